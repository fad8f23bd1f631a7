"""pythonfmu slave of the virtual HIL rig: the only file of this model that touches FMI.

Ports: `fmus.common.ports.rig_ports()` (the coupling ports: a pantograph's towards the catenary,
a catenary's towards the pantograph), then the rig's parameters (RIG_PORTS, one per field of
RigParameters, applied only when the importer set them; their start values are the defaults),
then diagnostics outputs per actuator (`actuator[s].command`, the D/A value; `actuator[s].stroke`;
`load_cell[s].force`, the cell's force before the A/D), then the second-wire ports
(`ports.rig_wire2_ports()`: the catenary's second wire in, the force's share on it out; towards the
pantograph a second wire never in reach).

Initialisation puts every actuator at rest with its shoe at the `strip[s].z_wire` input, its cell
carrying `start_force` when the importer set it (the co-simulation master initialises the rig
before the pantograph, so orchestrator/cosim/hil_coupling.py gives it the pantograph's force at rest and
the catenary's first step is loaded), else the `contact[s].force` input. With `identify` it first
identifies its actuators (model.identify_servo) and compensates with what it found
(`identified.*` outputs). Each doStep is a whole number of rig samples (the communication step
must be a multiple of 1 / sample_rate). A safety stop (stroke, rod speed, cell force, tracking, or
the stability observer's run-away) returns fmi2Error with the watch, the actuator, the value and
the time in the log; `interface[s].energy_*` and `loop.stable` are the observer's.
"""

from __future__ import annotations

from dataclasses import fields

import numpy as np

from pythonfmu.default_experiment import DefaultExperiment

from ..common.fmi import FmuError, PortSlave, step_count
from ..common.line import LineError, preset as line_preset
from ..common.ports import MAX_STRIPS, MAX_WIRE_HEIGHT, Port, contact, rig_ports, rig_wire2_ports, strip
from .model import HilRig, RigSafetyStop
from .parameters import DEFAULT_SOURCES, RigParameters

_DEFAULT = RigParameters()
_UNITS = {"sample_rate": "Hz", "actuator_frequency": "Hz", "nominal_frequency": "Hz", "transport_delay": "s",
          "nominal_delay": "s", "ramp_time": "s", "stroke_limit": "m", "stroke_full_scale": "m",
          "stagger_amplitude": "m", "span_length": "m", "stagger_x0": "m", "velocity_limit": "m/s",
          "shoe_mass": "kg", "nominal_shoe_mass": "kg", "load_cell_stiffness": "N/m", "force_full_scale": "N",
          "force_noise": "N", "force_limit": "N", "velocity_trip": "m/s", "tracking_limit": "m",
          "observer_window": "s", "start_force": "N", "saturation_time": "s", "identify_amplitude": "m", "identify_time": "s",
          "contact_stiffness": "N/m"}
_NOMINAL = {"nominal_frequency": "actuator_frequency", "nominal_damping": "actuator_damping",
            "nominal_delay": "transport_delay", "nominal_shoe_mass": "shoe_mass"}

RIG_PORTS = [Port("line", "parameter", "String", "", "",
                  "line preset whose span length the stagger uses (fmus/common/line.py); empty: span_length")]
for _f in fields(RigParameters):
    if _f.name == "n_strips":
        continue
    _v = 0.0 if _f.name in ("start_force", "velocity_trip") else getattr(_DEFAULT, _NOMINAL.get(_f.name, _f.name))
    _t = "Boolean" if isinstance(_v, bool) else "Integer" if isinstance(_v, int) else "Real"
    _desc = DEFAULT_SOURCES.get(_f.name, "")
    if _f.name in _NOMINAL:
        _desc = f"the compensation's model of {_NOMINAL[_f.name]} (default: the actual value)"
    if _f.name == "start_force":
        _desc = "force each load cell carries at rest (default: the contact[s].force input at initialisation)"
    if _f.name == "velocity_trip":
        _desc = "rod speed beyond which the test stops (default: none, the saturation_time watch holds)"
    RIG_PORTS.append(Port(_f.name, "parameter", _t, _UNITS.get(_f.name, ""), _v, _desc or _f.name))
MAX_SAMPLES = 2 ** 40  # 17 years at 2 kHz
MAX_LINE_POSITION = 1e7  # m
OVERRIDES = [p.name for p in RIG_PORTS if p.name != "line"]

DIAGNOSTICS = []
for _s in range(1, MAX_STRIPS + 1):
    DIAGNOSTICS += [
        Port(f"actuator[{_s}].command", "output", "Real", "m", 0.0, f"stroke command of actuator {_s} after the D/A",
             initial="calculated"),
        Port(f"actuator[{_s}].stroke", "output", "Real", "m", 0.0, f"rod stroke of actuator {_s}", initial="calculated"),
        Port(f"load_cell[{_s}].force", "output", "Real", "N", 0.0, f"force in load cell {_s} now",
             initial="calculated"),
        Port(f"interface[{_s}].energy_real", "output", "Real", "J", 0.0,
             f"work the pantograph did on shoe {_s} since the start", initial="calculated"),
        Port(f"interface[{_s}].energy_virtual", "output", "Real", "J", 0.0,
             f"work the rig's force {_s} did on the catenary since the start", initial="calculated"),
    ]
IDENTIFIED = ("frequency", "damping", "delay")
_ID_UNITS = {"frequency": "Hz", "damping": "", "delay": "s"}
DIAGNOSTICS += [Port(f"identified.{n}{sd}", "output", "Real", _ID_UNITS[n], 0.0,
                     f"{'standard deviation of the ' if sd else ''}servo {n} the identification found (0: not run)",
                     initial="calculated") for n in IDENTIFIED for sd in ("", "_std")]
DIAGNOSTICS += [Port("loop.stable", "output", "Boolean", "", True,
                     "false once the stability observer finds the loop running away", initial="calculated")]


class HilRigFmu(PortSlave):
    """Virtual HIL rig: actuators in stroke control, load cells, A/D and D/A, slider, safety, compensation."""

    PORTS = rig_ports() + RIG_PORTS + DIAGNOSTICS + rig_wire2_ports()
    description = ("Virtual hardware-in-the-loop test rig between a catenary and a pantograph: A/D and D/A at the "
                   "board's rate, servo actuators in stroke control, load cells with shoe mass, stagger slider, "
                   "safety limits, switchable compensation")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.5e-3)
    model_identifier = "hil_rig"

    model: HilRig | None

    def parameters(self) -> RigParameters:
        over = {n: self.values[n] for n in OVERRIDES if self.is_set(n)}
        line = self.values["line"]
        if line and "span_length" not in over:
            try:
                over["span_length"] = line_preset(line).span_length
            except LineError as e:
                raise FmuError(f"line = {line!r}: {e}") from None
        return RigParameters(n_strips=self.values["n_strips"], **over)

    def _inputs(self, n):
        """(z_wire, vz_wire, contact force, z_wire2, vz_wire2, contact force2), one value per strip each."""
        v = self.values
        return tuple([v[name(s, f)] for s in range(1, n + 1)] for name, f in
                     ((strip, "z_wire"), (strip, "vz_wire"), (contact, "force"), (strip, "z_wire2"),
                      (strip, "vz_wire2"), (contact, "force2")))

    def setup(self) -> None:
        p = self.parameters()
        z, vz, f, z2, vz2, _ = self._inputs(p.n_strips)
        self.model = HilRig(p, z, vz, f, self.values["x_train"], z2, vz2)
        self._outputs()
        self.log_info(f"hil_rig: {p.n_strips} actuator(s), {p.sample_rate:g} Hz, servo {p.actuator_frequency:g} Hz / "
                      f"{p.actuator_damping:g}, delay {p.transport_delay * 1e3:g} ms + {p.computation_delay} sample(s); "
                      f"compensation: predictor {p.predictor}, inverse {p.inverse}, inertia {p.inertia_compensation}")
        ide = self.model.identified
        if ide is not None:
            self.log_info(f"hil_rig: identified servo {ide.frequency:.4g} +- {ide.frequency_std:.2g} Hz, damping "
                          f"{ide.damping:.4g} +- {ide.damping_std:.2g}, delay {ide.delay * 1e3:.4g} +- "
                          f"{ide.delay_std * 1e3:.2g} ms (actual {p.actuator_frequency:g} Hz, {p.actuator_damping:g}, "
                          f"{p.transport_delay * 1e3:g} ms); the compensation uses them")

    def _outputs(self) -> None:
        m, v = self.model, self.values
        y = m.y_contact
        zc, vc, fo, fo2 = m.z_contact, m.vz_contact, m.force, m.force2
        for s in range(1, MAX_STRIPS + 1):
            on = s <= m.ns
            v[strip(s, "force")] = float(fo[s - 1]) if on else 0.0
            v[strip(s, "force2")] = float(fo2[s - 1]) if on else 0.0
            v[contact(s, "z2")], v[contact(s, "vz2")] = MAX_WIRE_HEIGHT, 0.0
            v[contact(s, "z")] = float(zc[s - 1]) if on else 0.0
            v[contact(s, "vz")] = float(vc[s - 1]) if on else 0.0
            v[contact(s, "y")] = y if on else 0.0
            v[f"actuator[{s}].command"] = float(m.u[s - 1]) if on else 0.0
            v[f"actuator[{s}].stroke"] = float(m.act.x[s - 1]) if on else 0.0
            v[f"load_cell[{s}].force"] = float(m.f_lc[s - 1]) if on else 0.0
            v[f"interface[{s}].energy_real"] = float(m.obs.w_real[s - 1]) if on else 0.0
            v[f"interface[{s}].energy_virtual"] = float(m.obs.w_virtual[s - 1]) if on else 0.0
        v["loop.stable"] = not m.obs.reason
        ident = m.identified.as_dict() if m.identified is not None else {}
        for n in IDENTIFIED:
            v[f"identified.{n}"] = float(ident.get(n, 0.0))
            v[f"identified.{n}_std"] = float(ident.get(f"{n}_std", 0.0))

    def step(self, t: float, dt: float, n_sub: int) -> None:
        m = self.model
        try:
            n = step_count(dt, m.T)
        except FmuError as e:
            if "integer multiple" not in str(e):
                raise
            raise FmuError(f"communication step {dt!r} s is not a whole number of rig samples (sample_rate = "
                           f"{m.p.sample_rate:g} Hz, 1 / sample_rate = {m.T:.6g} s): set sample_rate to a multiple of "
                           f"1 / step") from None
        z, vz, f, z2, vz2, f2 = self._inputs(m.ns)
        try:
            m.advance(n, z, vz, f, self.values["x_train"], self.values["speed"], z2, vz2, f2)
        except RigSafetyStop as e:
            self._outputs()
            raise FmuError(str(e)) from None
        self._outputs()

    def finish(self) -> None:
        m = self.model
        self.log_info(f"hil_rig: {m.time:.4g} s, {m.k} samples")

    def check_model_state(self, state) -> None:
        """The ring positions index the actuators' delay lines and the noise words rebuild the
        generator: both must lie in their ranges."""
        for tag, a in (("act", self.model.act), ("nom", self.model.nom)):
            pos = state[f"{tag}_pos"]
            if not 0 <= pos < a.line.shape[1]:
                raise FmuError(f"the state's {tag}_pos = {pos} is outside the delay line 0..{a.line.shape[1] - 1}")
        rng = state["rng"]
        if ((rng < 0) | (rng > 0xFFFFFFFF)).any() or rng[8] not in (0, 1) or not rng[4] & 1:
            raise FmuError("the state's noise generator words are not 32-bit words of a PCG64 state")
        if state["k"] < 0:
            raise FmuError(f"the state's sample count k = {state['k']} is negative")
        self._check_physical(state)

    def _check_physical(self, st) -> None:
        """A restored state must be one the rig could have reached: strokes, commands and heights
        within the converters' ranges, rod speeds within the velocity limit, forces within what the
        cell and the inertia term can give, the time that of its sample count, the observer's
        windows consistent."""
        m = self.model
        p, T = m.p, m.T
        x_fs, v_lim = p.stroke_full_scale, p.velocity_limit
        a_max = 2 * v_lim / T  # a rod speed changes by at most 2 v_lim within a sample
        f_max = 2 * p.force_full_scale + (p.shoe_mass + m.m_nom) * a_max
        v_wire = 10.0  # m/s: a contact wire moves at most about 0.5 m/s
        c_max = abs(m.a1) * v_wire + abs(m.a2) * 2 * v_wire / T
        w_max = f_max * 4 * x_fs * (st["k"] + 1)
        m_, ms, n_, j_ = "m", "m/s", "N", "J"
        bounds = {"act_x": (p.stroke_limit, m_), "act_line": (x_fs, m_), "u": (x_fs, m_), "nom_line": (x_fs, m_),
                  "nom_x": (2 * x_fs, m_), "z0": (2 * x_fs, m_), "z_prev": (2 * x_fs, m_), "zc_prev": (2 * x_fs, m_),
                  "z_off": (p.force_full_scale / p.load_cell_stiffness, m_), "act_v": (v_lim, ms),
                  "nom_v": (v_lim, ms), "v_prev": (v_lim, ms), "vn_prev": (v_lim, ms), "vz_prev": (v_wire, ms),
                  "a_prev": (a_max, "m/s2"), "an_prev": (a_max, "m/s2"), "lp_in": (c_max, m_),
                  "lp_out": (2 * c_max, m_), "f_c": (f_max, n_), "f_lc": (f_max, n_), "f_out": (f_max, n_),
                  "pipe": (f_max, n_), "f_out2": (f_max, n_), "f_est": (f_max, n_),
                  "z2_prev": (MAX_WIRE_HEIGHT, m_), "obs_w_real": (w_max, j_), "obs_w_virtual": (w_max, j_)}
        for name, (hi, unit) in bounds.items():
            big = float(np.max(np.abs(st[name]))) if np.size(st[name]) else 0.0
            if big > hi * (1 + 1e-9):
                raise FmuError(f"the state's {name} holds {big:.6g} {unit}, beyond the {hi:.6g} {unit} the rig can reach")
        k, t = st["k"], st["time"]
        if abs(t - k * T) > 1e-9 * max(1.0, abs(t)) or k > MAX_SAMPLES:
            raise FmuError(f"the state's time {t!r} s is not its sample count k = {k} times the sample period "
                           f"{T:g} s (at most {MAX_SAMPLES} samples)")
        if abs(st["x_train"]) > MAX_LINE_POSITION:
            raise FmuError(f"the state's x_train = {st['x_train']!r} m is beyond +-{MAX_LINE_POSITION:g} m")
        win = st["obs_win"]
        if (win[:, 1:3] < 0).any() or (win[:, 3:] < 0).any() or (win[:, 3:] > 1).any() or \
                (np.abs(win[:, 0]) > 2 * f_max * 4 * x_fs * m.obs.n_win).any():
            raise FmuError("the state's stability observer windows hold negative work or response, generated work "
                           "beyond what a window can carry, or a loss share outside 0..1")
        sat = st["saturated"]
        if (sat < 0).any() or (sat * T > p.saturation_time + T).any():
            raise FmuError(f"the state's saturated counts {sat.tolist()} are outside 0..saturation_time / sample period")
        if not (0 <= st["obs_i"] < m.obs.n_win and 0 <= st["obs_nloss"] <= st["obs_i"] and
                0 <= st["obs_nsat"] <= st["obs_i"] and 0 <= st["obs_nw"] <= k):
            raise FmuError(f"the state's observer counters (obs_i = {st['obs_i']}, obs_nloss = {st['obs_nloss']}, "
                           f"obs_nw = {st['obs_nw']}) do not fit its window of {m.obs.n_win} samples and k = {k}")
