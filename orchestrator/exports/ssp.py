"""Export a scenario's coupled system as an SSP 1.0 file (System Structure and Parameterization),
so a third-party co-simulation engine (e.g. libcosim / libcosimpy) can run it without our master.

The .ssp is a zip holding `SystemStructure.ssd` and the FMUs under `resources/`. The SSD lists one
component per FMU instance (`catenary`, `pantograph1`, ...), their coupled connectors, the
connections of the master's coupling (catenary contact[k].force <- pantograph strip[s].force;
pantograph strip[s].z_wire / vz_wire <- catenary contact[k].z / vz), and, per component, an inline
parameter set with exactly the values our master sets (scenario parameters, n_contacts, offsets,
x_start, step, and the constant `speed` input as a start value); a parameter an FMU does not
declare is refused as in the master, and a constant of a native FMU's build that holds the
scenario's value already (its line, its preset) is left out. The default experiment gives start and stop time; the
communication step goes in an OSP annotation (libcosim's fixed-step algorithm) and is also written
in the system's description.

With `--native`, every FMU of the SSP is Python-free (`native_scenario`): the scenario's catenary model
is replaced by its native build (modal -> native, fe-window -> fe-window-native: each model's
`native` in fmus/registry.py) and each pantograph by its native model (`pantograph_lumped_native`)
built for its preset and parameters (fmus.build, constants of that build), so an engine that never
loads libpython (the standalone `ecos` binary) runs it; the master's run of that same scenario is its
reference.

An FMU of another tool behind a port map (orchestrator.cosim.portmap: `[pantograph.ports]`,
`[catenary.ports]`) is written as the master binds it: its connectors and parameters by their own
names, the parameters in their units, the master's settings it has no port for left out (said as a
note), and each connection whose two ends differ in unit, offset or sign given as an SSP
LinearTransformation (end = factor * start + offset, from the units of their model description and
the map's sign and offset). An FMI 3.0 FMU is refused: SSP 1.0 components are FMI 1.0 and 2.0 FMUs.

Every component's parameter set has the same name, PARAMETER_SET. SSP 1.0 applies every
ParameterBinding of a component; engines differ in what they do with the set's name, and one name
for all makes them agree: libcosim applies each component's first set by default and also groups
the sets by name; Ecos applies only the sets of the one name given to its init (and none without a
name), so `init(parameter_set="scenario")` there applies every component's values. With a name per
component Ecos would parameterise one component and leave the others at their FMU defaults.
"""

from __future__ import annotations

import copy
import sys
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

from fmpy import read_model_description

from fmus import registry
from fmus.common import ports
from ..cosim.master import MasterError, second_wire_plan, settable_parameters
from ..cosim.system import System, compile_system
from ..scenario import Scenario, ScenarioError, check, load

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSP = "https://opensimulationplatform.com/SSP/1.0"
# the pantograph FMU of a --native export of the default pantograph (fmus/registry.py)
NATIVE_PANTOGRAPH = registry.model("pantograph", registry.model("pantograph", registry.DEFAULT_PANTOGRAPH).native).fmu
PARAMETER_SET = "scenario"  # the one name of every component's parameter set (see the module docstring)


def native_catenaries() -> dict[str, str]:
    """Catenary model word -> the word of its native build (a native word maps to itself), from the
    model registry (fmus/registry.py)."""
    return {m.word: m.native for m in registry.models("catenary") if m.native is not None}


def _python_fmu(path: Path) -> bool:
    return (read_model_description(str(path)).generationTool or "").lower().startswith("pythonfmu")


def native_scenario(sc: Scenario, out: Path | None = None) -> Scenario:
    """A copy of the scenario on Python-free FMUs only: its catenary model's native build and, per
    pantograph, the native pantograph built (or reused) for its preset and parameters. A given FMU
    (`fmu = PATH`) stays as it is unless pythonfmu made it. ScenarioError (one line) for a catenary
    model without a native build or a given pythonfmu FMU."""
    from fmus import build
    from ..run import fmu_dir
    words = native_catenaries()
    if sc.catenary_fmu:
        if _python_fmu(Path(sc.catenary_fmu)):
            raise ScenarioError(f"catenary.fmu = {sc.catenary_fmu!r}: a pythonfmu FMU, and --native exports "
                                f"Python-free FMUs only; drop catenary.fmu to use a native catenary model")
        s = copy.deepcopy(sc)
    elif sc.catenary_model not in words:
        raise ScenarioError(f"catenary.model = {sc.catenary_model!r}: no native build, and --native exports "
                            f"Python-free FMUs only; models with one: {', '.join(sorted(words))}")
    else:
        s = sc.with_changes(catenary=words[sc.catenary_model])
    for p, pan in enumerate(s.pantographs, 1):
        if pan.fmu:
            if _python_fmu(Path(pan.fmu)):
                raise ScenarioError(f"pantograph {p}: fmu = {pan.fmu!r}: a pythonfmu FMU, and --native exports "
                                    f"Python-free FMUs only")
            continue
        word = s.pantograph_entry(p).native
        if word is None:
            raise ScenarioError(f"pantograph {p}: model = {pan.model!r}: no native build, and --native exports "
                                f"Python-free FMUs only")
        pan.model = word
        name, options = s.pantograph_fmu_name(p), s.pantograph_build_options(p)
        try:
            pan.fmu = str(build.ensure([name], Path(out or fmu_dir()), options)[name].resolve())
        except (build.BuildError, OSError) as e:
            raise ScenarioError(f"pantograph {p} (preset {pan.preset!r}, parameters {pan.parameters}): "
                                f"cannot build {name}: {e}") from None
    return s


def check_exportable(sc: Scenario) -> None:
    """ScenarioError (one line) for an FMU an SSP 1.0 cannot hold: one of FMI 3.0 (SSP 1.0 components
    are FMI 1.0 and 2.0 FMUs)."""
    files = [("[catenary]", sc.catenary_fmu)] + [(f"[[pantograph]] {p}", pan.fmu)
                                                  for p, pan in enumerate(sc.pantographs, 1)]
    for where, fmu in files:
        if fmu and read_model_description(str(fmu)).fmiVersion.startswith("3"):
            raise ScenarioError(f"{where} fmu = {fmu!r} is an FMI 3.0 FMU: export-ssp writes SSP 1.0, whose "
                                "components are FMI 1.0 and 2.0 FMUs; run the scenario with `catenary-hil run`, or "
                                "give the FMI 2.0 build of that FMU")


def _bindings(system: System) -> dict:
    """{component: portmap.Binding} of the FMUs behind a port map, as the master binds them."""
    from ..cosim.master import port_bindings
    return port_bindings(system.components, [])


def _transformation(a, b) -> tuple[float, float]:
    """(factor, offset) from their output `a` to their input `b` (portmap.PortVar, or a plain variable:
    no conversion): ours = scale_a * theirs_a + shift_a, theirs_b = (ours - shift_b) / scale_b."""
    sa, ha = getattr(a, "scale", 1.0), getattr(a, "shift", 0.0)
    sb, hb = getattr(b, "scale", 1.0), getattr(b, "shift", 0.0)
    return sa / sb, (ha - hb) / sb


def _components(system: System) -> list[dict]:
    """(name, fmu path, parameter values, connectors) per instance, in the master's order: the constant
    `speed` input and the scenario's parameters."""
    return [{"name": c.role, "fmu": c.fmu, "params": {"speed": system.clock.speed_m_s, **c.parameters}}
            for c in system.components]


def resource_names(comps: list[dict]) -> dict[Path, str]:
    """The file name under resources/ of every distinct FMU: its own name, numbered when two builds
    of one FMU (two pantograph presets) share it."""
    names: dict[Path, str] = {}
    for c in comps:
        f = c["fmu"]
        if f not in names:
            name, i = f.name, 1
            while name in names.values():
                i += 1
                name = f"{f.stem}_{i}{f.suffix}"
            names[f] = name
    return names


def connections(system: System) -> list[tuple[str, str, str, str]]:
    """(start element, start connector, end element, end connector) of the coupling: the system's links,
    with the second contact wire's on a route with overlaps (master.second_wire_plan, from the
    variables of its FMUs; MasterError naming a missing port, as in the master)."""
    declared = {c.role: {v.name for v in read_model_description(str(c.fmu)).modelVariables}
                for c in system.components} if system.route_name is not None else {}
    plan = second_wire_plan(system, system.plan, declared)
    return [(ln.source, ln.output, ln.target, ln.input) for ln in plan.links]


def _type_xml(var, value) -> str:
    if var.type == "Real":
        return f'<ssv:Real value="{float(value)!r}"/>'
    if var.type in ("Integer", "Enumeration"):
        return f'<ssv:Integer value="{int(value)}"/>'
    if var.type == "Boolean":
        return f'<ssv:Boolean value="{"true" if value else "false"}"/>'
    return f"<ssv:String value={quoteattr(str(value))}/>"


def system_structure(system: System, initial: dict | None = None) -> tuple[str, list[dict], list[str]]:
    """The SSD text, the components, and the build-fixed constants left out (a native FMU's line and
    preset, which hold the scenario's values already). A parameter an FMU does not declare is a
    MasterError, as in the master.

    initial: master.initial_values() -- then the pantographs' coupled inputs start from the values our
    master initialises them with (pressed against the wire as the catenary initialised it, unloaded),
    so an engine that does not exchange values during initialisation starts from the same state."""
    comps = _components(system)
    conns = connections(system)
    for k in range(1, len(system.contacts) + 1):  # as in the master: the catenary initialises unloaded
        comps[0]["params"][ports.contact(k, "force")] = 0.0
    if initial is not None:
        for a, ac, b, bc in conns:
            if b != "catenary":
                comp = next(c for c in comps if c["name"] == b)
                comp["params"][bc] = initial[f"{a}.{ac}"]
    left_out = []
    bindings = _bindings(system)
    variables = {}  # component -> {our name: variable}; a bound FMU's by our port names (their_name theirs)
    for c in comps:
        b = bindings.get(c["name"])
        variables[c["name"]] = (dict(b.vars) if b else
                                {v.name: v for v in read_model_description(str(c["fmu"])).modelVariables})
    resources = resource_names(comps)
    h = system.clock.step_s
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<ssd:SystemStructureDescription xmlns:ssd="{SSD}" xmlns:ssc="{SSC}" xmlns:ssv="{SSV}" '
             f'xmlns:osp="{OSP}" version="1.0" name={quoteattr(system.name)} generationTool="catenary-hil">',
             f'  <ssd:System name={quoteattr(system.name)} description='
             + quoteattr(f"{system.description} (communication step {h} s; parameter set {PARAMETER_SET!r})") + ">",
             "    <ssd:Elements>"]
    for c in comps:
        lines += _component_xml(system, c, variables[c["name"]], conns, resources[c["fmu"]], c["name"] in bindings,
                                left_out)
    lines.append("    </ssd:Elements>")
    lines += _connections_xml(conns, variables)
    lines.append("  </ssd:System>")
    lines.append(f'  <ssd:DefaultExperiment startTime="0.0" stopTime="{system.clock.stop_time!r}">')
    lines.append('    <ssd:Annotations><ssc:Annotation type="com.opensimulationplatform">'
                 f'<osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="{h!r}"/></osp:Algorithm>'
                 "</ssc:Annotation></ssd:Annotations>")
    lines.append("  </ssd:DefaultExperiment>")
    lines.append("</ssd:SystemStructureDescription>")
    return "\n".join(lines) + "\n", comps, left_out


def _their_name(vars_: dict, name: str) -> str:
    """The FMU's own name of our port `name` (a bound FMU's port map), else `name`."""
    return getattr(vars_[name], "their_name", name)


def _component_xml(system: System, c: dict, vars_: dict, conns: list, resource: str, bound: bool,
                   left_out: list) -> list[str]:
    """The SSD lines of component c: its connected connectors and its parameter values (a bound FMU's
    in their units); the parameters it has no settable variable for are added to left_out."""
    md = read_model_description(str(c["fmu"]))
    used = {conn[1] for conn in conns if conn[0] == c["name"]} | {conn[3] for conn in conns if conn[2] == c["name"]}
    used = {_their_name(vars_, n) for n in used}
    lines = [f'      <ssd:Component name="{c["name"]}" type="application/x-fmu-sharedlibrary" '
             f'source="resources/{resource}">', "        <ssd:Connectors>"]
    for v in md.modelVariables:
        if v.name in used:
            lines.append(f'          <ssd:Connector name={quoteattr(v.name)} kind="{v.causality}">'
                         f'<ssc:{v.type}/></ssd:Connector>')
    lines.append("        </ssd:Connectors>")
    lines += ["        <ssd:ParameterBindings>", "          <ssd:ParameterBinding>",
              "            <ssd:ParameterValues>",
              f'              <ssv:ParameterSet version="1.0" name="{PARAMETER_SET}">',
              "                <ssv:Parameters>"]
    params = c["params"]
    if bound:  # the master's settings their FMU has a port for, in their units
        from types import SimpleNamespace
        from ..cosim.master import bound_parameters
        c["notes"] = []
        params = bound_parameters(SimpleNamespace(role=c["name"], vars=vars_, path=Path(c["fmu"])), params,
                                  system.component(c["name"]), c["notes"])
    settable = settable_parameters(vars_, c["name"], c["fmu"].name, params)
    left_out += [f'{c["name"]}.{name}' for name in params if name not in settable]
    for name, value in settable.items():
        v = vars_[name]
        if getattr(v, "converted", False):
            value = (float(value) - v.shift) / v.scale
        lines.append(f"                  <ssv:Parameter name={quoteattr(_their_name(vars_, name))}>"
                     f"{_type_xml(v, value)}</ssv:Parameter>")
    return lines + ["                </ssv:Parameters>", "              </ssv:ParameterSet>",
                    "            </ssd:ParameterValues>", "          </ssd:ParameterBinding>",
                    "        </ssd:ParameterBindings>", "      </ssd:Component>"]


def _connections_xml(conns: list, variables: dict) -> list[str]:
    """The SSD's connections, each with the linear transformation between the two FMUs' units where
    they differ."""
    lines = ["    <ssd:Connections>"]
    for a, ac, b, bc in conns:
        factor, offset = _transformation(variables[a][ac], variables[b][bc])
        head = (f'      <ssd:Connection startElement="{a}" startConnector={quoteattr(_their_name(variables[a], ac))} '
                f'endElement="{b}" endConnector={quoteattr(_their_name(variables[b], bc))}')
        if factor == 1.0 and offset == 0.0:
            lines.append(head + "/>")
        else:  # their units, offsets or signs: end = factor * start + offset
            lines.append(head + f'><ssc:LinearTransformation factor="{factor!r}" offset="{offset!r}"/>'
                         "</ssd:Connection>")
    return lines + ["    </ssd:Connections>"]


def export(sc: Scenario, fmus: dict[str, Path], path: str | Path, initial_inputs: bool = True) -> Path:
    """Write the scenario's coupled system as an .ssp file; returns its path. With initial_inputs,
    the FMUs are initialised once by the master to write the coupled inputs' start values."""
    check(sc)
    check_exportable(sc)
    return write(compile_system(sc, fmus), path, initial_inputs)


def write(system: System, path: str | Path, initial_inputs: bool = True) -> Path:
    """Write a compiled system as an .ssp file (see `export`); returns its path."""
    initial = None
    if initial_inputs:
        from ..cosim.master import initial_values
        initial = initial_values(system)
    text, comps, _ = system_structure(system, initial)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", text)
        for f, name in resource_names(comps).items():
            z.write(f, f"resources/{name}")
    return path


def main(args) -> int:
    """`catenary-hil export-ssp SCENARIO [--catenary] [--native] [--out FILE]`."""
    from ..run import ensure_fmus
    try:
        sc = load(args.scenario).with_changes(catenary=args.catenary)
        check(sc)
        check_exportable(sc)
        if getattr(args, "native", False):
            sc = native_scenario(sc)
    except ScenarioError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else Path("out") / f"{sc.name}.ssp"
    system = compile_system(sc, ensure_fmus(sc))
    try:
        _, comps, left_out = system_structure(system)
    except MasterError as e:  # a parameter or a second-wire port an FMU lacks
        print(f"error: {e}", file=sys.stderr)
        return 2
    path = write(system, out)
    if left_out:
        print(f"note: constants of their FMU's build, left out of the parameter sets: {', '.join(left_out)}",
              file=sys.stderr)
    for c in comps:
        for n in c.get("notes", []):
            print(f"note: {n}", file=sys.stderr)
    ck = system.clock
    print(f"wrote {path} ({len(connections(system))} connections, {len(system.components)} components, "
          f"step {ck.step_s} s, stop time {ck.stop_time:g} s; every component's parameters in the set "
          f"{PARAMETER_SET!r}, which Ecos applies with init(parameter_set={PARAMETER_SET!r}))")
    return 0
