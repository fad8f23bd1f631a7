"""Parameters of the real-time modal catenary (paper section 3.2 and Table 2).

`ModalParameters` is a frozen, validated description of one real-time model: the line it
represents (`fmus.common.line.Line`, shared with the FE catenary), the moving window of
`n_spans` spans, the modal bases of the contact and messenger wires (eq. 1), where the shift
forward happens, the integration step and the contact points. Every rule it enforces is stated
in the error it raises (parameter, value, rule).

Presets are the paper's Table 2 configurations, named as there: '<spans>s-<Nm>-<Nc>[-tum|-tms]'
(Nm messenger coordinates first, as the paper writes them).

Window geometry (window coordinate s = x - x_window, 0 <= s <= LT = n_spans * L):
- the window always starts and ends at a support, so the droppers and supports sit at the same
  window coordinates after every shift (their shape matrices are constant);
- 'tum' (under the mast): the shift happens when the leading contact point reaches the support
  at s = ceil(n_spans / 2) * L (end of the 2nd span for 3 spans, of the 3rd for 5: paper sec. 4);
- 'tms' (mid-span): half a span later, s = (ceil(n_spans / 2) + 0.5) * L (middle of the 4th span
  for 5 spans); refused where it would bring the leading contact closer than one span to the
  window's front end (3 and 4 spans, as the paper says for 3 spans);
- every contact point stays at least half a span from the rear end: the contacts must fit in
  the window's central part;
- 'none' (a study mode, no shift): the window is the stretch of the line from its first support,
  n_spans = 3 up to the line's whole tension section (line.n_spans); the run must fit in it (the
  model refuses a step that would bring the leading contact closer than one span to the front
  end). From a preset, Nc and Nm scale with n_spans (the preset's modes per metre, Table 2's
  lambda_min) unless given. It is the no-shift reference of the shift-artefact study
  (benchmarks/shift_artefact.py), not a real-time configuration.

How the window shifts (`shift_scheme`, README "Shift forward" has the measurement):
- 'classic' (default): the paper's shift forward, the fields projected on the window moved a span
  ahead (assembly.shift_matrix); the native build ports this one;
- 'absorbing': the same shift, plus viscous layers over the half span at each end of the window
  (the margins no contact point enters), matched to each wire's impedance, that absorb the waves
  the pinned ends would reflect back onto the contact (assembly.absorbing_layers).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..common.line import Line, LineError, c270, preset as line_preset
from ..common.ports import DEFAULT_STEP, MAX_CONTACTS, Port, catenary_ports


class ModalParameterError(ValueError):
    """A modal-catenary parameter that breaks a rule; the message names parameter, value and rule."""


# name -> (n_spans, n_modes_messenger, n_modes_contact, shift, shift_scheme): paper Table 2 and
# section 4.1, classic shift forward
TABLE2 = ("3s-75-115", "3s-50-135", "5s-75-115-tum", "5s-75-115-tms", "5s-50-135")
PRESETS: dict[str, tuple[int, int, int, str, str]] = {
    "3s-75-115": (3, 75, 115, "tum", "classic"),
    "3s-50-135": (3, 50, 135, "tum", "classic"),
    "5s-75-115-tum": (5, 75, 115, "tum", "classic"),
    "5s-75-115-tms": (5, 75, 115, "tms", "classic"),
    "5s-50-135": (5, 50, 135, "tum", "classic"),
    # The recommended real-time model, from the convergence sweep against FE (`catenary-hil paper
    # --sweep`, with the dropper clamp masses): C270, 3mass-hs, 300 km/h, banded force r.m.s. +1.9 /
    # +2.7 / +0.6 % to FE in 0-2 / 7-18 / 0-20 Hz, the smallest worst band of the 3-5 span windows that
    # fit the 0.5 ms budget (none reaches 2 % in every band); 760 coordinates on 4 spans.
    "rt-best": (4, 304, 456, "tum", "absorbing"),
}
ALIASES = {"5s-75-115": "5s-75-115-tum"}
DEFAULT_PRESET = "3s-75-115"

# Largest modal basis per wire: about four times the largest preset's (rt-best, Nc = 456); the step
# data hold dense N x N shift matrices (32 MB each at N = 2000), checked before any is built.
MAX_MODES = 2000
MIN_SPANS, MAX_SPANS = 3, 5  # paper section 3.2: "a minimum of three and a maximum of five spans"
SHIFTS = ("tum", "tms", "none")
SHIFT_SCHEMES = ("classic", "absorbing")


@dataclass(frozen=True)
class ModalParameters:
    """One real-time modal catenary. SI units.

    line: the overhead line (fmus/common/line.py); default the paper's modified C270.
    n_spans: spans in the moving window, 3..5 (paper sec. 3.2). LT = n_spans * line.span_length.
    n_modes_contact: Nc, sine modes of the contact wire over LT (eq. 1). Paper: 115 or 135.
    n_modes_messenger: Nm, sine modes of the messenger wire over LT (eq. 1). Paper: 75 or 50.
    shift: 'tum' (shift when the leading contact reaches a support) or 'tms' (at mid-span), sec. 4;
        'none': no shift, a window over n_spans of the line from its first support (study mode,
        the whole run must fit in it; n_spans up to line.n_spans).
    shift_scheme: 'classic' (the paper's shift forward, default) or 'absorbing' (the same shift
        with absorbing layers over the contact-free half span at each window end; README "Shift forward").
    step: s, fixed integration step; 0.5 ms as the paper's HIL board (sec. 2, 3.2).
    n_contacts: active contact points (collector strips), 1..MAX_CONTACTS.
    offsets: m, position of each contact point relative to the train reference (forward positive).
    x_start: m, train reference position at t = 0; negative means two spans into the line.
    name: the preset name it was made from (informative only).
    """

    line: Line = field(default_factory=c270)
    n_spans: int = 3
    n_modes_contact: int = 115
    n_modes_messenger: int = 75
    shift: str = "tum"
    shift_scheme: str = "classic"
    step: float = DEFAULT_STEP
    n_contacts: int = 1
    offsets: tuple[float, ...] = (0.0,)
    x_start: float = -1.0
    name: str = DEFAULT_PRESET

    def __post_init__(self):
        object.__setattr__(self, "offsets", tuple(float(o) for o in self.offsets))
        self.validate()

    # --- construction ---------------------------------------------------------------------
    @classmethod
    def preset(cls, name: str = DEFAULT_PRESET, line: Line | str | None = None, **overrides) -> "ModalParameters":
        """A Table 2 configuration on `line` (a Line or a line preset name; default c270), with
        keyword overrides of any field (n_spans, n_modes_contact, ..., offsets)."""
        key = ALIASES.get(str(name).lower(), str(name).lower())
        if key not in PRESETS:
            known = ", ".join(list(PRESETS) + list(ALIASES))
            raise ModalParameterError(f"preset = {name!r} is not a modal catenary preset; known: {known}")
        n_spans, nm, nc, shift, scheme = PRESETS[key]
        if "window_spans" in overrides:  # the FMU's name of the window's span count (the line's n_spans is its section)
            if "n_spans" in overrides:
                raise ModalParameterError("give the window's span count once: window_spans or n_spans")
            overrides["n_spans"] = overrides.pop("window_spans")
        if line is None:
            line = c270()
        elif not isinstance(line, Line):
            try:
                line = line_preset(line)
            except LineError as e:
                raise ModalParameterError(f"line = {line!r}: {e}") from None
        kw = dict(line=line, n_spans=n_spans, n_modes_contact=nc, n_modes_messenger=nm, shift=shift,
                  shift_scheme=scheme, name=key)
        unknown = set(overrides) - set(cls.__dataclass_fields__)
        if unknown:
            raise ModalParameterError(f"unknown modal parameter(s) {sorted(unknown)}; known: {sorted(cls.__dataclass_fields__)}")
        if overrides.get("shift") == "none" and "n_spans" in overrides:
            # no-shift study window: keep the preset's modes per metre (Table 2's lambda_min) unless given
            ratio = float(overrides["n_spans"]) / n_spans
            kw["n_modes_contact"] = int(round(nc * ratio))
            kw["n_modes_messenger"] = int(round(nm * ratio))
        kw.update(overrides)
        if "offsets" in overrides and "n_contacts" not in overrides:
            kw["n_contacts"] = len(overrides["offsets"])
        return cls(**kw)

    def with_(self, **changes) -> "ModalParameters":
        return replace(self, **changes)

    # --- derived --------------------------------------------------------------------------
    @property
    def span(self) -> float:
        return float(self.line.span_length)

    @property
    def window_length(self) -> float:
        """LT (m), total length of the modelled window (eq. 1)."""
        return self.n_spans * self.span

    @property
    def n_modes(self) -> int:
        return self.n_modes_contact + self.n_modes_messenger

    @property
    def shift_position(self) -> float:
        """Window coordinate (m) the leading contact point reaches when the window shifts forward
        (inf for shift 'none': the window never shifts)."""
        if self.shift == "none":
            return math.inf
        base = math.ceil(self.n_spans / 2) * self.span
        return base + (0.5 * self.span if self.shift == "tms" else 0.0)

    @property
    def lead_limit(self) -> float:
        """Window coordinate (m) the leading contact point may not pass: the shift position, or for
        shift 'none' one span before the window's front end (the end of the run that fits)."""
        return self.window_length - self.span if self.shift == "none" else self.shift_position

    def window_start(self, x_lead: float) -> float:
        """Line position of the window's rear end (a support) that puts a leading contact point at
        x_lead in [s_shift - L, s_shift): where the model starts, and where it is after each shift.
        For shift 'none', the line's first support."""
        if self.shift == "none":
            return 0.0
        L = self.span
        j = math.floor((x_lead - self.shift_position) / L) + 1
        return j * L

    @property
    def active_offsets(self) -> np.ndarray:
        return np.asarray(self.offsets[: self.n_contacts], dtype=float)

    @property
    def x_start_resolved(self) -> float:
        """Train reference position at t = 0 (m): x_start, or two spans into the line if negative."""
        return 2.0 * self.span if self.x_start < 0 else float(self.x_start)

    def min_wavelengths(self) -> tuple[float, float]:
        """(lambda_c_min, lambda_m_min) in m, paper eq. 9: 2 LT / N."""
        return 2 * self.window_length / self.n_modes_contact, 2 * self.window_length / self.n_modes_messenger

    # --- rules ----------------------------------------------------------------------------
    def validate(self) -> None:
        def fail(name, value, rule):
            raise ModalParameterError(f"{name} = {value!r}: {rule}")

        if not isinstance(self.line, Line):
            fail("line", self.line, "must be a fmus.common.line.Line")
        if self.shift not in SHIFTS:
            fail("shift", self.shift, f"must be one of {SHIFTS} (under the mast / mid-span / no shift)")
        if self.shift_scheme not in SHIFT_SCHEMES:
            fail("shift_scheme", self.shift_scheme, f"must be one of {SHIFT_SCHEMES}")
        if isinstance(self.n_spans, bool) or int(self.n_spans) != self.n_spans:
            fail("n_spans", self.n_spans, "must be a whole number of spans")
        if self.shift == "none":
            if not MIN_SPANS <= self.n_spans <= self.line.n_spans:
                fail("n_spans", self.n_spans, f"with shift 'none' the window is a stretch of the line from its first "
                                              f"support: {MIN_SPANS} to {self.line.n_spans} spans (line {self.line.name!r})")
            if self.shift_scheme != "classic":
                fail("shift_scheme", self.shift_scheme, "shift 'none' never shifts: the scheme would not apply; "
                                                        "use shift_scheme 'classic'")
        elif not MIN_SPANS <= self.n_spans <= MAX_SPANS:
            fail("n_spans", self.n_spans, f"the window must hold {MIN_SPANS} to {MAX_SPANS} whole spans (paper sec. 3.2); "
                                          f"longer windows only with shift 'none' (a study mode)")
        for name in ("n_modes_contact", "n_modes_messenger"):
            n = getattr(self, name)
            if isinstance(n, bool) or int(n) != n:
                fail(name, n, "must be a whole number")
            need = 2 * int(self.n_spans)
            if n > MAX_MODES:
                fail(name, n, f"at most {MAX_MODES} modes per wire (parameters.MAX_MODES: the step data hold dense "
                              f"N x N matrices, {8 * MAX_MODES ** 2 / 1e6:.0f} MB each at the limit)")
            if n < need:
                fail(name, n, f"too few coordinates: at least {need} sine modes are needed over {self.n_spans} spans "
                              f"for the shortest wavelength 2 LT / N (eq. 9) to resolve one span of {self.span} m")
        if not (isinstance(self.step, (int, float)) and math.isfinite(self.step) and self.step > 0):
            fail("step", self.step, "must be a finite positive time step in seconds")
        LT, L = self.window_length, self.span
        s_shift = self.lead_limit
        if s_shift > LT - L + 1e-9:
            fail("shift", self.shift, f"with {self.n_spans} spans the shift at s = {s_shift:g} m would bring the leading "
                                      f"contact closer than one span to the window's front end (LT = {LT:g} m); "
                                      f"use 'tum' or 5 spans (paper sec. 4)")
        if isinstance(self.n_contacts, bool) or int(self.n_contacts) != self.n_contacts \
                or not 1 <= self.n_contacts <= MAX_CONTACTS:
            fail("n_contacts", self.n_contacts, f"must be a whole number in 1..{MAX_CONTACTS}")
        if len(self.offsets) < self.n_contacts:
            fail("offsets", self.offsets, f"needs one offset per active contact point (n_contacts = {self.n_contacts})")
        off = self.active_offsets
        if not np.all(np.isfinite(off)):
            fail("offsets", self.offsets, "must be finite")
        spread = float(off.max() - off.min())
        # leading contact at s_shift - L just after a shift (for 'none': at least one span in); rear margin L / 2
        room = s_shift - L - 0.5 * L
        if spread > room + 1e-9:
            fail("offsets", tuple(off.tolist()), f"the contact points spread over {spread:g} m but the window's central part holds "
                                        f"at most {room:g} m ({self.n_spans} spans, shift '{self.shift}': every contact "
                                        f"must stay half a span from the rear end); use more spans")
        if not (isinstance(self.x_start, (int, float)) and math.isfinite(self.x_start)):
            fail("x_start", self.x_start, "must be finite (negative means two spans into the line)")
        if self.line.wave_speed() <= 0:  # pragma: no cover - Line already checks tension and mass
            fail("line", self.line.name, "contact wire wave speed must be positive")


MODAL_OVERRIDES = ("window_spans", "n_modes_contact", "n_modes_messenger", "shift", "shift_scheme")
# The modal catenary FMUs' own parameter ports (after the shared catenary ports), used by the
# pythonfmu adapter (fmu.py) and the native build (native/build.py).
# start values: the default preset's (read-only information; the preset holds unless they are set)
_SPANS, _NM, _NC, _SHIFT, _SCHEME = PRESETS[DEFAULT_PRESET]
MODAL_PORTS = [
    Port("preset", "parameter", "String", "", DEFAULT_PRESET,
         f"modal catenary preset (paper Table 2; rt-best: the sweep's recommendation): {', '.join(PRESETS)}"),
    Port("window_spans", "parameter", "Integer", "", _SPANS, "spans in the moving window, 3..5 (up to the line's tension section "
         "with shift none; overrides the preset when set); the line's own n_spans is its tension section"),
    Port("n_modes_contact", "parameter", "Integer", "", _NC,
         "contact-wire modal coordinates Nc (overrides the preset when set)"),
    Port("n_modes_messenger", "parameter", "Integer", "", _NM,
         "messenger-wire modal coordinates Nm (overrides the preset when set)"),
    Port("shift", "parameter", "String", "", _SHIFT,
         "where the window shifts forward: tum (under the mast) or tms (mid-span); overrides the preset when set; "
         "none = study mode, no shift: a window of window_spans (up to the line's tension section) from the line's first "
         "support that the whole run must fit in"),
    Port("shift_scheme", "parameter", "String", "", _SCHEME,
         "how the window shifts: classic (the paper's shift forward) or absorbing (the same shift with absorbing "
         "layers over the contact-free half span at each window end, which remove the 4-5 Hz shift artefact; see the "
         "model's README)"),
]


def modal_catenary_ports() -> list[Port]:
    """Every port of the modal catenary FMUs, in value-reference order."""
    return catenary_ports() + MODAL_PORTS
