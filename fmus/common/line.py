"""Description of an overhead contact line, shared by every catenary model, and its file format.

A `Line` is one tension section of a simple catenary (contact wire hung by droppers from one
messenger wire, registration/steady arms on the contact wire and suspensions on the messenger at
every support): wires, tensions, spans, dropper layout, supports, damping. Every catenary model
(FE, modal, native) builds from it, so they are the same line by construction.

Line files (`load`, `Line.to_toml`): a TOML `[line]` table, either in a file of its own or inside
a scenario, with the field names of `Line` and `Wire` in SI units. `base = "en50318"` (a preset or
another line file) starts from that line and overrides what follows. Per-dropper quantities
(`dropper_stiffness` N/m, `dropper_axial_stiffness` EA in N, `contact_clamp_mass` and
`messenger_clamp_mass` kg) take one value or one per dropper position of a span; every span of
the section repeats them. Unknown keys, wrong types and values that break a rule of
`Line.validate` raise `LineError` naming the file, the key, the value and the rule.

Presets are the shipped line files fmus/common/lines/<name>.toml:
- `c270`: the modified Italian C270 of the reference paper (Facchinetti, Gasparetto, Bruni 2013,
  Table 1: contact wire 30 kN, 1.35 kg/m; messenger 16 kN, 1.08 kg/m; 57 m spans, 9 droppers).
  Everything else the paper does not give is a stated assumption (its `[line.sources]`).
- `en50318`: the reference catenary of EN 50318:2002 as independent codes report it (the
  standard's text was not at hand; its `[line.sources]` say which values are reported and which
  are assumed).
- `highspeed-27kn-65m` and `conventional-12kn-50m-presag`: two further simple catenaries of
  typical dimensions (no particular installation) for checking the models on other tensions,
  spans, presag and dropper layouts (droppers by their axial stiffness; per-dropper stiffness and
  clamp masses); their sources say what each value is.

Static loads (`static_loads`): the contact wire is held at its design profile (presag parabola
at the droppers, nominal height at the supports) by the droppers and the steady arms; with the
wire straight between consecutive hangers, vertical equilibrium of each hanger point gives its
static force from the wire weight, the clamp weight and the kink of the tensioned wire.

Static design of the droppers (`Line.design`): the messenger, a tensioned string held at the
encumbrance at both supports of a span and loaded by its weight and, at each dropper, the dropper
tension and the messenger clamp's weight, hangs at e - M(x) / T_m (M the bending moment of a simply
supported span under those loads). A dropper's stretched length is the messenger height minus the
contact wire's design height; its unstretched length L is that minus its static elongation T / k
(for an axial stiffness EA: L = stretched / (1 + T / EA), and k = EA / L). Every model uses these
per-dropper stiffnesses (`Line.dropper_k`). The FE's static design (fmus.common.fe.static.design,
with bending stiffness) gives dropper lengths within 5 mm of these on the shipped lines: the
messenger's bending stiffness rounds its kink at each support over sqrt(EJ / T), about 9 cm
(tests/test_line.py).

Static profile (`Line.static_height`, `Line.static_slope`): the contact wire's static height as a
tensioned string: the design height at every hanger (steady arm, droppers), straight between
them, plus the sag of its own weight w = rho_c g over each bay [a, b],
-w (s - a)(b - s) / (2 T_c) (about 2 mm in the middle of a 6 m bay at 30 kN). This is the static
equilibrium the FE catenary computes, up to its bending stiffness (a boundary layer
sqrt(EJ / T) long at each hanger); both catenaries' `contact[k].z` output it.

Installation tolerances (`dropper_height_error_std` m, at most 0.05; `dropper_height_error_seed`):
each dropper of the section has its unstretched length off by an error drawn from
N(0, std) with numpy's Generator(PCG64(seed)) (`Line.dropper_length_errors`). The FE static design
hangs both wires by the droppers of the changed lengths (fmus.common.fe.assembly: Newton on the
piecewise-linear dropper law from the design state), so the contact wire is not at its design
height at the droppers: a dropper shorter by e lifts the contact wire and pulls the messenger down,
together by about e (on EN 50318 the contact wire takes 43 % of it); a dropper slack at rest is
refused. Those contact-wire heights come from the FE design (fmus.common.fe.static.dropper_height_errors:
the line itself holds data and imports no model), and the static profile then runs over the whole
section (`Line.profile_hangers` given them, or fmus.common.fe.static.profile_hangers; repeating every section
instead of every span), so the modal catenary outputs the same irregular profile as the FE and
the FE window. Std 0 (the default) is today's line, bit for bit, and is not written by `to_toml`.
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import numpy as np

GRAVITY = 9.81  # m/s^2
LINES_DIR = Path(__file__).with_name("lines")


class LineError(ValueError):
    """A line description that breaks a rule; the message names the file, the key, the value and the rule."""


@dataclass(frozen=True)
class Wire:
    """A tensioned wire. tension (N), mass_per_length (kg/m), bending_stiffness EJ (N m^2)."""

    tension: float
    mass_per_length: float
    bending_stiffness: float

    def wave_speed(self) -> float:
        """Transverse wave propagation speed sqrt(T / rho A) (m/s)."""
        return float(np.sqrt(self.tension / self.mass_per_length))


PerDropper = float | tuple[float, ...]


@dataclass(frozen=True, kw_only=True)
class Line:
    """One tension section of a simple catenary. SI units throughout, heights upward.

    Positions along the line start at the first support (x = 0); support i is at i * span_length.
    Per-dropper fields hold one value for every dropper or one per entry of dropper_positions.
    """

    name: str
    contact_wire: Wire
    messenger: Wire
    span_length: float  # m
    n_spans: int  # spans in the tension section (the FE model uses all of them)
    dropper_positions: tuple[float, ...]  # m from the span's first support, increasing
    dropper_stiffness: PerDropper | None = None  # N/m in tension; none in compression (slack)
    dropper_axial_stiffness: PerDropper | None = None  # N, EA: k = EA / L, L from the static design
    encumbrance: float  # m, messenger height above the contact wire at the supports
    presag: float  # m, design sag of the contact wire at mid-span (>= 0, downward)
    contact_clamp_mass: PerDropper  # kg, dropper clamp on the contact wire
    messenger_clamp_mass: PerDropper  # kg, dropper clamp on the messenger wire
    steady_arm_mass: float  # kg, registration/steady arm mass on the contact wire at a support (m_r)
    steady_arm_stiffness: float  # N/m, vertical stiffness of the steady arm
    steady_arm_damping: float  # N s/m
    messenger_support_stiffness: float  # N/m, k_s (paper eq. 8)
    messenger_support_damping: float  # N s/m, c_s
    messenger_support_mass: float  # kg, lumped mass of the messenger support
    damping_alpha: float  # 1/s, Rayleigh mass-proportional structural damping of the wires
    damping_beta: float  # s, Rayleigh stiffness-proportional structural damping of the wires
    dropper_height_error_std: float = 0.0  # m, installation tolerance: std of each dropper's length error
    dropper_height_error_seed: int = 0  # seed of the errors' draw (dropper_length_errors)
    sources: dict = field(default_factory=dict, compare=False, hash=False)  # parameter -> source or assumption

    def __post_init__(self):
        for name in PER_DROPPER + ("dropper_positions",):
            value = getattr(self, name)
            if isinstance(value, (list, tuple, np.ndarray)):
                object.__setattr__(self, name, tuple(float(v) for v in value))
        self.validate()

    # --- rules -----------------------------------------------------------------------------
    def validate(self) -> None:
        where = f"line {self.name!r}"

        def number(name, value):
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise LineError(f"{where}: {name} = {value!r} must be a number")
            return float(value)

        def positive(name, value):
            if not (math.isfinite(number(name, value)) and value > 0):
                raise LineError(f"{where}: {name} = {value!r} must be a finite positive number")

        def non_negative(name, value):
            if not (math.isfinite(number(name, value)) and value >= 0):
                raise LineError(f"{where}: {name} = {value!r} must be finite and >= 0")

        if not isinstance(self.name, str) or not self.name.strip():
            raise LineError(f"line name = {self.name!r} must be a non-empty string")
        for wname in ("contact_wire", "messenger"):
            w = getattr(self, wname)
            if not isinstance(w, Wire):
                raise LineError(f"{where}: {wname} = {w!r} must be a Wire (tension, mass_per_length, bending_stiffness)")
            positive(f"{wname}.tension", w.tension)
            positive(f"{wname}.mass_per_length", w.mass_per_length)
            non_negative(f"{wname}.bending_stiffness", w.bending_stiffness)
        positive("span_length", self.span_length)
        if isinstance(self.n_spans, bool) or not isinstance(self.n_spans, (int, np.integer)) or self.n_spans < 1:
            raise LineError(f"{where}: n_spans = {self.n_spans!r} must be a whole number >= 1")
        if self.n_spans > MAX_SPANS:
            raise LineError(f"{where}: n_spans = {self.n_spans!r} must be at most {MAX_SPANS} (a tension section is "
                            f"a few km; {MAX_SPANS} spans of {self.span_length} m is {MAX_SPANS * self.span_length / 1000:g} km)")
        positive("encumbrance", self.encumbrance)
        for name in ("presag", "steady_arm_mass", "steady_arm_stiffness", "steady_arm_damping",
                     "messenger_support_stiffness", "messenger_support_damping", "messenger_support_mass",
                     "damping_alpha", "damping_beta"):
            non_negative(name, getattr(self, name))
        if not isinstance(self.dropper_positions, tuple) or not self.dropper_positions:
            raise LineError(f"{where}: dropper_positions = {self.dropper_positions!r} must be a non-empty list of "
                            "positions (m); a simple catenary needs droppers")
        for v in self.dropper_positions:
            number("dropper_positions", v)
        d = np.asarray(self.dropper_positions, dtype=float)
        if not np.all(np.isfinite(d)) or np.any(d <= 0) or np.any(d >= self.span_length):
            raise LineError(f"{where}: dropper_positions = {list(self.dropper_positions)} must lie strictly inside the "
                            f"span (0, {self.span_length}) m: a dropper outside the span (or the span shorter than its "
                            "dropper layout)")
        if np.any(np.diff(d) <= 0):
            raise LineError(f"{where}: dropper_positions = {list(self.dropper_positions)} must be strictly increasing")
        if (self.dropper_stiffness is None) == (self.dropper_axial_stiffness is None):
            raise LineError(f"{where}: give exactly one of dropper_stiffness (N/m) and dropper_axial_stiffness (EA, N); "
                            f"got dropper_stiffness = {self.dropper_stiffness!r}, dropper_axial_stiffness = "
                            f"{self.dropper_axial_stiffness!r}")
        for name in PER_DROPPER:
            value = getattr(self, name)
            if value is None:
                continue
            check = positive if name in ("dropper_stiffness", "dropper_axial_stiffness") else non_negative
            if isinstance(value, tuple):
                if len(value) != d.size:
                    raise LineError(f"{where}: {name} = {list(value)} has {len(value)} values but there are {d.size} "
                                    f"dropper_positions; give one value, or one per dropper position")
                for v in value:
                    check(name, v)
            else:
                check(name, value)
        if self.presag >= self.encumbrance:
            raise LineError(f"{where}: presag = {self.presag!r} m must be below the encumbrance {self.encumbrance} m")
        std = self.dropper_height_error_std
        if not (math.isfinite(number("dropper_height_error_std", std)) and 0 <= std <= MAX_HEIGHT_ERROR):
            raise LineError(f"{where}: dropper_height_error_std = {std!r} m must be finite, >= 0 and at most "
                            f"{MAX_HEIGHT_ERROR} m (an installation tolerance of dropper lengths, a few mm)")
        seed = self.dropper_height_error_seed
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise LineError(f"{where}: dropper_height_error_seed = {seed!r} must be a whole number >= 0")

    # --- derived geometry -----------------------------------------------------------------
    @property
    def length(self) -> float:
        return self.span_length * self.n_spans

    @property
    def n_droppers(self) -> int:
        """Droppers per span."""
        return len(self.dropper_positions)

    def per_dropper(self, name: str) -> np.ndarray:
        """A per-dropper field as one value per dropper of a span (n_droppers,)."""
        value = getattr(self, name)
        return np.broadcast_to(np.asarray(value, dtype=float), (self.n_droppers,)).copy()

    def clamp_masses(self) -> tuple[np.ndarray, np.ndarray]:
        """(contact, messenger) clamp mass (kg) of each dropper of a span."""
        return self.per_dropper("contact_clamp_mass"), self.per_dropper("messenger_clamp_mass")

    def dropper_k(self) -> np.ndarray:
        """Stiffness in tension (N/m) of each dropper of a span: dropper_stiffness, or EA / L with L
        the unstretched length of the static design (`design`)."""
        if self.dropper_stiffness is not None:
            return self.per_dropper("dropper_stiffness")
        return self.per_dropper("dropper_axial_stiffness") / self.design().dropper_length

    def support_positions(self, n_spans: int | None = None) -> np.ndarray:
        n = self.n_spans if n_spans is None else n_spans
        return np.arange(n + 1) * self.span_length

    def dropper_x(self, n_spans: int | None = None) -> np.ndarray:
        """Positions of every dropper over n_spans spans from x = 0 (m)."""
        n = self.n_spans if n_spans is None else n_spans
        d = np.asarray(self.dropper_positions, dtype=float)
        return (np.arange(n)[:, None] * self.span_length + d[None, :]).ravel()

    def dropper_length_errors(self) -> np.ndarray:
        """Installation error (m, + longer) of the unstretched length of every dropper of the section
        (dropper_x order), drawn from N(0, dropper_height_error_std) with numpy's
        Generator(PCG64(dropper_height_error_seed)); zeros for std 0."""
        n = self.n_spans * self.n_droppers
        if self.dropper_height_error_std == 0:
            return np.zeros(n)
        rng = np.random.Generator(np.random.PCG64(int(self.dropper_height_error_seed)))
        return rng.normal(0.0, float(self.dropper_height_error_std), n)

    def section_hangers(self, dropper_heights) -> tuple[np.ndarray, np.ndarray]:
        """(positions, heights) of the hangers of the whole section from x = 0: steady arms at every
        support, the droppers at design height plus `dropper_heights` (m, every dropper of the section
        in dropper_x order: fmus.common.fe.static.dropper_height_errors)."""
        L, n, nd = self.span_length, self.n_spans, self.n_droppers
        hx, hz = self.hangers()
        x = (np.arange(n)[:, None] * L + hx[None, :-1]).ravel()
        z = np.tile(hz[:-1], n)
        drop = np.ones(x.size, dtype=bool)
        drop[::nd + 1] = False
        z[drop] += np.asarray(dropper_heights, dtype=float)
        return np.append(x, n * L), np.append(z, 0.0)

    def profile_hangers(self, dropper_heights=None) -> tuple[np.ndarray, np.ndarray]:
        """The hangers that carry the static profile (`static_height`): one span (`hangers`, the
        profile repeats every span) without installation errors, the whole section
        (`section_hangers`, repeating every section) with them, whose dropper heights the caller
        gives (fmus.common.fe.static.profile_hangers does)."""
        if self.dropper_height_error_std == 0:
            return self.hangers()
        if dropper_heights is None:
            raise LineError(f"line {self.name!r}: dropper_height_error_std = {self.dropper_height_error_std:g} m: its "
                            f"static profile needs the dropper heights of the FE static design; take "
                            f"fmus.common.fe.static.profile_hangers(line)")
        return self.section_hangers(dropper_heights)

    def design_height(self, s: np.ndarray | float) -> np.ndarray:
        """Design contact-wire height (m, relative to nominal) at distance s from a span's first support:
        the presag parabola -presag * 4 s (L - s) / L^2, zero at the supports."""
        s = np.mod(np.asarray(s, dtype=float), self.span_length)
        L = self.span_length
        return -self.presag * 4.0 * s * (L - s) / L**2

    def hangers(self) -> tuple[np.ndarray, np.ndarray]:
        """(positions, design heights) of the hangers of one span, from the span's first support:
        steady arm at 0, the droppers, steady arm at L (m). Consecutive entries bound the bays."""
        x = np.concatenate(([0.0], np.asarray(self.dropper_positions, dtype=float), [self.span_length]))
        z = self.design_height(x)
        z[-1] = 0.0  # design_height wraps L to 0; the support is at nominal height
        return x, z

    @property
    def bay_curvature(self) -> float:
        """w / T of the contact wire (1/m): the curvature of its static sag between hangers."""
        return float(self.contact_wire.mass_per_length * GRAVITY / self.contact_wire.tension)

    def _bay(self, s, hangers=None):
        hx, hz = self.profile_hangers() if hangers is None else hangers
        s = np.mod(np.asarray(s, dtype=float), hx[-1])
        # bay [a, b) holding s; at a hanger the bay ahead of it (the contact point moves forward)
        j = np.clip(np.searchsorted(hx, s, side="right") - 1, 0, hx.size - 2)
        return s, hx[j], hx[j + 1], hz[j], hz[j + 1]

    def static_height(self, s: np.ndarray | float, hangers=None) -> np.ndarray:
        """Static contact-wire height (m, relative to nominal) at distance s from a span's first
        support (s is taken modulo the span; with installation errors s is the line position, taken
        modulo the section, and `hangers` = fmus.common.fe.static.profile_hangers(line) carry the droppers'
        heights): design height at the hangers, straight between them,
        plus the bay sag -w (s - a)(b - s) / (2 T) of the wire's weight between hangers a, b.

        The sag does not change `static_loads`: a symmetric parabola over a bay of length l adds
        the slopes -w l / (2 T) and +w l / (2 T) at its ends, so at each hanger the tension's extra
        kink is exactly the half weights w (l_left + l_right) / 2 that `static_loads` already lumps
        there (tests/test_modal_static_profile.py checks the balance numerically)."""
        s, a, b, za, zb = self._bay(s, hangers)
        chord = za + (zb - za) * (s - a) / (b - a)
        return chord - 0.5 * self.bay_curvature * (s - a) * (b - s)

    def static_slope(self, s: np.ndarray | float, hangers=None) -> np.ndarray:
        """d static_height / ds (1); at a hanger, where the slope jumps, that of the bay ahead."""
        s, a, b, za, zb = self._bay(s, hangers)
        return (zb - za) / (b - a) - 0.5 * self.bay_curvature * ((b - s) - (s - a))

    def wave_speed(self) -> float:
        """Wave propagation speed of the contact wire (m/s): the limit of any train speed."""
        return self.contact_wire.wave_speed()

    def design(self) -> "Design":
        """Static design of one (periodic) span: dropper tensions, messenger heights and dropper
        lengths (module docstring, "Static design of the droppers")."""
        loads = static_loads(self)
        L = self.span_length
        x = np.asarray(self.dropper_positions, dtype=float)
        w = self.messenger.mass_per_length * GRAVITY
        P = loads.dropper + self.per_dropper("messenger_clamp_mass") * GRAVITY
        r_a = 0.5 * w * L + np.sum(P * (L - x)) / L
        moment = r_a * x - 0.5 * w * x**2 - np.array([np.sum(P[:j] * (x[j] - x[:j])) for j in range(x.size)])
        z_m = self.encumbrance - moment / self.messenger.tension
        stretched = z_m - self.design_height(x)
        if self.dropper_stiffness is not None:
            length = stretched - loads.dropper / self.per_dropper("dropper_stiffness")
        else:
            length = stretched / (1.0 + loads.dropper / self.per_dropper("dropper_axial_stiffness"))
        if np.any(length <= 0):
            bad = int(np.argmin(length))
            raise LineError(f"line {self.name!r}: encumbrance = {self.encumbrance} m leaves dropper {bad + 1} at "
                            f"{x[bad]} m with a non-positive length ({length[bad]:.3f} m); the messenger sags below "
                            "the contact wire: raise the encumbrance or the messenger tension")
        return Design(dropper_tension=loads.dropper, messenger_height=z_m, dropper_length=length,
                      steady_arm=loads.steady_arm, messenger_support=loads.messenger_support)

    # --- changes and the file form --------------------------------------------------------
    def with_overrides(self, **values) -> "Line":
        """A copy with scalar overrides; dotted names address wires ('contact_wire.tension').
        Setting dropper_stiffness replaces an axial stiffness EA and the other way round."""
        direct, wires = {}, {}
        for key, value in values.items():
            if "." in key:
                wname, attr = key.split(".", 1)
                if wname not in ("contact_wire", "messenger") or attr not in Wire.__dataclass_fields__:
                    raise LineError(f"line {self.name!r}: unknown parameter {key!r}")
                wires.setdefault(wname, {})[attr] = float(value)
            elif key in Line.__dataclass_fields__ and key not in ("name", "sources", "contact_wire", "messenger"):
                direct[key] = value
            else:
                raise LineError(f"line {self.name!r}: unknown parameter {key!r}")
        if "dropper_stiffness" in direct and "dropper_axial_stiffness" not in direct:
            direct["dropper_axial_stiffness"] = None
        if "dropper_axial_stiffness" in direct and "dropper_stiffness" not in direct:
            direct["dropper_stiffness"] = None
        for wname, attrs in wires.items():
            direct[wname] = replace(getattr(self, wname), **attrs)
        return replace(self, **direct)

    def to_table(self) -> dict:
        """The line as its TOML `[line]` table (plain Python values)."""
        t = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None:
                continue
            if isinstance(value, Wire):
                value = {a.name: float(getattr(value, a.name)) for a in fields(Wire)}
            elif isinstance(value, tuple):
                value = [float(v) for v in value]
            elif f.name == "sources":
                value = {str(k): str(v) for k, v in value.items()}
                if not value:
                    continue
            elif f.name in ("dropper_height_error_std", "dropper_height_error_seed") and \
                    self.dropper_height_error_std == 0:
                continue
            elif f.name in ("n_spans", "dropper_height_error_seed"):
                value = int(value)
            elif f.name != "name":
                value = float(value)
            t[f.name] = value
        return t

    def to_toml(self) -> str:
        """The line as a line file (`load` reads it back to an equal Line, bit for bit)."""
        t = self.to_table()
        out = ["[line]"]
        tables = {}
        for key, value in t.items():
            if isinstance(value, dict):
                tables[key] = value
            else:
                out.append(f"{key} = {_toml_value(value)}")
        for key, value in tables.items():
            out += ["", f"[line.{key}]"] + [f"{json.dumps(k) if not k.isidentifier() else k} = {_toml_value(v)}"
                                            for k, v in value.items()]
        return "\n".join(out) + "\n"


def _toml_value(v) -> str:
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"no TOML form for {v!r}")


PER_DROPPER = ("dropper_stiffness", "dropper_axial_stiffness", "contact_clamp_mass", "messenger_clamp_mass")
MAX_SPANS = 1000
MAX_HEIGHT_ERROR = 0.05  # m, bound of dropper_height_error_std: installation tolerances are a few mm
OPTIONAL_KEYS = ("dropper_height_error_std", "dropper_height_error_seed")


@dataclass(frozen=True)
class StaticLoads:
    """Static forces (N, positive = the element pulls the contact wire up) holding the contact wire
    at its design profile in one (periodic) span."""

    dropper: np.ndarray  # N, tension of each dropper of the span
    steady_arm: float  # N, vertical force of the steady arm at each support
    messenger_support: float  # N, vertical reaction at each messenger support (messenger weight + droppers)


@dataclass(frozen=True)
class Design:
    """Static design of one span (`Line.design`)."""

    dropper_tension: np.ndarray  # N, each dropper of the span
    messenger_height: np.ndarray  # m, messenger above the nominal contact wire height at each dropper
    dropper_length: np.ndarray  # m, unstretched length of each dropper
    steady_arm: float  # N, steady-arm force on the contact wire at each support
    messenger_support: float  # N, vertical reaction at each messenger support


def static_loads(line: Line) -> StaticLoads:
    """Dropper tensions and support forces of an interior span (spans repeat, so every span of the
    section has the same loads). The chords between consecutive hangers (steady arm, droppers,
    next steady arm) at their design heights give the kinks; each bay's weight goes half to each
    end. That is exact for the static profile `Line.static_height` (chords plus the symmetric
    bay sag, whose end slopes carry exactly those half weights)."""
    L = line.span_length
    d = np.asarray(line.dropper_positions, dtype=float)
    # hanger points of one period: steady arm at 0, droppers, steady arm at L
    xs, zs = line.hangers()
    w = line.contact_wire.mass_per_length * GRAVITY
    T = line.contact_wire.tension
    slopes = np.diff(zs) / np.diff(xs)
    seg = np.diff(xs)
    mc, mm = line.clamp_masses()
    # droppers (interior points 1..n): weight of half the adjacent segments + clamp - tension kink
    drop = w * 0.5 * (seg[:-1] + seg[1:]) + mc * GRAVITY + T * (slopes[:-1] - slopes[1:])
    # steady arm: periodic neighbours are the last dropper of the previous span and the first of this one
    arm = w * 0.5 * (seg[0] + seg[-1]) + T * (slopes[-1] - slopes[0])
    msg = line.messenger.mass_per_length * GRAVITY * L + drop.sum() + np.sum(mm * GRAVITY)
    if np.any(drop <= 0):
        bad = int(np.argmin(drop))
        raise LineError(f"line {line.name!r}: dropper {bad + 1} at {d[bad]} m would need a compressive static force "
                        f"({drop[bad]:.1f} N) to hold the presag {line.presag} m; droppers cannot push")
    return StaticLoads(dropper=drop, steady_arm=float(arm), messenger_support=float(msg))


# --- line files ------------------------------------------------------------------------------------

WIRE_KEYS = tuple(f.name for f in fields(Wire))
# key -> (kind, rule text); kinds: real (a number), int, str, list (numbers), per (a number or a list), wire, sources
KEYS = {
    "base": ("str", "a line preset name or a line file to start from"),
    "name": ("str", "a non-empty string"),
    "span_length": ("real", "a number (m)"),
    "n_spans": ("int", "a whole number"),
    "dropper_positions": ("list", "a list of numbers (m from the span's first support)"),
    "dropper_stiffness": ("per", "a number (N/m) or a list of one per dropper position"),
    "dropper_axial_stiffness": ("per", "a number (EA, N) or a list of one per dropper position"),
    "encumbrance": ("real", "a number (m)"),
    "presag": ("real", "a number (m)"),
    "contact_clamp_mass": ("per", "a number (kg) or a list of one per dropper position"),
    "messenger_clamp_mass": ("per", "a number (kg) or a list of one per dropper position"),
    "steady_arm_mass": ("real", "a number (kg)"),
    "steady_arm_stiffness": ("real", "a number (N/m)"),
    "steady_arm_damping": ("real", "a number (N s/m)"),
    "messenger_support_stiffness": ("real", "a number (N/m)"),
    "messenger_support_damping": ("real", "a number (N s/m)"),
    "messenger_support_mass": ("real", "a number (kg)"),
    "damping_alpha": ("real", "a number (1/s)"),
    "damping_beta": ("real", "a number (s)"),
    "dropper_height_error_std": ("real", "a number (m, std of the dropper length errors)"),
    "dropper_height_error_seed": ("int", "a whole number (seed of the dropper length errors)"),
    "contact_wire": ("wire", "a table of tension (N), mass_per_length (kg/m), bending_stiffness (N m2)"),
    "messenger": ("wire", "a table of tension (N), mass_per_length (kg/m), bending_stiffness (N m2)"),
    "sources": ("sources", "a table of strings (what each value comes from)"),
}


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check_types(table: dict, where: str) -> None:
    if not isinstance(table, dict):
        raise LineError(f"{where}: [line] must be a table, got {table!r}")
    for key, value in table.items():
        if key not in KEYS:
            raise LineError(f"{where}: [line] unknown key {key!r} = {value!r}; known: {', '.join(KEYS)}")
        kind, rule = KEYS[key]
        ok = {"real": _is_number(value), "int": isinstance(value, int) and not isinstance(value, bool),
              "str": isinstance(value, str),
              "list": isinstance(value, list) and all(_is_number(v) for v in value),
              "per": _is_number(value) or (isinstance(value, list) and all(_is_number(v) for v in value)),
              "wire": isinstance(value, dict), "sources": isinstance(value, dict)}[kind]
        if not ok:
            raise LineError(f"{where}: [line] {key} = {value!r} must be {rule}")
        if kind == "wire":
            for k, v in value.items():
                if k not in WIRE_KEYS:
                    raise LineError(f"{where}: [line.{key}] unknown key {k!r} = {v!r}; known: {', '.join(WIRE_KEYS)}")
                if not _is_number(v):
                    raise LineError(f"{where}: [line.{key}] {k} = {v!r} must be a number")
        if kind == "sources":
            for k, v in value.items():
                if not isinstance(v, str):
                    raise LineError(f"{where}: [line.sources] {k} = {v!r} must be a string")


class _BaseCycle(LineError):
    """A chain of `base` keys that comes back to a file it started from (said once, unwrapped)."""


def from_table(table: dict, source: str = "line", base_dir: str | Path | None = None, *,
               chain: tuple[str, ...] = ()) -> Line:
    """A Line from its `[line]` table; `source` names the file in errors, `base_dir` resolves `base`;
    `chain` lists the line files whose `base` led here (a file met twice is a cycle)."""
    _check_types(table, source)
    table = dict(table)
    base_name = table.pop("base", None)
    if base_name is not None:
        try:
            base = load(base_name, base_dir, chain=chain)
        except _BaseCycle:
            raise
        except LineError as e:
            raise LineError(f"{source}: [line] base = {base_name!r}: {e}") from None
        merged = base.to_table()
        for key, value in table.items():
            if key in ("contact_wire", "messenger"):
                merged[key] = {**merged[key], **value}
            else:
                merged[key] = value
        if "dropper_stiffness" in table and "dropper_axial_stiffness" not in table:
            merged.pop("dropper_axial_stiffness", None)
        if "dropper_axial_stiffness" in table and "dropper_stiffness" not in table:
            merged.pop("dropper_stiffness", None)
        changed = sorted(k for k in table if k not in ("name", "sources"))
        if "name" not in table:
            merged["name"] = base.name if not changed else f"{base.name}-modified"
        sources = {k: v for k, v in base.sources.items() if k.split(".")[0] not in changed}
        if changed:
            sources["overrides"] = f"{base.name} with {', '.join(changed)} from {source}"
        merged["sources"] = {**sources, **table.get("sources", {})}
        table = merged
    missing = [k for k in KEYS if k not in table and k not in ("base", "sources", "dropper_stiffness",
                                                                "dropper_axial_stiffness", *OPTIONAL_KEYS)]
    if "name" in missing and source not in ("line", "<line text>"):
        table["name"] = Path(source).stem
        missing.remove("name")
    if missing:
        raise LineError(f"{source}: [line] misses {', '.join(missing)} (or start from a preset: base = \"c270\")")
    for wname in ("contact_wire", "messenger"):
        gone = [k for k in WIRE_KEYS if k not in table[wname]]
        if gone:
            raise LineError(f"{source}: [line.{wname}] misses {', '.join(gone)}")
    kw = {k: v for k, v in table.items() if k not in ("contact_wire", "messenger")}
    try:
        return Line(contact_wire=Wire(**table["contact_wire"]), messenger=Wire(**table["messenger"]), **kw)
    except LineError as e:
        raise LineError(f"{source}: {e}") from None


# The shipped files are read once, at import: an FMU's Python sources stay imported after the
# importer removes the folder it unpacked them to, and a later instance still finds the presets.
_PRESET_TEXT = {p.stem: p.read_text(encoding="utf-8") for p in sorted(LINES_DIR.glob("*.toml"))}


def presets() -> list[str]:
    """Names of the shipped line files."""
    return sorted(_PRESET_TEXT)


def _looks_like_toml(spec: str) -> bool:
    return "\n" in spec or "=" in spec or spec.lstrip().startswith("[")


def load(spec, base_dir: str | Path | None = None, *, chain: tuple[str, ...] = ()) -> Line:
    """A Line from a preset name, a path to a line file (relative to base_dir if given) or the
    TOML text itself. The TOML holds a `[line]` table (or the table's keys at its top level).
    `chain`: the files whose `base` led here (from_table); meeting one of them again is refused."""
    if isinstance(spec, Line):
        return spec
    if not isinstance(spec, (str, Path)):
        raise LineError(f"line = {spec!r} must be a preset name ({', '.join(presets())}), a line file or its TOML text")
    text, source, folder, key = None, None, None, None  # key: what a base cycle is told by (None: TOML text)
    if isinstance(spec, str) and _looks_like_toml(spec):
        text, source = spec, "<line text>"
        folder = Path(base_dir) if base_dir is not None else None
    elif isinstance(spec, str) and spec in _PRESET_TEXT:
        text, source, folder = _PRESET_TEXT[spec], f"fmus/common/lines/{spec}.toml", LINES_DIR
        key = source
    else:
        path = Path(spec)
        if not path.is_absolute() and base_dir is not None:
            path = Path(base_dir) / path
        if not path.is_file():
            raise LineError(f"line = {str(spec)!r}: neither a line preset ({', '.join(presets())}) nor a line file "
                            f"({path} is not a file)")
        key = str(path.resolve())
    if key in chain:
        loop = [*chain[chain.index(key):], key]
        raise _BaseCycle(f"the line files' base keys form a cycle: {' -> '.join(loop)} (each starts from the next): "
                         "let one of them start from a preset or give its keys itself")
    if key is not None:
        chain = (*chain, key)
    if text is None:
        source, folder = str(path), path.parent
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as e:
            raise LineError(f"{path}: cannot read the line file: {e}") from None
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise LineError(f"{source}: not valid TOML: {e}") from None
    table = d["line"] if set(d) == {"line"} and isinstance(d["line"], dict) else d
    return from_table(table, source, folder, chain=chain)


def preset(name: str) -> Line:
    """A shipped line by name (also a line file or TOML text: see `load`)."""
    return load(name)


def c270() -> Line:
    """Modified C270 of the reference paper, contact wire tension raised to 30 kN."""
    return load("c270")


def en50318() -> Line:
    """EN 50318:2002 reference catenary as reported by independent codes (standard's text not at hand)."""
    return load("en50318")
