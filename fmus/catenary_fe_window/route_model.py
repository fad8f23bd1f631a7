"""The FE moving window over a route (fmus/common/route.py) as a plain Python object.

Every tension section the pantograph is over has its own moving window (FEWindowCatenary on the
section's spans, about the section's own FE static design: fmus/catenary_fe/route.py
section_statics, its height offsets included). A section enters when a contact point first
reaches its first support: its window is placed there with the section's first support as its
pinned left end, at rest at the static design, which is exact (sections touch only through the
pantograph: an untouched section is at rest in the full FE too). It leaves when every contact
point is past its last support (the window then ends at that pinned support; the pantograph never
comes back). Inside a section the window shifts span by span as on a line, an absorbing end behind.
Every section's window carries every contact point (those off the section with no force) and is
grown behind for their spread as on a line (parameters.holding), its size checked for every
section at initialisation.

Contact is the full route FE's (fmus/catenary_fe/route_model.py): wire 1 the lower of the wires
reaching a contact point, wire 2 the other (z2 = MAX_WIRE_HEIGHT where there is none), the forces
on the wires of the step's start. A force on a wire whose contact point would leave that wire's
section within the step is dropped for the step (the wire is out of running there, raised).

A section's window needs the section to repeat the line's span (every span of its length, its
dropper layout). Sections of one geometry (line, spans, height offsets, encumbrance, stitch wires:
`geometry_key`) share one window system, and every distinct one is assembled when the model is
built, with as many windows on it as can be open at once (two where sections of one geometry follow
each other). A section entering takes a window waiting for its geometry and sets it back to rest
(`reset`); a section leaving gives its window back. The memory is bounded by the distinct
geometries, not by the route's length.

An entry's own work is kept out of the entry step: a few steps before the leading contact point
reaches the next section, its window is taken and set to rest where it will start, in two steps that
did not shift (`Ready`: its state zeroed, then placed); at the entry only its clocks are set
(`set_clocks`). Nothing steps a waiting window, so it enters exactly as `reset` would have left it.
The entering window's first advances stay slower than its later ones (benchmarks/bench_route_entry.py).
"""

from __future__ import annotations

import math
from bisect import bisect_left, bisect_right

import numpy as np

from ..catenary_fe.route import section_law, section_statics
from ..common.fe.assembly import NDOF_NODE, WM, Statics
from ..common.fe.contacts import checked_contact_points, checked_speed, read_forces
from ..common.fe.parameters import FEParameters
from ..common.ports import MAX_CONTACTS, MAX_WIRE_HEIGHT, contact
from ..common.route import Route, load as load_route
from .assembly import WindowAssemblyError, assemble_window
from ..common.fe.kernels_loader import kernels as fe_kernels
from .model import FEWindowCatenary, FEWindowError, window_kernels
from .parameters import WindowParameters, check_size, holding

EDGE = 1e-9  # m
PREPARE_STEPS = 3  # steps before an entry from which its window is made ready (late: its arrays stay in cache)


def geometry_key(sec) -> tuple:
    """What a section's window system depends on: its line and its geometry about its first support
    (not its position or name)."""
    return (sec.line, tuple(sec.spans), tuple(sec.height_offset), tuple(sec.encumbrance), sec.stitch)


def section_window_system(sec, fe: FEParameters, window: WindowParameters):
    """The window system of a route section: the line's window matrices, the section's static design."""
    line = sec.line
    if any(abs(L - line.span_length) > 1e-9 for L in sec.spans):
        raise FEWindowError(f"section {sec.name!r}: spans {sorted(set(sec.spans))} m differ from the span of its line "
                            f"{line.name!r} ({line.span_length:g} m): the moving window repeats the line's span; use the "
                            "full FE (fe)")
    try:
        sysw = assemble_window(line.with_overrides(n_spans=sec.n_spans), fe, window, sec.stitch)
    except WindowAssemblyError as e:
        raise FEWindowError(f"section {sec.name!r}: {e}") from None
    st = section_statics(sec, fe)
    if st.mesh.n_nodes != sysw.full_mesh.n_nodes or not np.allclose(st.mesh.x - sec.start, sysw.full_mesh.x, atol=1e-9):
        raise FEWindowError(f"section {sec.name!r}: its mesh differs from the line's; the window cannot hold it")
    law = sysw.dropper_law
    e0 = law.elongation(st.dropper_tension)
    if sec.stitch is not None:  # the window's dropper stiffness repeats the line's; the FE's is the section's own
        own = section_law(sec, fe)
        k_fe = own.tangent(own.segment(own.elongation(st.dropper_tension)).astype(np.int64))
        k_win = np.tile(sysw.dropper_k[:sysw.droppers_per_span], sec.n_spans)
        if not np.allclose(k_win, k_fe, rtol=1e-12, atol=0.0):
            off = 100 * np.max(np.abs(k_fe / k_win - 1))
            raise FEWindowError(f"section {sec.name!r}: its droppers' stiffness (EA / L of line {line.name!r}) changes "
                                f"with the stitch wires' shorter droppers by up to {off:.0f} % and the window repeats "
                                "the line's; use the full FE (fe)")
    sysw.statics = Statics(contact=st.contact, messenger=st.messenger, dropper_tension=st.dropper_tension,
                           dropper_length=st.dropper_length, steady_arm_force=st.steady_arm_force,
                           messenger_support_force=st.messenger_support_force)
    sysw.stitch_statics = tuple((x - sec.start, z) for x, z in st.stitches)
    sysw.dropper_e0 = e0
    sysw.dropper_seg0 = law.segment(e0).astype(np.int64)
    return sysw


def reset(w: FEWindowCatenary, x_local: float, speed: float) -> None:
    """A window set back to what FEWindowCatenary builds at x_train = x_local: at rest at the static
    design, its first span where a new window would start, its clocks and counters at zero."""
    zero_state(w)
    place_at_rest(w, start_span(w, x_local))
    set_clocks(w, x_local, speed)


def start_span(w: FEWindowCatenary, x_local: float) -> int:
    """The first span of a window that starts with the train at x_local (FEWindowCatenary's)."""
    return w._start_span(float(x_local) + w._off_max)


def zero_state(w: FEWindowCatenary) -> None:
    """A window's displacement, velocity, acceleration (from the static design) and forces at zero."""
    w.u[:], w.v[:], w.acc[:] = 0.0, 0.0, 0.0
    w.forces[:] = 0.0


def place_at_rest(w: FEWindowCatenary, s0: int) -> None:
    """A window placed at first span s0 (its static slices and ends), its droppers on their static segments."""
    w._place(s0)
    w.seg[:] = w._seg0


def set_clocks(w: FEWindowCatenary, x_local: float, speed: float) -> None:
    """A window's position, clocks and counters as FEWindowCatenary builds them at x_train = x_local."""
    w.x_train = float(x_local)
    w.time, w.speed, w.unconverged_steps, w.shifts = 0.0, float(speed), 0, 0


class Ready:
    """A window made ready for a section's entry, one piece per step: its state zeroed (here), then
    placed at rest at first span s0 (`place`)."""

    def __init__(self, w: FEWindowCatenary, s0: int):
        zero_state(w)
        self.window, self.s0, self.placed = w, s0, False

    def place(self) -> None:
        place_at_rest(self.window, self.s0)
        self.placed = True


class FERouteWindowCatenary:
    """The FE window over a whole route, one window per section under the pantograph (module docstring)."""

    two_wires = True

    def __init__(self, route: Route | str, fe: FEParameters | None = None, window: WindowParameters | None = None, *,
                 n_contacts: int = 1, offsets=None, x_start: float = -1.0, speed: float = 0.0):
        self.route = route = load_route(route)
        self.params = fe = FEParameters() if fe is None else fe
        self.window = window = WindowParameters() if window is None else window
        self.n_contacts, self.offsets = checked_contact_points(n_contacts, offsets, x_start, FEWindowError)
        first = route.sections[0]
        self.x_train = route.start + sum(first.spans[:2]) if x_start < 0 else float(x_start)
        self.x_min, self.x_max = route.start, route.end - route.sections[-1].spans[-1]
        self._c = min(s.line.wave_speed() for s in route.sections)
        self.speed = checked_speed(speed, self._c, route.name, FEWindowError, "the window moves forward only")
        self._check_positions(self.x_contacts, "at the start")
        self._spread = float(self.offsets.max() - self.offsets.min())  # each section's window holds it (holding)
        self._k, self._kw = fe_kernels(), window_kernels()  # shared by every window (FESlave.KERNELS)
        # section index -> its window system, one per distinct geometry, all assembled now, each grown
        # behind for the contact points' spread and within the size limits
        self._systems = {}
        self._by_geometry = {}
        for j, sec in enumerate(route.sections):
            key = geometry_key(sec)
            if key not in self._by_geometry:
                grown = holding(window, self._spread, sec.line.span_length, sec.n_spans)
                check_size(sec.line.with_overrides(n_spans=sec.n_spans), fe, grown)
                self._by_geometry[key] = section_window_system(sec, fe, grown)
            self._systems[j] = self._by_geometry[key]
        # id(system) -> windows at rest waiting for a section of that geometry: as many as can be open at
        # once (two where sections of one geometry follow each other), built now, so that an entry only
        # sets one back to rest
        self._spare: dict[int, list[FEWindowCatenary]] = {}
        for j, sysw in self._systems.items():
            need = 2 if any(self._systems.get(i) is sysw for i in (j - 1, j + 1)) else 1
            pool = self._spare.setdefault(id(sysw), [])
            while len(pool) < need:
                pool.append(self._new_window(sysw))
        self._ready: dict[int, Ready] = {}  # section index -> its window made ready, waiting to enter
        self.preparation_steps = 0  # steps that did a piece of it
        self._lead = float(self.offsets.max())
        # the sections' extents as floats, read every step (Section.end sums its spans at each call)
        self._starts = [float(sec.start) for sec in route.sections]
        self._ends = [float(sec.end) for sec in route.sections]
        self.windows: dict[int, FEWindowCatenary] = {}
        self.left: set[int] = set()
        self._assign = None
        self.time = 0.0
        self.unconverged_steps = 0
        self.entered = []  # (section index, x_train) at each entry
        self.forces = np.zeros(self.n_contacts)
        self.forces2 = np.zeros(self.n_contacts)
        # the FMU's range checks (fmus/common/fe/slave.py: _bounds), over every section's line
        self.min_tension = min(min(s.line.contact_wire.tension, s.line.messenger.tension) for s in route.sections)
        self.max_span = max(max(s.spans) for s in route.sections)
        self.n_dropper_segments = 1 if fe.dropper_curve is None else len(fe.dropper_curve) - 1
        self.min_element_length = min(min(s.spans) / math.ceil(min(s.spans) / fe.element_length - 1e-9)
                                      for s in route.sections)
        self._update_windows()

    @property
    def wave_speed(self) -> float:
        return self._c

    # the state of the windows in the route, in section order (the FMU's range checks)
    def _cat(self, name: str) -> np.ndarray:
        parts = [getattr(self.windows[j], name) for j in sorted(self.windows)]
        return np.concatenate(parts) if parts else np.zeros(0)

    u = property(lambda self: self._cat("u"))
    v = property(lambda self: self._cat("v"))
    acc = property(lambda self: self._cat("acc"))
    seg = property(lambda self: self._cat("seg"))

    @property
    def dof_kind(self) -> np.ndarray | None:
        """The kind (WC, TC, WM, TM) of every entry of `u`, a stitch wire's deflection counted as WM (the
        FMU's range checks); None where every open window has 4 dofs per node."""
        parts = [self.windows[j].system for j in sorted(self.windows)]
        if all(s.dofs_per_node == NDOF_NODE for s in parts):
            return None
        out = []
        for s in parts:
            kind = np.full((s.mesh.n_nodes, s.dofs_per_node), WM, dtype=np.int64)
            for c, col in enumerate(s.layout):
                kind[:, col] = c
            out.append(kind.ravel())
        return np.concatenate(out)

    @property
    def n_slack(self) -> int:
        return sum(w.n_slack for w in self.windows.values())

    def get_state(self) -> dict:
        """A flat dict of arrays and scalars (fmus/common/fmu_state.py): the route's, then each open
        window's entries under `window<j>.`."""
        out = {"u": self.u, "v": self.v, "acc": self.acc, "seg": self.seg, "x_train": self.x_train,
               "time": self.time, "speed": self.speed, "forces": self.forces.copy(), "forces2": self.forces2.copy(),
               "unconverged_steps": self.unconverged_steps, "left": np.array(sorted(self.left), dtype=np.int64),
               "open": np.array(sorted(self.windows), dtype=np.int64),
               "entered_section": np.array([j for j, _ in self.entered], dtype=np.int64),
               "entered_x": np.array([x for _, x in self.entered], dtype=float)}
        for j, w in self.windows.items():
            out.update({f"window{j}.{k}": v for k, v in w.get_state().items()})
        return out

    def set_state(self, s: dict) -> None:
        n = len(self.route.sections)
        open_ = [int(j) for j in s["open"]]
        if any(not 0 <= j < n for j in open_ + [int(j) for j in s["left"]]):
            raise FEWindowError(f"the state's sections {open_} / {list(s['left'])} are not sections of route "
                                f"{self.route.name!r} (0..{n - 1})")
        for j in list(self.windows):
            self._release(j)
        self._unready()
        for j in open_:
            w = self._window(j)
            w.set_state({k.split(".", 1)[1]: v for k, v in s.items() if k.startswith(f"window{j}.")})
            w.x_max = math.inf
        self.left = {int(j) for j in s["left"]}
        self.entered = [(int(j), float(x)) for j, x in zip(s["entered_section"], s["entered_x"])]
        self.x_train, self.time, self.speed = float(s["x_train"]), float(s["time"]), float(s["speed"])
        self.forces[:], self.forces2[:] = s["forces"], s["forces2"]
        self.unconverged_steps = int(s["unconverged_steps"])
        self._assign = None

    @property
    def x_contacts(self) -> np.ndarray:
        return self.x_train + self.offsets

    def _check_positions(self, xs, when: str) -> None:
        for k, x in enumerate(np.atleast_1d(xs)):
            if not (self.x_min - 1e-9 <= x <= self.x_max + 1e-9):
                raise FEWindowError(f"contact point {k + 1} at x = {x:.3f} m {when} is outside [{self.x_min:g}, "
                                    f"{self.x_max:g}] m: a run on route {self.route.name!r} stays between its first "
                                    "support and the last span of its last section")

    def _holds(self, j: int, x: float) -> bool:
        return self._starts[j] - EDGE <= x <= self._ends[j] + EDGE

    def _window(self, j: int) -> FEWindowCatenary:
        """Section j's window, entering it (placed at its first support, at rest) the first time: the
        window made ready for it, or a window its geometry left set back to rest, or a new one on the
        shared system."""
        w = self.windows.get(j)
        if w is None:
            sec = self.route.sections[j]
            x_local = max(self.x_train - sec.start, 0.0)
            ready = self._ready.pop(j, None)
            if ready is not None and ready.placed and ready.s0 == start_span(ready.window, x_local):
                w = ready.window
                set_clocks(w, x_local, self.speed)
            else:
                if ready is not None:
                    self._spare[id(ready.window.system)].append(ready.window)
                spare = self._spare.get(id(self._systems[j]))
                w = spare.pop() if spare else self._new_window(self._systems[j])
                reset(w, x_local, self.speed)
            w.x_train = self.x_train - sec.start
            self.windows[j] = w
            self.entered.append((j, self.x_train))
        return w

    def _new_window(self, sysw) -> FEWindowCatenary:
        """A window on a section's system, at rest, built where every contact point is inside it (`reset`
        then places it)."""
        return FEWindowCatenary(sysw.line, self.params, self.window, n_contacts=self.n_contacts, offsets=self.offsets,
                                x_start=max(-float(self.offsets.min()), 0.0), speed=self.speed, system=sysw,
                                bounded=False)  # a route runs through its sections' last spans and beyond

    def _unready(self, *keep: int) -> None:
        """The windows made ready for sections other than those in keep go back to wait for their geometry."""
        for j in [j for j in self._ready if j not in keep]:
            w = self._ready.pop(j).window
            self._spare[id(w.system)].append(w)

    def _prepare(self, dx: float, shifted: bool) -> None:
        """One piece of making the next section's window ready (`Ready`), from PREPARE_STEPS steps of dx
        before the leading contact point reaches its first support; nothing in a step that shifted (a
        shift step stays a shift step)."""
        hi = self.x_train + self._lead
        j = bisect_right(self._starts, hi + EDGE)  # the first section ahead of every contact point
        if self._ready and not self._ready.keys() <= {j - 1, j}:  # j - 1 enters at the next contact_wires
            self._unready(j - 1, j)
        if shifted or not dx > 0.0:
            return
        for k in (j - 1, j):
            ready = self._ready.get(k)
            if ready is not None and not ready.placed:
                ready.place()
                self.preparation_steps += 1
                return
        if j >= len(self._starts) or j in self._ready or self._starts[j] - EDGE - hi > PREPARE_STEPS * dx:
            return
        spare = self._spare.get(id(self._systems[j]))
        if spare and j not in self.windows and j not in self.left:
            w = spare.pop()
            self._ready[j] = Ready(w, start_span(w, max(-self._lead, 0.0)))  # enters with the lead at its start
            self.preparation_steps += 1

    def _release(self, j: int) -> None:
        """Section j's window closes; it waits for the next section of its geometry."""
        w = self.windows.pop(j)
        self._spare.setdefault(id(w.system), []).append(w)

    def _update_windows(self) -> None:
        xc = self.x_contacts
        lo, hi = float(xc.min()), float(xc.max())
        for j in [j for j in self.windows if lo > self._ends[j] + EDGE]:
            self._release(j)  # every contact point is past it: it leaves
            self.left.add(j)
        # the sections whose extent may hold a contact point: starts up to the leading one's, ends
        # from the trailing one's on (sections are in order of position, their ends too)
        first = bisect_left(self._ends, lo - EDGE)
        last = bisect_right(self._starts, hi + EDGE)
        for j in range(first, last):
            if j not in self.left and j not in self.windows and any(self._holds(j, float(x)) for x in xc):
                self._window(j)

    def contact_wires(self):
        self._update_windows()
        xc = self.x_contacts
        nk = xc.size
        z, vz = np.zeros(nk), np.zeros(nk)
        z2, vz2 = np.full(nk, MAX_WIRE_HEIGHT), np.zeros(nk)
        assign = np.full((nk, 2), -1, dtype=np.int64)
        states = {j: w.contact_state() for j, w in self.windows.items()}
        for k in range(nk):
            cand = sorted((float(states[j][1][k]), j, float(states[j][2][k])) for j in self.windows
                          if self._holds(j, float(xc[k])))
            z[k], assign[k, 0], vz[k] = cand[0]
            if len(cand) > 1:
                z2[k], assign[k, 1], vz2[k] = cand[1]
        return xc, z, vz, z2, vz2, assign

    def outputs(self) -> dict:
        xc, z, vz, z2, vz2, assign = self.contact_wires()
        self._assign = assign
        out = {"x_train": float(self.x_train)}
        for k in range(MAX_CONTACTS):
            names = [contact(k + 1, f) for f in ("x", "z", "vz", "z2", "vz2")]
            vals = (xc[k], z[k], vz[k], z2[k], vz2[k]) if k < self.n_contacts else (0.0, 0.0, 0.0, MAX_WIRE_HEIGHT, 0.0)
            out.update({n: float(v) for n, v in zip(names, vals)})
        j = int(assign[0, 0])
        xs, up = self.windows[j].nearest_support(float(xc[0]) - self.route.sections[j].start)
        out["x_support"], out["uplift_support"] = xs + self.route.sections[j].start, up
        out["n_slack"] = sum(w.n_slack for w in self.windows.values())
        return out

    def advance(self, dt: float, speed: float, forces, forces2=None) -> None:
        h = self.params.step
        speed = checked_speed(speed, self._c, self.route.name, FEWindowError, "the window moves forward only")
        f1, f2 = np.zeros(self.n_contacts), np.zeros(self.n_contacts)
        read_forces(forces, f1, FEWindowError)
        if forces2 is not None:
            read_forces(forces2, f2, FEWindowError)
        assign = self._assign if self._assign is not None else self.contact_wires()[5]
        n_sub = int(round(dt / h)) if math.isfinite(dt) else 0
        if n_sub < 1 or abs(dt - n_sub * h) > 1e-6 * h:
            raise FEWindowError(f"time step dt = {dt!r} s must be a positive integer multiple of step = {h} s")
        x_end = self.x_contacts + n_sub * speed * h
        if x_end.max() > self.x_max + 1e-9:
            self._check_positions(x_end, f"at t = {self.time + n_sub * h:.4f} s")
        per = {j: np.zeros(self.n_contacts) for j in self.windows}
        for k in range(self.n_contacts):
            for w, f in ((0, f1[k]), (1, f2[k])):
                j = int(assign[k, w])
                if j < 0:
                    if f != 0.0:
                        raise FEWindowError(f"{contact(k + 1, 'force2')} = {float(f)!r} N: only one contact wire reaches "
                                            "this contact point; the force on a second wire must be 0")
                    continue
                if self._holds(j, float(x_end[k])):
                    per[j][k] += f
        shifted = False
        for j, w in self.windows.items():
            before, shifts = w.unconverged_steps, w.shifts
            w.advance(dt, speed, per[j])
            self.unconverged_steps += w.unconverged_steps - before
            shifted |= w.shifts != shifts
        self.speed = speed
        self.forces[:], self.forces2[:] = f1, f2
        self.x_train += n_sub * speed * h
        self.time += n_sub * h
        self._assign = None
        for j, w in self.windows.items():  # the windows' clocks follow the route's, no drift between them
            w.x_train = self.x_train - self._starts[j]
        self._prepare(n_sub * speed * h, shifted)
