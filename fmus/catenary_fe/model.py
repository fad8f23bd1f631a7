"""The FE reference catenary as a plain Python object (paper section 3.1), usable without any FMU.

`FECatenary` owns the assembled system and the Newmark integrator with its factorised effective
matrix (the FE library, fmus/common/fe: assembly.py, newmark.py) and the dynamic state
(displacements, velocities, accelerations from the static design configuration, the slack set
of the droppers, the train position). Inputs: `speed` and the
contact forces at K contact points x_train + offset_k; outputs follow fmus/common/ports.py
(contact[k].z is the static shape plus the dynamic displacement, relative to the nominal height;
contact[k].vz is its rate of change under the moving point, dw/dt + V dz/dx, which is what the
pantograph's "wire at z + vz tau through the step" needs; the material velocity dw/dt alone would
misplace the wire under the strip by V dz/dx tau, a contact-force error of k_contact V step dz/dx).

The whole tension section is modelled (no shift forward): a contact point must stay in
[0, (n_spans - 1) * span_length], i.e. the run ends before the pantograph reaches the last span.
"""

from __future__ import annotations

import math

import numpy as np

from ..common.fe.assembly import TC, WC, WM, System, assemble
from ..common.fe.contacts import ContactOutputs, checked_contact_points, checked_speed, read_forces
from ..common.fe.kernels_loader import kernels
from ..common.fe.newmark import build_integrator
from ..common.fe.parameters import FEParameters, preset as fe_preset
from ..common.fe.static import StaticSolution, dropper_arrays, point_load_vector, static_operators, static_response, wire_field
from ..common.line import Line
from ..common.ports import MAX_CONTACTS, contact
from ..common.timestep import step_count


class FECatenaryError(ValueError):
    """A refused input or setting; the message names the quantity, its value and the rule."""


class FECatenary(ContactOutputs):
    """FE catenary over a whole tension section.

    line: a Line, a preset name ('en50318', 'c270'), a line file or its TOML text (fmus.common.line.load);
        with a preset name and no params, the FE preset's settings.
    params: FEParameters (element length, step, Newmark constants, termination).
    n_contacts, offsets: active contact points and their offsets from the train reference (m).
    x_start: train reference position at t = 0 (m); negative means two spans into the line.
    speed: train speed at t = 0 (m/s), for the contact velocity output before the first step.
    """

    def __init__(self, line: Line | str = "c270", params: FEParameters | None = None, *, n_contacts: int = 1,
                 offsets=None, x_start: float = -1.0, speed: float = 0.0):
        if not isinstance(line, Line):
            preset_line, preset_params = fe_preset(line)
            line = preset_line
            params = preset_params if params is None else params
        params = FEParameters() if params is None else params
        self.line, self.params = line, params
        self.n_contacts, self.offsets = checked_contact_points(n_contacts, offsets, x_start, FECatenaryError)
        self.x_train = 2.0 * line.span_length if x_start < 0 else float(x_start)
        self.x_max = (line.n_spans - 1) * line.span_length
        self._check_positions(self.x_train + self.offsets, "at the start")

        self._k = kernels()
        self.system: System = assemble(line, params)
        self.integ = build_integrator(self.system, params.step)
        sysm, st = self.system, self.system.statics
        n = sysm.n
        self.u, self.v, self.acc = np.zeros(n), np.zeros(n), np.zeros(n)
        self.seg = sysm.dropper_seg0.copy()  # segment of the dropper law each dropper is on (-1: slack)
        self.time = 0.0
        self.forces = np.zeros(self.n_contacts)
        if not (math.isfinite(speed) and abs(speed) < line.wave_speed()):
            raise FECatenaryError(f"speed = {speed!r} m/s must be finite and below the wave speed {line.wave_speed():.3f} m/s")
        self.speed = float(speed)  # the contact points' speed, until the first step sets it
        self.unconverged_steps = 0
        self._xn = sysm.mesh.x
        self._dw = np.ascontiguousarray(sysm.dof[:, WC])
        self._dt = np.ascontiguousarray(sysm.dof[:, TC])
        self._zs_w = np.ascontiguousarray(st.contact[:, 0])
        self._zs_t = np.ascontiguousarray(st.contact[:, 1])
        self._T0 = np.ascontiguousarray(st.dropper_tension)
        nd = self._T0.size
        self._rhs, self._p, self._q = np.zeros(n), np.zeros(n), np.zeros(n)
        self._widx = np.zeros(nd, dtype=np.int64)
        self._wA = np.zeros((nd, nd))
        self._wg = np.zeros(nd)
        self._static = None  # lazily: static stiffness factorisation and influence matrices
        # per-call constants, bound once: the step is called at 2 kHz
        self._support_dof = [int(d) for d in sysm.dof[sysm.mesh.support_nodes, WC]]
        self._out_names = [(contact(k, "x"), contact(k, "z"), contact(k, "vz")) for k in range(1, MAX_CONTACTS + 1)]
        self._c = line.wave_speed()
        self._off_min, self._off_max = float(self.offsets.min()), float(self.offsets.max())
        self._f_in = np.zeros(self.n_contacts)
        self._xc = np.zeros(self.n_contacts)
        ig = self.integ
        self._kargs_a = (ig.a, self.u, self.v, self.acc, ig.M_band, ig.KwB_band, ig.c_diag, line.damping_alpha,
                         ig.chol_R, ig.chol_C, ig.chol_invd, self._xn, self._dw, self._dt)
        self._law = dropper_arrays(sysm)
        self._kargs_b = (sysm.drop_c, sysm.drop_m, *self._law, ig.Z, ig.z_lo, ig.z_hi, ig.G, self.seg,
                         params.max_slack_iterations, self._rhs, self._p, self._q, self._widx, self._wA, self._wg)

    # --- inputs / stepping ---------------------------------------------------------------------
    @property
    def wave_speed(self) -> float:
        return self.line.wave_speed()

    def _check_positions(self, xs: np.ndarray, when: str) -> None:
        for k, x in enumerate(np.atleast_1d(xs)):
            if not (0.0 <= x <= self.x_max + 1e-9):
                raise FECatenaryError(
                    f"contact point {k + 1} at x = {x:.3f} m {when} is outside [0, {self.x_max:.1f}] m: the FE "
                    f"catenary models the whole {self.line.n_spans}-span section of line {self.line.name!r} without "
                    "shift forward, so a run must end before the pantograph reaches the last span "
                    "(shorten the run, start earlier, or use a longer section)")

    def advance(self, dt: float, speed: float, forces) -> None:
        """Advance by dt (an integer multiple of params.step) with the speed and contact forces held."""
        h = self.params.step
        n_sub = step_count(dt, h, FECatenaryError)
        speed = checked_speed(speed, self._c, self.line.name, FECatenaryError)
        f = self._f_in
        read_forces(forces, f, FECatenaryError)
        dx = speed * n_sub * h
        lo, hi = self.x_train + self._off_min + min(dx, 0.0), self.x_train + self._off_max + max(dx, 0.0)
        if lo < 0.0 or hi > self.x_max + 1e-9:
            self._check_positions(self.x_contacts + dx, f"at t = {self.time + n_sub * h:.4f} s")
        self.forces[:] = f
        self.speed = speed
        xc = self._xc
        xc[:] = self.x_train
        xc += self.offsets
        bad = self._k.advance(n_sub, *self._kargs_a, xc, speed * h, self.forces, *self._kargs_b)
        self.unconverged_steps += int(bad)
        # integer step count keeps x_train free of round-off drift against the kernel's positions
        self.x_train += dx
        self.time += n_sub * h

    # --- outputs ---------------------------------------------------------------------------------
    def contact_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, z, vz) of the active contact points: z static + dynamic height relative to nominal (m); vz its
        rate of change as the point moves at the current speed, dw/dt + speed * dz/dx (m/s)."""
        xc = self.x_contacts
        z, vz = np.zeros(xc.size), np.zeros(xc.size)
        self._k.contact_outputs(self._xn, self._dw, self._dt, self.u, self.v, self._zs_w, self._zs_t, xc, self.speed,
                                z, vz)
        return xc, z, vz

    def nearest_support(self, x: float) -> tuple[float, float]:
        """(position, uplift from its static height) of the contact wire at the support nearest to x."""
        L = self.line.span_length
        i = min(max(int(round(x / L)), 0), self.line.n_spans)
        d = self._support_dof[i]
        return i * L, (float(self.u[d]) if d >= 0 else 0.0)

    def wire_heights(self, x, wire: str = "contact", dynamic: bool = True) -> np.ndarray:
        """Height (m, relative to the nominal contact wire height) of a wire at positions x."""
        x = np.atleast_1d(np.asarray(x, dtype=float))
        off = self._wire_offset(wire)
        stat = self.system.statics.contact if wire == "contact" else self.system.statics.messenger
        return self._field(x, off, stat, self.u if dynamic else None)

    def wire_displacements(self, x, wire: str = "contact", vec=None) -> np.ndarray:
        """Displacement from the static configuration (m) of a wire at x (from `vec`, default the state)."""
        x = np.atleast_1d(np.asarray(x, dtype=float))
        return self._field(x, self._wire_offset(wire), None, self.u if vec is None else vec)

    @staticmethod
    def _wire_offset(wire: str) -> int:
        if wire not in ("contact", "messenger"):
            raise FECatenaryError(f"wire = {wire!r} must be 'contact' or 'messenger'")
        return WC if wire == "contact" else WM

    def _field(self, x, off, stat, vec):
        return wire_field(self.system, x, off, stat, vec)

    # --- FMU state -------------------------------------------------------------------------------
    def get_state(self) -> dict:
        return {"u": self.u.copy(), "v": self.v.copy(), "acc": self.acc.copy(), "seg": self.seg.copy(),
                "x_train": self.x_train, "time": self.time, "forces": self.forces.copy(), "speed": self.speed,
                "unconverged_steps": self.unconverged_steps}

    def set_state(self, s: dict) -> None:
        if s["u"].shape != self.u.shape or s["seg"].shape != self.seg.shape:
            raise FECatenaryError("the state does not belong to this FE catenary (different mesh or line)")
        self.u[:], self.v[:], self.acc[:], self.seg[:] = s["u"], s["v"], s["acc"], s["seg"]
        self.forces[:] = s["forces"]
        self.x_train, self.time, self.speed = float(s["x_train"]), float(s["time"]), float(s["speed"])
        self.unconverged_steps = int(s["unconverged_steps"])

    # --- statics -----------------------------------------------------------------------------------
    def _static_operators(self):
        if self._static is None:
            self._static = static_operators(self.system)  # lazily: needed at the start only
        return self._static

    def start_in_static_equilibrium(self, forces) -> None:
        """Set the state to the nonlinear static equilibrium under the contact forces at the current
        contact points (zero velocity and acceleration), so that a pantograph pressing with these
        forces starts without the transient of a force switched on at t = 0."""
        f = np.asarray(forces, dtype=float).ravel()
        if f.size != self.n_contacts or not np.all(np.isfinite(f)):
            raise FECatenaryError(f"initial contact forces {f.tolist()} must be {self.n_contacts} finite numbers (N)")
        sol = self.static_response(self.x_contacts, f)
        self.u[:] = sol.u
        self.v[:] = 0.0
        self.acc[:] = 0.0
        self.seg[:] = sol.segment
        self.forces[:] = f

    def point_load_vector(self, x, force) -> np.ndarray:
        """Free-dof load vector of upward point forces on the contact wire at positions x."""
        return point_load_vector(self.system, x, force)

    def static_response(self, x, force) -> StaticSolution:
        """Nonlinear static response (droppers slacken) to upward point forces on the contact wire."""
        return static_response(self.system, self._static_operators(), x, force, FECatenaryError)

    def static_stiffness(self, x, force: float) -> np.ndarray:
        """Static stiffness (N/m) of the contact wire at each position x for an upward force there."""
        xs = np.atleast_1d(np.asarray(x, dtype=float))
        out = np.empty(xs.size)
        for i, xi in enumerate(xs):
            sol = self.static_response([xi], [force])
            out[i] = force / self.wire_displacements([xi], "contact", sol.u)[0]
        return out
