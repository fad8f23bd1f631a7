"""FMI 2.0 co-simulation slave of the FE reference catenary (`catenary_fe.fmu`).

The only file of this model that touches FMI: it maps the shared catenary ports
(fmus/common/ports.py: catenary_ports()) and the FE-specific parameters onto `FECatenary` and
back. Line overrides and the FE-specific parameters apply only when the importer set them;
otherwise the line preset's and the FE preset's values hold. With the `route` parameter set
(ports.catenary_route_ports) the model is the FE over that route (route_model.FERouteCatenary:
every section its own mesh, a second wire per contact point in the overlaps); without it the
second-wire outputs read no wire (z2 out of reach).

Initialisation starts from the static equilibrium under `contact[k].static_force` when one of
them is not 0 (FECatenary.start_in_static_equilibrium). Stepping, outputs, the unconverged-step
warnings, the kernels' warm-up in initialisation (a throwaway copy of the model takes one step)
and the restored state's checks are the FE library's `FESlave` (fmus/common/fe/slave.py), shared with the
moving-window FE.

Default experiment: a constant 120 N upward force at 300 km/h (the ports' start values) on the
C270 line for 5 s, from two spans into the 20-span section (about 420 m along the line).
"""

from __future__ import annotations

from pythonfmu import DefaultExperiment

from ..common.fe.slave import FESlave
from ..common.fmi import PortSlave
from ..common.ports import Port, catenary_ports, catenary_route_ports, contact, static_force_ports
from .model import FECatenary
from .route_model import FERouteCatenary
from .parameters import check_size, preset as fe_preset

_LINE, _FE = fe_preset("c270")  # start values: the default preset's (it holds unless they are set)
FE_PORTS = [
    Port("element_length", "parameter", "Real", "m", _FE.element_length,
         "largest Hermite beam element (nodes snap to supports and droppers); overrides the preset when set"),
    Port("n_spans", "parameter", "Integer", "", _LINE.n_spans,
         "spans in the modelled tension section (the whole section, no shift forward); overrides the line preset when set"),
    Port("newmark_gamma", "parameter", "Real", "", _FE.newmark_gamma,
         "Newmark gamma (0.5: no numerical damping); when set, beta = (gamma + 1/2)^2 / 4"),
]


class CatenaryFE(FESlave, PortSlave):
    """FE reference catenary: the whole tension section as tensioned Euler-Bernoulli beams."""

    PORTS = catenary_ports() + FE_PORTS + static_force_ports() + catenary_route_ports()
    description = ("FE reference catenary (Facchinetti, Gasparetto, Bruni 2013, sec. 3.1): contact and messenger wires "
                   "as tensioned Euler-Bernoulli Hermite beams over the whole tension section, bilinear droppers with "
                   "clamp masses, steady arms and messenger supports, static design, Newmark implicit integration")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=5.0, step_size=0.5e-3)

    model_identifier = "catenary_fe"

    model: FECatenary | FERouteCatenary | None

    def build_model(self) -> FECatenary | FERouteCatenary:
        v = self.values
        if v["route"]:
            return self.build_route_model()
        try:
            line, params = fe_preset(v["line"])
        except ValueError as e:
            shown = v["line"] if len(v["line"]) <= 60 else v["line"][:60] + "..."
            raise ValueError(str(e) if str(e).startswith("line =") else f"line = {shown!r}: {e}") from None
        line, params = self.line_and_fe(line, params)
        check_size(line, params)  # before anything is allocated
        return FECatenary(line, params, n_contacts=v["n_contacts"], offsets=self.contact_offsets(),
                          x_start=v["x_start"], speed=v["speed"])

    def build_route_model(self) -> FERouteCatenary:
        """The FE over the route of the `route` parameter: every section its own line and mesh."""
        route, params = self.route_and_fe()
        return FERouteCatenary(route, params, n_contacts=self.values["n_contacts"], offsets=self.contact_offsets(),
                               x_start=self.values["x_start"], speed=self.values["speed"])

    def setup(self) -> None:
        self.model = m = self.build_model()
        self.warm_up()  # before the static start: its factorisation is not copied
        static = [self.values[contact(k, "static_force")] for k in range(1, m.n_contacts + 1)]
        if any(static):
            m.start_in_static_equilibrium(static)
            m._static = None  # the static factorisation is needed at the start only
        self._outputs()
        if isinstance(m, FERouteCatenary):
            self.log_info(f"catenary_fe: route {m.route.name}, {len(m.sections)} sections, "
                          f"{sum(s.system.n for s in m.sections)} dofs, step {m.params.step:g} s, contact points must "
                          f"stay in {m.x_min:g} ... {m.x_max:g} m")
            return
        self.log_info(f"catenary_fe: line {m.line.name}, {m.line.n_spans} spans, {m.system.mesh.n_nodes - 1} elements "
                      f"per wire (<= {m.params.element_length:g} m), {m.system.n} dofs, step {m.params.step:g} s, "
                      f"contact points must stay below x = {m.x_max:g} m")
