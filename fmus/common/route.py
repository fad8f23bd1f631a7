"""Description of a route (tension sections joined by overlaps) and its static design as strings.

A `Route` is a sequence of tension sections (`Section`), each a `Line` (fmus/common/line.py: wires,
tensions, dropper layout, supports, damping) laid out on its own geometry: its position along the
route, its span lengths, the contact wire's design height offset and the messenger's encumbrance
at each support, and optional stitch wires. Consecutive sections share masts over their overlap
spans. The file format is documented in fmus/common/routes/README.md; presets are the shipped
files fmus/common/routes/<name>.toml.

Geometry of a section. Support i is at position + sum of the first i spans. A span of length L_i
carries the line's droppers at s * L_i / L (s its dropper_positions, L its span_length). The
contact wire's design height is the support offsets interpolated linearly plus the presag parabola
-p_i 4 s (L_i - s) / L_i^2, with p_i = presag * L_i / L. The messenger is held at offset +
encumbrance at every support; both wires are pinned at the section's first and last support.

Static design (`design`), the string design of Line.design without its periodicity: the contact
wire (tension T_c, weight w_c) is held at its design height at every hanger (steady arms at the
supports, droppers); a tensioned string between point supports is straight between them plus the
bay sag -w (s - a)(b - s) / (2 T), so each hanger's reaction is the half weights of its bays, its
clamp's weight and the tension's kink T (slope_left - slope_right). These reactions are the dropper
tensions and the steady-arm forces (on the wire; at the end supports the terminations'). The
messenger and the stitch wires are strings loaded by their weights, the dropper tensions and the
messenger clamps, held at the messenger supports: one sparse linear solve of the string network
(exact at the nodes for strings under nodal and uniform loads) gives their heights at every
dropper. A dropper's stretched length is the height of the wire it hangs from minus the contact
wire's design height; its unstretched length subtracts the elongation T / k (for an axial
stiffness EA: L = stretched / (1 + T / EA)).

Stitch wires: at a stitched support a wire of the given length and tension is clamped to the
messenger at support +- length / 2 and carries the droppers between its ends (their messenger
clamps sit on it); it pulls the messenger down at its two clamps by what it carries. Its height at
a dropper is the chord between its clamps minus M(x) / T_s, M the moment of a simply supported
beam of its length under its weight and the droppers' loads (tests/test_route.py checks this).
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .line import GRAVITY, Line, LineError, _toml_value, from_table as line_from_table, load as load_line

ROUTES_DIR = Path(__file__).with_name("routes")
MAST_TOLERANCE = 1e-3  # m: two supports closer than this are one mast
RUNNING_TOLERANCE = 1e-6  # m: a contact wire with |offset| below this is at operating height (in running)
MAX_SECTIONS = 1000


class RouteError(LineError):
    """A route description that breaks a rule; the message names the file, the key, the value and the rule."""


# --- the description -------------------------------------------------------------------------------

@dataclass(frozen=True)
class Stitch:
    """Stitch wires of a section: one of each at every support in `supports`."""

    length: float  # m, between its two clamps on the messenger (centred on the support)
    tension: float  # N
    mass_per_length: float  # kg/m
    supports: tuple[int, ...]  # indices of the stitched supports (interior supports of the section)


@dataclass(frozen=True)
class Section:
    """One tension section on the route. Lengths in m along the route, heights upward from the
    operating contact-wire height."""

    name: str
    line: Line
    position: float  # m, route position of the first support
    spans: tuple[float, ...]  # m, length of each span
    height_offset: tuple[float, ...]  # m, contact-wire design height at each support (0: operating height)
    encumbrance: tuple[float, ...]  # m, messenger above the contact wire at each support
    stitch: Stitch | None = None

    @property
    def n_spans(self) -> int:
        return len(self.spans)

    @property
    def support_x(self) -> np.ndarray:
        return self.position + np.concatenate(([0.0], np.cumsum(self.spans)))

    @property
    def start(self) -> float:
        return float(self.position)

    @property
    def end(self) -> float:
        return float(self.support_x[-1])

    def dropper_s(self) -> np.ndarray:
        """(n_spans, n_droppers) distance of each dropper from its span's first support: the line's
        layout stretched to each span."""
        d = np.asarray(self.line.dropper_positions, dtype=float)
        return np.asarray(self.spans)[:, None] / self.line.span_length * d[None, :]

    def dropper_x(self) -> np.ndarray:
        """Route position of every dropper, span by span."""
        return (self.support_x[:-1, None] + self.dropper_s()).ravel()

    def per_dropper(self, name: str) -> np.ndarray:
        """A per-dropper field of the line for every dropper of the section."""
        return np.tile(self.line.per_dropper(name), self.n_spans)

    def design_height(self, x) -> np.ndarray:
        """Contact-wire design height (m) at route positions x inside the section: the support
        offsets interpolated linearly, plus each span's presag parabola."""
        x = np.asarray(x, dtype=float)
        sx = self.support_x
        i = np.clip(np.searchsorted(sx, x, side="right") - 1, 0, self.n_spans - 1)
        L = np.asarray(self.spans)[i]
        s = x - sx[i]
        off = np.asarray(self.height_offset)
        presag = self.line.presag * L / self.line.span_length
        return off[i] + (off[i + 1] - off[i]) * s / L - presag * 4.0 * s * (L - s) / L**2

    def stitched_droppers(self) -> list[np.ndarray]:
        """For each stitched support, the indices (dropper_x order) of the droppers its stitch carries."""
        if self.stitch is None:
            return []
        xd = self.dropper_x()
        out = []
        for k in self.stitch.supports:
            c = self.support_x[k]
            out.append(np.flatnonzero(np.abs(xd - c) < 0.5 * self.stitch.length))
        return out


@dataclass(frozen=True)
class Route:
    """Tension sections along a route, in order of position."""

    name: str
    sections: tuple[Section, ...]
    sources: dict = field(default_factory=dict, compare=False, hash=False)

    @property
    def start(self) -> float:
        return self.sections[0].start

    @property
    def end(self) -> float:
        return self.sections[-1].end

    def overlaps(self) -> list[tuple[int, float, float]]:
        """(index of the outgoing section, first, last route position) of every overlap."""
        return [(k, self.sections[k + 1].start, self.sections[k].end) for k in range(len(self.sections) - 1)]

    def to_toml(self) -> str:
        """The route as a route file with every section's line written out in it (`load` reads it
        back to an equal Route, bit for bit): what a model gets when it is handed the route."""
        out = ["[route]", f"name = {_toml_value(self.name)}"]
        if self.sources:
            out += ["", "[route.sources]"] + [f"{json.dumps(str(k))} = {_toml_value(str(v))}"
                                              for k, v in self.sources.items()]
        for sec in self.sections:
            out += ["", "[[route.section]]", f"name = {_toml_value(sec.name)}",
                    f"position = {_toml_value(float(sec.position))}",
                    f"span_length = {_toml_value([float(v) for v in sec.spans])}",
                    f"height_offset = {_toml_value([float(v) for v in sec.height_offset])}",
                    f"encumbrance = {_toml_value([float(v) for v in sec.encumbrance])}"]
            if sec.stitch is not None:
                st = sec.stitch
                out += ["", "[route.section.stitch]", f"length = {_toml_value(float(st.length))}",
                        f"tension = {_toml_value(float(st.tension))}",
                        f"mass_per_length = {_toml_value(float(st.mass_per_length))}",
                        f"supports = {_toml_value([int(k) for k in st.supports])}"]
            line = sec.line.to_toml().splitlines()
            out += [""] + [ln.replace("[line", "[route.section.line", 1) if ln.startswith("[line") else ln
                           for ln in line]
        return "\n".join(out) + "\n"

    def masts(self) -> np.ndarray:
        """Route position of every mast (supports of overlapping sections are one mast)."""
        x = np.sort(np.concatenate([s.support_x for s in self.sections]))
        keep = np.concatenate(([True], np.diff(x) > MAST_TOLERANCE))
        return x[keep]


# --- the rules ---------------------------------------------------------------------------------------

def _check_section(sec: Section, where: str) -> None:
    L = np.asarray(sec.spans)
    n = L.size
    if sec.line.dropper_height_error_std != 0:
        raise RouteError(f"{where}: line {sec.line.name!r} has dropper_height_error_std = "
                         f"{sec.line.dropper_height_error_std} m: installation errors are not drawn on a route "
                         "(its design is the design geometry); give the line without them")
    for key, values, count, rule in (("height_offset", sec.height_offset, n + 1, None),
                                     ("encumbrance", sec.encumbrance, n + 1, "positive")):
        if len(values) != count:
            raise RouteError(f"{where}: {key} = {list(values)} has {len(values)} values but the section has "
                             f"{count} supports ({n} spans); give one value, or one per support")
        for i, v in enumerate(values):
            if not math.isfinite(v) or (rule == "positive" and v <= 0):
                raise RouteError(f"{where}: {key}[{i}] = {v!r} m must be finite" + (" and > 0" if rule else ""))
        if key == "encumbrance":
            bad = [i for i, v in enumerate(values) if v <= sec.line.presag]
            if bad:
                raise RouteError(f"{where}: encumbrance[{bad[0]}] = {values[bad[0]]} m must be above the "
                                 f"presag {sec.line.presag} m")
    st = sec.stitch
    if st is None:
        return
    for key in ("length", "tension", "mass_per_length"):
        v = getattr(st, key)
        if not (math.isfinite(v) and v > 0):
            raise RouteError(f"{where}: stitch.{key} = {v!r} must be a finite positive number")
    sx, xd = sec.support_x, sec.dropper_x()
    for k in st.supports:
        if not 0 < k < n:
            raise RouteError(f"{where}: stitch.supports has {k}: a stitch wire hangs at an interior support "
                             f"(1 ... {n - 1}); supports 0 and {n} are the section's terminations")
        half = 0.5 * st.length
        if half >= min(L[k - 1], L[k]):
            raise RouteError(f"{where}: stitch.length = {st.length} m reaches beyond the spans next to support {k} "
                             f"({L[k - 1]:g} m, {L[k]:g} m): its clamps must lie inside them")
        for end in (sx[k] - half, sx[k] + half):
            near = np.min(np.abs(xd - end))
            if near < MAST_TOLERANCE:
                raise RouteError(f"{where}: stitch.length = {st.length} m puts a clamp at x = {end:g} m on a dropper "
                                 "of the section: a stitch wire ends between droppers")
        left = np.sum((xd > sx[k] - half) & (xd < sx[k]))
        right = np.sum((xd < sx[k] + half) & (xd > sx[k]))
        if left == 0 or right == 0:
            raise RouteError(f"{where}: stitch.length = {st.length} m carries no dropper on one side of support "
                             f"{k} (x = {sx[k]:g} m; droppers carried: {left} before, {right} after): a stitch wire "
                             "carries at least the first dropper on either side")


def check(route: Route, source: str = "route") -> None:
    """The rules of a route (each section's, then how the sections join): one RouteError naming
    the file, the key, the value and the rule."""
    secs = route.sections
    if not secs:
        raise RouteError(f"{source}: [route] has no [[route.section]]; a route holds at least one tension section")
    if len(secs) > MAX_SECTIONS:
        raise RouteError(f"{source}: [route] has {len(secs)} sections; at most {MAX_SECTIONS}")
    names = [s.name for s in secs]
    for k, sec in enumerate(secs):
        _check_section(sec, f"{source}: [[route.section]] {sec.name!r}")
        if names.index(sec.name) != k:
            raise RouteError(f"{source}: [[route.section]] name = {sec.name!r} is given twice; section names are unique")
    for k in range(len(secs) - 1):
        a, b = secs[k], secs[k + 1]
        where = f"{source}: [[route.section]] {b.name!r}"
        if b.start <= a.start:
            raise RouteError(f"{where}: position = {b.start:g} m must be beyond the previous section {a.name!r} "
                             f"(position {a.start:g} m): sections are listed in order along the route")
        if b.start > a.end + MAST_TOLERANCE:
            raise RouteError(f"{where}: position = {b.start:g} m leaves a gap after section {a.name!r}, which ends at "
                             f"x = {a.end:g} m: no contact wire over {a.end:g} ... {b.start:g} m; consecutive "
                             "sections overlap over shared masts")
        if b.start > a.end - MAST_TOLERANCE:
            raise RouteError(f"{where}: position = {b.start:g} m is the last support of section {a.name!r}: "
                             "consecutive sections overlap by at least one span on shared masts")
        if k + 2 < len(secs) and secs[k + 2].start < a.end - MAST_TOLERANCE:
            c = secs[k + 2]
            raise RouteError(f"{source}: [[route.section]] {c.name!r}: position = {c.start:g} m lies inside section "
                             f"{a.name!r} (ends at {a.end:g} m): only consecutive sections overlap")
        if b.end <= a.end + MAST_TOLERANCE:
            raise RouteError(f"{where}: ends at x = {b.end:g} m, inside section {a.name!r} (ends at {a.end:g} m): a "
                             "section must reach beyond the one before it")
        # masts of the overlap: every support of either section in it is a support of the other
        for s1, s2 in ((b, a), (a, b)):
            x1, x2 = s1.support_x, s2.support_x
            inside = np.flatnonzero((x1 >= b.start - MAST_TOLERANCE) & (x1 <= a.end + MAST_TOLERANCE))
            for i in inside:
                j = int(np.argmin(np.abs(x2 - x1[i])))
                if abs(x2[j] - x1[i]) > MAST_TOLERANCE:
                    raise RouteError(f"{source}: [[route.section]] {s1.name!r}: support {i} at x = {x1[i]:g} m lies in "
                                     f"the overlap {b.start:g} ... {a.end:g} m but is no mast of section {s2.name!r} "
                                     f"(nearest: its support {j} at x = {x2[j]:g} m): the sections of an overlap "
                                     "share its masts (span_length, position)")
    # every wire at or above operating height; at every mast one wire in running
    for sec in secs:
        for i, h in enumerate(sec.height_offset):
            if h < -RUNNING_TOLERANCE:
                raise RouteError(f"{source}: [[route.section]] {sec.name!r}: height_offset[{i}] = {h!r} m at x = "
                                 f"{sec.support_x[i]:g} m puts the contact wire below operating height in the running "
                                 "zone; offsets are >= 0 (an out-of-running wire is raised)")
    for x in route.masts():
        wires = [(sec.name, i, sec.height_offset[i]) for sec in secs
                 if sec.start - MAST_TOLERANCE <= x <= sec.end + MAST_TOLERANCE
                 for i in [int(np.argmin(np.abs(sec.support_x - x)))]]
        if all(abs(h) > RUNNING_TOLERANCE for *_, h in wires):
            kind = "an overlap" if len(wires) > 1 else "a section"
            got = ", ".join(f"section {n!r} height_offset[{i}] = {h:g} m" for n, i, h in wires)
            raise RouteError(f"{source}: {got}: no contact wire in running at the mast x = {x:g} m in {kind}; at "
                             "every mast one wire is at operating height (offset 0)")


# --- the static design -------------------------------------------------------------------------------

def string_network(n_nodes: int, strings, load: np.ndarray, fixed: np.ndarray, height: np.ndarray):
    """Static heights of tensioned strings sharing nodes: `strings` lists (nodes, x, tension,
    mass_per_length) with each string's nodes in order along it; `load` (N, downward) acts at the
    nodes; the nodes `fixed` are held at `height`. Each bay of length l adds T / l [[1, -1], [-1, 1]]
    and half its weight to either end (the linear element, exact at the nodes of a string).
    Returns the node heights and the upward reactions at the fixed nodes."""
    rows, cols, vals = [], [], []
    f = -np.asarray(load, dtype=float).copy()
    for nodes, x, T, m in strings:
        nodes, x = np.asarray(nodes), np.asarray(x, dtype=float)
        a, b, l = nodes[:-1], nodes[1:], np.diff(x)
        k = T / l
        rows += [a, b, a, b]
        cols += [a, b, b, a]
        vals += [k, k, -k, -k]
        np.add.at(f, a, -0.5 * m * GRAVITY * l)
        np.add.at(f, b, -0.5 * m * GRAVITY * l)
    K = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(n_nodes, n_nodes)).tocsr()
    z = np.zeros(n_nodes)
    z[fixed] = height
    free = np.setdiff1d(np.arange(n_nodes), fixed)
    if free.size:
        z[free] = spla.spsolve(K[free][:, free].tocsc(), f[free] - K[free][:, fixed] @ z[fixed])
    return z, (K @ z - f)[fixed]


def sag_profile(xn: np.ndarray, zn: np.ndarray, curvature: float, x) -> np.ndarray:
    """Height at x of a string through the nodes (xn, zn): straight between them plus the bay sag
    -curvature (x - a)(b - x) / 2 of its weight (curvature = w / T)."""
    x = np.asarray(x, dtype=float)
    j = np.clip(np.searchsorted(xn, x, side="right") - 1, 0, xn.size - 2)
    a, b = xn[j], xn[j + 1]
    return zn[j] + (zn[j + 1] - zn[j]) * (x - a) / (b - a) - 0.5 * curvature * (x - a) * (b - x)


@dataclass(frozen=True)
class StitchDesign:
    """Static design of one stitch wire (heights upward from operating height)."""

    support: int  # index of its support in the section
    x: np.ndarray  # m, its clamps and the droppers it carries, in order
    z: np.ndarray  # m, its height there
    droppers: np.ndarray  # indices (section dropper order) of the droppers it carries
    clamp_force: np.ndarray  # N, downward pull on the messenger at its two clamps


@dataclass(frozen=True)
class SectionDesign:
    """Static design of one tension section (forces in N, upward positive on the wire they hold)."""

    section: Section
    support_x: np.ndarray  # m
    contact_support_height: np.ndarray  # m, steady-arm (registration) height at each support = height offset
    messenger_support_height: np.ndarray  # m, offset + encumbrance
    dropper_x: np.ndarray  # m
    contact_height: np.ndarray  # m, contact-wire design height at each dropper
    upper_height: np.ndarray  # m, height of the wire each dropper hangs from (messenger or stitch wire)
    messenger_height: np.ndarray  # m, messenger height at each dropper position
    dropper_tension: np.ndarray  # N
    dropper_length: np.ndarray  # m, unstretched
    dropper_k: np.ndarray  # N/m, stiffness in tension
    steady_arm_force: np.ndarray  # N, on the contact wire at each support (ends: the termination's reaction)
    messenger_support_force: np.ndarray  # N, on the messenger at each support (ends: the termination's)
    messenger_x: np.ndarray  # m, the messenger's nodes (supports, its droppers, stitch clamps)
    messenger_z: np.ndarray  # m
    stitches: tuple[StitchDesign, ...]

    def contact_static_height(self, x) -> np.ndarray:
        """Static contact-wire height at route positions x: design height at the hangers, straight
        between them, plus the bay sag of its weight."""
        xn, zn = self._contact_nodes()
        return sag_profile(xn, zn, self.section.line.bay_curvature, x)

    def _contact_nodes(self):
        xn = np.concatenate([self.support_x, self.dropper_x])
        zn = np.concatenate([self.contact_support_height, self.contact_height])
        order = np.argsort(xn, kind="stable")
        return xn[order], zn[order]

    def messenger_static_height(self, x) -> np.ndarray:
        m = self.section.line.messenger
        return sag_profile(self.messenger_x, self.messenger_z, m.mass_per_length * GRAVITY / m.tension, x)


def design(section: Section) -> SectionDesign:
    """The string design of one section from its own geometry (module docstring)."""
    line = section.line
    sx, xd = section.support_x, section.dropper_x()
    off = np.asarray(section.height_offset, dtype=float)
    zc = section.design_height(xd)
    where = f"section {section.name!r} (line {line.name!r})"
    steady, tension = _contact_wire(section, where)
    net = _MessengerNetwork(section, tension)
    length, k = _dropper_lengths(section, net.upper - zc, tension, net.on_stitch, where)
    return SectionDesign(section=section, support_x=sx, contact_support_height=off.copy(),
                         messenger_support_height=off + np.asarray(section.encumbrance), dropper_x=xd,
                         contact_height=zc, upper_height=net.upper, messenger_height=net.messenger_at,
                         dropper_tension=tension, dropper_length=length, dropper_k=k, steady_arm_force=steady,
                         messenger_support_force=net.r_m, messenger_x=net.messenger_x, messenger_z=net.messenger_z,
                         stitches=net.stitches())


def _contact_wire(section: Section, where: str) -> tuple[np.ndarray, np.ndarray]:
    """(steady-arm forces, dropper tensions): the contact wire held at every hanger at its design
    height; the reactions are those forces. RouteError if a dropper would have to push."""
    line = section.line
    sx, xd = section.support_x, section.dropper_x()
    ns = sx.size
    off = np.asarray(section.height_offset, dtype=float)
    zc = section.design_height(xd)
    mc = section.per_dropper("contact_clamp_mass")
    xn = np.concatenate([sx, xd])
    order = np.argsort(xn, kind="stable")
    cw = line.contact_wire
    loads = np.concatenate([np.zeros(ns), mc * GRAVITY])
    nodes = np.empty(xn.size, dtype=np.int64)
    nodes[order] = np.arange(xn.size)
    _, reaction = string_network(xn.size, [(np.arange(xn.size), xn[order], cw.tension, cw.mass_per_length)],
                                 loads[order], nodes, np.concatenate([off, zc]))
    steady, tension = reaction[:ns], reaction[ns:]
    if np.any(tension <= 0):
        bad = int(np.argmin(tension))
        raise RouteError(f"{where}: the dropper at x = {xd[bad]:.3f} m would need a compressive static force "
                         f"({tension[bad]:.1f} N) to hold the contact wire's design height; droppers cannot push")
    return steady, tension


class _MessengerNetwork:
    """The messenger and the stitch wires as one string network, hung at the supports and loaded by
    the dropper tensions and the messenger clamps: its heights, support reactions and, per stitch
    wire, its nodes and positions."""

    def __init__(self, section: Section, tension: np.ndarray):
        line = section.line
        self.section = section
        sx, xd = section.support_x, section.dropper_x()
        ns, nd = sx.size, xd.size
        off = np.asarray(section.height_offset, dtype=float)
        mm = section.per_dropper("messenger_clamp_mass")
        self.stitched = stitched = section.stitched_droppers()
        self.on_stitch = on_stitch = np.zeros(nd, dtype=bool)
        for idx in stitched:
            on_stitch[idx] = True
        clamp_x = []
        if section.stitch is not None:
            for k in section.stitch.supports:
                clamp_x += [sx[k] - 0.5 * section.stitch.length, sx[k] + 0.5 * section.stitch.length]
        mx = np.concatenate([sx, xd[~on_stitch], np.asarray(clamp_x, dtype=float)])
        m_order = np.argsort(mx, kind="stable")
        n_m = mx.size
        n_nodes = n_m + int(on_stitch.sum())
        load = np.zeros(n_nodes)
        p = tension + mm * GRAVITY
        load[ns:ns + int((~on_stitch).sum())] = p[~on_stitch]  # the messenger's own droppers
        # global nodes: the messenger's (supports, its droppers, stitch clamps), then each stitch wire's droppers
        strings = [(m_order, mx[m_order], line.messenger.tension, line.messenger.mass_per_length)]
        upper_node = np.empty(nd, dtype=np.int64)
        upper_node[~on_stitch] = ns + np.arange(int((~on_stitch).sum()))
        next_node = n_m
        self.stitch_nodes = []
        n_free = int((~on_stitch).sum())
        for s_i, idx in enumerate(stitched):
            ca, cb = ns + n_free + 2 * s_i, ns + n_free + 2 * s_i + 1
            own = np.arange(next_node, next_node + idx.size)
            next_node += idx.size
            upper_node[idx] = own
            load[own] = p[idx]
            nodes_s = np.concatenate([[ca], own, [cb]])
            x_s = np.concatenate([[mx[ca]], xd[idx], [mx[cb]]])
            strings.append((nodes_s, x_s, section.stitch.tension, section.stitch.mass_per_length))
            self.stitch_nodes.append((nodes_s, x_s))
        support_z = off + np.asarray(section.encumbrance)
        self.z, self.r_m = string_network(n_nodes, strings, load, np.arange(ns), support_z)
        self.upper = self.z[upper_node]
        self.messenger_x, self.messenger_z = mx[m_order], self.z[m_order]
        mline = line.messenger
        self.messenger_at = sag_profile(self.messenger_x, self.messenger_z,
                                        mline.mass_per_length * GRAVITY / mline.tension, xd)

    def stitches(self) -> tuple[StitchDesign, ...]:
        """Each stitch wire's design: its nodes' heights and the pull at its two clamps."""
        section, z = self.section, self.z
        out = []
        for s_i, ((nodes_s, x_s), idx) in enumerate(zip(self.stitch_nodes, self.stitched)):
            zs = z[nodes_s]
            T, w = section.stitch.tension, section.stitch.mass_per_length * GRAVITY
            l0, l1 = x_s[1] - x_s[0], x_s[-1] - x_s[-2]
            pull = np.array([-(T * (zs[1] - zs[0]) / l0 - 0.5 * w * l0), -(T * (zs[-2] - zs[-1]) / l1 - 0.5 * w * l1)])
            out.append(StitchDesign(support=section.stitch.supports[s_i], x=x_s, z=zs, droppers=idx,
                                    clamp_force=pull))
        return tuple(out)


def _dropper_lengths(section: Section, stretched: np.ndarray, tension: np.ndarray, on_stitch: np.ndarray,
                     where: str) -> tuple[np.ndarray, np.ndarray]:
    """(unstretched lengths, stiffnesses) of the droppers stretched to `stretched` under `tension`;
    RouteError if a wire above sags below the contact wire."""
    line, xd = section.line, section.dropper_x()
    if line.dropper_stiffness is not None:
        length = stretched - tension / section.per_dropper("dropper_stiffness")
    else:
        length = stretched / (1.0 + tension / section.per_dropper("dropper_axial_stiffness"))
    if np.any(length <= 0):
        bad = int(np.argmin(length))
        raise RouteError(f"{where}: the dropper at x = {xd[bad]:.3f} m gets a non-positive length ({length[bad]:.3f} m): "
                         f"the {'stitch wire' if on_stitch[bad] else 'messenger'} sags below the contact wire: raise "
                         "the encumbrance or the tension")
    k = (section.per_dropper("dropper_stiffness") if line.dropper_stiffness is not None
         else section.per_dropper("dropper_axial_stiffness") / length)
    return length, k


def handover(a: SectionDesign, b: SectionDesign, points: int = 4001) -> tuple[float, float] | None:
    """Static handover of the overlap of sections a (outgoing) and b (incoming): the first route
    position where b's static contact-wire height comes down to a's (interpolated), and the height
    there; None where the two wires are at the same height over the whole overlap."""
    x = np.linspace(b.section.start, a.section.end, points)
    d = b.contact_static_height(x) - a.contact_static_height(x)
    if np.all(np.abs(d) < RUNNING_TOLERANCE):
        return None
    below = np.flatnonzero(d <= 0)
    if below.size == 0:
        return None
    j = int(below[0])
    if j == 0:
        xh = float(x[0])
    else:
        xh = float(x[j - 1] + (x[j] - x[j - 1]) * d[j - 1] / (d[j - 1] - d[j]))
    return xh, float(a.contact_static_height(xh))


# --- route files -------------------------------------------------------------------------------------

ROUTE_KEYS = {"name": "a non-empty string", "line": "a line preset, a line file or a [line] table (the sections' default)",
              "section": "an array of tables [[route.section]]", "sources": "a table of strings"}
SECTION_KEYS = {
    "name": "a non-empty string",
    "line": "a line preset, a line file (relative to the route file) or a [line] table",
    "position": "a number (m, route position of the first support)",
    "span_length": "a number (m) or a list of one per span",
    "n_spans": "a whole number >= 1",
    "height_offset": "a number (m) or a list of one per support",
    "encumbrance": "a number (m) or a list of one per support",
    "stitch": "a table of length (m), tension (N), mass_per_length (kg/m) and optionally supports",
    "repeat": "a whole number >= 1 (the section stands for that many copies, each `pitch` further along)",
    "pitch": "a number (m) > 0, the distance between the first supports of consecutive copies",
}
STITCH_KEYS = {"length": "a number (m)", "tension": "a number (N)", "mass_per_length": "a number (kg/m)",
               "supports": "a list of support indices (whole numbers)"}


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _numbers(v) -> bool:
    return _is_number(v) or (isinstance(v, list) and bool(v) and all(_is_number(x) for x in v))


def _section(t, k: int, default_line, source: str, base_dir) -> Section:
    label = f"[[route.section]] {k}"
    if not isinstance(t, dict):
        raise RouteError(f"{source}: {label} = {t!r} must be a table")
    if isinstance(t.get("name"), str) and t["name"].strip():
        label = f"[[route.section]] {t['name']!r}"
    where = f"{source}: {label}"
    for key, value in t.items():
        if key not in SECTION_KEYS:
            raise RouteError(f"{where}: unknown key {key!r} = {value!r}; known: {', '.join(SECTION_KEYS)}")
    checks = {"name": lambda v: isinstance(v, str) and bool(v.strip()), "line": lambda v: isinstance(v, (str, dict)),
              "position": _is_number, "span_length": _numbers,
              "n_spans": lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 1,
              "height_offset": _numbers, "encumbrance": _numbers, "stitch": lambda v: isinstance(v, dict),
              "repeat": lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 1,
              "pitch": lambda v: _is_number(v) and math.isfinite(v) and v > 0}
    for key, value in t.items():
        if not checks[key](value):
            raise RouteError(f"{where}: {key} = {value!r} must be {SECTION_KEYS[key]}")
    if "position" not in t:
        raise RouteError(f"{where}: misses position (m, the route position of its first support)")
    spec = t.get("line", default_line)
    if spec is None:
        raise RouteError(f"{where}: misses line (a preset, a line file or a [line] table; or give [route] line)")
    try:
        line = (line_from_table(spec, f"{source}: {label} [line]", base_dir) if isinstance(spec, dict)
                else load_line(spec, base_dir))
    except LineError as e:
        raise RouteError(str(e) if isinstance(spec, dict) else f"{where}: line: {e}") from None
    spans = t.get("span_length", line.span_length)
    if isinstance(spans, list):
        if "n_spans" in t and t["n_spans"] != len(spans):
            raise RouteError(f"{where}: n_spans = {t['n_spans']} but span_length lists {len(spans)} spans; give one "
                             "or make them agree")
        spans = tuple(float(v) for v in spans)
    else:
        spans = (float(spans),) * int(t.get("n_spans", line.n_spans))
    for i, v in enumerate(spans):
        if not (math.isfinite(v) and v > 0):
            raise RouteError(f"{where}: span_length = {t.get('span_length')!r}: span {i} is {v!r} m; spans are "
                             "finite positive lengths")
    n = len(spans)

    def per_support(key, default):
        v = t.get(key, default)
        return tuple(float(x) for x in v) if isinstance(v, list) else (float(v),) * (n + 1)

    stitch = None
    if "stitch" in t:
        st = t["stitch"]
        for key, value in st.items():
            if key not in STITCH_KEYS:
                raise RouteError(f"{where}: [stitch] unknown key {key!r} = {value!r}; known: {', '.join(STITCH_KEYS)}")
            ok = (isinstance(value, list) and all(isinstance(x, int) and not isinstance(x, bool) for x in value)
                  if key == "supports" else _is_number(value))
            if not ok:
                raise RouteError(f"{where}: stitch.{key} = {value!r} must be {STITCH_KEYS[key]}")
        missing = [key for key in ("length", "tension", "mass_per_length") if key not in st]
        if missing:
            raise RouteError(f"{where}: [stitch] misses {', '.join(missing)}")
        sup = tuple(st.get("supports", range(1, n)))
        if len(set(sup)) != len(sup):
            raise RouteError(f"{where}: stitch.supports = {list(sup)} names a support twice")
        stitch = Stitch(length=float(st["length"]), tension=float(st["tension"]),
                        mass_per_length=float(st["mass_per_length"]), supports=tuple(sorted(sup)))
    return Section(name=t.get("name", f"{k}"), line=line, position=float(t["position"]), spans=spans,
                   height_offset=per_support("height_offset", 0.0),
                   encumbrance=per_support("encumbrance", line.encumbrance), stitch=stitch)


def _copies(t, sec: Section, source: str) -> list[Section]:
    """A section table's sections: itself, or its `repeat` copies named <name>-1 ... <name>-N at
    position + i pitch (the copies then meet the route's rules like any other sections)."""
    where = f"{source}: [[route.section]] {sec.name!r}"
    if "repeat" not in t:
        if "pitch" in t:
            raise RouteError(f"{where}: pitch = {t['pitch']!r} m without repeat; pitch is the distance between "
                             "the copies of a repeated section (give repeat = N)")
        return [sec]
    n = t["repeat"]
    if n > MAX_SECTIONS:
        raise RouteError(f"{where}: repeat = {n} copies; a route has at most {MAX_SECTIONS} sections")
    if n > 1 and "pitch" not in t:
        raise RouteError(f"{where}: repeat = {n} misses pitch (m, the distance between the first supports of "
                         "consecutive copies)")
    pitch = float(t.get("pitch", 0.0))
    return [replace(sec, name=f"{sec.name}-{i + 1}", position=sec.position + i * pitch) for i in range(n)]


def from_table(table: dict, source: str = "route", base_dir: str | Path | None = None) -> Route:
    """A Route from its `[route]` table; `source` names the file in errors, `base_dir` resolves line files."""
    if not isinstance(table, dict):
        raise RouteError(f"{source}: [route] must be a table, got {table!r}")
    for key, value in table.items():
        if key not in ROUTE_KEYS:
            raise RouteError(f"{source}: [route] unknown key {key!r} = {value!r}; known: {', '.join(ROUTE_KEYS)}")
    name = table.get("name", Path(source).stem if source not in ("route", "<route text>") else None)
    if not isinstance(name, str) or not name.strip():
        raise RouteError(f"{source}: [route] name = {name!r} must be {ROUTE_KEYS['name']}")
    default_line = table.get("line")
    if default_line is not None and not isinstance(default_line, (str, dict)):
        raise RouteError(f"{source}: [route] line = {default_line!r} must be {ROUTE_KEYS['line']}")
    secs = table.get("section", [])
    if not isinstance(secs, list):
        raise RouteError(f"{source}: [route] section = {secs!r} must be {ROUTE_KEYS['section']}")
    sources = table.get("sources", {})
    if not isinstance(sources, dict) or not all(isinstance(v, str) for v in sources.values()):
        raise RouteError(f"{source}: [route.sources] = {sources!r} must be {ROUTE_KEYS['sources']}")
    sections = []
    for k, t in enumerate(secs):
        sections += _copies(t, _section(t, k, default_line, source, base_dir), source)
        if len(sections) > MAX_SECTIONS:
            raise RouteError(f"{source}: [route] has {len(sections)} sections by [[route.section]] {k}; at most "
                             f"{MAX_SECTIONS}")
    route = Route(name=name, sections=tuple(sections), sources=dict(sources))
    check(route, source)
    return route


# The shipped files are read once, at import (as the line presets are).
_PRESET_TEXT = {p.stem: p.read_text(encoding="utf-8") for p in sorted(ROUTES_DIR.glob("*.toml"))}


def presets() -> list[str]:
    """Names of the shipped route files."""
    return sorted(_PRESET_TEXT)


def load(spec, base_dir: str | Path | None = None) -> Route:
    """A Route from a preset name, a route file (relative to base_dir if given) or the TOML text."""
    if isinstance(spec, Route):
        return spec
    if not isinstance(spec, (str, Path)):
        raise RouteError(f"route = {spec!r} must be a route preset ({', '.join(presets())}), a route file or its TOML text")
    if isinstance(spec, str) and ("\n" in spec or "=" in spec or spec.lstrip().startswith("[")):
        text, source, folder = spec, "<route text>", Path(base_dir) if base_dir is not None else None
    elif isinstance(spec, str) and spec in _PRESET_TEXT:
        text, source, folder = _PRESET_TEXT[spec], f"fmus/common/routes/{spec}.toml", ROUTES_DIR
    else:
        path = Path(spec)
        if not path.is_absolute() and base_dir is not None:
            path = Path(base_dir) / path
        if not path.is_file():
            raise RouteError(f"route = {str(spec)!r}: neither a route preset ({', '.join(presets())}) nor a route "
                             f"file ({path} is not a file)")
        source, folder = str(path), path.parent
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as e:
            raise RouteError(f"{path}: cannot read the route file: {e}") from None
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise RouteError(f"{source}: not valid TOML: {e}") from None
    if set(d) != {"route"} or not isinstance(d["route"], dict):
        raise RouteError(f"{source}: a route file holds one [route] table (with its [[route.section]]), got "
                         f"{', '.join(map(repr, d)) or 'nothing'}")
    return from_table(d["route"], source, folder)


def design_table(route: Route) -> dict:
    """The route's static design as plain values (the `catenary-hil route` JSON)."""
    designs = [design(s) for s in route.sections]
    out = {"route": route.name, "start_m": route.start, "end_m": route.end, "masts_m": route.masts().tolist(),
           "sources": {str(k): str(v) for k, v in route.sources.items()}, "sections": [], "overlaps": []}
    for sec, d in zip(route.sections, designs):
        out["sections"].append({
            "name": sec.name, "line": sec.line.name, "position_m": sec.start, "end_m": sec.end,
            "span_length_m": list(sec.spans), "support_x_m": d.support_x.tolist(),
            "height_offset_m": list(sec.height_offset), "encumbrance_m": list(sec.encumbrance),
            "steady_arm_height_m": d.contact_support_height.tolist(),
            "messenger_support_height_m": d.messenger_support_height.tolist(),
            "steady_arm_force_N": d.steady_arm_force.tolist(),
            "messenger_support_force_N": d.messenger_support_force.tolist(),
            "dropper_x_m": d.dropper_x.tolist(), "dropper_contact_height_m": d.contact_height.tolist(),
            "dropper_upper_height_m": d.upper_height.tolist(), "dropper_tension_N": d.dropper_tension.tolist(),
            "dropper_length_m": d.dropper_length.tolist(), "dropper_stiffness_N_per_m": d.dropper_k.tolist(),
            "stitch": None if sec.stitch is None else {
                "length_m": sec.stitch.length, "tension_N": sec.stitch.tension,
                "mass_per_length_kg_m": sec.stitch.mass_per_length,
                "wires": [{"support": s.support, "x_m": s.x.tolist(), "z_m": s.z.tolist(),
                           "droppers": s.droppers.tolist(), "clamp_force_N": s.clamp_force.tolist()}
                          for s in d.stitches]},
        })
    for k, x0, x1 in route.overlaps():
        h = handover(designs[k], designs[k + 1])
        out["overlaps"].append({"outgoing": route.sections[k].name, "incoming": route.sections[k + 1].name,
                                "from_m": x0, "to_m": x1,
                                "handover_x_m": None if h is None else h[0],
                                "handover_height_m": None if h is None else h[1]})
    return out


def to_json(route: Route) -> str:
    return json.dumps(design_table(route), indent=1)
