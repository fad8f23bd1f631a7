"""Values the Python and the C side both hold come from one source (fmus/common/ports.py, the
pythonfmu slave classes), read here from what each build writes, without compiling:

- the units of both model descriptions (pythonfmu and native) are ports.base_unit's, and a unit
  outside its symbols is refused with a message naming it;
- one doStep asks for at most ports.MAX_SUBSTEPS internal steps in config.h (the C core's only
  limit) and in the `step` description of both model descriptions;
- the C structs of the FE window's step core have ports.MAX_CONTACTS contact slots, on the ctypes
  side and in src/fewin.h;
- a native build's default experiment is its pythonfmu twin's;
- the step data format's constants (magic, version, sizes) reach the C reader through config.h.
"""

from __future__ import annotations

import re
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest

from fmus.catenary_fe_window.fmu import CatenaryFEWindow
from fmus.catenary_modal.fmu import CatenaryModal
from fmus.catenary_modal.native import build as modal_native
from fmus.common import ports
from fmus.common.native import codegen, stepdata
from fmus.pantograph_lumped.fmu import PantographLumped
from fmus.pantograph_lumped.native import build as pantograph_native

ROOT = Path(__file__).resolve().parents[1]
CORE = ROOT / "fmus" / "common" / "native" / "fmu_core.c"


@pytest.fixture(scope="module")
def descriptions():
    """{kind: (pythonfmu modelDescription root, native modelDescription root)} of the modal
    catenary and the lumped pantograph, as their builders write them."""
    out = {}
    for kind, slave, native in (("catenary", CatenaryModal, modal_native), ("pantograph", PantographLumped,
                                                                            pantograph_native)):
        py = slave(instance_name="one-source", resources=None).to_xml()
        nat = ET.fromstring(codegen.model_description(native.model(), "{one-source}", []))
        out[kind] = (py, nat, native.model())
    return out


def _units(root) -> dict[str, dict[str, int]]:
    return {u.get("name"): {k: int(e) for k, e in u.find("BaseUnit").attrib.items()}
            for u in root.find("UnitDefinitions")}


def test_base_units_are_the_si_dimensions():
    assert ports.base_unit("N") == {"kg": 1, "m": 1, "s": -2}
    assert ports.base_unit("N.s2/m2") == {"kg": 1, "m": -1}  # the mass per length of N s^2 / m^2
    assert ports.base_unit("N.s/m") == {"kg": 1, "s": -1}
    assert ports.base_unit("N.m2") == {"kg": 1, "m": 3, "s": -2}
    assert ports.base_unit("1/s") == {"s": -1} and ports.base_unit("Hz") == {"s": -1}
    assert list(ports.base_unit("W/m")) == ["kg", "m", "s"]  # BaseUnit attribute order


@pytest.mark.parametrize("kind", ["catenary", "pantograph"])
def test_both_model_descriptions_take_their_units_from_the_port_table(descriptions, kind):
    py, nat, _ = descriptions[kind]
    a, b = _units(py), _units(nat)
    assert set(a) == set(b) and "N" in a and "m/s" in a
    for unit in a:
        assert a[unit] == b[unit] == ports.base_unit(unit), unit


def test_a_unit_outside_the_table_is_refused_naming_it():
    with pytest.raises(codegen.NativeBuildError, match=r"unit 'N.furlong': symbol 'furlong' is not one of kg, m"):
        codegen._unit_xml("N.furlong")
    with pytest.raises(ValueError, match="symbol 'kN'"):
        ports.base_unit("kN")  # a scaled unit is no port unit: SI only


@pytest.mark.parametrize("kind", ["catenary", "pantograph"])
def test_the_substep_limit_is_the_port_tables_in_c_and_both_descriptions(descriptions, kind):
    py, nat, model = descriptions[kind]
    config = codegen.config_h(model, embedded=False)
    assert int(re.search(r"#define CFG_MAX_SUBSTEPS (\d+)", config).group(1)) == ports.MAX_SUBSTEPS
    for root in (py, nat):
        step = next(sv for sv in root.iter("ScalarVariable") if sv.get("name") == "step")
        assert f"of at most {ports.MAX_SUBSTEPS} steps" in step.get("description"), step.get("description")
    core = CORE.read_text()
    assert "#define MAX_SUBSTEPS ((double)CFG_MAX_SUBSTEPS)" in core
    assert not re.search(r"\b1e9\b|1000000000", core)  # no limit of its own


def test_the_fe_windows_c_structs_have_the_port_tables_contact_slots():
    from fmus.catenary_fe_window.native import binding

    assert binding.MAX_CONTACTS is ports.MAX_CONTACTS
    assert binding.Fewin.offsets.size == binding.Fewin.forces.size == 8 * ports.MAX_CONTACTS  # doubles
    header = (ROOT / "fmus" / "catenary_fe_window" / "native" / "src" / "fewin.h").read_text()
    assert int(re.search(r"#define FEWIN_MAX_CONTACTS (\d+)", header).group(1)) == ports.MAX_CONTACTS


@pytest.mark.parametrize("slave, native", [(CatenaryModal, "fmus.catenary_modal.native.build"),
                                           (CatenaryFEWindow, "fmus.catenary_fe_window.native.build"),
                                           (PantographLumped, "fmus.pantograph_lumped.native.build")])
def test_a_native_build_runs_the_default_experiment_of_its_pythonfmu_twin(slave, native):
    import importlib

    exp = importlib.import_module(native).EXPERIMENT
    d = slave.default_experiment
    assert (exp["startTime"], exp["stopTime"], exp["stepSize"]) == (d.start_time, d.stop_time, d.step_size)
    assert exp["stepSize"] == ports.DEFAULT_STEP and exp["stopTime"] > exp["startTime"]


def test_the_step_data_reader_takes_the_writers_format_constants():
    model = modal_native.model()
    config = codegen.config_h(model, embedded=False)
    for name, value in stepdata.c_constants(codegen.n_arrays(model)).items():
        assert f"#define CFG_SD_{name} {value}\n" in config, name
    c = stepdata.c_constants(codegen.n_arrays(model))
    assert stepdata.ENTRY.format.startswith(f"<{c['NAME_BYTES']}s")  # an entry starts with its name field
    assert (c["HEADER_SIZE"], c["ENTRY_SIZE"]) == (f"{stepdata.HEADER.size}u", f"{stepdata.ENTRY.size}u")
    here = ROOT / "fmus" / "common" / "native"
    for f in ("stepdata.h", "stepdata.c"):
        text = (here / f).read_text()
        assert "CATHILSD" not in text, f
        assert not re.search(r"#define SD_(?!FNV_)\w+ \d", text), f  # no number of its own but the FNV-1a basis
        assert not re.search(r"#define (HEADER|ENTRY)_SIZE \d", text), f
