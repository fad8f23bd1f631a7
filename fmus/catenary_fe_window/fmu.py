"""FMI 2.0 co-simulation slave of the FE moving-window catenary (`catenary_fe_window.fmu`).

The only file of this model that touches FMI: it maps the shared catenary ports
(fmus/common/ports.py: catenary_ports()) and the window's own parameters onto
`FEWindowCatenary` and back. Line overrides and the FE and window parameters apply only when
the importer set them; otherwise the line preset's, the FE preset's and the default window's
values hold.

Default experiment: a constant 120 N upward force at 300 km/h (the ports' start values) on the
C270 line for 5 s, from two spans into the 20-span section.

With the `route` parameter set (ports.catenary_route_ports) the model is the window over that
route (route_model.FERouteWindowCatenary: a window per section under the pantograph, two wires per
contact point in the overlaps); without it the second-wire outputs read no wire.

Stepping, outputs, the unconverged-step warnings, the kernels' warm-up in initialisation (a
throwaway copy of the model takes one step) and the checks of a restored state's dropper segments
and counters are the FE library's (fmus/common/fe/slave.py: `FESlave`), shared with the full FE; this slave adds the checks
of the window's position.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from pythonfmu import DefaultExperiment

from ..common.fe.slave import FESlave
from ..common.fmi import PortSlave
from ..common.ports import Port, catenary_ports, catenary_route_ports
from .model import FEWindowCatenary
from .parameters import ELEMENT_LENGTH, WindowParameters, preset as window_preset
from .route_model import FERouteWindowCatenary

WINDOW_PORTS = [
    Port("window_spans", "parameter", "Integer", "", WindowParameters.window_spans,
         "whole spans in the moving window, 3..7"),
    Port("spans_ahead", "parameter", "Integer", "", WindowParameters.spans_ahead,
         "whole spans of the window ahead of the span holding the leading contact point, 0..window_spans - 1"),
    Port("element_length", "parameter", "Real", "m", ELEMENT_LENGTH,
         "largest Hermite beam element (nodes snap to supports and droppers); overrides the preset when set"),
    Port("n_spans", "parameter", "Integer", "", 20,
         "spans in the tension section (its ends are the line's own); overrides the line preset when set"),
    Port("newmark_gamma", "parameter", "Real", "", 0.5,
         "Newmark gamma (0.5: no numerical damping); when set, beta = (gamma + 1/2)^2 / 4"),
]


class CatenaryFEWindow(FESlave, PortSlave):
    """FE catenary on a window of whole spans moving with the train."""

    PORTS = catenary_ports() + WINDOW_PORTS + catenary_route_ports()
    description = ("FE moving-window catenary: the FE reference model's discretisation (Facchinetti, Gasparetto, Bruni "
                   "2013, sec. 3.1: tensioned Euler-Bernoulli Hermite beams, bilinear droppers with clamp masses, steady "
                   "arms, messenger supports, static design, Newmark) on 3 to 7 whole spans around the pantograph, "
                   "shifted span by span as a copy, absorbing window ends, the section's own ends where they lie inside")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=5.0, step_size=0.5e-3)

    model_identifier = "catenary_fe_window"
    KERNELS = ("_k", "_kw")  # the FE's stepping kernels and the window's shift kernels

    model: FEWindowCatenary | FERouteWindowCatenary | None

    def build_model(self) -> FEWindowCatenary | FERouteWindowCatenary:
        v = self.values
        if v["route"]:  # a window per section under the pantograph (route_model.py)
            route, fe = self.route_and_fe()
            if not self.is_set("element_length"):  # the window's own default, as on a line
                fe = replace(fe, element_length=ELEMENT_LENGTH)
            win = {k: v[k] for k in ("window_spans", "spans_ahead") if self.is_set(k)}
            return FERouteWindowCatenary(route, fe, WindowParameters(**win), n_contacts=v["n_contacts"],
                                         offsets=self.contact_offsets(), x_start=v["x_start"], speed=v["speed"])
        try:
            line, fe, window = window_preset(v["line"])
        except ValueError as e:
            raise ValueError(f"line = {v['line']!r}: {e}") from None
        line, fe = self.line_and_fe(line, fe)
        win = {k: v[k] for k in ("window_spans", "spans_ahead") if self.is_set(k)}
        if win:
            window = replace(window, **win)
        return FEWindowCatenary(line, fe, window, n_contacts=v["n_contacts"], offsets=self.contact_offsets(),
                                x_start=v["x_start"], speed=v["speed"])

    def setup(self) -> None:
        self.model = m = self.build_model()
        self._outputs()
        self.warm_up()
        w = m.window
        if isinstance(m, FERouteWindowCatenary):
            self.log_info(f"catenary_fe_window: route {m.route.name}, {len(m.route.sections)} sections, a window of "
                          f"{w.window_spans} spans ({w.spans_ahead} ahead) per section under the pantograph, step "
                          f"{m.params.step:g} s")
            return
        grown = f" = {w.chosen_spans} + {w.spans_trailing} for the contact points' spread" if w.spans_trailing else ""
        self.log_info(f"catenary_fe_window: line {m.line.name}, {m.line.n_spans}-span section, window of {w.window_spans} "
                      f"spans{grown} ({w.spans_ahead} ahead, {w.spans_behind} behind), {m.system.mesh.n_nodes - 1} elements per "
                      f"wire (<= {m.params.element_length:g} m), {m.system.n} dofs, {len(m.system.configs)} end "
                      f"configuration(s), step {m.params.step:g} s, contact points must stay below x = {m.x_max:g} m")

    def check_model_state(self, state) -> None:
        super().check_model_state(state)  # the FE's checks: segments, counters, clock, bounds, outputs
        m = self.model
        if isinstance(m, FERouteWindowCatenary):
            return  # each section's window is placed by its own state (FEWindowCatenary.set_state)
        smax = m.system.max_start_span
        s0 = int(state["s0"])
        if not 0 <= s0 <= smax:
            raise ValueError(f"the state's window first span s0 = {s0} is outside 0..{smax} (the {m.line.n_spans}-span "
                             f"section holds a window of {m.window.window_spans} spans)")
        if state["shifts"] < 0:
            raise ValueError(f"the state's shifts = {state['shifts']} is negative")
        # the kernels clamp positions to the window's mesh: a contact point outside it would be read at its end
        lo, hi = s0 * m.L, (s0 + m.window.window_spans) * m.L
        xc = float(state["x_train"]) + m.offsets
        if np.any(xc < lo - 1e-9) or np.any(xc > hi + 1e-9):
            raise ValueError(f"the state's contact points at x = {', '.join(f'{x:.3f}' for x in xc)} m lie outside its "
                             f"window [{lo:g}, {hi:g}] m (first span s0 = {s0})")
        # the window moves forward only, one span per shift, from the first span of the train's start
        s_start = m._start_span(self._x_start + m._off_max)
        if state["shifts"] != s0 - s_start:
            raise ValueError(f"the state's shifts = {state['shifts']} with first span s0 = {s0}: a window that starts "
                             f"at span {s_start} and shifts one span forward at a time has shifted {s0 - s_start} "
                             f"times")
