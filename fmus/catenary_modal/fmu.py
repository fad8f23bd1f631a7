"""FMI 2.0 co-simulation slave of the real-time modal catenary (`catenary_modal.fmu`).

The only file of this model that touches FMI: it maps the shared catenary ports
(fmus/common/ports.py: catenary_ports()) and the modal-specific parameters onto
`ModalParameters` / `ModalCatenary` and back. Line overrides and the modal-specific parameters
(window_spans, n_modes_contact, n_modes_messenger, shift, shift_scheme) apply only when the importer
set them; otherwise the line preset's and the modal preset's values hold.

Initialisation starts from the static equilibrium under `contact[k].static_force` when one of
them is not 0 (ModalCatenary.start_in_static_equilibrium), and advances a throwaway copy of the model by one step, so numba's stepping
kernel is loaded before the first doStep.

Default experiment: a constant 120 N upward force at 300 km/h (the ports' start values) for 3 s,
about 250 m along the line, through several shifts forward of the window.
"""

from __future__ import annotations

import copy

import numpy as np
from pythonfmu import DefaultExperiment

from ..common import fmu_state
from ..common.fmi import PortSlave
from ..common.line import LineError, preset as line_preset
from ..common.ports import LINE_OVERRIDES, MAX_CONTACTS, MAX_POSITION, contact, static_force_ports
from .model import ModalCatenary
from .parameters import MODAL_OVERRIDES, ModalParameters, modal_catenary_ports


class CatenaryModal(PortSlave):
    """Real-time modal catenary: modal superposition over a 3-5 span window with shift forward."""

    PORTS = modal_catenary_ports() + static_force_ports()
    description = ("Real-time modal catenary (Facchinetti, Gasparetto, Bruni 2013, sec. 3.2): contact and messenger "
                   "wires as tensioned beams on sine modes over a 3-5 span window, bilinear droppers, suspensions, "
                   "registration-arm masses, Rayleigh damping, semi-implicit Euler, shift forward")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=3.0, step_size=0.5e-3)

    model_identifier = "catenary_modal"

    model: ModalCatenary | None

    def parameters(self) -> ModalParameters:
        v = self.values
        try:
            line = line_preset(v["line"])
        except LineError as e:
            shown = v["line"] if len(v["line"]) <= 60 else v["line"][:60] + "..."
            raise ValueError(str(e) if str(e).startswith("line =") else f"line = {shown!r}: {e}") from None
        line_over = self.overrides([name for name, *_ in LINE_OVERRIDES])
        if line_over:
            line = line.with_overrides(**line_over)
        modal_over = self.overrides(MODAL_OVERRIDES)
        offsets = tuple(v[contact(k, "offset")] for k in range(1, MAX_CONTACTS + 1))
        return ModalParameters.preset(v["preset"], line=line, step=v["step"], n_contacts=v["n_contacts"],
                                      offsets=offsets, x_start=v["x_start"], **modal_over)

    def setup(self) -> None:
        p = self.parameters()
        self.model = m = ModalCatenary(p)
        self._inputs()
        static = [self.values[contact(k, "static_force")] for k in range(1, m.n_contacts + 1)]
        if any(static):
            m.start_in_static_equilibrium(static)
        self._outputs()
        copy.deepcopy(m, {id(m._k): m._k}).advance_steps(1)  # loads the stepping kernel now, not in the first doStep
        self.log_info(f"catenary_modal: preset {p.name} on line {p.line.name}, {p.n_spans} spans, Nc = "
                      f"{p.n_modes_contact}, Nm = {p.n_modes_messenger}, shift {p.shift} ({p.shift_scheme}) at s = {p.shift_position:g} m, "
                      f"step {p.step:g} s (stability bound {m.step_bound:.3g} s)")

    def _inputs(self) -> None:
        m, v = self.model, self.values
        m.set_speed(v["speed"])
        m.set_forces([v[contact(k, "force")] for k in range(1, m.n_contacts + 1)])

    def _outputs(self) -> None:
        m, v = self.model, self.values
        v["x_train"] = m.x_train
        x, z, vz = m.contact_x, m.contact_z, m.contact_vz
        for k in range(m.n_contacts):
            v[contact(k + 1, "x")] = float(x[k])
            v[contact(k + 1, "z")] = float(z[k])
            v[contact(k + 1, "vz")] = float(vz[k])
        v["x_support"] = m.x_support
        v["uplift_support"] = m.uplift_support
        v["n_slack"] = m.n_slack

    def step(self, t: float, dt: float, n_sub: int) -> None:
        self._inputs()
        m = self.model
        m.advance_steps(n_sub)
        self._outputs()
        v = self.values  # the outputs' range, as a restored state's (the model checks q and v): cheap first
        if any(abs(v[n]) > lim for n, lim in fmu_state.CATENARY_OUTPUT_LIMITS):
            self._check_range(m.q, m.v, v, m.x_train, f"at t = {t + dt:.4f} s {fmu_state.AFTER_STEP}")

    def _check_range(self, q, v, values, x_train: float, prefix: str) -> None:
        """The modal catenary's range (fmu_state.STATE_MARGIN), after a step and in a restored state."""
        m = self.model
        m.check_range(q, v, prefix)
        fmu_state.check_catenary_ports(values, x_train=x_train, offsets=m.offsets[:m.n_contacts], span=m.params.span,
                                       n_droppers=m.data.pd_c.shape[0], prefix=prefix)

    def check_model_state(self, state) -> None:
        m = self.model
        x_train, x_window = (float(x) for x in state["xs"])
        span, length = m.params.span, m.params.window_length
        lead = x_train + m.lead_offset - x_window
        if not (abs(x_train) <= MAX_POSITION and -span <= lead <= length + span):
            raise ValueError(f"the state's train position {x_train:g} m and window {x_window:g} m do not hold the "
                             f"contact points inside the {length:g} m window")
        if (state["counters"] < 0).any():
            raise ValueError(f"the state's counters {state['counters'].tolist()} are negative")
        r = self.restoring
        fmu_state.check_clock(state["time"], r.elapsed, m.h)
        x0 = m.params.x_start_resolved
        fmu_state.check_travel(x_train, x0, state["time"])
        fmu_state.check_catenary_inputs(state["speed"], state["forces"], m.wave_speed)
        if np.any(state["forces"][m.n_contacts:] != 0):
            raise ValueError(f"the state's forces {state['forces'].tolist()} N load contact points beyond n_contacts = "
                             f"{m.n_contacts}")
        self._check_range(state["q"], state["v"], r.values, x_train, "the state's ")
        n_droppers = m.data.pd_c.shape[0]
        slack, shifts = (int(c) for c in state["counters"])
        fmu_state.within("counters[0] (slack droppers)", slack, 0, n_droppers, f"the window holds {n_droppers} droppers")
        # the window starts at the support its start position gives and moves forward a span per shift
        w0 = m.initial_window(x0)
        if abs(x_window - (w0 + shifts * span)) > 1e-9 * (abs(w0) + shifts * span + 1.0):
            raise ValueError(f"the state's window at {x_window:g} m after counters[1] = {shifts} shifts: a window that "
                             f"starts at {w0:g} m and moves {span:g} m per shift is at {w0 + shifts * span:g} m")
        if r.values["n_slack"] != slack:
            raise ValueError(f"the state's output n_slack = {r.values['n_slack']} differs from its counters[0] = {slack}")
