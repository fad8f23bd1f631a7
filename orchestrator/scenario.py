"""Scenarios: what a coupled pantograph-catenary run is, read from TOML and checked before it starts.

A scenario names the catenary model (one word switches between the models of fmus/registry.py: the FMUs
share their ports), the line and its parameters, one or more pantographs with their collector strips and
positions on the train, the speed, where the run starts and ends, the analysis section, the
communication step and the coupling scheme. Shipped scenarios live in orchestrator/scenarios/.

File format (every length in m along the line from its first support, speed in km/h in the file and
m/s inside the code; keys carry their unit where it is not SI):

    name = "default"
    description = "..."

    [catenary]
    model = "modal"              # a catenary word of fmus/registry.py: modal | fe | fe-window | native | ...
    line = "c270"                # a line preset (fmus/common/lines) or a line file, relative to this file
    preset = "3s-75-115"         # the modal window's preset (modal and native; the FE has none)
    [catenary.parameters]        # any other parameter of the catenary FMU, by its FMI name
    "contact_wire.tension" = 30000.0

    [line]                       # or the line itself, in place of [catenary] line (fmus.common.line.load)
    base = "en50318"
    span_length = 63.0

    [catenary]                   # or a route, in place of the line: tension sections joined by overlaps
    route = "en50318-3sections"  #  (fmus/common/route.py): a route preset (fmus/common/routes) or a route
                                 #  file, relative to this file; only a catenary the registry says takes
                                 #  routes (fe) runs one, the others refuse it with the reason

    [[pantograph]]               # one table per pantograph; pantograph 1 first
    model = "lumped"             # lumped (pythonfmu) | native (C, built for this preset and parameters)
    preset = "3mass-hs"
    n_strips = 1                 # collector strips, 1..2
    strip_spacing_m = 0.0        # distance between the strips (centred on position_m)
    position_m = 0.0             # on the train, from the train reference point, forward positive
    [pantograph.parameters]      # any other parameter of the pantograph FMU

    [run]
    speed_kmh = 300.0
    x_start_m = 114.0            # train reference point at t = 0 (default: two spans in)
    x_end_m = 570.0              # ... at the end of the run (or duration_s = ...; default: 8 spans in)
    step_s = 0.0005              # communication step
    coupling = "gauss-seidel"    # gauss-seidel | jacobi
    start = "rest"               # rest: the wire at its static design, the uplift switched on at t = 0;
                                 # equilibrium: the wire deflected under the pantographs' static uplift

    [analysis]                   # statistics over this section of line (each pantograph's own
    x_from_m = 228.0             #  contact point 1 inside it)
    x_to_m = 570.0
    filter_order = 8             # Butterworth order of the low-pass (default orchestrator.analysis.stats.FILTER_ORDER)
    [[analysis.window]]          # optional, any number: the statistics again over a part of the run
    name = "overlap-AB"          #  (stats.json `windows` of each pantograph; its contact point 1 inside)
    x_from_m = 540.0
    x_to_m = 720.0

    [outputs]
    every = 1                    # record every n-th communication step
    plots = true

    [rig]                        # optional: the HIL rig between the catenary and pantograph 1
    model = "python"             #  a rig word of fmus/registry.py: python (pythonfmu) | native (C, built
                                 #  for the parameters below)
    actuator_frequency = 80.0    #  (`catenary-hil hil`); any parameter of the hil_rig FMU by its
    transport_delay = 0.0005     #  FMI name (fmus/hil_rig/README.md)

Every key is read with its type (a number is never a string, a boolean or a list; a whole number
is never 1.5; a boolean is never "no"); unknown keys are errors. `check()` validates a scenario
before any FMU is loaded and raises ScenarioError naming the key, the value and what to do;
`check_out()` does the same for the results folder.
"""

from __future__ import annotations

import copy
import math
import os
import tomllib
import warnings
import zipfile
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from fmus import registry
from fmus.common import ports
from fmus.common.line import Line, LineError, from_table as line_from_table, load as load_line, presets as line_presets

from .analysis import schema

FILTER_ORDER = 8  # orchestrator.analysis.stats.FILTER_ORDER (kept here so reading a scenario never imports scipy)

START_SPANS, END_SPANS = 2, 8  # a run's default start and end, in spans of its line from the first support

# catenary model word -> FMU name (fmus/registry.py)
CATENARY_FMUS = {m.word: m.fmu for m in registry.models("catenary")}
# catenary model words whose line is periodic by construction: the modal window shifts span by span
# over identical spans, so a run may go on past the tension section's length (the FE models the
# section itself and must leave it before its last span)
PERIODIC_CATENARIES = tuple(m.word for m in registry.models("catenary") if m.periodic)
COUPLINGS = ("gauss-seidel", "jacobi")
STARTS = ("rest", "equilibrium")
# EN 50119 recommends a speed below 70 % of the contact wire's wave speed
WAVE_SPEED_ADVISORY = 0.7
MAX_STEPS = 1e9  # a run of more steps is a typo (days of simulated time at 0.5 ms)


class ScenarioError(ValueError):
    """A scenario that cannot run; the message says which key, which value and what to fix."""


@dataclass
class Pantograph:
    model: str = registry.DEFAULT_PANTOGRAPH  # a pantograph word of fmus/registry.py
    preset: str = "3mass-hs"
    n_strips: int = 1
    strip_spacing_m: float = 0.0
    position_m: float = 0.0
    parameters: dict = field(default_factory=dict)
    fmu: str | None = None  # explicit FMU file; None = the built FMU of the model
    ports: dict | None = None  # [pantograph.ports]: our port -> portmap.Entry (their variable)

    def strip_offsets(self) -> list[float]:
        """Offsets of the strips from the train reference point, strip 1 leading, centred on position_m."""
        n = self.n_strips
        return [self.position_m + ((n - 1) / 2 - s) * self.strip_spacing_m for s in range(n)]


@dataclass
class Scenario:
    name: str = "scenario"
    description: str = ""
    catenary_model: str = registry.DEFAULT_CATENARY
    line: str = "c270"  # preset name or line file as written ("[line]" for a table in the scenario)
    line_table: dict | None = None  # the scenario's own [line] table
    route: str | None = None  # [catenary] route: a route preset name or file as written (None: the line)
    catenary_preset: str | None = None
    catenary_parameters: dict = field(default_factory=dict)
    catenary_fmu: str | None = None  # explicit FMU file; None = the built one for the model
    catenary_ports: dict | None = None  # [catenary.ports]: our port -> portmap.Entry (their variable)
    pantographs: list[Pantograph] = field(default_factory=lambda: [Pantograph()])
    speed_kmh: float = 300.0
    x_start_m: float = START_SPANS * 57.0  # START_SPANS and END_SPANS spans of the default line (c270)
    x_end_m: float | None = END_SPANS * 57.0
    duration_s: float | None = None
    step_s: float = ports.DEFAULT_STEP
    coupling: str = "gauss-seidel"
    start: str = "rest"
    analysis_from_m: float | None = None
    analysis_to_m: float | None = None
    record_every: int = 1
    plots: bool = True
    filter_order: int = FILTER_ORDER
    analysis_windows: tuple = ()  # ((name, x_from_m, x_to_m), ...) of [[analysis.window]]
    rig: dict | None = None  # [rig]: parameters of the hil_rig FMU (None: no rig table)
    rig_model: str = registry.DEFAULT_RIG  # [rig] model: the rig's word in fmus/registry.py
    source: str = ""  # file it came from

    # --- derived ---------------------------------------------------------------------------
    @property
    def speed(self) -> float:
        """Train speed (m/s)."""
        return self.speed_kmh / 3.6

    @property
    def catenary_entry(self) -> registry.Model:
        return registry.model("catenary", self.catenary_model)

    @property
    def catenary_fmu_name(self) -> str:
        return CATENARY_FMUS[self.catenary_model]

    def pantograph_entry(self, p: int) -> registry.Model:
        return registry.model("pantograph", self.pantographs[p - 1].model)

    def pantograph_fmu_name(self, p: int) -> str:
        return self.pantograph_entry(p).fmu

    def pantograph_build_options(self, p: int) -> dict:
        """The build options pantograph p's model takes from the scenario ({} for a pythonfmu FMU)."""
        return self.pantograph_entry(p).build_options(self, p)

    def pantograph_fmu_key(self, p: int) -> str:
        """Pantograph p's key in a run's FMU map ({key: .fmu path}, orchestrator.run.ensure_fmus): its FMU
        name when it is the default build (shared by every such pantograph), else its role (a build of its
        own, for its preset and parameters)."""
        return self.pantograph_fmu_name(p) if not self.pantograph_build_options(p) else schema.role("pantograph", p)

    @property
    def end_time(self) -> float:
        if self.duration_s is not None:
            return float(self.duration_s)
        return (self.x_end_m - self.x_start_m) / self.speed

    @property
    def n_steps(self) -> int:
        # enough steps to reach the end (a run given by x_end_m never stops short of it)
        return int(math.ceil(self.end_time / self.step_s - 1e-6))

    @property
    def x_end(self) -> float:
        return self.x_start_m + self.speed * self.n_steps * self.step_s

    def contacts(self) -> list[tuple[int, int, float]]:
        """(pantograph p, strip s, offset m) of every catenary contact point k = 1.. in order:
        pantograph 1's strips first, then pantograph 2's."""
        return [(p, s, off) for p, pan in enumerate(self.pantographs, 1)
                for s, off in enumerate(pan.strip_offsets(), 1)]

    def analysis(self) -> tuple[float, float]:
        a = self.x_start_m if self.analysis_from_m is None else self.analysis_from_m
        b = self.x_end if self.analysis_to_m is None else self.analysis_to_m
        return float(a), float(b)

    @property
    def base_dir(self) -> Path | None:
        """Folder that relative line files are read from: the scenario file's."""
        return Path(self.source).parent if self.source else None

    def route_obj(self):
        """The route the scenario names (fmus.common.route.Route), None when it runs a line."""
        if self.route is None:
            return None
        from fmus.common.route import load as load_route

        return load_route(self.route, self.base_dir)

    def route_parameter(self) -> str:
        """The catenary FMU's `route` parameter: the preset name for an unchanged preset, else the
        route's TOML text with every section's line written out (Route.to_toml)."""
        from fmus.common.route import load as load_route, presets as route_presets

        route = self.route_obj()
        if self.route in route_presets() and route == load_route(self.route):
            return self.route
        return route.to_toml()

    def base_line(self) -> Line:
        """The line the scenario names or holds, before the overrides of [catenary.parameters]; for a
        route, its first section's line (its span sets the default start and end)."""
        if self.route is not None:
            return self.route_obj().sections[0].line
        if self.line_table is not None:
            return line_from_table(self.line_table, f"{self.source or 'scenario'} [line]", self.base_dir)
        return load_line(self.line, self.base_dir)

    def line_obj(self) -> Line:
        """The line with the scenario's overrides of its scalars (fmus.common.line)."""
        names = {n for n, *_ in ports.LINE_OVERRIDES}
        over = {k: v for k, v in self.catenary_parameters.items() if k in names}
        return self.base_line().with_overrides(**over)

    def line_parameter(self) -> str:
        """The catenary FMUs' `line` parameter: the preset name for an unchanged preset, else the
        line's TOML text (Line.to_toml)."""
        line = self.base_line()
        if line.name in line_presets() and line == load_line(line.name):
            return line.name
        return line.to_toml()

    @property
    def line_label(self) -> str:
        """How to name the line in a message: its preset name or file, or the scenario's [line]."""
        if self.route is not None:
            return f"route {self.route}"
        return f"[line] of {self.source or 'the scenario'}" if self.line_table is not None else self.line

    def catenary_fmu_parameters(self) -> dict:
        """Parameters the scenario gives the catenary FMU (only these are set)."""
        params = {"line": self.line_parameter(), "n_contacts": len(self.contacts()), "x_start": float(self.x_start_m),
                  "step": float(self.step_s)}
        if self.route is not None:
            del params["line"]  # the route's sections carry their lines
            params["route"] = self.route_parameter()
        if self.catenary_preset is not None and self.catenary_entry.preset:
            params["preset"] = self.catenary_preset
        for k, (_, _, off) in enumerate(self.contacts(), 1):
            params[ports.contact(k, "offset")] = float(off)
        if self.start == "equilibrium":
            for k, force in enumerate(self.static_forces(), 1):
                params[ports.contact(k, "static_force")] = force
        params.update(self.catenary_parameters)
        return params

    def static_forces(self) -> list[float]:
        """Static force (N) of every contact point k = 1.. at the start: its pantograph's uplift at the
        start speed (static plus aerodynamic, fmus.pantograph_lumped), shared equally by its strips."""
        from fmus.pantograph_lumped.parameters import preset as pantograph_preset

        out = []
        for i, pan in enumerate(self.pantographs, 1):
            uplift = {k: v for k, v in pan.parameters.items() if k in ("static_force", "aero_coefficient")}
            try:
                force = pantograph_preset(pan.preset, **uplift).uplift(self.speed)
            except (ValueError, TypeError) as e:
                raise ScenarioError(f"scenario {self.name!r}: [run] start = 'equilibrium' needs pantograph {i}'s "
                                    f"uplift: {e}") from None
            out += [float(force) / pan.n_strips] * pan.n_strips
        return out

    def pantograph_fmu_parameters(self, p: int) -> dict:
        pan = self.pantographs[p - 1]
        params = {"preset": pan.preset, "n_strips": int(pan.n_strips), "step": float(self.step_s)}
        params.update(pan.parameters)
        return params

    def to_dict(self) -> dict:
        """The scenario in its TOML layout (for run.json and the SSP export)."""
        d = {"name": self.name, "description": self.description,
             "catenary": {"model": self.catenary_model,
                          **({"route": self.route} if self.route is not None else
                             {"line": self.line} if self.line_table is None else {}),
                          **({"preset": self.catenary_preset} if self.catenary_preset is not None else {}),
                          **({"fmu": self.catenary_fmu} if self.catenary_fmu else {}),
                          **({"ports": _ports_table(self.catenary_ports)} if self.catenary_ports else {}),
                          "parameters": dict(self.catenary_parameters)},
             "pantograph": [{**({"model": p.model} if p.model != registry.DEFAULT_PANTOGRAPH else {}),
                             "preset": p.preset, "n_strips": p.n_strips, "strip_spacing_m": p.strip_spacing_m,
                             "position_m": p.position_m, "parameters": dict(p.parameters),
                             **({"fmu": p.fmu} if p.fmu else {}),
                             **({"ports": _ports_table(p.ports)} if p.ports else {})} for p in self.pantographs],
             "run": {"speed_kmh": self.speed_kmh, "x_start_m": self.x_start_m, "step_s": self.step_s,
                     "coupling": self.coupling, **({"start": self.start} if self.start != "rest" else {}),
                     **({"duration_s": self.duration_s} if self.duration_s is not None else {"x_end_m": self.x_end_m})},
             "analysis": {**dict(zip(("x_from_m", "x_to_m"), self.analysis())), "filter_order": self.filter_order,
                          **({"window": [{"name": n, "x_from_m": a, "x_to_m": b} for n, a, b in self.analysis_windows]}
                             if self.analysis_windows else {})},
             "outputs": {"every": self.record_every, "plots": self.plots}}
        if self.line_table is not None:
            d["line"] = self.base_line().to_table()
        if self.rig is not None:
            d["rig"] = {**({"model": self.rig_model} if self.rig_model != registry.DEFAULT_RIG else {}), **self.rig}
        return d

    def with_changes(self, catenary: str | None = None, speed_kmh: float | None = None,
                     coupling: str | None = None) -> "Scenario":
        """A copy with the command line's overrides."""
        s = copy.deepcopy(self)
        if catenary is not None:
            if catenary in registry.words("catenary") and not registry.model("catenary", catenary).preset:
                s.catenary_preset = None  # a preset is the modal model's (python and native); the FE models have none
            s.catenary_model = catenary
            s.catenary_fmu = None
            s.catenary_ports = None
        if speed_kmh is not None:
            s.speed_kmh = float(speed_kmh)
        if coupling is not None:
            s.coupling = coupling
        return s


def _ports_table(entries: dict) -> dict:
    return {port: e.to_toml() for port, e in entries.items()}


# --- reading ---------------------------------------------------------------------------------

_KEYS = {
    "": {"name", "description", "catenary", "line", "pantograph", "run", "analysis", "outputs", "rig"},
    "catenary": {"model", "line", "route", "preset", "parameters", "fmu", "ports"},
    "pantograph": {"model", "preset", "n_strips", "strip_spacing_m", "position_m", "parameters", "fmu", "ports"},
    "run": {"speed_kmh", "x_start_m", "x_end_m", "duration_s", "step_s", "coupling", "start"},
    "analysis": {"x_from_m", "x_to_m", "filter_order", "window"},
    "analysis.window": {"name", "x_from_m", "x_to_m"},
    "outputs": {"every", "plots"},
}
_MISSING = object()
MAX_FILTER_ORDER = 12  # a Butterworth sos filter of higher order gains nothing for 20 Hz at 2 kHz


def _unknown(table: str, d: dict, where: str) -> None:
    extra = set(d) - _KEYS[table]
    if extra:
        hint = ""
        if table == "run" and "speed" in extra:
            hint = " (the speed is given in km/h as speed_kmh)"
        raise ScenarioError(f"{where}: unknown key(s) {sorted(extra)} in [{table or 'top level'}]{hint}; "
                            f"known: {sorted(_KEYS[table])}")


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


_RULES = {
    "number": ("a finite number", lambda v: _is_number(v) and math.isfinite(v)),
    "int": ("a whole number (not 1.5, not a string)", lambda v: isinstance(v, int) and not isinstance(v, bool)),
    "bool": ("true or false (a TOML boolean, not a string)", lambda v: isinstance(v, bool)),
    "str": ("a string", lambda v: isinstance(v, str)),
    "name": ("a plain name: a non-empty string without '/', '\\' or NUL, not '.' or '..' (it names the folder "
             "out/<name>)", lambda v: isinstance(v, str) and v.strip() != "" and v not in (".", "..")
             and not any(c in v for c in "/\\\0")),
    "path": ("a file path (a string)", lambda v: isinstance(v, str) and v != "" and "\0" not in v),
}


def _get(d: dict, key: str, kind: str, where: str, table: str, default=_MISSING):
    """d[key] checked against the rule of `kind` (or default when absent)."""
    if key not in d:
        if default is _MISSING:
            raise ScenarioError(f"{where}: [{table}] {key} is missing")
        return default
    value = d[key]
    rule, ok = _RULES[kind]
    if not ok(value):
        raise ScenarioError(f"{where}: [{table or 'top level'}] {key} = {value!r} must be {rule}")
    return float(value) if kind == "number" else value


def _parameters(d: dict, key: str, where: str, table: str) -> dict:
    """A [*.parameters] table: FMU parameter name -> a number, a boolean or a string (FMI scalars)."""
    params = d.get(key, {})
    table = f"{table}.{key}" if table else key
    if not isinstance(params, dict):
        raise ScenarioError(f"{where}: [{table}] = {params!r} must be a table of FMU parameters")
    line_names = {n for n, *_ in ports.LINE_OVERRIDES}
    for name, value in params.items():
        if name in line_names:
            if not (_is_number(value) and math.isfinite(value)):
                raise ScenarioError(f"{where}: [{table}] {name} = {value!r} must be a finite number "
                                    "(a line value in SI units)")
        elif not (isinstance(value, (bool, str)) or (_is_number(value) and math.isfinite(value))):
            raise ScenarioError(f"{where}: [{table}] {name} = {value!r} must be a finite number, a boolean or a "
                                "string (an FMU parameter is a scalar)")
    return dict(params)


def _port_map(d: dict, kind: str, where: str, table: str) -> dict | None:
    """A `ports` sub-table (orchestrator.cosim.portmap); only beside `fmu`, the FMU it maps."""
    if "ports" not in d:
        return None
    from .cosim.portmap import PortMapError, parse

    if "fmu" not in d:
        raise ScenarioError(f"{where}: {table} maps our ports to the variables of an FMU of your own: give its "
                            f"file as fmu = PATH in the same table")
    try:
        return parse(d["ports"], kind, f"{where}: {table}")
    except PortMapError as e:
        raise ScenarioError(str(e)) from None


def from_dict(d: dict, source: str = "") -> Scenario:
    """The scenario of a parsed scenario file `d` (from `source`), every key checked: one
    ScenarioError naming the key, its value and the rule at the first one refused."""
    where = source or "scenario"
    if not isinstance(d, dict):
        raise ScenarioError(f"{where}: a scenario is a TOML table")
    _unknown("", d, where)
    cat, run, ana, out = _tables(d, where)
    pantographs = _pantographs(d, where)
    if "x_end_m" in run and "duration_s" in run:
        raise ScenarioError(f"{where}: [run] gives both x_end_m and duration_s; give one")
    line_table = _line_table(d, cat, where)
    D = Scenario  # the defaults of a key the file does not give are the dataclass's
    line_spec = _get(cat, "line", "path", where, "catenary", D.line) if line_table is None else "[line]"
    name = _get(d, "name", "name", where, "", Path(source).stem if source else "scenario")
    s = Scenario(
        name=name, description=_get(d, "description", "str", where, "", D.description),
        catenary_model=_get(cat, "model", "str", where, "catenary", D.catenary_model), line=line_spec, line_table=line_table,
        route=_get(cat, "route", "path", where, "catenary", None),
        catenary_preset=_get(cat, "preset", "str", where, "catenary", None),
        catenary_parameters=_parameters(cat, "parameters", where, "catenary"),
        catenary_fmu=_get(cat, "fmu", "path", where, "catenary", None), pantographs=pantographs,
        catenary_ports=_port_map(cat, "catenary", where, "[catenary.ports]"),
        speed_kmh=_get(run, "speed_kmh", "number", where, "run", D.speed_kmh),
        x_end_m=None, duration_s=_get(run, "duration_s", "number", where, "run", None),
        step_s=_get(run, "step_s", "number", where, "run", D.step_s),
        coupling=_get(run, "coupling", "str", where, "run", D.coupling),
        start=_get(run, "start", "str", where, "run", D.start),
        analysis_from_m=_get(ana, "x_from_m", "number", where, "analysis", None),
        analysis_to_m=_get(ana, "x_to_m", "number", where, "analysis", None),
        filter_order=_get(ana, "filter_order", "int", where, "analysis", D.filter_order),
        analysis_windows=_windows(ana, where),
        record_every=_get(out, "every", "int", where, "outputs", D.record_every),
        plots=_get(out, "plots", "bool", where, "outputs", D.plots), source=source)
    _run_section(s, run, where)
    if "rig" in d:
        _rig(s, d["rig"], where)
    return s


def _tables(d: dict, where: str) -> tuple[dict, dict, dict, dict]:
    """The [catenary], [run], [analysis] and [outputs] tables (empty where absent), their keys checked."""
    tables = {}
    for t in ("catenary", "run", "analysis", "outputs"):
        v = d.get(t, {})
        if not isinstance(v, dict):
            raise ScenarioError(f"{where}: [{t}] = {v!r} must be a table")
        _unknown(t, v, where)
        tables[t] = v
    return tuple(tables[k] for k in ("catenary", "run", "analysis", "outputs"))


def _pantographs(d: dict, where: str) -> list[Pantograph]:
    """The [[pantograph]] tables (one [pantograph] table is one pantograph; none, the default one)."""
    pans = d.get("pantograph", [{}])
    if isinstance(pans, dict):
        pans = [pans]
    if not isinstance(pans, list) or not pans:
        raise ScenarioError(f"{where}: pantograph = {pans!r} must be one or more [[pantograph]] tables")
    pantographs = []
    for i, p in enumerate(pans, 1):
        if not isinstance(p, dict):
            raise ScenarioError(f"{where}: [[pantograph]] {i} = {p!r} must be a table (preset, n_strips, ...)")
        _unknown("pantograph", p, where)
        t = f"pantograph {i}"
        pantographs.append(Pantograph(model=_get(p, "model", "str", where, t, registry.DEFAULT_PANTOGRAPH),
                                      preset=_get(p, "preset", "str", where, t, "3mass-hs"),
                                      n_strips=_get(p, "n_strips", "int", where, t, 1),
                                      strip_spacing_m=_get(p, "strip_spacing_m", "number", where, t, 0.0),
                                      position_m=_get(p, "position_m", "number", where, t, 0.0),
                                      parameters=_parameters(p, "parameters", where, t),
                                      fmu=_get(p, "fmu", "path", where, t, None),
                                      ports=_port_map(p, "pantograph", where, f"[pantograph.ports] of pantograph {i}")))
    return pantographs


def _line_table(d: dict, cat: dict, where: str) -> dict | None:
    """The [line] table or None, refused beside a [catenary] line or route."""
    line_table = d.get("line")
    if line_table is not None and not isinstance(line_table, dict):
        raise ScenarioError(f"{where}: [line] = {line_table!r} must be a table (the line's fields, fmus.common.line)")
    if line_table is not None and "line" in cat:
        raise ScenarioError(f"{where}: both [catenary] line = {cat['line']!r} and a [line] table; give one (a [line] "
                            "table may start from a preset or file with base = ...)")
    if "route" in cat and (line_table is not None or "line" in cat):
        given = "a [line] table" if line_table is not None else f"[catenary] line = {cat['line']!r}"
        raise ScenarioError(f"{where}: both [catenary] route = {cat['route']!r} and {given}; give one (a route's "
                            "sections name their lines in the route file)")
    return line_table


def _run_section(s: Scenario, run: dict, where: str) -> None:
    """The run's section: [run] x_start_m and x_end_m, by default START_SPANS and END_SPANS spans into the
    line (x_end_m only without duration_s)."""
    try:  # defaults: start START_SPANS spans into the line, end END_SPANS spans in
        span = s.base_line().span_length
    except LineError:
        span = None  # check() reports the line's error
    if span is not None:
        s.x_start_m, s.x_end_m = START_SPANS * span, END_SPANS * span
    s.x_start_m = _get(run, "x_start_m", "number", where, "run", s.x_start_m)
    if s.duration_s is None:
        s.x_end_m = _get(run, "x_end_m", "number", where, "run", s.x_end_m)


def _rig(s: Scenario, table, where: str) -> None:
    """The [rig] table: its model (a registered rig) and its hil_rig parameters."""
    if not isinstance(table, dict):
        raise ScenarioError(f"{where}: [rig] must be a table of hil_rig parameters, not {table!r}")
    table = dict(table)
    s.rig_model = table.pop("model", registry.DEFAULT_RIG)
    if s.rig_model not in registry.words("rig"):
        raise ScenarioError(f"{where}: [rig] model = {s.rig_model!r}: one of {', '.join(registry.words('rig'))}")
    s.rig = _parameters({"rig": table}, "rig", where, "")


def _windows(ana: dict, where: str) -> tuple:
    """The [[analysis.window]] tables as ((name, x_from_m, x_to_m), ...): each a name (unique) and a
    section x_from_m < x_to_m."""
    ws = ana.get("window", [])
    if isinstance(ws, dict):
        ws = [ws]
    if not isinstance(ws, list) or not all(isinstance(w, dict) for w in ws):
        raise ScenarioError(f"{where}: [analysis] window = {ws!r} must be [[analysis.window]] tables (name, x_from_m, "
                            f"x_to_m)")
    out = []
    for i, w in enumerate(ws, 1):
        _unknown("analysis.window", w, where)
        t = f"analysis.window {i}"
        for key in ("name", "x_from_m", "x_to_m"):
            if key not in w:
                raise ScenarioError(f"{where}: [[analysis.window]] {i} has no {key}; a window needs name, x_from_m "
                                    f"and x_to_m")
        name = _get(w, "name", "name", where, t, None)
        a, b = (float(_get(w, k, "number", where, t, None)) for k in ("x_from_m", "x_to_m"))
        if not (math.isfinite(a) and math.isfinite(b) and a < b):
            raise ScenarioError(f"{where}: [[analysis.window]] {name!r}: x_from_m = {a:g} must be below x_to_m = "
                                f"{b:g} (m, both finite)")
        if name in [n for n, *_ in out]:
            raise ScenarioError(f"{where}: [[analysis.window]] name = {name!r} is given twice; each window its own "
                                f"name")
        out.append((name, a, b))
    return tuple(out)


def shipped() -> dict[str, Path]:
    """Shipped scenarios: name -> file."""
    folder = resources.files("orchestrator") / "scenarios"
    return {Path(str(f)).stem: Path(str(f)) for f in folder.iterdir() if str(f).endswith(".toml")}


def load(name_or_path: str | Path | None) -> Scenario:
    """A scenario from a TOML file or a shipped scenario name (None = 'default')."""
    name = "default" if name_or_path is None else str(name_or_path)
    path = Path(name)
    if path.is_dir():
        raise ScenarioError(f"scenario {name!r} is a folder; give a scenario TOML file or a shipped scenario name")
    if not path.is_file():
        table = shipped()
        if name not in table:
            raise ScenarioError(f"scenario {name!r}: no such file and no shipped scenario of that name; "
                                f"shipped: {', '.join(sorted(table))}")
        path = table[name]
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as e:
        raise ScenarioError(f"{path}: not a scenario: the file is not UTF-8 text ({e.reason} at byte {e.start}); "
                            "a scenario is a TOML text file") from None
    except OSError as e:
        raise ScenarioError(f"{path}: cannot read the scenario: {e.strerror or e}") from None
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{path}: not valid TOML: {e}") from None
    return from_dict(d, str(path))


# --- checks ----------------------------------------------------------------------------------

def check(s: Scenario) -> list[str]:
    """Raise ScenarioError on anything that keeps the scenario from running; return advisories."""
    where = f"scenario {s.name!r}"
    notes = []
    if s.catenary_model not in CATENARY_FMUS:
        raise ScenarioError(f"{where}: [catenary] model = {s.catenary_model!r} is not one of "
                            f"{', '.join(CATENARY_FMUS)}")
    for i, p in enumerate(s.pantographs, 1):
        if p.model not in registry.words("pantograph"):
            raise ScenarioError(f"{where}: pantograph {i} model = {p.model!r} is not one of "
                                f"{', '.join(registry.words('pantograph'))}")
    route = _checked_route(s, where)
    try:
        # a route's speed is checked against its slowest contact wire
        line = s.line_obj() if route is None else min((sec.line for sec in route.sections), key=Line.wave_speed)
    except LineError as e:
        raise ScenarioError(f"{where}: {'[line]' if s.line_table is not None else '[catenary] line'}: {e}") from None
    _check_fmu_files(s, where)
    if s.catenary_preset is not None and not s.catenary_entry.preset:
        notes.append(f"[catenary] preset = {s.catenary_preset!r} is the modal window's preset: the "
                     f"{s.catenary_model} catenary has none")
    _check_run(s, line, where, notes)
    _check_pantographs(s, where)
    notes += _check_port_maps(s, where)
    _check_on_line(s, line, where, route)
    return notes


def checked_notes(s: Scenario, extra=()) -> list[str]:
    """The scenario check's notes and `extra`, each shown as a warning."""
    notes = check(s) + list(extra)
    for n in notes:
        warnings.warn(n, UserWarning, stacklevel=3)
    return notes


def _checked_route(s: Scenario, where: str):
    """The scenario's route (None for a line), refused by a catenary that takes none, with the reason."""
    if s.route is None:
        return None
    entry = s.catenary_entry
    if not entry.routes:
        raise ScenarioError(f"{where}: [catenary] route = {s.route!r}: the {s.catenary_model} catenary takes no route: "
                            f"{entry.no_route or 'it models one line'}; the catenaries that take routes: "
                            f"{', '.join(m.word for m in registry.models('catenary') if m.routes)}")
    try:
        route = s.route_obj()
    except LineError as e:  # a RouteError is a LineError
        raise ScenarioError(f"{where}: [catenary] route: {e}") from None
    lined = sorted(set(s.catenary_parameters) & ({n for n, *_ in ports.LINE_OVERRIDES} | {"n_spans"}))
    if lined:
        raise ScenarioError(f"{where}: [catenary.parameters] {', '.join(lined)} with [catenary] route = {s.route!r}: a "
                            "route's sections carry their own lines and spans; change them in the route file")
    return route


def _check_fmu_files(s: Scenario, where: str) -> None:
    """The FMU files a scenario names exist and are FMUs."""
    for key, val in (("catenary.fmu", s.catenary_fmu), *((f"pantograph[{i}].fmu", p.fmu)
                                                          for i, p in enumerate(s.pantographs, 1))):
        if val is None:
            continue
        if not Path(val).is_file():
            raise ScenarioError(f"{where}: {key} = {val!r}: FMU file not found; build it (catenary-hil build) "
                                f"or remove the key to use the built one")
        try:
            with zipfile.ZipFile(val) as z:
                is_fmu = "modelDescription.xml" in z.namelist()
        except (zipfile.BadZipFile, OSError):
            is_fmu = False
        if not is_fmu:
            raise ScenarioError(f"{where}: {key} = {val!r} is not an FMU: an FMU is a zip archive holding "
                                "modelDescription.xml")


def _check_port_maps(s: Scenario, where: str) -> list[str]:
    """Every FMU of the scenario with a port map (or of FMI 3.0) bound to our ports; ScenarioError
    with one `error:` line per failure (port and rule) otherwise; the bindings' notes."""
    from .cosim.portmap import PortMapError, check_file

    notes, errors = [], []
    roles = [("catenary", "[catenary]", s.catenary_fmu, s.catenary_ports, len(s.contacts()))]
    roles += [("pantograph", f"[[pantograph]] {i}", p.fmu, p.ports, p.n_strips) for i, p in enumerate(s.pantographs, 1)]
    for kind, key, path, entries, n in roles:
        if path is None:
            continue
        try:
            notes += check_file(path, kind, entries, n, key)
        except PortMapError as e:
            errors += e.lines
        except Exception as e:  # fmpy raises bare Exceptions for a model description it cannot read
            text = "; ".join(t.strip("- ") for t in str(e).splitlines() if t.strip())
            errors.append(f"{key} fmu = {path!r}: cannot read its model description: {type(e).__name__}: {text}")
    if s.start == "equilibrium":
        for i, p in enumerate(s.pantographs, 1):
            if p.ports:
                errors.append(f"[run] start = 'equilibrium' with [[pantograph]] {i} fmu = {p.fmu!r}: the static "
                              f"uplift the catenary starts under is our preset {p.preset!r}'s, not that FMU's; use "
                              "start = 'rest'")
    if errors:
        raise ScenarioError(f"{where}: " + "\nerror: ".join(errors))
    return notes


def check_speed(speed_kmh: float, line, key: str) -> None:
    """ScenarioError unless `speed_kmh` is a positive number of km/h below the wave speed of the
    contact wire of `line` (where the models lose meaning); `key` names the value in the message."""
    if not (math.isfinite(speed_kmh) and speed_kmh > 0):
        raise ScenarioError(f"{key} = {speed_kmh:g} must be a positive number of km/h")
    c = line.wave_speed()
    if speed_kmh / 3.6 >= c:
        raise ScenarioError(f"{key} = {speed_kmh:g} is at or above the wave speed of the contact wire, sqrt(T/rho) = "
                            f"{c * 3.6:.1f} km/h ({c:.1f} m/s) for line {line.name!r}; lower the speed or raise the "
                            "contact wire tension")


def _check_run(s: Scenario, line, where: str, notes: list[str]) -> None:
    """[run], [analysis] filter_order: speed (against the wave speed), step, length, coupling, start."""
    if not 1 <= s.filter_order <= MAX_FILTER_ORDER:
        raise ScenarioError(f"{where}: [analysis] filter_order = {s.filter_order!r} must be a whole number in "
                            f"1..{MAX_FILTER_ORDER} (the Butterworth order of the low-pass)")
    check_speed(s.speed_kmh, line, f"{where}: [run] speed_kmh")
    c = line.wave_speed()
    if s.speed >= WAVE_SPEED_ADVISORY * c:
        notes.append(f"speed {s.speed_kmh:g} km/h is {100 * s.speed / c:.0f} % of the contact wire wave speed "
                     f"({c * 3.6:.0f} km/h); EN 50119 recommends at most {100 * WAVE_SPEED_ADVISORY:.0f} %")
    if not (math.isfinite(s.step_s) and s.step_s > 0):
        raise ScenarioError(f"{where}: [run] step_s = {s.step_s!r} must be a positive number of seconds")
    if s.end_time / s.step_s > MAX_STEPS:
        raise ScenarioError(f"{where}: the run is {s.end_time / s.step_s:.3g} steps of {s.step_s:g} s; at most "
                            f"{MAX_STEPS:.0e} (shorten the run or raise step_s)")
    if s.coupling not in COUPLINGS:
        raise ScenarioError(f"{where}: [run] coupling = {s.coupling!r} is not one of {', '.join(COUPLINGS)}")
    if s.start not in STARTS:
        raise ScenarioError(f"{where}: [run] start = {s.start!r} is not one of {', '.join(STARTS)} (rest: the wire at "
                            "its static design and the uplift switched on at t = 0; equilibrium: the wire deflected "
                            "under the pantographs' static uplift)")
    if s.duration_s is not None and not s.duration_s > 0:
        raise ScenarioError(f"{where}: [run] duration_s = {s.duration_s!r} must be > 0")
    if s.duration_s is None and not (s.x_end_m > s.x_start_m):
        raise ScenarioError(f"{where}: [run] x_end_m = {s.x_end_m} must be beyond x_start_m = {s.x_start_m}")
    if s.n_steps < 2:
        raise ScenarioError(f"{where}: the run is {s.n_steps} step(s) of {s.step_s} s; make it longer")


def _check_pantographs(s: Scenario, where: str) -> None:
    """[[pantograph]] tables, the contact points they make, [outputs] every."""
    if not s.pantographs:
        raise ScenarioError(f"{where}: no [[pantograph]]; give at least one")
    for i, p in enumerate(s.pantographs, 1):
        if int(p.n_strips) != p.n_strips or not 1 <= p.n_strips <= ports.MAX_STRIPS:
            raise ScenarioError(f"{where}: pantograph {i} n_strips = {p.n_strips!r} must be 1..{ports.MAX_STRIPS}")
        if p.n_strips > 1 and not p.strip_spacing_m > 0:
            raise ScenarioError(f"{where}: pantograph {i} has {p.n_strips} strips but strip_spacing_m = "
                                f"{p.strip_spacing_m}; give their distance (> 0 m)")
        if not isinstance(p.preset, str) or not p.preset:
            raise ScenarioError(f"{where}: pantograph {i} preset = {p.preset!r} must be a preset name")
    k = len(s.contacts())
    if k > ports.MAX_CONTACTS:
        raise ScenarioError(f"{where}: {k} contact points (strips of all pantographs) but a catenary has at most "
                            f"{ports.MAX_CONTACTS}")
    if not isinstance(s.record_every, int) or s.record_every < 1:
        raise ScenarioError(f"{where}: [outputs] every = {s.record_every!r} must be a whole number >= 1")


def _check_on_line(s: Scenario, line, where: str, route=None) -> None:
    """Every contact point on the line (or route) for the whole run; the analysis section and windows on
    it and in every pantograph's run."""
    if route is not None:
        return _check_on_route(s, route, where)
    # every contact point must be on the line for the whole run
    offs = [off for *_, off in s.contacts()]
    first = s.x_start_m + min(offs)
    if first < 0:
        raise ScenarioError(f"{where}: a contact point starts at x = {first:.1f} m, before the first support; raise "
                            f"[run] x_start_m by at least {-first:.1f} m")
    # the FE models run on the line's tension section: the run ends before its last span (they model
    # the whole section); the modal window repeats the line's span, so it runs as long as asked
    periodic = s.catenary_model in PERIODIC_CATENARIES
    limit = line.length - line.span_length
    last = s.x_end + max(offs)
    if not periodic and last > limit + 1e-9:
        raise ScenarioError(f"{where}: a contact point reaches x = {last:.1f} m but line {line.name!r} "
                            f"({line.n_spans} spans of {line.span_length} m) must be left before its last span "
                            f"at {limit:.1f} m; shorten the run (x_end_m) or use a longer line (n_spans); the "
                            f"periodic modal catenaries ({', '.join(PERIODIC_CATENARIES)}) run past it")
    _check_sections(s, where, 0.0, math.inf if periodic else line.length,
                    f"line {line.name!r} ({'from 0 m on' if periodic else f'0 - {line.length:g} m'}, "
                    f"{line.n_spans} spans of {line.span_length} m)")


def _check_on_route(s: Scenario, route, where: str) -> None:
    """Every contact point on the route from its start to its last span for the whole run (the FE
    models the whole route, as a line's section); the analysis section and windows on the route."""
    offs = [off for *_, off in s.contacts()]
    lo, hi = route.start, route.end - route.sections[-1].spans[-1]
    first, last = s.x_start_m + min(offs), s.x_end + max(offs)
    label = f"route {route.name!r} ({route.start:g} - {route.end:g} m, {len(route.sections)} sections)"
    if first < lo - 1e-9:
        raise ScenarioError(f"{where}: a contact point starts at x = {first:.1f} m, before the first support of {label}; "
                            f"raise [run] x_start_m by at least {lo - first:.1f} m")
    if last > hi + 1e-9:
        raise ScenarioError(f"{where}: a contact point reaches x = {last:.1f} m but {label} must be left before the last "
                            f"span of its last section at {hi:.1f} m; shorten the run (x_end_m)")
    _check_sections(s, where, route.start, route.end, label)


def _check_sections(s: Scenario, where: str, lo: float, hi: float, label: str) -> None:
    """The analysis section and every [[analysis.window]] on [lo, hi] (of `label`) and inside every
    pantograph's run."""
    parts = [("[analysis]", *s.analysis())] + [(f"[[analysis.window]] {n!r}", a, b)
                                               for n, a, b in s.analysis_windows]
    for key, a, b in parts:
        for k, v in (("x_from_m", a), ("x_to_m", b)):
            if not lo <= v <= hi:
                raise ScenarioError(f"{where}: {key} {k} = {v:g} m is not on {label}")
        if not a < b:
            raise ScenarioError(f"{where}: {key} x_from_m = {a} must be below x_to_m = {b}")
        for i, p in enumerate(s.pantographs, 1):
            rlo, rhi = s.x_start_m + p.position_m, s.x_end + p.position_m
            if a < rlo - 1e-9 or b > rhi + 1e-9:
                what = "section" if key == "[analysis]" else "window"
                raise ScenarioError(f"{where}: {key} {what} {a:.1f} - {b:.1f} m lies outside the run of pantograph "
                                    f"{i} ({rlo:.1f} - {rhi:.1f} m); move the {what} inside or change "
                                    "x_start_m/x_end_m")


def check_out(out: str | Path, option: str = "--out") -> Path:
    """The results folder, created and writable, with no result file name taken by a folder;
    ScenarioError naming the option, the value and the rule otherwise."""
    out = Path(out)
    for parent in [out, *out.parents]:
        if parent.exists() and not parent.is_dir():
            raise ScenarioError(f"{option} = {str(out)!r}: {str(parent)!r} is a file, not a folder; the results "
                                "go into a folder: give a folder path")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".write-probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise ScenarioError(f"{option} = {str(out)!r}: cannot write results there ({e.strerror or e}); give a "
                            "writable folder") from None
    from .analysis.results import RESULT_FILES  # pyarrow is loaded only by a command that writes results

    for name in RESULT_FILES:
        if (out / name).is_dir():
            raise ScenarioError(f"{option} = {str(out)!r}: {name} there is a folder, where the run writes a file; "
                                "remove it or choose another folder")
    return out


def main(args) -> int:
    """`catenary-hil scenarios`: list the shipped scenarios."""
    rows = []
    for name, path in sorted(shipped().items()):
        try:
            s = load(path)
            a, b = s.analysis()
            rows.append((name, s.catenary_model, s.line_label, s.catenary_preset or "-",
                         "+".join(p.preset for p in s.pantographs), f"{s.speed_kmh:g}",
                         f"{s.x_start_m:g}-{s.x_end:g}", f"{a:g}-{b:g}", s.description))
        except ScenarioError as e:
            rows.append((name, "?", "?", "?", "?", "?", "?", "?", f"INVALID: {e}"))
    head = ("name", "catenary", "line", "preset", "pantograph(s)", "km/h", "run (m)", "analysis (m)", "description")
    widths = [max(len(str(r[i])) for r in rows + [head]) for i in range(len(head) - 1)]
    for r in [head] + rows:
        print("  ".join(f"{str(v):<{w}}" for v, w in zip(r[:-1], widths)) + "  " + r[-1])
    return 0
