"""pythonfmu slave of the lumped pantograph: the only file of this model that touches FMI.

Ports: exactly `fmus.common.ports.pantograph_ports()`, then the pantograph's own parameters
(PANTOGRAPH_PORTS), each applied over the preset only when the importer set it. Start values
of the own parameters are those of the default preset `3mass-hs`, for reading only.

Initialisation (fmi2ExitInitializationMode) builds the model from the preset and the set
parameters and puts it at static equilibrium pressed on the wires at the `strip[k].z_wire`
inputs under the uplift at the `speed` input (model.py). Each doStep advances n_sub internal
steps with the wire moving at `strip[k].vz_wire` from `strip[k].z_wire` (inputs are the wire at
the start of the step, as FMI defines them; `extrapolate_wire = false` holds the height instead,
for a master that feeds the wire of the step's end) and writes the strip forces, contact flags
and heights. Strips beyond `n_strips` give force 0, no contact.
Losses of contact are counted in the model and reported in the log at fmi2Terminate.
Initialisation also advances a throwaway copy of the model by one step, so numba's kernels are
loaded (from the per-user cache, or compiled) before the first doStep, an HIL importer's first
deadline.
"""

from __future__ import annotations

import copy

import numpy as np
from pythonfmu.default_experiment import DefaultExperiment

from ..common import fmu_state
from ..common.fmi import PortSlave
from ..common.ports import MAX_SPEED, MAX_STRIPS, MAX_WIRE_HEIGHT, Port, pantograph_ports, pantograph_wire2_ports, strip
from .model import HardwarePantograph, LumpedPantograph, pantograph
from .parameters import DEFAULT_PRESET, HardwareParameters, PantographParameterError, preset, three_mass_hs

_DEFAULT = three_mass_hs()

PANTOGRAPH_PORTS = [
    Port("static_force", "parameter", "Real", "N", _DEFAULT.static_force,
         "static uplift on the lowest body (overrides the preset when set)"),
    Port("aero_coefficient", "parameter", "Real", "N.s2/m2", _DEFAULT.aero_coefficient,
         "aerodynamic uplift c in c*speed^2 on the lowest body (overrides the preset when set)"),
    Port("contact_stiffness", "parameter", "Real", "N/m", _DEFAULT.contact_stiffness,
         "penalty contact stiffness of each strip (overrides the preset when set)"),
]
for _i in range(3):
    _n = _i + 1
    _below = "the next body" if _n < 3 else "the car roof"
    PANTOGRAPH_PORTS += [
        Port(f"body[{_n}].mass", "parameter", "Real", "kg", _DEFAULT.mass[_i],
             f"mass of body {_n} (1 = head; overrides the preset when set)"),
        Port(f"body[{_n}].stiffness", "parameter", "Real", "N/m", _DEFAULT.stiffness[_i],
             f"spring joining body {_n} to the body below it, or the last one to the roof (overrides the preset when set)"),
        Port(f"body[{_n}].damping", "parameter", "Real", "N.s/m", _DEFAULT.damping[_i],
             f"damper joining body {_n} to the body below it, or the last one to the roof (overrides the preset when set)"),
    ]
_HW = HardwareParameters()
# The stagger of a line is at most 0.4 m (EN 50119) and a head at most 1.95 m wide (EN 50367): a wire
# 1 m or more from the head's centre is off the head.
MAX_LATERAL = 1.0  # m
# the hardware-like option (preset 3mass-hw): the lateral contact positions, and its parameters
HARDWARE_PORTS = [Port(strip(s, "y_wire"), "input", "Real", "m", 0.0,
                       f"lateral position of the wire across strip {s} from the head's centre (a rolling strip "
                       f"feels it; the plain presets ignore it), |y_wire| <= {MAX_LATERAL:g} m", min=-MAX_LATERAL,
                       max=MAX_LATERAL) for s in range(1, MAX_STRIPS + 1)]
for _j, _mu in enumerate(_HW.joint_friction, 1):
    HARDWARE_PORTS.append(Port(f"hw.joint_friction[{_j}]", "parameter", "Real", "N", _mu,
                               f"Coulomb friction of frame joint {_j} (below body {_j + 1}; hardware-like presets)"))
for _name, _unit, _desc in (("friction_velocity", "m/s", "velocity over which the friction law is regularised"),
                            ("backlash", "m", "total play of each head suspension link"),
                            ("bump_clearance", "m", "head suspension travel before the bump stops"),
                            ("bump_stiffness", "N/m", "stiffness of each bump stop"),
                            ("pneumatic_tau", "s", "time constant of the uplift's pressure regulator"),
                            ("air_stiffness", "N/m", "stiffness of the uplift bellows, relaxed by the regulator")):
    HARDWARE_PORTS.append(Port(f"hw.{_name}", "parameter", "Real", _unit, getattr(_HW, _name),
                               f"{_desc} (hardware-like presets)"))
OVERRIDES = [p.name for p in PANTOGRAPH_PORTS]
HW_OVERRIDES = [p.name for p in HARDWARE_PORTS if p.causality == "parameter"]


class PantographLumped(PortSlave):
    """Lumped-mass pantograph (2 or 3 bodies), static + aerodynamic uplift, penalty contact per strip."""

    PORTS = pantograph_ports() + PANTOGRAPH_PORTS + HARDWARE_PORTS + pantograph_wire2_ports()
    description = ("Lumped-mass pantograph (2 or 3 bodies) with static and aerodynamic uplift and a penalty contact "
                   "spring per collector strip; presets en50318 (EN 50318 reference) and 3mass-hs")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=2.0, step_size=0.5e-3)

    model_identifier = "pantograph_lumped"

    model: LumpedPantograph | HardwarePantograph | None

    def parameters(self):
        v = self.values
        n = v["n_strips"]
        if not 1 <= n <= MAX_STRIPS:
            raise PantographParameterError(f"n_strips = {n}: must be in 1..{MAX_STRIPS}")
        name = v["preset"] or DEFAULT_PRESET
        p = preset(name, n_strips=n, step=v["step"], **self.overrides(OVERRIDES))
        hw = self.overrides(HW_OVERRIDES)
        if hw and p.hardware is None:
            raise PantographParameterError(f"{', '.join(sorted(hw))}: preset {name!r} has no hardware-like option "
                                           f"(use 3mass-hw)")
        return p.with_overrides(**hw) if hw else p

    def setup(self) -> None:
        p = self.parameters()
        z, _ = self._wire(p.n_strips)
        z2, _ = self._wire(p.n_strips, "2")
        self.model = m = pantograph(p, z, self.values["speed"], z2)
        # the model's arrays (updated in place by its kernels) with the largest magnitude _check_range allows
        f_lo, f_hi, z0 = self._limits()
        H, V = fmu_state.MAX_STATE_HEIGHT, fmu_state.MAX_STATE_VELOCITY
        f_max = p.contact_stiffness * (H + z0 + MAX_WIRE_HEIGHT)
        bounds = {"x": H, "xf": H, "zs": H, "v": V, "vf": V, "vs": V, "th": 1.0, "force": f_max, "force2": f_max}
        if p.hardware is not None:
            bounds["ths"] = V / (0.5 * p.hardware.strip_length)
            bounds["f_pn"] = max(abs(f_lo), abs(f_hi)) + p.hardware.air_stiffness * H
        self._fast_range = [(getattr(m, n), b * b) for n, b in bounds.items() if hasattr(m, n)]
        self._outputs()
        copy.deepcopy(self.model).advance(1, z, [0.0] * len(z), self.values["speed"])  # loads the kernels
        self.log_info(f"pantograph_lumped: preset {p.name}, {p.n_bodies} bodies, {p.n_strips} strip(s), uplift "
                      f"{p.uplift(self.values['speed']):.2f} N at {self.values['speed']:.2f} m/s, step {p.step:g} s "
                      f"(stability bound {self.model.step_bound:.3g} s)")

    def _wire(self, n, wire: str = ""):
        """Height and velocity inputs of wire 1 (`wire` "") or wire 2 ("2") at the first n strips."""
        v = self.values
        return ([v[strip(s, "z_wire" + wire)] for s in range(1, n + 1)],
                [v[strip(s, "vz_wire" + wire)] for s in range(1, n + 1)])

    def _outputs(self) -> None:
        m, v = self.model, self.values
        zh = m.z_head
        v["z_head"] = zh
        hw = isinstance(m, HardwarePantograph)
        for s in range(1, MAX_STRIPS + 1):
            active = s <= m.ns
            v[strip(s, "force")] = float(m.force[s - 1]) if active else 0.0
            v[strip(s, "force2")] = float(m.force2[s - 1]) if active else 0.0
            v[strip(s, "in_contact")] = bool(m.contact[s - 1]) if active else False
            v[strip(s, "z")] = (m.z_strip(s - 1) if hw else zh) if active else zh

    def step(self, t: float, dt: float, n_sub: int) -> None:
        z, vz = self._wire(self.model.ns)
        z2, vz2 = self._wire(self.model.ns, "2")
        if not self.values["extrapolate_wire"]:
            vz = vz2 = [0.0] * len(vz)
        if isinstance(self.model, HardwarePantograph):
            y = [self.values[strip(s, "y_wire")] for s in range(1, self.model.ns + 1)]
            self.model.advance(n_sub, z, vz, self.values["speed"], y, z2, vz2)
        else:
            self.model.advance(n_sub, z, vz, self.values["speed"], z2, vz2)
        self._outputs()
        m, v = self.model, self.values  # the model's range, as a restored state's: cheap first, then why
        for a, bound2 in self._fast_range:  # sum a^2 <= b^2 holds every |a_i| <= b (a NaN fails it too)
            if not a @ a <= bound2:
                self._check_range(m.get_state(), v, f"at t = {t + dt:.4f} s {fmu_state.AFTER_STEP}")
                break

    def finish(self) -> None:
        m = self.model
        lost = ", ".join(f"strip {s + 1}: {int(m.events[s])} loss(es), {m.t_off[s]:.4g} s out of contact"
                         for s in range(m.ns))
        self.log_info(f"pantograph_lumped: {m.time:.4g} s simulated; {lost}")

    def _limits(self) -> tuple[float, float, float]:
        """(uplift range low, high, head height at rest bound) of the preset in use."""
        p = self.model.params
        # the uplift is the one at the start speed, a speed in the port's range
        f_lo, f_hi = sorted((p.uplift(0.0), p.uplift(MAX_SPEED)))
        # at rest the head presses on wires within the z_wire port's range with at most that uplift
        return f_lo, f_hi, MAX_WIRE_HEIGHT + max(abs(f_lo), abs(f_hi)) / p.contact_stiffness

    def _check_range(self, state, values, prefix: str) -> None:
        """The pantograph's range (fmu_state.STATE_MARGIN), after a step and in a restored state: the bodies'
        travel and velocities, the strips' roll, the uplift, the contact forces, the heights it outputs."""
        p = self.model.params
        f_lo, f_hi, z0 = self._limits()
        H, V = fmu_state.MAX_STATE_HEIGHT, fmu_state.MAX_STATE_VELOCITY
        for name in ("x", "xf", "zs"):
            if name in state:
                fmu_state.within(name, state[name], -H, H, "a body's travel from its static position beyond any "
                                 "a pantograph reaches (fmu_state.MAX_STATE_HEIGHT)", prefix)
        for name in ("v", "vf", "vs"):
            if name in state:
                fmu_state.within(name, state[name], -V, V, "a body's velocity beyond any a pantograph reaches "
                                 "(fmu_state.MAX_STATE_VELOCITY)", prefix)
        if "th" in state:  # the rolling strips: a roll of a radian is far past the head's bump stops
            fmu_state.within("th", state["th"], -1.0, 1.0, "a strip's roll beyond a radian", prefix)
            half = 0.5 * p.hardware.strip_length
            fmu_state.within("ths", state["ths"], -V / half, V / half, "a strip end's velocity beyond "
                             "MAX_STATE_VELOCITY", prefix)
            air = p.hardware.air_stiffness * H
            fmu_state.within("f_pn", state["f_pn"], f_lo - air, f_hi + air,
                             "the regulated uplift plus the bellows' stiffness over a body's whole travel", prefix)
        # penalty contact: k_contact times a penetration of at most the head's and the wire's whole range
        f_max = p.contact_stiffness * (H + z0 + MAX_WIRE_HEIGHT)
        fmu_state.within("force", state["force"], 0.0, f_max, "k_contact times the largest penetration", prefix)
        if "force2" in state:
            fmu_state.within("force2", state["force2"], 0.0, f_max, "k_contact times the largest penetration",
                             prefix)
        fmu_state.within("output z_head", values["z_head"], -(z0 + H), z0 + H,
                         "the head at rest plus a body's whole travel", prefix)
        for name in [strip(s, "z") for s in range(1, MAX_STRIPS + 1)]:  # a rolling strip adds its roll times y_wire
            fmu_state.within(f"output {name}", values[name], -(z0 + H + MAX_LATERAL), z0 + H + MAX_LATERAL,
                             "the head at rest plus a body's whole travel and a radian's roll at the widest y_wire",
                             prefix)

    def check_model_state(self, state) -> None:
        """A state the pantograph could have reached (fmu_state: the bounds and why)."""
        contact = state["contact"]
        if ((contact != 0) & (contact != 1)).any() or (state["events"] < 0).any() or (state["t_off"] < 0).any():
            raise ValueError("the state's contact flags are not 0/1 or its loss counters are negative")
        m, r = self.model, self.restoring
        p = m.params
        steps = fmu_state.check_clock(state["time"], r.elapsed, p.step)
        fmu_state.within("events", state["events"], 0, steps, f"at most one loss of contact per internal step ({steps})")
        fmu_state.within("t_off", state["t_off"], 0.0, state["time"] + 0.5 * p.step,
                         "the time out of contact is at most the time run")
        f_lo, f_hi, z0 = self._limits()
        fmu_state.within("f_ref", state["f_ref"], f_lo, f_hi, f"the uplift at a speed of 0..{MAX_SPEED:g} m/s")
        fmu_state.within("z_head0", state["z_head0"], -z0, z0, "the head at rest on a wire within the z_wire range")
        self._check_range(state, r.values, "the state's ")
        if np.any((contact == 0) & ((state["force"] != 0) | (state["force2"] != 0))):
            raise ValueError(f"the state's forces {state['force'].tolist()}, {state['force2'].tolist()} N: a strip out "
                             f"of contact carries none")
        # the outputs are those of the model state (_outputs)
        v = r.values
        for s in range(1, MAX_STRIPS + 1):
            active = s <= m.ns
            force = float(state["force"][s - 1]) if active else 0.0
            force2 = float(state["force2"][s - 1]) if active else 0.0
            touch = bool(contact[s - 1]) if active else False
            if v[strip(s, "force2")] != force2:
                raise ValueError(f"the state's output {strip(s, 'force2')} = {v[strip(s, 'force2')]!r} differs from "
                                 f"its model state's {force2!r}")
            if v[strip(s, "force")] != force or v[strip(s, "in_contact")] != touch:
                raise ValueError(f"the state's outputs {strip(s, 'force')} = {v[strip(s, 'force')]!r}, "
                                 f"{strip(s, 'in_contact')} = {v[strip(s, 'in_contact')]!r} differ from its model "
                                 f"state's {force!r}, {touch!r}")

