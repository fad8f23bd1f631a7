"""The FMI 3.0 co-simulation build of the native catenary (`build(fmi_version=3)`): the same C
model and core as the FMI 2.0 default, behind fmi3_layer.c. `fmpy validate` is clean, the
variables are the same ports (Real -> Float64, Integer -> Int32; the build's constants; the
independent time), `fmpy simulate` gives the FMI 2.0 build's numbers bit for bit, an FMU state
repeats a run, and refusals are those of the core. A C host (tests/c/importer3.c, no Python, empty
environment) prints what the FMI 2.0 importer prints for the FMI 2.0 build, byte for byte, with no
allocation in fmi3DoStep; `catenary-hil build --fmi3` builds it."""

from __future__ import annotations

import subprocess
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.fmi3 import FMU3Slave
from fmpy.model_description import read_model_description

from fmus.catenary_modal.native import build as nb
from fmus import build
from fmus.catenary_modal.parameters import modal_catenary_ports
from fmus.common.compiler import host_compiler

from test_native_binaries import importer  # noqa: E402,F401  (the FMI 2.0 C importer)
from test_native_fmu import native_fmu  # noqa: E402  (one build per session)


@pytest.fixture(scope="module")
def fmu3(fmu_cache):
    return build.ensure(["catenary_modal_native"], fmu_cache, {"fmi_version": 3})["catenary_modal_native"]


def test_fmi3_build_declares_the_fmi2_ports_in_order(fmu3):
    # validation and the shared ports' attributes: tests/test_fmu_contract.py
    assert fmu3.name == "catenary_modal_native_fmi3.fmu"
    md = read_model_description(str(fmu3))
    assert md.fmiVersion == "3.0" and md.coSimulation.canGetAndSetFMUstate
    ports = modal_catenary_ports()
    variables = [v for v in md.modelVariables if v.causality != "independent"]
    assert [v.name for v in variables] == [p.name for p in ports]
    types = {"Real": "Float64", "Integer": "Int32", "String": "String", "Boolean": "Boolean"}
    for vr, (v, p) in enumerate(zip(variables, ports)):
        assert v.valueReference == vr and v.type == types[p.type], p.name
    assert sum(v.variability == "constant" for v in variables) == 16
    names = zipfile.ZipFile(fmu3).namelist()
    assert "binaries/x86_64-linux/catenary_modal_native.so" in names and "sources/buildDescription.xml" in names


def test_fmi3_build_gives_the_fmi2_numbers_bit_for_bit(fmu3):
    start = {"contact[1].force": 200.0}  # slack droppers, shifts forward
    a = fmpy.simulate_fmu(str(fmu3), stop_time=2.0, output_interval=1e-3, start_values=start)
    b = fmpy.simulate_fmu(str(native_fmu()), stop_time=2.0, output_interval=1e-3,
                          start_values=start)
    assert b["n_slack"].max() >= 1 and np.ptp(b["x_support"]) >= 2 * 57.0
    assert a.dtype.names == b.dtype.names
    for name in b.dtype.names:
        assert np.array_equal(a[name], b[name]), name


def test_fmi3_state_repeats_a_run_and_refusals_are_logged(fmu3, tmp_path):
    md = read_model_description(str(fmu3))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    d = tmp_path / "unz"
    with zipfile.ZipFile(fmu3) as z:
        z.extractall(d)
    messages = []
    fmu = FMU3Slave(guid=md.guid, unzipDirectory=str(d), modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="fmi3")
    fmu.instantiate(logMessage=lambda env, status, category, message: messages.append(message.decode()))
    with pytest.raises(Exception):
        fmu.setInt32([vr["n_contacts"]], [1000])
    assert "(n_contacts) = 1000: the parameter must be in [1, 4]" in messages[-1]
    with pytest.raises(Exception):
        fmu.setString([vr["line"]], ["en50318"])
    assert "fixed by the build" in messages[-1]
    fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    for k in range(400):
        fmu.doStep(k * 1e-3, 1e-3)
    state = fmu.getFMUState()
    blob = fmu.serializeFMUState(state)
    first = []
    for k in range(400, 900):
        fmu.doStep(k * 1e-3, 1e-3)
        first.append(fmu.getFloat64([vr["contact[1].z"], vr["uplift_support"], vr["time"]]))
    fmu.setFMUState(fmu.deserializeFMUState(blob))
    again = []
    for k in range(400, 900):
        fmu.doStep(k * 1e-3, 1e-3)
        again.append(fmu.getFloat64([vr["contact[1].z"], vr["uplift_support"], vr["time"]]))
    assert np.array_equal(first, again) and again[-1][2] == pytest.approx(0.9)
    bad = bytearray(blob)
    bad[len(bad) // 2] ^= 0x55
    with pytest.raises(Exception):
        fmu.deserializeFMUState(bytes(bad))
    assert "checksum" in messages[-1]
    fmu.terminate()
    fmu.freeInstance()


IMPORTER3 = Path(__file__).resolve().parent / "c" / "importer3.c"


def test_c_fmi3_importer_in_an_empty_environment_gives_the_fmi2_numbers_without_allocating(fmu3, importer, tmp_path):
    """tests/c/importer3.c (FMI 3.0, no Python, env -i) steps the default experiment of the FMI 3.0
    build: its CSV is that of the FMI 2.0 importer on the FMI 2.0 build byte for byte, and
    fmi3DoStep neither allocates nor opens a file (instantiation does: the count works)."""
    exe3 = tmp_path / "importer3"
    cmd = host_compiler()
    subprocess.run(cmd + ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", f"-I{nb.fmi_headers_dir()}",
                          str(IMPORTER3), "-o", str(exe3), "-ldl"], check=True, capture_output=True)
    md = read_model_description(str(fmu3))
    stop, dt = float(md.defaultExperiment.stopTime), float(md.defaultExperiment.stepSize)
    dirs = {}
    for tag, fmu in (("fmi3", fmu3), ("fmi2", native_fmu())):
        dirs[tag] = tmp_path / tag
        with zipfile.ZipFile(fmu) as z:
            z.extractall(dirs[tag])
    runs = {}
    for tag, exe in (("fmi3", exe3), ("fmi2", importer)):
        proc = subprocess.run(["/usr/bin/env", "-i", str(exe), str(dirs[tag]), repr(float(stop)), repr(float(dt))],
                              capture_output=True, text=True, env={})
        assert proc.returncode == 0, proc.stderr
        runs[tag] = proc
    assert runs["fmi3"].stdout == runs["fmi2"].stdout
    lines = runs["fmi3"].stdout.strip().splitlines()
    rows = np.array([[float(x) for x in ln.split(",")] for ln in lines[1:]])
    got = {n: rows[:, j] for j, n in enumerate(lines[0].split(","))}
    assert len(got["time"]) == int(round(stop / dt)) + 1
    assert got["n_slack"].max() >= 1 and np.ptp(got["x_support"]) >= 57.0  # slack droppers and a shift in it
    err = runs["fmi3"].stderr
    assert "calls during fmi3DoStep: 0" in err, err
    assert int(err.split("calls during fmi3InstantiateCoSimulation: ")[1].split()[0]) >= 2, err
    so = (dirs["fmi3"] / "binaries" / "x86_64-linux" / "catenary_modal_native.so").read_bytes()
    assert b"_Py_" not in so and b"libpython" not in so


def test_cli_build_fmi3_makes_the_fmi3_variant_beside_the_fmi2_default(tmp_path, monkeypatch):
    """`catenary-hil build --fmi3` asks for the FMI 3.0 native build; that build is an options variant
    of its own (`<name>_fmi3.fmu`, not the FMI 2.0 default's path), rebuilt only when its sources or
    options change; a version other than 2 or 3 is refused naming it."""
    from fmus import build
    from orchestrator import cli

    asked = {}
    monkeypatch.setattr(build, "build_all", lambda out, only, **kw: asked.update(kw, only=only))
    assert cli.main(["build", "--out", str(tmp_path), "--only", "catenary_modal_native", "--fmi3"]) == 0
    assert asked["fmi_version"] == 3 and asked["only"] == ["catenary_modal_native"]
    assert cli.main(["build", "--out", str(tmp_path), "--only", "catenary_modal_native"]) == 0
    assert asked["fmi_version"] == 2
    monkeypatch.undo()

    out = tmp_path / "fmus"
    opts = {"fmi_version": 3, "platforms": ["linux64"]}
    path = build.ensure("catenary_modal_native", out, opts)["catenary_modal_native"]
    assert path == build.fmu_path("catenary_modal_native", out, opts) and path.name == "catenary_modal_native_fmi3.fmu"
    assert path.parent != build.fmu_path("catenary_modal_native", out, {"platforms": ["linux64"]}).parent
    assert read_model_description(str(path)).fmiVersion == "3.0"
    stamp = path.stat().st_mtime_ns
    assert build.ensure("catenary_modal_native", out, opts)["catenary_modal_native"] == path
    assert path.stat().st_mtime_ns == stamp  # same sources and options: not rebuilt
    with pytest.raises(build.BuildError, match="fmi_version = 4"):
        build.options(fmi_version=4)
