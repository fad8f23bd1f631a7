"""The lumped pantograph as plain Python: build, initialise at static equilibrium, advance.

`LumpedPantograph(params, z_wire, speed)` starts at the static equilibrium with every strip
pressed on its wire at the heights `z_wire` (m, relative to the nominal contact-wire height,
upward positive) under the uplift at `speed`: total contact force = static_force +
aero_coefficient * speed^2, shared by the strips. That configuration is the reference (x = 0)
of the linear chain (assembly.py); the springs carry their static preload there.
`advance(n, z_wire, vz_wire, speed)` takes n steps of `params.step` with the wire moving on the
straight line z_wire + vz_wire * tau during them (the importer gives height and velocity at the
start of a communication step), and the uplift of the current speed.

Contact: strip force k_contact * (z_head - z_wire) when positive, else 0 (never negative), on each
wire the strip reaches: `force` on wire 1 (`z_wire`), `force2` on wire 2 (`z_wire2`, in an overlap
the other contact wire; by default MAX_WIRE_HEIGHT, out of reach); the head carries their sum.
A strip that stops touching both counts one loss of contact (`loss_events`); the time spent out of
contact is summed (`time_out_of_contact`). Neither is an error.
The step is refused at construction when it exceeds the stability bound of semi-implicit Euler
(assembly.stability_bound, every strip in contact with two wires), with a message giving the bound.
"""

from __future__ import annotations

import math

import numpy as np

from ..common.numba_cache import KernelsFile
from ..common.ports import MAX_WIRE_HEIGHT, strip_values
from . import assembly
from .parameters import PantographParameterError, PantographParameters

kernels = KernelsFile(__file__)  # the numba kernels through the per-user cache (fmus/common/numba_cache.py)


def head_height_at_rest(p: PantographParameters, z_wire, force: float) -> tuple[float, np.ndarray]:
    """Head height where the strips on wires at `z_wire` carry `force` in total, and the active strips
    (a contact per wire: with two wires per strip `z_wire` lists every strip's wire 1, then wire 2).

    Strips engage from the lowest wire up: the sum of k (z_head - z_wire_s) over touching strips
    equals `force`. That sum is piecewise linear and increasing in z_head, so with the wires sorted
    the answer uses the n lowest, for the first n whose head height stays below the next wire."""
    zw = np.asarray(z_wire, dtype=float)
    order = np.argsort(zw)
    for n_active in range(1, len(zw) + 1):
        active = order[:n_active]
        z_head = (force / p.contact_stiffness + zw[active].sum()) / n_active
        if n_active == len(zw) or z_head <= zw[order[n_active]]:
            mask = np.zeros(len(zw), dtype=bool)
            mask[active] = True
            return float(z_head), mask
    raise AssertionError("unreachable")


def _rest(p: PantographParameters, zw: np.ndarray, zw2: np.ndarray, force: float):
    """(head height, force on wire 1, force on wire 2, contact flag per strip) at rest on both wires
    carrying `force` in total."""
    ns = zw.size
    z_head0, active = head_height_at_rest(p, np.concatenate([zw, zw2]), force)
    f1 = np.where(active[:ns], p.contact_stiffness * (z_head0 - zw), 0.0)
    f2 = np.where(active[ns:], p.contact_stiffness * (z_head0 - zw2), 0.0)
    return z_head0, f1, f2, (active[:ns] | active[ns:]).astype(np.int8)


class _ContactRecord:
    """Per-strip contact record both pantograph models keep in `contact`, `events` and `t_off`, and
    the second wire's inputs `_zw2`, `_vzw2` (out of reach at rest until given)."""

    def _init_wire2(self) -> None:
        self._zw2, self._vzw2 = np.full(self.ns, MAX_WIRE_HEIGHT), np.zeros(self.ns)
        self._wire2_given = False

    def _set_wire2(self, z_wire2, vz_wire2) -> None:
        """The second wire of this step: given per strip (finite), else out of reach at rest."""
        zw2, vzw2, ns = self._zw2, self._vzw2, self.ns
        if z_wire2 is None:
            if self._wire2_given:  # back out of reach (written only then: this runs every step)
                zw2.fill(MAX_WIRE_HEIGHT)
                vzw2.fill(0.0)
                self._wire2_given = False
            return
        if len(z_wire2) != ns or len(vz_wire2) != ns:
            raise PantographParameterError(f"z_wire2, vz_wire2: {len(z_wire2)}, {len(vz_wire2)} values given for "
                                           f"{ns} strip(s)")
        for s in range(ns):
            a, b = float(z_wire2[s]), float(vz_wire2[s])
            if not (math.isfinite(a) and math.isfinite(b)):
                raise PantographParameterError(f"strip {s + 1}: z_wire2 = {a!r} m, vz_wire2 = {b!r} m/s must be "
                                               f"finite")
            zw2[s], vzw2[s] = a, b
        self._wire2_given = True

    @property
    def in_contact(self) -> np.ndarray:
        """Whether each strip touches its wire."""
        return self.contact.astype(bool)

    @property
    def loss_events(self) -> np.ndarray:
        """Number of losses of contact per strip."""
        return self.events.copy()

    @property
    def time_out_of_contact(self) -> np.ndarray:
        """Time each strip has spent out of contact (s)."""
        return self.t_off.copy()


class LumpedPantograph(_ContactRecord):
    """A 2- or 3-body lumped pantograph with penalty contact; see the module docstring."""

    def __init__(self, params: PantographParameters, z_wire=None, speed: float = 0.0, z_wire2=None):
        self.params = p = params
        bound = assembly.stability_bound(p)
        if not p.step <= bound:
            f_max = assembly.natural_frequencies(p, 2 * p.n_strips)[-1]
            raise PantographParameterError(
                f"pantograph {p.name!r}: step = {p.step!r} s exceeds the stability bound {bound:.4g} s of "
                f"semi-implicit Euler (highest mode {f_max:.1f} Hz with {p.n_strips} strip(s) in contact with two "
                f"wires each, contact_stiffness {p.contact_stiffness:g} N/m); use a smaller step")
        self.step_bound = bound
        m, self.K, self.C = assembly.matrices(p)
        self.minv = 1.0 / m
        self.n = p.n_bodies
        self.ns = p.n_strips
        self._zw, self._vzw = np.zeros(self.ns), np.zeros(self.ns)  # wire inputs, reused every step
        self._init_wire2()
        self.reset(np.zeros(self.ns) if z_wire is None else z_wire, speed, z_wire2)

    # ---- state -------------------------------------------------------------------------------
    def reset(self, z_wire, speed: float, z_wire2=None) -> None:
        """Static equilibrium pressed on wires at `z_wire` and `z_wire2` (per strip; None: no second
        wire in reach) under the uplift at `speed`."""
        zw = self._strip_array("z_wire", z_wire)
        zw2 = self._strip_array("z_wire2", np.full(self.ns, MAX_WIRE_HEIGHT) if z_wire2 is None else z_wire2)
        self._check_speed(speed)
        p = self.params
        self.f_ref = p.uplift(speed)
        self.x = np.zeros(self.n)
        self.v = np.zeros(self.n)
        self.z_head0, self.force, self.force2, self.contact = _rest(p, zw, zw2, self.f_ref)
        self.events = np.zeros(self.ns, dtype=np.int64)
        self.t_off = np.zeros(self.ns)
        self.time = 0.0

    def get_state(self) -> dict:
        return {"x": self.x.copy(), "v": self.v.copy(), "force": self.force.copy(), "force2": self.force2.copy(),
                "contact": self.contact.copy(), "events": self.events.copy(), "t_off": self.t_off.copy(),
                "time": self.time, "f_ref": self.f_ref, "z_head0": self.z_head0}

    def set_state(self, s: dict) -> None:
        for name in ("x", "v", "force", "force2", "contact", "events", "t_off"):
            getattr(self, name)[:] = s[name]
        self.time, self.f_ref, self.z_head0 = s["time"], s["f_ref"], s["z_head0"]

    # ---- stepping ----------------------------------------------------------------------------
    def advance(self, n_steps: int, z_wire, vz_wire, speed: float, z_wire2=None, vz_wire2=None) -> None:
        """Take `n_steps` steps with the wire at z_wire + vz_wire * tau (per strip), the second wire at
        z_wire2 + vz_wire2 * tau (None: out of reach) and the uplift at `speed`."""
        zw, vzw = self._zw, self._vzw
        if len(z_wire) != self.ns or len(vz_wire) != self.ns:
            raise PantographParameterError(f"z_wire, vz_wire: {len(z_wire)}, {len(vz_wire)} values given for "
                                           f"{self.ns} strip(s)")
        for s in range(self.ns):  # scalar loop: this runs every communication step (0.5 ms budget)
            a, b = float(z_wire[s]), float(vz_wire[s])
            if not (math.isfinite(a) and math.isfinite(b)):
                raise PantographParameterError(f"strip {s + 1}: z_wire = {a!r} m, vz_wire = {b!r} m/s must be finite")
            zw[s], vzw[s] = a, b
        self._set_wire2(z_wire2, vz_wire2)
        self._check_speed(speed)
        p = self.params
        kernels().advance(self.x, self.v, self.minv, self.K, self.C, self.f_ref, p.uplift(speed), self.z_head0,
                          p.contact_stiffness, zw, vzw, self._zw2, self._vzw2, p.step, int(n_steps), self.force,
                          self.force2, self.contact, self.events, self.t_off)
        self.time += n_steps * p.step

    # ---- outputs -----------------------------------------------------------------------------
    @property
    def z_head(self) -> float:
        """Head (and strip) height relative to the nominal contact-wire height (m)."""
        return float(self.z_head0 + self.x[0])

    @property
    def z_bodies(self) -> np.ndarray:
        """Heights of the bodies relative to their reference (static-equilibrium) position (m)."""
        return self.x.copy()

    def energy(self) -> float:
        """Kinetic + elastic energy of the chain relative to the reference configuration (J)."""
        return float(0.5 * np.sum(self.v ** 2 / self.minv) + 0.5 * self.x @ self.K @ self.x)

    # ---- checks ------------------------------------------------------------------------------
    def _strip_array(self, name: str, values) -> np.ndarray:
        return strip_values(name, values, self.ns, PantographParameterError)

    @staticmethod
    def _check_speed(speed: float) -> None:
        if not (math.isfinite(speed) and speed >= 0):
            raise PantographParameterError(f"speed = {speed!r} m/s must be finite and >= 0")


class HardwarePantograph(_ContactRecord):
    """The hardware-like option (parameters.HardwareParameters; README.md): the lumped chain's frame
    with Coulomb friction in its joints, one rolling strip per collector strip on links with backlash
    and bump stops, and a pneumatic uplift with its own dynamics. Same interface as LumpedPantograph,
    plus the lateral contact positions `y_wire` (m, from the head's centre) in `advance`."""

    def __init__(self, params: PantographParameters, z_wire=None, speed: float = 0.0, z_wire2=None):
        self.params = p = params
        hw = p.hardware
        if hw is None:
            raise PantographParameterError(f"pantograph {p.name!r} has no hardware parameters")
        self.ns, self.n = p.n_strips, p.n_bodies
        self.mf = np.array(p.mass[1:], dtype=float)
        self.kf = np.array(p.stiffness[1:], dtype=float)
        self.cf = np.array(p.damping[1:], dtype=float)
        self.muf = np.array(hw.joint_friction, dtype=float)
        self.ms = p.mass[0] / self.ns
        self.js = self.ms * hw.strip_length ** 2 / 12.0
        self.ke = p.stiffness[0] / (2 * self.ns)
        self.ce = p.damping[0] / (2 * self.ns)
        self.step_bound = self._bound()
        if not p.step <= self.step_bound:
            raise PantographParameterError(
                f"pantograph {p.name!r}: step = {p.step!r} s exceeds the stability bound {self.step_bound:.4g} s of "
                f"the hardware-like model (stiffest link with bump stop and contact on two wires, friction regularised "
                f"over {hw.friction_velocity:g} m/s); use a smaller step or a larger hw.friction_velocity")
        self._zw, self._vzw, self._yw = np.zeros(self.ns), np.zeros(self.ns), np.zeros(self.ns)
        self._init_wire2()
        self._af = np.zeros(self.n - 1)
        self.reset(np.zeros(self.ns) if z_wire is None else z_wire, speed, z_wire2)

    def _bound(self) -> float:
        """Largest stable step by Gershgorin bounds on the stiffest motion and the friction's damping."""
        p, hw = self.params, self.params.hardware
        kc, b = 2.0 * p.contact_stiffness, hw.link_half_span  # a strip on two wires: two penalty springs
        y = max(b, hw.strip_length / 2)
        w2 = [(2 * (self.ke + hw.bump_stiffness) + kc) / self.ms,
              (2 * (self.ke + hw.bump_stiffness) * b * b + kc * y * y) / self.js]
        k_links = 2 * self.ns * (self.ke + hw.bump_stiffness)
        for i in range(self.n - 1):
            k = self.kf[i] + (self.kf[i - 1] if i else k_links)
            w2.append(2 * k / self.mf[i])
        h_w = 2.0 / math.sqrt(max(w2))
        c_eq = [(self.cf[i] + self.muf[i] / hw.friction_velocity + (self.cf[i - 1] + self.muf[i - 1] / hw.friction_velocity if i else 0.0))
                / self.mf[i] for i in range(self.n - 1)]
        h_c = 1.0 / max(c_eq) if max(c_eq) > 0 else math.inf
        return 0.9 * min(h_w, h_c)

    def reset(self, z_wire, speed: float, z_wire2=None) -> None:
        zw = np.array(z_wire, dtype=float).reshape(-1)
        if zw.size != self.ns or not np.all(np.isfinite(zw)):
            raise PantographParameterError(f"z_wire = {zw.tolist()}: {self.ns} finite value(s) needed")
        zw2 = strip_values("z_wire2", np.full(self.ns, MAX_WIRE_HEIGHT) if z_wire2 is None else z_wire2, self.ns,
                           PantographParameterError)
        LumpedPantograph._check_speed(speed)
        p = self.params
        self.f_ref = p.uplift(speed)
        self.xf, self.vf = np.zeros(self.n - 1), np.zeros(self.n - 1)
        self.zs, self.vs = np.zeros(self.ns), np.zeros(self.ns)
        self.th, self.ths = np.zeros(self.ns), np.zeros(self.ns)
        self.f_pn = np.array([self.f_ref])
        self.z_head0, self.force, self.force2, self.contact = _rest(p, zw, zw2, self.f_ref)
        self.events = np.zeros(self.ns, dtype=np.int64)
        self.t_off = np.zeros(self.ns)
        self.time = 0.0

    _STATE = ("xf", "vf", "zs", "vs", "th", "ths", "f_pn", "force", "force2", "contact", "events", "t_off")

    def get_state(self) -> dict:
        return {**{k: getattr(self, k).copy() for k in self._STATE}, "time": self.time, "f_ref": self.f_ref,
                "z_head0": self.z_head0}

    def set_state(self, s: dict) -> None:
        for k in self._STATE:
            getattr(self, k)[:] = s[k]
        self.time, self.f_ref, self.z_head0 = float(s["time"]), float(s["f_ref"]), float(s["z_head0"])

    def advance(self, n_steps: int, z_wire, vz_wire, speed: float, y_wire=None, z_wire2=None, vz_wire2=None) -> None:
        zw, vzw, yw = self._zw, self._vzw, self._yw
        for s in range(self.ns):
            a, b = float(z_wire[s]), float(vz_wire[s])
            c = float(y_wire[s]) if y_wire is not None else 0.0
            if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c)):
                raise PantographParameterError(f"strip {s + 1}: z_wire = {a!r} m, vz_wire = {b!r} m/s, y_wire = "
                                               f"{c!r} m must be finite")
            zw[s], vzw[s], yw[s] = a, b, c
        self._set_wire2(z_wire2, vz_wire2)
        LumpedPantograph._check_speed(speed)
        p, hw = self.params, self.params.hardware
        kernels().advance_hardware(
            self.xf, self.vf, self._af, self.mf, self.kf, self.cf, self.muf, self.zs, self.vs, self.th, self.ths,
            self.ms, self.js, self.ke, self.ce, hw.link_half_span, hw.backlash, hw.bump_clearance or math.inf,
            hw.bump_stiffness, self.f_ref, self.f_pn, p.uplift(speed), hw.pneumatic_tau, hw.air_stiffness,
            hw.friction_velocity, self.z_head0, p.contact_stiffness, zw, vzw, self._zw2, self._vzw2, yw, p.step,
            int(n_steps), self.force, self.force2, self.contact, self.events, self.t_off)
        self.time += n_steps * p.step

    @property
    def z_head(self) -> float:
        """Mean height of the strips' centres relative to the nominal contact-wire height (m)."""
        return float(self.z_head0 + np.mean(self.zs))

    def z_strip(self, s: int) -> float:
        """Height of strip s's contact point (at the lateral position of the last step) (m)."""
        return float(self.z_head0 + self.zs[s] + self.th[s] * self._yw[s])

    @property
    def z_bodies(self) -> np.ndarray:
        return np.concatenate([[np.mean(self.zs)], self.xf])


def pantograph(params: PantographParameters, z_wire=None, speed: float = 0.0, z_wire2=None):
    """The model a parameter set describes: HardwarePantograph when it has hardware parameters."""
    cls = HardwarePantograph if params.hardware is not None else LumpedPantograph
    return cls(params, z_wire, speed, z_wire2)
