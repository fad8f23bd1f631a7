"""The FE moving-window catenary as a plain Python object, usable without any FMU.

`FEWindowCatenary` is the full FE model's discretisation (the FE library fmus/common/fe: its
elements, static design and Newmark kernel) on a window of N whole spans that moves with the
train. The window's first span s0 is chosen so that the span holding the leading contact point
has `spans_ahead` spans ahead of it:

    s0 = clamp(floor(x_lead / L) - spans_behind, 0, n_spans - N).

When the leading contact point crosses a support (at the internal step whose end position lies
beyond it), s0 grows by one: the state (u, v, a) moves back by one span's nodes, the entering
span is at rest (displacement 0 from its static design), the droppers' law segments move with
it, and the static profile and dropper tensions under the window are the next slice of the whole
section's static design. The matrices do not change (the line repeats span by span), except
where a window end becomes a section end: then it is pinned, the section's own termination, and
the window stops shifting there.

Inputs, outputs and their meaning are the FE model's (fmus/common/ports.py): contact z on the
static profile plus the dynamic displacement, vz = w_t + V dz/dx, x_support and uplift_support
at the support nearest contact point 1, n_slack counted over the droppers in the window.

Several contact points (pantographs, strips) share one window. Spread d (first to last) within
(spans_behind - 1.5) L: the chosen window holds them, every trailing point keeps at least 1.5 spans
of window behind it. Wider (a trailing pantograph 200 m behind): the window grows behind by
ceil(d / L) spans (parameters.holding), so the trailing point keeps at least the leading one's
spans behind itself and the waves between the two stay inside, as in the full FE.
"""

from __future__ import annotations

import math

import numpy as np

from ..common.fe.contacts import ContactOutputs, checked_speed, read_forces
from ..common.fe.element import shape_at
from ..common.fe.kernels_loader import kernels as fe_kernels
from ..common.fe.parameters import FEParameters
from ..common.line import Line
from ..common.numba_cache import KernelsFile
from ..common.ports import MAX_CONTACTS, contact
from .assembly import WS, WindowSystem, assemble_window
from .parameters import TRAILING_MARGIN_SPANS, WindowParameters, default_fe, holding, preset as window_preset  # noqa: F401


class FEWindowError(ValueError):
    """A refused input or setting; the message names the quantity, its value and the rule."""


window_kernels = KernelsFile(__file__)  # copied at import: a later instance's folder may be gone


class FEWindowCatenary(ContactOutputs):
    """FE catenary on a window of whole spans that moves with the train.

    line: a Line or a preset name ('en50318', 'c270'); with a name, the FE preset's settings unless given.
    fe: FEParameters (element length, step, Newmark constants, dropper law); None: the FE defaults with the
        window's element length (parameters.ELEMENT_LENGTH).
    window: WindowParameters (window_spans, spans_ahead, window ends); grown behind for contact points spread
        wider than it holds (parameters.holding); self.window is the window used.
    n_contacts, offsets, x_start, speed: as FECatenary.
    bounded: False for a route's section (route_model.py): contact points may lie off the section, where they
        carry no force; no end of run.
    """

    def __init__(self, line: Line | str = "c270", fe: FEParameters | None = None, window: WindowParameters | None = None,
                 *, n_contacts: int = 1, offsets=None, x_start: float = -1.0, speed: float = 0.0,
                 system: WindowSystem | None = None, bounded: bool = True):
        if isinstance(line, str):
            line, fe_p, win_p = window_preset(line)
            fe = fe_p if fe is None else fe
            window = win_p if window is None else window
        fe = default_fe() if fe is None else fe
        window = WindowParameters() if window is None else window
        self.line, self.params = line, fe
        if isinstance(n_contacts, bool) or int(n_contacts) != n_contacts or not 1 <= n_contacts <= MAX_CONTACTS:
            raise FEWindowError(f"n_contacts = {n_contacts!r} must be a whole number in 1..{MAX_CONTACTS}")
        self.n_contacts = int(n_contacts)
        offsets = np.zeros(self.n_contacts) if offsets is None else np.asarray(offsets, dtype=float).ravel()
        if offsets.size != self.n_contacts or not np.all(np.isfinite(offsets)):
            raise FEWindowError(f"offsets = {offsets.tolist()} must be {self.n_contacts} finite numbers (m), "
                                "one per active contact point")
        self.offsets = offsets
        if not math.isfinite(x_start):
            raise FEWindowError(f"x_start = {x_start!r} m must be finite")
        if not (math.isfinite(speed) and 0.0 <= speed < line.wave_speed()):
            raise FEWindowError(f"speed = {speed!r} m/s must be finite, >= 0 (the window moves forward only) and below "
                                f"the wave speed {line.wave_speed():.3f} m/s")
        L = line.span_length
        self.L = L
        self.x_train = 2.0 * L if x_start < 0 else float(x_start)
        self.x_max = (line.n_spans - 1) * L if bounded else math.inf
        if bounded:
            self._check_positions(self.x_train + self.offsets, "at the start")
        sep = float(offsets.max() - offsets.min())
        if window.chosen_spans > line.n_spans:
            raise FEWindowError(f"window_spans = {window.chosen_spans} exceeds the {line.n_spans} spans of line "
                                f"{line.name!r}'s tension section; use a smaller window or the full FE model (catenary_fe)")
        grown = holding(window, sep, L, line.n_spans)
        if system is not None and system.window != grown:
            raise FEWindowError(f"the assembled window of {system.window.window_spans} spans is not the one contact "
                                f"points {sep:.3f} m apart need ({grown.window_spans} spans)")
        self.window = window = grown

        self._k = fe_kernels()
        self._kw = window_kernels()
        # an assembled window may be given (a route's section: its own static design, route_model.py)
        self.system: WindowSystem = assemble_window(line, fe, window) if system is None else system
        sysw = self.system
        N = window.window_spans
        self._nb = window.spans_behind
        self._smax = sysw.max_start_span
        nn = sysw.mesh.n_nodes
        n = sysw.n
        nd = N * sysw.droppers_per_span
        self.u, self.v, self.acc = np.zeros(n), np.zeros(n), np.zeros(n)
        self.seg = np.zeros(nd, dtype=np.int64)
        self._zs_w, self._zs_t = np.zeros(nn), np.zeros(nn)
        self._T0, self._e0, self._seg0 = np.zeros(nd), np.zeros(nd), np.zeros(nd, dtype=np.int64)
        self._kj = np.ascontiguousarray(sysw.dropper_k)
        self._xn = np.ascontiguousarray(sysw.mesh.x)
        self._rhs, self._p, self._q = np.zeros(n), np.zeros(n), np.zeros(n)
        self._widx = np.zeros(nd, dtype=np.int64)
        self._wA = np.zeros((nd, nd))
        self._wg = np.zeros(nd)
        self.time = 0.0
        self.forces = np.zeros(self.n_contacts)
        self.speed = float(speed)
        self.unconverged_steps = 0
        self.shifts = 0
        self._f_in = np.zeros(self.n_contacts)
        self._xc = np.zeros(self.n_contacts)
        self._c = line.wave_speed()
        self._off_min, self._off_max = float(offsets.min()), float(offsets.max())
        self._out_names = [(contact(k, "x"), contact(k, "z"), contact(k, "vz")) for k in range(1, MAX_CONTACTS + 1)]
        self.s0 = -1
        self._place(self._start_span(self.x_train + self._off_max))
        self.seg[:] = self._seg0
        self._warm_up()

    def _warm_up(self) -> None:
        """Load (or compile) every kernel the steps use now, not in the first step: zero-length calls."""
        self._kw.shift_state(0, self.u, self.v, self.acc)
        self._kw.shift_droppers(0, self.seg, self._seg0)
        self._xc[:] = self.x_train - self.s0 * self.L + self.offsets
        self._k.advance(0, *self._kargs_a, self._xc, 0.0, self.forces, *self._kargs_b)

    # --- window placement ---------------------------------------------------------------------
    def _start_span(self, x_lead: float) -> int:
        return min(max(int(math.floor(x_lead / self.L + 1e-12)) - self._nb, 0), self._smax)

    def _place(self, s0: int) -> None:
        """Window at first span s0: static slices and the end configuration (the state is not touched)."""
        sysw = self.system
        a = s0 * sysw.nodes_per_span
        st = sysw.statics
        self._zs_w[:] = st.contact[a:a + self._zs_w.size, 0]
        self._zs_t[:] = st.contact[a:a + self._zs_t.size, 1]
        b = s0 * sysw.droppers_per_span
        nd = self._T0.size
        self._T0[:] = st.dropper_tension[b:b + nd]
        self._e0[:] = sysw.dropper_e0[b:b + nd]
        self._seg0[:] = sysw.dropper_seg0[b:b + nd]
        self.s0 = s0
        self.config = cfg = sysw.configs[sysw.ends_pinned(s0)]
        ig = cfg.integ
        law = sysw.dropper_law
        self._kargs_a = (ig.a, self.u, self.v, self.acc, ig.M_band, ig.KwB_band, ig.c_diag, self.line.damping_alpha,
                         ig.chol_R, ig.chol_C, ig.chol_invd, self._xn, cfg.dw, cfg.dt)
        self._law = (self._T0, self._e0, self._kj, law.eb, law.Fb, law.ks, self._seg0)
        self._kargs_b = (sysw.drop_c, cfg.drop_m, *self._law, ig.Z, ig.z_lo, ig.z_hi, ig.G, self.seg,
                         self.params.max_slack_iterations, self._rhs, self._p, self._q, self._widx, self._wA, self._wg)

    def shift(self) -> None:
        """Move the window one span forward: the state moves back by one span, a span at rest enters."""
        if self.s0 >= self._smax:
            raise FEWindowError(f"the window already ends at the section's last support (first span {self.s0})")
        sysw = self.system
        self._kw.shift_state(sysw.dofs_per_node * sysw.nodes_per_span, self.u, self.v, self.acc)
        self._place(self.s0 + 1)
        dead = self.config.dead  # a stitch wire cut at the window's end: its dof there is held at rest
        self.u[dead], self.v[dead], self.acc[dead] = 0.0, 0.0, 0.0
        self._kw.shift_droppers(sysw.droppers_per_span, self.seg, self._seg0)
        self.shifts += 1

    def _steps_in_window(self, x_lead: float, dx: float) -> float:
        """How many steps of dx the leading contact point takes before the window must shift."""
        if self.s0 >= self._smax or dx <= 0.0:
            return math.inf
        xb = (self.s0 + self._nb + 1) * self.L
        return max(math.ceil((xb - x_lead) / dx - 1e-9) - 1, 0)

    # --- inputs / stepping --------------------------------------------------------------------
    @property
    def x_window(self) -> float:
        """Position of the window's first support along the line (m)."""
        return self.s0 * self.L

    def _check_positions(self, xs, when: str) -> None:
        for k, x in enumerate(np.atleast_1d(xs)):
            if not (0.0 <= x <= self.x_max + 1e-9):
                raise FEWindowError(
                    f"contact point {k + 1} at x = {x:.3f} m {when} is outside [0, {self.x_max:.1f}] m: line "
                    f"{self.line.name!r} is a {self.line.n_spans}-span section and, as in the full FE model, a run "
                    "must stay between its first support and the start of its last span")

    def advance(self, dt: float, speed: float, forces) -> None:
        """Advance by dt (an integer multiple of params.step) with the speed and contact forces held."""
        h = self.params.step
        n_sub = round(dt / h) if math.isfinite(dt) else 0
        if n_sub < 1 or abs(dt - n_sub * h) > 1e-6 * h:
            raise FEWindowError(f"time step dt = {dt!r} s must be a positive integer multiple of step = {h} s")
        speed = checked_speed(speed, self._c, self.line.name, FEWindowError, "the window moves forward only")
        f = self._f_in
        read_forces(forces, f, FEWindowError)
        dx_step = speed * h
        if self.x_train + self._off_max + n_sub * dx_step > self.x_max + 1e-9:
            self._check_positions(self.x_contacts + n_sub * dx_step, f"at t = {self.time + n_sub * h:.4f} s")
        self.forces[:] = f
        self.speed = speed
        left = n_sub
        while left > 0:
            m = self._steps_in_window(self.x_train + self._off_max, dx_step)
            if m == 0:
                self.shift()
                continue
            k = int(min(m, left))
            xc = self._xc
            xc[:] = self.x_train - self.s0 * self.L
            xc += self.offsets
            bad = self._k.advance(k, *self._kargs_a, xc, dx_step, self.forces, *self._kargs_b)
            self.unconverged_steps += int(bad)
            self.x_train += k * dx_step
            self.time += k * h
            left -= k

    # --- outputs --------------------------------------------------------------------------------
    def contact_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, z, vz) of the active contact points, as FECatenary.contact_state."""
        xc = self.x_contacts
        z, vz = np.zeros(xc.size), np.zeros(xc.size)
        cfg = self.config
        self._k.contact_outputs(self._xn, cfg.dw, cfg.dt, self.u, self.v, self._zs_w, self._zs_t, xc - self.s0 * self.L,
                                self.speed, z, vz)
        return xc, z, vz

    def nearest_support(self, x: float) -> tuple[float, float]:
        """(position, uplift from its static height) of the contact wire at the support nearest to x."""
        i = min(max(int(round(x / self.L)), 0), self.line.n_spans)
        node = (i - self.s0) * self.system.nodes_per_span
        if not 0 <= node < self.system.mesh.n_nodes:
            return i * self.L, 0.0
        d = self.config.dw[node]
        return i * self.L, (float(self.u[d]) if d >= 0 else 0.0)

    def wire_displacements(self, x, wire: str = "contact") -> np.ndarray:
        """Displacement from the static design (m) of a wire at positions x along the line; 0 outside the window."""
        if wire not in ("contact", "messenger"):
            raise FEWindowError(f"wire = {wire!r} must be 'contact' or 'messenger'")
        off = self.system.layout[0 if wire == "contact" else 2]
        xl = np.atleast_1d(np.asarray(x, dtype=float)) - self.s0 * self.L
        xn = self._xn
        out = np.zeros(xl.size)
        inside = (xl >= 0) & (xl <= xn[-1])
        e, N = shape_at(xn, xl)
        D = self.system.dofs_per_node
        for Nm, nodes, c in zip(N, (e, e, e + 1, e + 1), (0, 1, 0, 1)):
            out += Nm * self.u[D * nodes + off + c]
        return np.where(inside, out, 0.0)

    def stitch_heights(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """(x along the line, height) of every stitch wire under the window at its nodes inside it: the
        section's static design plus the window's displacement (its own dof, the messenger's where it is
        hinged: its clamps, a window end that cuts it)."""
        sysw = self.system
        D, a = sysw.dofs_per_node, self.s0 * sysw.nodes_per_span
        live = np.ones(sysw.n, dtype=bool)
        live[self.config.dead] = False
        out = []
        for x, z in sysw.stitch_statics:
            i = np.searchsorted(sysw.full_mesh.x, x - 1e-9) - a
            inside = (i >= 0) & (i < sysw.mesh.n_nodes)
            if not inside.any():
                continue
            i = i[inside]
            ws, wm = D * i + WS, D * i + sysw.layout[2]
            out.append((x[inside], z[inside] + self.u[np.where(live[ws], ws, wm)]))
        return out

    # --- FMU state ---------------------------------------------------------------------------------
    def get_state(self) -> dict:
        return {"u": self.u.copy(), "v": self.v.copy(), "acc": self.acc.copy(), "seg": self.seg.copy(),
                "s0": self.s0, "x_train": self.x_train, "time": self.time, "forces": self.forces.copy(),
                "speed": self.speed, "unconverged_steps": self.unconverged_steps, "shifts": self.shifts}

    def set_state(self, s: dict) -> None:
        if s["u"].shape != self.u.shape or s["seg"].shape != self.seg.shape:
            raise FEWindowError("the state does not belong to this FE window (different mesh, window or line)")
        self._place(int(s["s0"]))
        self.u[:], self.v[:], self.acc[:], self.seg[:] = s["u"], s["v"], s["acc"], s["seg"]
        self.forces[:] = s["forces"]
        self.x_train, self.time, self.speed = float(s["x_train"]), float(s["time"]), float(s["speed"])
        self.unconverged_steps, self.shifts = int(s["unconverged_steps"]), int(s["shifts"])
