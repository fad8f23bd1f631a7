"""catenary_fe_window_native.fmu: the FE moving window as a Python-free FMU on the generic native layer.

Contract: fmpy validates it, it declares the pythonfmu FMU's ports (the window's parameters as
constants of the build), ships its sources and the three platforms' binaries, linux64 for glibc
2.17. Parity: the FMU against the numba model it is built from (FEWindowCatenary on the same
line, mesh and window), output by output, through the section start (pinned rear end), shifts,
slack droppers and the far section end, on C270 and on a line file with its own stiffness and clamp
masses at each dropper. FMU state: a serialised state repeats a run bit for bit;
a crafted state (checksum resealed) is refused with a message and changes nothing. Coupled: the
master with the scenario word `fe-window-native` gives the `fe-window` run's contact force."""

from __future__ import annotations

import math
import re
import struct
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from fmus.common.fe.parameters import FEParameters
from fmus.catenary_fe_window.model import FEWindowCatenary
from fmus.catenary_fe_window.native import build as native
from fmus.catenary_fe_window.parameters import WindowParameters
from fmus.common.compiler import host_compiler
from fmus.common.line import preset

from fmu_instance import Instance

V = 300 / 3.6
L = 57.0
H = 5e-3  # communication step of the parity run (10 internal steps)
# a small build: 9-span section, 5-span window (2 ahead), 1 m elements
OVERRIDES = {"n_spans": 9, "element_length": 1.0, "window_spans": 5, "spans_ahead": 2}


@pytest.fixture(scope="module")
def fmu(tmp_path_factory):
    return native.build(tmp_path_factory.mktemp("fewin-native"), overrides=OVERRIDES)


@pytest.fixture(scope="module")
def unzipped(fmu, tmp_path_factory):
    return extract(str(fmu), str(tmp_path_factory.mktemp("unzip")))


def numba_model(**kw) -> FEWindowCatenary:
    line = preset("c270").with_overrides(n_spans=9)
    return FEWindowCatenary(line, FEParameters(element_length=1.0), WindowParameters(window_spans=5, spans_ahead=2),
                            **kw)


def start(unzipped, name="a", **params) -> Instance:
    s = Instance(unzipped, name)
    s.init(**{"n_contacts": 2, "contact[2].offset": -0.8, "x_start": 1.0, "speed": V, **params})
    return s


def force(i: int) -> list[float]:
    return [160.0 + 60.0 * math.sin(2 * math.pi * 3 * i * H), 120.0]


OUT = ("x_train", "contact[1].x", "contact[1].z", "contact[2].z", "contact[1].vz", "contact[2].vz", "x_support",
       "uplift_support")


def outputs(s: Instance) -> np.ndarray:
    return np.array([s.get(k) for k in OUT] + [s.get("n_slack")])


# --- contract ---------------------------------------------------------------------------------

def test_a_build_fixes_its_window_and_ships_sources_and_three_platforms(fmu):
    # validation and the shared ports' attributes of the default build: tests/test_fmu_contract.py
    md = read_model_description(str(fmu))
    names = [v.name for v in md.modelVariables]
    assert names == [p.name for p in native.window_ports()]
    var = {v.name: v for v in md.modelVariables}
    for name in ("line", "n_spans", "window_spans", "spans_ahead", "element_length", "contact_wire.tension"):
        assert (var[name].causality, var[name].variability) == ("local", "constant"), name
    assert int(var["window_spans"].start) == 5 and float(var["element_length"].start) == 1.0
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    with zipfile.ZipFile(fmu) as z:
        files = set(z.namelist())
    for f in ("sources/fewin.c", "sources/fewin_model.c", "sources/fewin.h", "sources/fmi2_layer.c",
              "sources/config.h", "resources/catenary_fe_window.bin",
              "binaries/linux64/catenary_fe_window_native.so", "binaries/win64/catenary_fe_window_native.dll",
              "binaries/darwin64/catenary_fe_window_native.dylib"):
        assert f in files, f


def test_linux64_binary_needs_glibc_2_17_at_most(unzipped):
    out = subprocess.run(["objdump", "-T", f"{unzipped}/binaries/linux64/catenary_fe_window_native.so"],
                         capture_output=True, text=True)
    if out.returncode != 0:
        pytest.skip("objdump is not available")
    versions = {tuple(int(x) for x in v.split(".")) for v in re.findall(r"GLIBC_([0-9.]+)", out.stdout)}
    assert versions and max(versions) <= (2, 17), versions


def test_c_importer_without_python_steps_without_allocating_and_gives_fmpys_numbers(unzipped, fmu, tmp_path):
    """tests/c/importer.c (dlopen, empty environment) counts malloc/calloc/realloc/fopen inside fmi2DoStep."""
    from fmpy import simulate_fmu

    from fmus.common.native import codegen

    exe = tmp_path / "importer"
    cmd = host_compiler()
    subprocess.run(cmd + ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", f"-I{codegen.fmi_headers_dir()}",
                          str(Path(__file__).resolve().parent / "c" / "importer.c"), "-o", str(exe), "-ldl"],
                   check=True, capture_output=True)
    stop, dt = 2.0, 1e-3  # from x = 114 m past three supports: two shifts
    proc = subprocess.run(["/usr/bin/env", "-i", str(exe), str(unzipped), repr(stop), repr(dt)], capture_output=True,
                          text=True, env={})
    assert proc.returncode == 0, proc.stderr
    assert "calls during fmi2DoStep: 0" in proc.stderr, proc.stderr
    assert int(proc.stderr.split("calls during fmi2Instantiate: ")[1].split()[0]) >= 2  # the count works
    lines = proc.stdout.strip().splitlines()
    names = lines[0].split(",")
    rows = np.array([[float(x) for x in ln.split(",")] for ln in lines[1:]])
    ref = simulate_fmu(str(fmu), stop_time=stop, output_interval=dt)
    assert rows.shape[0] == len(ref) == 2001
    for j, name in enumerate(names):
        assert np.array_equal(rows[:, j], ref[name]), name
    assert np.ptp(ref["x_support"]) >= 2 * L


# --- parity with the numba model ---------------------------------------------------------------

def parity_run(s: Instance, m: FEWindowCatenary) -> tuple[np.ndarray, int, set]:
    """Step the FMU and the numba model side by side from x_start to the start of the last span;
    (worst output difference relative to the output's scale, most slack droppers, end configurations)."""
    scale = np.zeros(len(OUT))
    worst = np.zeros(len(OUT))
    slack, configs = 0, set()
    n = int(((m.line.n_spans - 1) * m.L - 2.0) / V / H)
    for i in range(n):
        f = force(i)
        s.setv("contact[1].force", f[0])
        s.setv("contact[2].force", f[1])
        s.step(H)
        m.advance(H, V, f)
        o = m.outputs()
        want = np.array([o[k] for k in OUT] + [o["n_slack"]])
        got = outputs(s)
        assert got[-1] == want[-1], (i, got[-1], want[-1])
        scale = np.maximum(scale, np.abs(want[:-1]))
        worst = np.maximum(worst, np.abs(got[:-1] - want[:-1]))
        slack = max(slack, o["n_slack"])
        configs.add((m.config.left_pinned, m.config.right_pinned))
    return worst / np.maximum(scale, 1e-3), slack, configs


def test_fmu_steps_as_the_numba_model_through_shifts_slack_and_both_section_ends(unzipped):
    s = start(unzipped)
    m = numba_model(n_contacts=2, offsets=[0.0, -0.8], x_start=1.0, speed=V)
    try:
        rel, slack, configs = parity_run(s, m)
        assert np.all(rel <= 1e-9), dict(zip(OUT, rel))
        assert m.shifts == 9 - 5 and slack > 0
        assert configs == {(True, False), (False, False), (False, True)}
        assert not s.errors()
    finally:
        s.close()


def test_a_line_file_with_per_dropper_stiffness_and_clamps_steps_as_the_numba_model(tmp_path):
    # its own stiffness and clamp masses at each dropper position of a span, and presag
    line_file = Path(__file__).resolve().parents[1] / "fmus" / "common" / "lines" / "conventional-12kn-50m-presag.toml"
    over = {"line": str(line_file), "n_spans": 7, "element_length": 1.0, "window_spans": 5, "spans_ahead": 2}
    line, fe, window, _ = native.parameters(over)
    assert len(set(line.dropper_k())) > 1 and len(set(line.clamp_masses()[0])) > 1
    fmu = native.build(tmp_path, overrides=over, platforms=("linux64",))
    s = start(extract(str(fmu), str(tmp_path / "unzip")))
    m = FEWindowCatenary(line, fe, window, n_contacts=2, offsets=[0.0, -0.8], x_start=1.0, speed=V)
    np.testing.assert_array_equal(m.system.dropper_k, np.tile(line.dropper_k(), 5))
    try:
        rel, slack, configs = parity_run(s, m)
        assert np.all(rel <= 1e-9), dict(zip(OUT, rel))
        assert m.shifts == 7 - 5 and slack > 0
        assert configs == {(True, False), (False, False), (False, True)}
        assert not s.errors()
    finally:
        s.close()


# --- FMU state ---------------------------------------------------------------------------------

def run(s: Instance, i0: int, n: int) -> np.ndarray:
    rows = []
    for i in range(i0, i0 + n):
        f = force(i)
        s.setv("contact[1].force", f[0])
        s.setv("contact[2].force", f[1])
        s.step(H)
        rows.append(outputs(s))
    return np.array(rows)


def test_a_serialised_state_repeats_the_run_across_a_shift_bit_for_bit(unzipped):
    s = start(unzipped)
    try:
        run(s, 0, 400)  # x = 168 m, the window still at the section start
        blob = bytes(s.fmu.serializeFMUstate(s.fmu.getFMUstate()))
        t = s.t
        first = run(s, 400, 150)
        assert first[0, 0] < 3 * L < first[-1, 0]  # the window shifted in between (at x = 3 L)
        st = s.fmu.deSerializeFMUstate(blob)
        s.fmu.setFMUstate(st)
        s.fmu.freeFMUstate(st)
        s.t = t
        again = run(s, 400, 150)
        assert np.array_equal(first, again)
        # a second instance restores it as well
        b = start(unzipped, "b")
        try:
            st = b.fmu.deSerializeFMUstate(blob)
            b.fmu.setFMUstate(st)
            b.fmu.freeFMUstate(st)
            b.t = t
            assert np.array_equal(run(b, 400, 150), first)
        finally:
            b.close()
    finally:
        s.close()


def fnv1a(data: bytes) -> int:
    h = 1469598103934665603
    for x in data:
        h = ((h ^ x) * 1099511628211) & 0xFFFFFFFFFFFFFFFF
    return h


def reseal(blob: bytearray) -> bytes:
    struct.pack_into("<Q", blob, 8, fnv1a(bytes(blob[16:])))
    return bytes(blob)


@pytest.mark.parametrize("where,value,message", [
    ("s0", 1.5, "window first span 1.5 is not a whole number"),
    ("s0", 4.0, "outside the window"),
    ("seg", 7.0, "law segment 7 is not a whole number"),
    ("shifts", -1.0, "shift count -1"),
])
def test_a_crafted_state_is_refused_and_changes_nothing(unzipped, where, value, message):
    s = start(unzipped)
    try:
        run(s, 0, 450)  # x = 188 m: one shift
        blob = bytearray(s.fmu.serializeFMUstate(s.fmu.getFMUstate()))
        md = native.model(overrides=OVERRIDES).arrays
        n, nd = int(md["n"]), int(md["nd"])
        first = len(blob) - 8 * (15 + 3 * n + nd)  # the model's doubles close the state
        assert struct.unpack_from("<d", blob, first)[0] == 1.0  # s0 after one shift
        offset = {"s0": first, "shifts": first + 8, "seg": len(blob) - 8}[where]
        struct.pack_into("<d", blob, offset, value)
        before = outputs(s)
        with pytest.raises(FMICallException):
            s.fmu.deSerializeFMUstate(reseal(blob))
        assert message in s.errors(), s.errors()
        assert np.array_equal(outputs(s), before)
        run(s, 450, 2)  # the instance stays usable
    finally:
        s.close()


def test_a_set_value_the_build_fixed_is_refused_with_the_rebuild_command(unzipped):
    s = Instance(unzipped, "c")
    try:
        s.fmu.setupExperiment(startTime=0.0)
        with pytest.raises(FMICallException):
            s.setv("step", 2.5e-4)
        assert "factorised" in s.errors()
        with pytest.raises(FMICallException):
            s.fmu.setInteger([s.vr["window_spans"].valueReference], [7])
        assert "catenary-hil build --only catenary_fe_window_native --set window_spans=7" in s.errors()
    finally:
        s.close()


# --- coupled through the master ------------------------------------------------------------------

def test_master_run_with_fe_window_native_gives_the_fe_window_force(tmp_path):
    from orchestrator.analysis import results
    from orchestrator.run import run_scenario
    from orchestrator.scenario import Pantograph, Scenario

    out = {}
    for word in ("fe-window", "fe-window-native"):
        sc = Scenario(name=word, catenary_model=word, line="c270", pantographs=[Pantograph()],
                      catenary_parameters={"element_length": 1.0}, x_start_m=2 * L, x_end_m=4 * L,
                      analysis_from_m=3 * L, analysis_to_m=4 * L, plots=False)
        res = run_scenario(sc, tmp_path / word, progress=False)
        assert res.report.ok, res.report.reason
        out[word] = results.read(tmp_path / word)
    a, b = out["fe-window"], out["fe-window-native"]
    force = [c for c in a.dtype.names if c.endswith("force") and "pantograph" in c][0]
    assert a.size == b.size > 1000
    fa, fb = np.asarray(a[force]), np.asarray(b[force])
    assert 100 < fa.mean() < 250
    assert np.max(np.abs(fb - fa)) <= 1e-8 * np.max(np.abs(fa)), np.max(np.abs(fb - fa))


def test_embedded_build_reads_no_file_and_gives_the_resource_builds_numbers(fmu, tmp_path):
    from fmpy import simulate_fmu

    emb = native.build(tmp_path, overrides=OVERRIDES, platforms=("linux64",), embedded=True)
    with zipfile.ZipFile(emb) as z:
        names = z.namelist()
    assert "sources/stepdata_embedded.c" in names and not any(n.startswith("resources/") for n in names)
    a = simulate_fmu(str(fmu), stop_time=1.0, output_interval=1e-3)
    b = simulate_fmu(str(emb), stop_time=1.0, output_interval=1e-3)
    for name in a.dtype.names:
        assert np.array_equal(a[name], b[name]), name


def test_refusals_name_the_value_and_the_rule(unzipped):
    """Contact points spread beyond the window's room, a speed at the wave speed and a run into the
    section's last span are fmi2Error with a message, as the numba model refuses them."""
    s = Instance(unzipped, "spread")
    try:
        with pytest.raises(FMICallException):
            s.init(**{"n_contacts": 2, "contact[2].offset": -40.0})  # room: (2 - 1.5) spans = 28.5 m
        assert "40.000 m apart" in s.errors() and "28.5 m" in s.errors(), s.errors()
    finally:
        s.close()
    s = start(unzipped, "fast")
    try:
        with pytest.raises(FMICallException):
            s.setv("speed", 500.0)
        assert "speed" in s.errors() and "wave speed" in s.errors(), s.errors()
    finally:
        s.close()
    s = start(unzipped, "end", x_start=7 * L)  # the run must stay before x = 8 L
    try:
        with pytest.raises(FMICallException):
            for _ in range(200):
                s.step(H)
        assert "would pass x = 456.0 m" in s.errors(), s.errors()
        assert 8 * L - V * H <= s.get("x_train") <= 8 * L
    finally:
        s.close()


def test_fmi3_build_validates_and_gives_the_fmi2_numbers_bit_for_bit(fmu, tmp_path):
    from fmpy import simulate_fmu

    fmu3 = native.build(tmp_path, overrides=OVERRIDES, platforms=("linux64",), fmi_version=3)
    assert fmu3.name == "catenary_fe_window_native_fmi3.fmu"
    assert validate_fmu(str(fmu3)) == []
    md = read_model_description(str(fmu3))
    assert md.fmiVersion == "3.0" and md.coSimulation.canGetAndSetFMUstate
    names = [v.name for v in md.modelVariables if v.causality != "independent"]
    assert names == [p.name for p in native.window_ports()]
    start = {"contact[1].force": 200.0}
    a = simulate_fmu(str(fmu3), stop_time=1.0, output_interval=1e-3, start_values=start)
    b = simulate_fmu(str(fmu), stop_time=1.0, output_interval=1e-3, start_values=start)
    assert b["n_slack"].max() >= 1
    assert a.dtype.names == b.dtype.names
    for name in b.dtype.names:
        assert np.array_equal(a[name], b[name]), name


def test_a_line_build_for_contact_points_200_m_apart_grows_its_window_as_the_numba_window_does():
    """n_contacts and contact[k].offset set at build time size the window (parameters.holding): the step data
    are the numba window's for those contact points, the window_spans constant stays the chosen one."""
    over = {"n_spans": 12, "element_length": 1.0, "window_spans": 5, "spans_ahead": 2}
    spread = {"n_contacts": 2, "contact[2].offset": -200.0}
    m = native.model(overrides={**over, **spread})
    py = FEWindowCatenary(preset("c270").with_overrides(n_spans=12), FEParameters(element_length=1.0),
                          WindowParameters(window_spans=5, spans_ahead=2), n_contacts=2, offsets=[0.0, -200.0],
                          x_start=300.0)
    assert py.window.window_spans == 9 and int(m.arrays["n"]) == py.system.n
    assert int(m.arrays["spans_behind"]) == py.window.spans_behind and float(m.arrays["room"]) >= 200.0
    assert m.constants["window_spans"] == 5
    assert int(native.model(overrides=over).arrays["n"]) < py.system.n  # one pantograph: the chosen window
