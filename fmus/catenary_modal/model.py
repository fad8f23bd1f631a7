"""The real-time modal catenary as a plain Python object (paper sec. 3.2), usable without any FMU.

`ModalCatenary` owns the state (modal displacements and velocities, train and window positions)
and the preallocated work arrays, builds the step data from `ModalParameters` (assembly.py),
checks the integrator's stability bound at construction, and advances with the numba kernel
(kernels.py), which also performs the shift forward. Conventions (fmus/common/ports.py):
contact z = static height (Line.static_height: design height at the hangers, straight between
them, plus the bay sag of the wire's weight) + dynamic displacement of the contact wire, upward
positive; contact vz = dz/dt + speed dz/dx, the rate of that height under the moving point
(the speed set last); contact forces act upward on the wire.

Shift schemes (ModalParameters.shift_scheme; README "Shift forward" has the measurement):
'classic' steps with `kernels.advance` (the paper's shift forward, the one the native build
ports); 'absorbing' with `kernels.advance_absorbing` (the same steps and shift, plus viscous
layers over the contact-free half span at both ends of the window, assembly.absorbing_layers).
Shift 'none' (study mode) steps with `advance` and a window that never shifts; a step that would
bring the leading contact closer than one span to its front end, i.e. a run that does not fit in
the window, is refused before it is taken.
"""

from __future__ import annotations

import math

import numpy as np

from ..common import fmu_state
from ..common.numba_cache import KernelsFile
from ..common.ports import MAX_CONTACTS
from ..common.timestep import step_count
from .assembly import StepData, absorbing_layers, assemble, stability_bound
from .parameters import ModalParameterError, ModalParameters


kernels = KernelsFile(__file__)  # the numba kernels (kernels.py) through the per-user cache (fmus/common/numba_cache.py)


_RANGE_Q2, _RANGE_V2 = fmu_state.MAX_STATE_HEIGHT ** 2, fmu_state.MAX_STATE_VELOCITY ** 2


class ModalInputError(ValueError):
    """A refused runtime input (speed, forces, time step) or model state; the message names the
    quantity, its value and the rule."""


class ModalCatenary:
    """Real-time modal catenary: set inputs, `advance(dt)`, read outputs.

    params: ModalParameters; data: optional prebuilt StepData (e.g. assembly.strip(...) for
    analytic checks); it must come from the same parameters' window and bases.
    """

    def __init__(self, params: ModalParameters, data: StepData | None = None):
        self.params = params
        self.data = data if data is not None else assemble(params)
        d = self.data
        if (d.nc, d.nm, d.n_spans) != (params.n_modes_contact, params.n_modes_messenger, params.n_spans):
            raise ModalParameterError("data: step data do not match the parameters (nc, nm, n_spans)")
        self.h = float(params.step)
        line = params.line
        self.step_bound, self.omega_max = stability_bound(d, line.damping_alpha, line.damping_beta)
        if self.h > self.step_bound:
            raise ModalParameterError(
                f"step = {self.h:g} s: beyond the stability bound {self.step_bound:.6g} s of semi-implicit Euler "
                f"for the highest mode (omega_max = {self.omega_max:.6g} rad/s, 2/omega_max = {2 / self.omega_max:.6g} s, "
                f"reduced by its Rayleigh damping); use step <= {self.step_bound:.6g} s or fewer modes "
                f"(n_modes_contact = {d.nc}, n_modes_messenger = {d.nm})")
        self.wave_speed = line.wave_speed()
        n, nc = d.n, d.nc
        self.q = np.zeros(n)
        self.v = np.zeros(n)
        self.n_contacts = int(params.n_contacts)
        self.offsets = np.zeros(MAX_CONTACTS)
        self.offsets[: self.n_contacts] = params.active_offsets
        self.lead_offset = float(params.active_offsets.max())
        self.forces = np.zeros(MAX_CONTACTS)
        self.speed = 0.0
        self.time = 0.0
        x0 = params.x_start_resolved
        self.xs = np.array([x0, self.initial_window(x0)])
        self.counters = np.zeros(2, dtype=np.int64)
        # work arrays of the kernel, allocated once
        self._f = np.zeros(n)
        self._phi = np.zeros((MAX_CONTACTS, nc))
        self._work = np.zeros(max(d.nc, d.nm))
        self._small = np.zeros(2 * max(d.mass_rows_c.shape[0], d.mass_rows_m.shape[0], 1))
        self._x = np.zeros(MAX_CONTACTS)
        self._z = np.zeros(MAX_CONTACTS)
        self._vz = np.zeros(MAX_CONTACTS)
        self._support = np.zeros(2)
        self._k = kernels()
        self.layers = absorbing_layers(d, line) if params.shift_scheme == "absorbing" else None
        if self.layers is not None:
            rate = self.layers.damping_rate_max(d)
            if self.h * rate >= 1.0:
                raise ModalParameterError(
                    f"step = {self.h:g} s: the absorbing end layers (shift_scheme 'absorbing') damp their fastest "
                    f"motion at {rate:.4g} 1/s; their explicit update needs step * rate < 1, i.e. step < {1 / rate:.4g} s "
                    f"(fewer modes or shift_scheme 'classic')")
        if params.shift == "none":
            self._check_fit(self.x_train)
        self._update_outputs()

    @classmethod
    def from_preset(cls, name: str = "3s-75-115", line=None, **overrides) -> "ModalCatenary":
        return cls(ModalParameters.preset(name, line=line, **overrides))

    # --- geometry -------------------------------------------------------------------------
    def initial_window(self, x_train: float) -> float:
        """Window rear end (a support) placing the leading contact in [s_shift - L, s_shift)."""
        return self.params.window_start(x_train + self.lead_offset)

    @property
    def x_train(self) -> float:
        return float(self.xs[0])

    @property
    def x_window(self) -> float:
        return float(self.xs[1])

    @property
    def n_shifts(self) -> int:
        return int(self.counters[1])

    @property
    def n_slack(self) -> int:
        return int(self.counters[0])

    def _check_fit(self, x_train: float) -> None:
        """shift 'none': every contact must be half a span into the window and the leading one stay a
        span from its front end (the whole run must fit in the window)."""
        p = self.params
        rear = x_train + float(p.active_offsets.min()) - self.x_window
        lead = x_train + self.lead_offset - self.x_window
        if rear < 0.5 * p.span - 1e-9:
            raise ModalParameterError(
                f"x_start = {p.x_start!r}: with shift 'none' the window starts at the line's first support and every "
                f"contact must be at least half a span ({0.5 * p.span:g} m) into it; a contact is at {rear:g} m")
        if lead > p.lead_limit + 1e-9:
            raise ModalParameterError(
                f"n_spans = {p.n_spans}: with shift 'none' the whole run must fit in the window; the leading contact "
                f"would reach x = {lead + self.x_window:.6g} m, closer than one span to the window's front end at "
                f"{self.x_window + p.window_length:g} m; use more spans (at most line.n_spans = {p.line.n_spans}), "
                f"a shorter run, or a shifting window (shift 'tum' or 'tms')")

    # --- inputs ---------------------------------------------------------------------------
    def set_speed(self, speed: float) -> None:
        speed = float(speed)
        if not math.isfinite(speed) or speed < 0:
            raise ModalInputError(f"speed = {speed!r} m/s: must be finite and >= 0 (the window only shifts forward)")
        if speed >= self.wave_speed:
            raise ModalInputError(f"speed = {speed:g} m/s: must stay below the contact-wire wave speed "
                                  f"{self.wave_speed:.4g} m/s (sqrt(T / rho A)); at or above it the wire cannot "
                                  f"respond ahead of the pantograph")
        if speed != self.speed:
            self.speed = speed
            self._update_outputs()  # contact vz carries speed * dz/dx

    def set_forces(self, forces) -> None:
        f = np.asarray(forces, dtype=float).ravel()
        if f.size != self.n_contacts:
            raise ModalInputError(f"forces = {f.tolist()}: needs one force per active contact point "
                                  f"(n_contacts = {self.n_contacts})")
        if not np.all(np.isfinite(f)):
            raise ModalInputError(f"forces = {f.tolist()} N: contact forces must be finite")
        self.forces[: self.n_contacts] = f

    def start_in_static_equilibrium(self, forces) -> None:
        """Set the state to the static equilibrium of the window under upward `forces` (N, one per
        active contact point) at the current contact points, slack droppers included (stiffness.py),
        at rest; a pantograph pressing with these forces then starts without the transient of a
        force switched on at t = 0."""
        from .stiffness import StaticSolver

        f = np.asarray(forces, dtype=float).ravel()
        if f.size != self.n_contacts or not np.all(np.isfinite(f)):
            raise ModalInputError(f"static forces = {f.tolist()} N: needs {self.n_contacts} finite values, one per "
                                  "active contact point")
        s = self.x_train + self.offsets[: self.n_contacts] - self.x_window
        q, slack = StaticSolver(self.data).solve(s, f)
        self.q[:] = q
        self.v[:] = 0.0
        self.counters[0] = int(np.count_nonzero(slack))
        self.set_forces(f)
        self._update_outputs()

    # --- time stepping --------------------------------------------------------------------
    def steps_in(self, dt: float) -> int:
        return step_count(dt, self.h, ModalInputError)

    def advance(self, dt: float) -> None:
        """Advance by dt (an integer multiple of the step) with the current inputs."""
        self.advance_steps(self.steps_in(dt))

    def advance_steps(self, n: int) -> None:
        if self.params.shift == "none":
            self._check_fit(self.x_train + n * self.h * self.speed)
        state = (int(n), self.h, self.speed, self.n_contacts, self.offsets, self.forces, self.lead_offset,
                 self.q, self.v, self.xs, self.counters)
        buffers = (self._f, self._phi, self._work, self._small)
        if self.layers is not None:
            a = self.layers
            self._k.advance_absorbing(*state, *self._matrices(), a.rows_c, a.coef_c, a.rows_m, a.coef_m, *buffers)
        else:
            self._k.advance(*state, *self._matrices(), *buffers)
        self.time += n * self.h
        # one pass each: sum q^2 <= H^2 holds every |q_i| <= H (and fails on a NaN); beyond it, the exact check
        qq, vv = float(self.q @ self.q), float(self.v @ self.v)
        if not (qq <= _RANGE_Q2 and vv <= _RANGE_V2):
            if not (math.isfinite(qq) and math.isfinite(vv)):
                raise ModalInputError(f"the modal state is no longer finite at t = {self.time:g} s (inputs: speed "
                                      f"{self.speed} m/s, forces {self.forces[:self.n_contacts].tolist()} N)")
            self.check_range(self.q, self.v, f"at t = {self.time:g} s {fmu_state.AFTER_STEP}")
        self._update_outputs()

    @staticmethod
    def check_range(q, v, prefix: str = "the state's ") -> None:
        """The modal model's range (fmus/common/fmu_state.py STATE_MARGIN), after a step and in a
        restored state: sine modes of unit amplitude, so q_i is mode i's deflection at its antinode and
        v_i its velocity there."""
        fmu_state.within("q", q, -fmu_state.MAX_STATE_HEIGHT, fmu_state.MAX_STATE_HEIGHT,
                         "a mode's deflection beyond any wire height a catenary reaches (fmu_state.MAX_STATE_HEIGHT)",
                         prefix)
        fmu_state.within("v", v, -fmu_state.MAX_STATE_VELOCITY, fmu_state.MAX_STATE_VELOCITY,
                         "a mode's velocity beyond any a catenary reaches (fmu_state.MAX_STATE_VELOCITY)", prefix)

    def _matrices(self) -> tuple:
        """The step data in the order the stepping kernels take them (kernels.advance)."""
        d = self.data
        return (d.nc, d.nm, d.window_length, d.span, d.s_shift, d.minv_wire, d.k_wire, d.c_wire,
                d.u_c, d.mass_rows_c, d.w_c, d.k_arm, d.c_arm, d.u_m, d.mass_rows_m, d.w_m, d.k_sup, d.c_sup,
                d.pd_c, d.pd_m, d.t0, d.k_dropper, d.shift_ct, d.shift_mt)

    def _update_outputs(self) -> None:
        d = self.data
        self._k.outputs(self.q, self.v, self.xs, self.speed, self.n_contacts, self.offsets, d.nc, d.window_length,
                        d.span, d.hanger_x, d.hanger_z, d.bay_curvature, d.u_c, self._x, self._z, self._vz,
                        self._support)

    # --- outputs --------------------------------------------------------------------------
    @property
    def contact_x(self) -> np.ndarray:
        return self._x[: self.n_contacts].copy()

    @property
    def contact_z(self) -> np.ndarray:
        return self._z[: self.n_contacts].copy()

    @property
    def contact_vz(self) -> np.ndarray:
        return self._vz[: self.n_contacts].copy()

    @property
    def x_support(self) -> float:
        return float(self._support[0])

    @property
    def uplift_support(self) -> float:
        return float(self._support[1])

    def outputs(self) -> dict:
        return {"x_train": self.x_train, "contact_x": self.contact_x, "contact_z": self.contact_z,
                "contact_vz": self.contact_vz, "x_support": self.x_support, "uplift_support": self.uplift_support,
                "n_slack": self.n_slack}

    def wire_displacement(self, x, wire: str = "contact") -> np.ndarray:
        """Dynamic displacement (m) of a wire at line positions x inside the current window."""
        from .assembly import shapes

        d = self.data
        s = np.atleast_1d(np.asarray(x, dtype=float)) - self.x_window
        if wire == "contact":
            return shapes(d.nc, s, d.window_length) @ self.q[: d.nc]
        return shapes(d.nm, s, d.window_length) @ self.q[d.nc:]

    def energy(self) -> float:
        """Mechanical energy (J) of the linearised model about the static state: wire kinetic and
        elastic energy, lumped masses and springs, droppers with their bilinear potential."""
        d = self.data
        nc = d.nc
        qc, qm, vc, vm = self.q[:nc], self.q[nc:], self.v[:nc], self.v[nc:]
        e = 0.5 * np.sum(d.m_wire * self.v**2) + 0.5 * np.sum(d.k_wire * self.q**2)
        e += 0.5 * np.sum(d.mass_c * (d.mass_rows_c @ vc) ** 2) + 0.5 * np.sum(d.mass_m * (d.mass_rows_m @ vm) ** 2)
        e += 0.5 * d.k_arm * np.sum((d.u_c @ qc) ** 2) + 0.5 * d.k_sup * np.sum((d.u_m @ qm) ** 2)
        delta = d.pd_m @ qm - d.pd_c @ qc
        kd, t0 = d.k_dropper, d.t0
        taut = t0 + kd * delta >= 0
        e += np.sum(np.where(taut, 0.5 * kd * delta**2, -t0 * delta - 0.5 * t0**2 / kd))
        return float(e)

    # --- state ----------------------------------------------------------------------------
    def get_state(self) -> dict:
        return {"q": self.q.copy(), "v": self.v.copy(), "xs": self.xs.copy(), "counters": self.counters.copy(),
                "time": self.time, "speed": self.speed, "forces": self.forces.copy()}

    def set_state(self, state: dict) -> None:
        for key in ("q", "v", "xs", "counters"):
            arr = np.asarray(state[key])
            if arr.shape != getattr(self, key).shape:
                raise ModalInputError(f"state[{key!r}] has shape {arr.shape}, expected {getattr(self, key).shape}")
            getattr(self, key)[:] = arr
        self.time = float(state["time"])
        self.speed = float(state["speed"])
        self.forces[:] = state["forces"]
        self._update_outputs()
