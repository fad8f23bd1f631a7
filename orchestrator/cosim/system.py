"""The system to run: a scenario compiled once into its FMU instances, their FMU files and parameter
values, their port maps, the coupling plan, the clock and what is recorded.

`compile_system(scenario, fmus)` is the one place that reads a Scenario for a run; the master
(orchestrator.cosim.master.run_system), the rig insertion (hil_coupling.with_rig) and the SSP export
(orchestrator.exports.ssp) read only the System. The second contact wire is linked when the FMUs are
opened (master.second_wire_plan), because it depends on the ports they declare; the System carries
the route's overlaps that ask for it.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType

from ..analysis import schema
from .coupling import Plan, plan_for


@dataclass(frozen=True)
class Component:
    """One FMU instance: its role, its FMU file (None when not built: `fmu_name` says what to build),
    the parameter values the scenario gives it, and its port map (portmap: another tool's FMU)."""

    role: str
    kind: str  # catenary | pantograph | the role of an inserted FMU (the rig)
    fmu: Path | None
    fmu_name: str  # the FMU name to build (`catenary-hil build --only`)
    parameters: MappingProxyType  # what the master sets from the scenario, in this order
    given: frozenset = frozenset()  # the names the scenario's [*.parameters] table gives
    port_map: MappingProxyType | None = None  # [*.ports] entries: their names and units behind ours
    n_active: int = 0  # active contact points (catenary) or strips (pantograph)

    @property
    def index(self) -> int:
        """A pantograph's number (1, 2, ...); 0 for another component."""
        return int(self.role.removeprefix("pantograph")) if self.kind == "pantograph" else 0


@dataclass(frozen=True)
class Clock:
    """The run's time grid: communication step, steps, the recorded steps, the train's motion."""

    step_s: float
    n_steps: int
    record_every: int
    x_start_m: float
    speed_m_s: float
    speed_kmh: float

    @property
    def stop_time(self) -> float:
        return self.n_steps * self.step_s


@dataclass(frozen=True)
class System:
    """A compiled scenario: what the master runs, the SSP export writes and the rig is inserted into."""

    name: str
    description: str
    source: str | None
    components: tuple[Component, ...]
    plan: Plan
    coupling: str  # gauss-seidel | jacobi
    contacts: tuple  # (pantograph, strip, offset m) per contact point k
    clock: Clock
    route_name: str | None = None
    overlaps: tuple = ()  # (section, start m, end m) where a strip touches two contact wires
    route_layout: dict | None = None  # run.json's `route` (schema.route_layout)
    span_length_m: float = 0.0  # the line's span (the rig's stagger)
    rig: MappingProxyType | None = None  # the scenario's [rig] table: the rig is to be inserted
    rig_model: str | None = None  # its [rig] model word (fmus/registry.py)
    scenario: MappingProxyType = field(default_factory=lambda: MappingProxyType({}))  # run.json's `scenario`

    def component(self, role: str) -> Component:
        return next(c for c in self.components if c.role == role)

    def paths(self) -> dict[str, Path | None]:
        """{role: FMU file} of every component, in the plan's order."""
        return {c.role: c.fmu for c in self.components}

    def with_plan(self, plan: Plan, extra: tuple[Component, ...] = ()) -> "System":
        """This system coupled by `plan`, with the components `extra` of the roles the plan inserts."""
        comps = {c.role: c for c in (*self.components, *extra)}
        return replace(self, plan=plan, components=tuple(comps[r] for r in plan.order))


def _frozen(d: dict | None) -> MappingProxyType | None:
    return None if d is None else MappingProxyType(dict(d))


def compile_system(sc, fmus: dict[str, Path], plan: Plan | None = None) -> System:
    """The System of scenario `sc` ({FMU name or role: path} as run.ensure_fmus gives them). `plan`:
    a plan other than the scenario's own (an FMU inserted: its role's file in `fmus` under the role).
    An FMU file that is not there is left None (the master says how to build it)."""
    contacts = tuple(sc.contacts())
    plan = plan or plan_for(list(contacts), sc.speed)
    cat = Path(sc.catenary_fmu) if sc.catenary_fmu else fmus.get(sc.catenary_fmu_name)
    comps = [Component("catenary", "catenary", Path(cat) if cat is not None else None, sc.catenary_fmu_name,
                       _frozen(sc.catenary_fmu_parameters()), frozenset(sc.catenary_parameters),
                       _frozen(sc.catenary_ports), len(contacts))]
    for i, p in enumerate(sc.pantographs, 1):
        pp = Path(p.fmu) if p.fmu else fmus.get(sc.pantograph_fmu_key(i))
        comps.append(Component(schema.role("pantograph", i), "pantograph", Path(pp) if pp is not None else None,
                               sc.pantograph_fmu_name(i), _frozen(sc.pantograph_fmu_parameters(i)),
                               frozenset(p.parameters), _frozen(p.ports), p.n_strips))
    own = {c.role for c in comps}
    comps += [Component(r, r, Path(fmus[r]), r, _frozen({})) for r in plan.order if r not in own]
    route = sc.route_obj()
    clock = Clock(sc.step_s, sc.n_steps, sc.record_every, sc.x_start_m, sc.speed, sc.speed_kmh)
    system = System(sc.name, sc.description, sc.source, tuple(comps), plan, sc.coupling, contacts, clock,
                    route_name=route.name if route is not None else None,
                    overlaps=tuple(route.overlaps()) if route is not None else (),
                    route_layout=schema.route_layout(route) if route is not None else None,
                    span_length_m=float((route.sections[0].line if route is not None else sc.base_line()).span_length),
                    rig=_frozen(sc.rig), rig_model=sc.rig_model,
                    scenario=MappingProxyType(sc.to_dict()))
    return system.with_plan(plan)
