"""The native pantograph FMU (fmus/pantograph_lumped/native): the pythonfmu pantograph's ports and
start values; its numbers, preset by preset, equal the pythonfmu FMU's (the numba kernels) to the
bit, driven alone and coupled to the native catenary through the master; the FMI 3.0 and embedded
builds give the FMI 2.0 numbers; refusals name the value and the rule; an FMU state repeats a run;
it runs in a process without Python; the cross-platform build, linux64 against glibc 2.17, and its
sources.

Bits are meant equal on every machine here: both sides are plain IEEE double arithmetic in the
same operation order without fused multiply-add (numba without fastmath, C with
-ffp-contract=off), and the hardware-like friction's tanh is the C library's in both.
"""

from __future__ import annotations

import shutil
import subprocess
import zipfile

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException

from fmus import build as registry
from fmus.common.compiler import host_compiler
from fmus.common.native.codegen import PLATFORMS
from fmus.pantograph_lumped.fmu import PantographLumped
from fmus.pantograph_lumped.native import build as pb
from fmus.pantograph_lumped.parameters import preset
from orchestrator.analysis import results
from orchestrator.cosim import master
from orchestrator.run import ensure_fmus
from orchestrator.scenario import load

from fmu_instance import Instance

H = 0.5e-3
PRESETS = ("en50318", "3mass-hs", "3mass-hw")


def native(tmp_path_factory, name="3mass-hs", **kw):
    """A linux64-only build per preset and options, once per session."""
    tag = "-".join([name] + [f"{k}" for k in sorted(kw)])
    out = tmp_path_factory.getbasetemp() / f"native-pantograph-{tag}"
    fmu = out / (pb.MODEL_IDENTIFIER + ("_fmi3" if kw.get("fmi_version") == 3 else "") + ".fmu")
    if not fmu.is_file():
        pb.build(out, preset=name, platforms=("linux64",), **kw)
    return fmu


@pytest.fixture(scope="module")
def pythonfmu(fmu_cache):
    return registry.ensure(["pantograph_lumped"], fmu_cache)["pantograph_lumped"]


def unzip(fmu, d):
    with zipfile.ZipFile(fmu) as z:
        z.extractall(d)
    return d


def wire_inputs(n_strips: int, seconds: float = 2.0) -> np.ndarray:
    """A wire moving at 1.3 Hz and 9 Hz under each strip (the strips lose contact at the troughs),
    an accelerating train and a wire sweeping across the head (the rolling strips feel it)."""
    t = np.arange(0.0, seconds + H / 2, H)
    cols = [("time", float), ("speed", float)]
    for s in range(1, n_strips + 1):
        cols += [(f"strip[{s}].z_wire", float), (f"strip[{s}].vz_wire", float), (f"strip[{s}].y_wire", float)]
    u = np.zeros(len(t), dtype=cols)
    u["time"], u["speed"] = t, 70.0 + 10.0 * t
    for s in range(1, n_strips + 1):
        tau = t - 0.01 * s
        u[f"strip[{s}].z_wire"] = 0.03 * np.sin(2 * np.pi * 1.3 * tau) + 0.01 * np.sin(2 * np.pi * 9.0 * tau)
        u[f"strip[{s}].vz_wire"] = (0.03 * 2 * np.pi * 1.3 * np.cos(2 * np.pi * 1.3 * tau)
                                    + 0.01 * 2 * np.pi * 9.0 * np.cos(2 * np.pi * 9.0 * tau))
        u[f"strip[{s}].y_wire"] = 0.3 * np.sin(2 * np.pi * 0.5 * t + s)
    return u


def outputs(n_strips: int) -> list[str]:
    return ["z_head"] + [f"strip[{s}].{f}" for s in range(1, n_strips + 1) for f in ("force", "in_contact", "z")]


def drive(fmu, n_strips: int, start: dict, seconds: float = 2.0) -> np.ndarray:
    return fmpy.simulate_fmu(str(fmu), stop_time=seconds, step_size=H, output_interval=H,
                             input=wire_inputs(n_strips, seconds), output=outputs(n_strips),
                             start_values={"n_strips": n_strips, **start})


# --- the model description contract ----------------------------------------------------------

def test_model_description_fixes_the_preset_and_body_and_ships_its_sources(tmp_path_factory, tmp_path):
    # validation and the shared ports' causality, variability, unit and start: tests/test_fmu_contract.py
    fmu = native(tmp_path_factory)
    md = read_model_description(str(unzip(fmu, tmp_path / "u")), validate=True)
    assert md.coSimulation.needsExecutionTool is False
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert md.buildConfigurations[0].sourceFileSets[0].sourceFiles == list(pb.codegen.LAYER_SOURCES +
                                                                            pb.MODEL_SOURCES)
    ports = PantographLumped.PORTS
    assert [v.name for v in md.modelVariables] == [p.name for p in ports]
    fixed = []
    for vr, (v, p) in enumerate(zip(md.modelVariables, ports)):
        assert v.valueReference == vr and v.description.startswith(p.description), p.name
        if "fixed by this native build" in v.description:
            fixed.append(p.name)
            assert p.causality == "parameter" and (v.causality, v.variability) == ("local", "constant"), p.name
    runtime = {"n_strips", "step", "extrapolate_wire"}
    assert set(fixed) == {p.name for p in ports if p.causality == "parameter"} - runtime
    assert [u.variable.name for u in md.outputs] == [p.name for p in ports if p.causality == "output"]
    assert all(u.dependencies == [] for u in md.outputs)


def test_model_description_matches_the_built_pythonfmu_fmus(tmp_path_factory, pythonfmu):
    """Against the pythonfmu FMU's own modelDescription.xml: the same variables, value references,
    types, units and start values (the default build); what the build fixes is a constant."""
    py = read_model_description(str(pythonfmu)).modelVariables
    nat = read_model_description(str(native(tmp_path_factory))).modelVariables
    assert [(v.name, v.valueReference, v.type, v.unit) for v in nat] == [(v.name, v.valueReference, v.type, v.unit)
                                                                          for v in py]
    for a, b in zip(py, nat):
        if a.type == "Real" and a.start is not None:
            # pythonfmu writes 16 significant digits (not always the double itself: aero_coefficient
            # 0.0125712 for 0.012571200000000001), the native build the shortest exact repr
            assert float(a.start) == pytest.approx(float(b.start), rel=2.0 ** -52, abs=0.0), a.name
        else:
            assert a.start == b.start, a.name
        if b.variability != "constant":
            assert (a.causality, a.variability, a.initial) == (b.causality, b.variability, b.initial), a.name


def test_fmi3_build_has_the_same_variables(tmp_path_factory):
    fmu3 = native(tmp_path_factory, fmi_version=3)
    assert fmu3.name == "pantograph_lumped_native_fmi3.fmu"
    md3 = read_model_description(str(fmu3))
    md2 = read_model_description(str(native(tmp_path_factory)))
    assert md3.fmiVersion == "3.0"
    assert [v.name for v in md3.modelVariables if v.name != "time"] == [v.name for v in md2.modelVariables]


def test_a_build_holds_the_python_presets_values(tmp_path_factory):
    for name in ("en50318", "3mass-hw"):
        p = preset(name)
        by = {v.name: v for v in read_model_description(str(native(tmp_path_factory, name))).modelVariables}
        assert by["preset"].start == name
        for i in range(1, p.n_bodies + 1):
            for attr in ("mass", "stiffness", "damping"):
                assert float(by[f"body[{i}].{attr}"].start) == getattr(p, attr)[i - 1], (name, i, attr)
        assert float(by["static_force"].start) == p.static_force
        assert float(by["aero_coefficient"].start) == p.aero_coefficient
    hw = preset("3mass-hw").hardware
    assert float(by["hw.joint_friction[2]"].start) == hw.joint_friction[1]
    assert float(by["hw.pneumatic_tau"].start) == hw.pneumatic_tau


# --- parity with the pythonfmu pantograph ----------------------------------------------------

@pytest.mark.parametrize("name, n_strips", [("en50318", 1), ("en50318", 2), ("3mass-hs", 1), ("3mass-hs", 2),
                                            ("3mass-hw", 1), ("3mass-hw", 2)])
def test_driven_alone_it_gives_the_pythonfmu_numbers_bit_for_bit(tmp_path_factory, pythonfmu, name, n_strips):
    a = drive(pythonfmu, n_strips, {"preset": name})
    b = drive(native(tmp_path_factory, name), n_strips, {})
    for k in outputs(n_strips):
        assert np.array_equal(a[k], b[k]), (name, n_strips, k)
    # the run exercises the contact law: losses of contact and forces well above the uplift
    contact = a["strip[1].in_contact"]
    assert 0 < np.sum(~contact) < len(contact) and a["strip[1].force"].max() > 2 * preset(name).uplift(70.0)
    if name == "3mass-hw":  # the rolling strips tilt under the lateral wire position
        assert not np.array_equal(a["strip[1].z"], a["z_head"])


def two_wire_inputs(n_strips: int, seconds: float = 2.0) -> np.ndarray:
    """wire_inputs with a second wire above the first at each strip, 0 to 4 mm apart at 0.7 Hz: it
    comes into reach and leaves (an overlap's crossing, sped up)."""
    u = wire_inputs(n_strips, seconds)
    cols = list(u.dtype.descr) + [(f"strip[{s}].{f}", float) for s in range(1, n_strips + 1)
                                  for f in ("z_wire2", "vz_wire2")]
    v = np.zeros(len(u), dtype=cols)
    for name in u.dtype.names:
        v[name] = u[name]
    w = 2 * np.pi * 0.7
    for s in range(1, n_strips + 1):
        v[f"strip[{s}].z_wire2"] = u[f"strip[{s}].z_wire"] + 0.002 * (1 - np.cos(w * u["time"]))
        v[f"strip[{s}].vz_wire2"] = u[f"strip[{s}].vz_wire"] + 0.002 * w * np.sin(w * u["time"])
    return v


@pytest.mark.parametrize("name, n_strips", [("en50318", 2), ("3mass-hs", 1), ("3mass-hw", 1)])
def test_on_two_wires_it_gives_the_pythonfmu_numbers_bit_for_bit(tmp_path_factory, pythonfmu, name, n_strips):
    out = outputs(n_strips) + [f"strip[{s}].force2" for s in range(1, n_strips + 1)]

    def run(fmu, start):
        return fmpy.simulate_fmu(str(fmu), stop_time=2.0, step_size=H, output_interval=H,
                                 input=two_wire_inputs(n_strips), output=out,
                                 start_values={"n_strips": n_strips, **start})

    a, b = run(pythonfmu, {"preset": name}), run(native(tmp_path_factory, name), {})
    for k in out:
        assert np.array_equal(a[k], b[k]), (name, n_strips, k)
    # both wires carried force, at times together (the head on two penalty springs)
    both = (a["strip[1].force"] > 0) & (a["strip[1].force2"] > 0)
    assert 0 < both.sum() < len(both)


def test_the_hardware_parameters_of_a_build_give_the_pythonfmu_numbers(tmp_path_factory, pythonfmu, tmp_path):
    over = {"hw.backlash": 2e-3, "hw.joint_friction[1]": 5.0, "body[1].mass": 8.0, "hw.bump_clearance": 0.0}
    fmu = pb.build(tmp_path, preset="3mass-hw", overrides=over, platforms=("linux64",))
    a = drive(pythonfmu, 1, {"preset": "3mass-hw", **over})
    b = drive(fmu, 1, {})
    for k in outputs(1):
        assert np.array_equal(a[k], b[k]), k
    assert not np.array_equal(a["z_head"], drive(native(tmp_path_factory, "3mass-hw"), 1, {})["z_head"])


def coupled(sc, tmp_path, tag):
    full = []  # the pantograph's forces at full precision, read before each step

    def inject(step, slaves):
        pan = slaves[1]
        full.append(pan.fmu.getReal([pan.vars[f"strip[{s}].force"].valueReference
                                     for s in range(1, sc.pantographs[0].n_strips + 1)]))

    rep = master.run(sc, ensure_fmus(sc), out=tmp_path / tag, progress=False, inject=inject)
    assert rep.ok, rep.reason
    return np.array(full), results.read(tmp_path / tag)


@pytest.mark.parametrize("name, n_strips, coupling", [("en50318", 2, "jacobi"), ("3mass-hs", 1, "gauss-seidel"),
                                                      ("3mass-hw", 1, "jacobi")])
def test_coupled_to_the_native_catenary_it_gives_the_pythonfmu_run(tmp_path_factory, tmp_path, name, n_strips,
                                                                   coupling):
    sc = load("default").with_changes(catenary="native")
    sc.duration_s, sc.x_end_m, sc.analysis_from_m, sc.analysis_to_m = 0.5, None, None, None
    sc.coupling = coupling
    sc.pantographs[0].preset = name
    if n_strips == 2:
        sc.pantographs[0].n_strips, sc.pantographs[0].strip_spacing_m = 2, 0.6
    f_py, d_py = coupled(sc, tmp_path, "py")
    sc.pantographs[0].fmu = str(native(tmp_path_factory, name))
    f_c, d_c = coupled(sc, tmp_path, "c")
    assert f_py.shape == (sc.n_steps, n_strips)
    np.testing.assert_array_equal(f_c, f_py)
    for col in [c for c in d_py.dtype.names if c.startswith(("pantograph1.", "catenary.contact[1]"))]:
        assert np.array_equal(d_c[col], d_py[col]), col
    assert d_py["pantograph1.strip[1].force"].std() > 1.0  # a real loop: the force moves with the span


def test_pantograph_model_native_runs_through_run_and_gives_the_pythonfmu_force(tmp_path):
    """`model = "native"` in [[pantograph]]: run.ensure_fmus builds each pantograph's own C build (the
    default build for pantograph 1, a variant for pantograph 2's preset and parameter), and the run
    gives the lumped pythonfmu pantographs' contact forces bit for bit."""
    from orchestrator import run
    from orchestrator.scenario import check, from_dict

    def scenario(model):
        pans = [{"model": model, "preset": "3mass-hs"},
                {"model": model, "preset": "en50318", "position_m": -5.0, "n_strips": 2, "strip_spacing_m": 0.6,
                 "parameters": {"static_force": 110.0}}]
        return from_dict({"name": f"two-{model}", "catenary": {"model": "native"}, "pantograph": pans,
                          "run": {"speed_kmh": 300.0, "x_start_m": 114.0, "duration_s": 0.5},
                          "analysis": {"x_from_m": 114.0, "x_to_m": 150.0}})

    lumped, native_ = scenario("lumped"), scenario("native")
    check(native_)
    fmus = run.ensure_fmus(native_)
    assert fmus["pantograph_lumped_native"].name == "pantograph_lumped_native.fmu"  # the default build
    assert fmus["pantograph2"].parent.name.startswith("pantograph_lumped_native-")  # its own build
    assert "pantograph_lumped" not in fmus
    out = {}
    for sc in (lumped, native_):
        res = run.run_scenario(sc, tmp_path / sc.name, plots=False, progress=False)
        assert res.report.ok, res.report.reason
        out[sc.name] = results.read(tmp_path / sc.name)
    py, c = out["two-lumped"], out["two-native"]
    forces = [f"pantograph{p}.strip[{s}].force" for p, n in ((1, 1), (2, 2)) for s in range(1, n + 1)]
    for col in forces + ["pantograph1.z_head", "pantograph2.z_head"]:
        assert np.array_equal(c[col], py[col]), col
    for col in forces:
        assert py[col].std() > 1.0, col  # a real loop: the force moves with the span
    # pantograph 2's build holds its own parameter: the static uplift differs from pantograph 1's
    assert abs(py["pantograph2.strip[1].force"].mean() - py["pantograph1.strip[1].force"].mean()) > 1.0
    # a study's run (the statistics' columns only) takes the same per-pantograph FMU map
    fast = {sc.name: run.run_scenario(sc, tmp_path / f"{sc.name}-fast", plots=False, progress=False, loop="fast")
            for sc in (lumped, native_)}
    rep = fast["two-native"].report
    assert rep.ok, rep.reason
    for p in ("pantograph1", "pantograph2"):
        assert fast["two-native"].stats[p] == fast["two-lumped"].stats[p], p


def test_an_unknown_pantograph_model_is_one_error_naming_it():
    from orchestrator.scenario import ScenarioError, check, from_dict
    sc = from_dict({"pantograph": [{"model": "lumped"}, {"model": "c"}]})
    with pytest.raises(ScenarioError, match=r"pantograph 2 model = 'c' is not one of lumped, native"):
        check(sc)


# --- builds: FMI 3.0, embedded -----------------------------------------------------------------

@pytest.mark.parametrize("kw", [{"fmi_version": 3}, {"embedded": True}])
def test_fmi3_and_embedded_builds_give_the_fmi2_numbers(tmp_path_factory, kw):
    a = drive(native(tmp_path_factory, "3mass-hw"), 2, {})
    b = drive(native(tmp_path_factory, "3mass-hw", **kw), 2, {})
    for k in outputs(2):
        assert np.array_equal(a[k], b[k]), (kw, k)
    if kw.get("embedded"):
        with zipfile.ZipFile(native(tmp_path_factory, "3mass-hw", **kw)) as z:
            assert not any(n.startswith("resources/") for n in z.namelist())


# --- refusals and the FMU state ----------------------------------------------------------------

@pytest.fixture
def inst(tmp_path_factory, tmp_path):
    i = Instance(str(unzip(native(tmp_path_factory, "en50318"), tmp_path / "u")), "pantograph")
    yield i
    i.fmu.freeInstance()


def expect_error(inst, call, *words):
    inst.log.clear()
    with pytest.raises(FMICallException) as e:
        call()
    assert e.value.status == 3
    msgs = [m for status, m in inst.log if status >= 3]
    assert any(all(w in m for w in words) for m in msgs), msgs


def test_a_constant_takes_only_the_builds_value_and_the_step_its_bound(inst):
    inst.fmu.setupExperiment(startTime=0.0)
    inst.setv("preset", "en50318")  # the build's value: accepted
    inst.setv("body[1].mass", 7.2)
    expect_error(inst, lambda: inst.setv("preset", "3mass-hs"), "preset", "pantograph_lumped_native --set")
    expect_error(inst, lambda: inst.setv("body[1].mass", 8.0), "body[1].mass", "8")
    expect_error(inst, lambda: inst.setv("n_strips", 3), "n_strips", "1..2")
    expect_error(inst, lambda: inst.setv("step", 0.05), "step", "stability bound")
    expect_error(inst, lambda: inst.setv("strip[1].z_wire", 6.0), "strip[1].z_wire", "5")


def test_the_stability_bound_with_two_strips_is_checked_at_initialisation(tmp_path_factory, tmp_path):
    from fmus.pantograph_lumped import assembly
    p = preset("en50318")
    b1, b2 = assembly.stability_bound(p.with_overrides(n_strips=1)), assembly.stability_bound(p.with_overrides(n_strips=2))
    assert b2 < b1
    i = Instance(str(unzip(native(tmp_path_factory, "en50318"), tmp_path / "u")), "pantograph")
    i.fmu.setupExperiment(startTime=0.0)
    i.setv("n_strips", 2)
    i.setv("step", 0.5 * (b1 + b2))
    i.fmu.enterInitializationMode()
    expect_error(i, i.fmu.exitInitializationMode, "exceeds the stability bound", f"{b2:.4g} s", "2 strip(s)")
    i.fmu.freeInstance()


def test_an_fmu_state_repeats_the_run(tmp_path_factory, tmp_path):
    i = Instance(str(unzip(native(tmp_path_factory, "3mass-hw"), tmp_path / "u")), "pantograph")
    i.fmu.setupExperiment(startTime=0.0)
    i.setv("n_strips", 2)
    i.fmu.enterInitializationMode()
    i.fmu.exitInitializationMode()
    u = wire_inputs(2, 0.4)
    names = outputs(2)

    def run(k0, k1):
        rows = []
        for k in range(k0, k1):
            for col in u.dtype.names[1:]:
                i.setv(col, float(u[col][k]))
            i.fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
            rows.append([float(i.get(n)) for n in names])
        return np.array(rows)

    run(0, 200)
    state = i.fmu.serializeFMUstate(i.fmu.getFMUstate())
    a = run(200, 800)
    i.fmu.setFMUstate(i.fmu.deSerializeFMUstate(state))
    b = run(200, 800)
    assert np.array_equal(a, b) and np.ptp(a[:, 1]) > 10.0
    i.fmu.freeInstance()


# --- without Python; binaries and sources ------------------------------------------------------

def test_the_closed_loop_runs_in_an_empty_environment_without_python(tmp_path_factory, tmp_path):
    """No Python in the process: the rt-bench runner (C, dlopen) couples the native catenary and this
    FMU with `env -i`, free-running, and its contact force is the one it gives under Python."""
    import json
    from orchestrator import rtbench
    sc = rtbench.scenario(seconds=0.5)
    sc.pantographs[0].preset = "3mass-hw"
    pan = native(tmp_path_factory, "3mass-hw")
    exe = rtbench.build(tmp_path / "build")
    forces = []
    for tag, env in (("python", None), ("empty", {})):
        work = tmp_path / tag
        inp = rtbench.write_input(sc, rtbench.catenary_fmu(sc), work, sc.n_steps, realtime=False, trace=True,
                                  pantograph=pan)
        cmd = ([str(exe)] if env is None else ["/usr/bin/env", "-i", str(exe)]) + [str(inp)]
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
        assert proc.returncode == 0, proc.stderr
        rep = json.loads((work / "report.json").read_text())
        assert rep["status"] == "completed" and rep["steps"] == sc.n_steps
        forces.append(np.fromfile(work / "trace.bin").reshape(sc.n_steps, -1)[:, 2])
    assert np.array_equal(forces[0], forces[1]) and forces[0].std() > 1.0
    so = (unzip(pan, tmp_path / "u") / "binaries" / "linux64" / "pantograph_lumped_native.so").read_bytes()
    assert b"_Py_" not in so and b"libpython" not in so


def test_cross_platform_build_glibc_2_17_and_the_sources(tmp_path):
    """The one cross-platform build: linux64 (zig, glibc 2.17), win64 and darwin64 binaries; the
    sources/ compile alone with strict warnings into a binary that gives the shipped numbers."""
    from test_native_binaries import glibc_versions
    fmu = pb.build(tmp_path / "all", preset="3mass-hw", platforms=tuple(PLATFORMS))
    d = unzip(fmu, tmp_path / "u")
    suffix = {"linux64": ".so", "win64": ".dll", "darwin64": ".dylib"}
    for plat in PLATFORMS:
        assert (d / "binaries" / plat / f"pantograph_lumped_native{suffix[plat]}").stat().st_size > 1000, plat
    if shutil.which("readelf"):
        versions = glibc_versions(d / "binaries" / "linux64" / "pantograph_lumped_native.so")
        assert versions and max(versions) <= (2, 17), sorted(versions)
    src = d / "sources"
    cmd = host_compiler()
    files = [str(src / f) for f in pb.codegen.LAYER_SOURCES + pb.MODEL_SOURCES]
    lib = d / "binaries" / "linux64" / "pantograph_lumped_native.so"
    proc = subprocess.run(cmd + pb.codegen.CFLAGS + ["-fPIC", "-fvisibility=hidden", f"-I{src}"] + files +
                          ["-o", str(lib), "-lm"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    a = drive(fmu, 1, {})
    b = drive(d, 1, {})
    for k in outputs(1):
        assert np.array_equal(a[k], b[k]), k
