"""The FMU contract, over every model of the registry (fmus/registry.py): its model description
validates (fmpy), and it declares its role's shared ports (fmus/common/ports.py), in the table's
order, each with the table's type, causality, variability, unit and start. A native build may fix a
parameter as a constant (causality local, variability constant, its description saying so), holding
the table's start for the default build. Each FMU is the default build in the one FMU folder the
runs use (orchestrator.run.fmu_dir, as tests/fmu_instance.py), and a native model's FMI 3.0 build
there too: built once, then reused."""

from __future__ import annotations

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from fmus import registry
from fmus.common import ports

from fmus.build import ensure
from orchestrator.run import fmu_dir

SHARED = {"catenary": ports.catenary_ports, "pantograph": ports.pantograph_ports, "rig": ports.rig_ports}
FIXED = "fixed by this native build"  # how a native model description names a parameter its build holds


def _start(port: ports.Port, text):
    return {"Real": float, "Integer": int, "String": str}.get(port.type, lambda s: s == "true")(text)


# every model's default build, and the FMI 3.0 build of every native one
BUILDS = [(m.fmu, 2) for m in registry.MODELS] + [(m.fmu, 3) for m in registry.MODELS if m.is_native]
TYPES = {2: {"Real": "Real", "Integer": "Integer", "String": "String", "Boolean": "Boolean"},
         3: {"Real": "Float64", "Integer": "Int32", "String": "String", "Boolean": "Boolean"}}


@pytest.fixture(scope="module", params=BUILDS, ids=[f"{n}-fmi{v}" for n, v in BUILDS])
def model(request):
    """(model, FMI version, its build in the runs' FMU folder: built once, then found built)."""
    name, version = request.param
    m = registry.by_fmu(name)
    return m, version, ensure([name], fmu_dir(), {"fmi_version": version} if version != 2 else None)[name]


def test_every_role_has_a_port_table_and_every_word_one_model():
    assert {m.role for m in registry.MODELS} == set(SHARED)
    for role in SHARED:
        words = registry.words(role)
        assert len(words) == len(set(words)), role
    for m in registry.MODELS:
        assert m.native is None or registry.model(m.role, m.native).is_native, m.fmu


def test_model_description_validates_and_declares_its_roles_shared_ports(model):
    m, version, fmu = model
    assert validate_fmu(str(fmu)) == [], m.fmu
    md = read_model_description(str(fmu))
    assert md.fmiVersion.startswith(str(version)) and m.fmu in (md.modelName, md.coSimulation.modelIdentifier)
    variables = {v.name: v for v in md.modelVariables}
    shared = SHARED[m.role]()
    order = [v.name for v in md.modelVariables if v.name in {p.name for p in shared}]
    assert order == [p.name for p in shared], m.fmu
    for p in shared:
        v = variables[p.name]
        assert v.type == TYPES[version][p.type], (m.fmu, p.name)
        assert (v.unit or "") == (p.unit if p.type == "Real" else ""), (m.fmu, p.name)
        if m.is_native and FIXED in (v.description or ""):
            assert p.causality == "parameter" and (v.causality, v.variability) == ("local", "constant"), p.name
        else:
            assert (v.causality, v.variability) == (p.causality, ports.fmi_variability(p)), (m.fmu, p.name)
            assert ports.fmi_initial(p) is None or v.initial == ports.fmi_initial(p), (m.fmu, p.name)
        if v.initial == "calculated":
            assert v.start is None, (m.fmu, p.name)
        elif p.type == "Real":
            # pythonfmu writes 16 significant digits, a native build the shortest exact repr
            assert float(v.start) == pytest.approx(p.start, rel=2.0 ** -52, abs=0.0), (m.fmu, p.name)
        else:
            assert _start(p, v.start) == p.start, (m.fmu, p.name)


def test_the_readme_table_and_the_command_line_name_every_model_of_the_registry():
    import re
    from pathlib import Path

    from orchestrator import cli

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    table = readme.split("| FMU (`catenary-hil build`", 1)[1].split("\n\n", 1)[0]  # "What is in the box"
    rows = dict(re.findall(r"^\| `(\w+)\.fmu` [^|]*\| ([^|]*?) \|", table, re.M))
    expect = {m.fmu: (f"`{m.word}`" if m.role == "catenary" else f"{m.role} `{m.word}`") if m.word else "(`[rig]`)"
              for m in registry.MODELS}
    assert rows == expect
    sub = next(a for a in cli.parser()._actions if a.dest == "command").choices
    for command in ("run", "validate", "export-ssp"):
        catenary = next(a for a in sub[command]._actions if a.dest == "catenary")
        assert list(catenary.choices) == registry.words("catenary"), command
    only = next(a for a in sub["build"]._actions if a.dest == "only")
    assert all(m.fmu in only.help for m in registry.MODELS)
