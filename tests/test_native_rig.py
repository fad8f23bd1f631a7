"""The native HIL rig FMU (fmus/hil_rig/native): the pythonfmu rig's ports; in a coupled HIL run
(orchestrator/hil_coupling.couple, the `hil` command's machinery) its numbers equal the pythonfmu
rig's to the bit, with and without compensation, two actuators, an identified servo; its safety
chain and its stability observer stop the run at the same sample with the same message; a
parameter its build fixes, set to another value, and a build parameter it cannot carry are
refused naming the value and the rule; the FMI 3.0 and embedded builds give the FMI 2.0 numbers;
an FMU state repeats a run; the linux64 binary needs no Python and glibc 2.17 at most.

Bits are meant equal on every machine here: both sides are plain IEEE double arithmetic in the
same operation order without fused multiply-add (numba without fastmath, C with
-ffp-contract=off), the servo maps are the numbers scipy's matrix exponential gave the Python
rig, and the converters round half to even on both sides (Python's round, C's nearbyint).
"""

from __future__ import annotations

import shutil
import zipfile

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description

from fmus import registry
from fmus.common import compiler
from fmus.common.native.codegen import NativeBuildError
from fmus.hil_rig.fmu import HilRigFmu
from fmus.hil_rig.native import build as rb
from orchestrator import cli, scenario
from orchestrator.study import hil
from orchestrator.cosim.hil_coupling import RUNAWAY

from fmu_instance import Instance

H = 0.5e-3
SPAN = 57.0
COMPENSATED = {"predictor": True, "inverse": True, "inertia_compensation": True}


def native_rig(tmp_path_factory, **kw):
    """A linux64-only default build per options, once per session."""
    tag = "-".join(sorted(kw)) or "default"
    out = tmp_path_factory.getbasetemp() / f"native-rig-{tag}"
    fmu = out / (rb.MODEL_IDENTIFIER + ("_fmi3" if kw.get("fmi_version") == 3 else "") + ".fmu")
    if not fmu.is_file():
        rb.build(out, platforms=("linux64",), **kw)
    return fmu


def unzip(fmu, d):
    with zipfile.ZipFile(fmu) as z:
        z.extractall(d)
    return d


def _sc(model: str, spans: float = 0.5, n_strips: int = 1, **rig):
    """The HIL study's short run (tests/test_hil_study.py) on the native catenary, the rig `model`."""
    pan = {"preset": "3mass-hs", **({"n_strips": 2, "strip_spacing_m": 0.6} if n_strips == 2 else {})}
    d = {"name": f"hil-{model}", "catenary": {"model": "native", "line": "c270", "preset": "3s-75-115"},
         "pantograph": [pan],
         "run": {"speed_kmh": 300.0, "x_start_m": 114.0, "x_end_m": 114.0 + (0.25 + spans) * SPAN},
         "analysis": {"x_from_m": 114.0 + 0.25 * SPAN, "x_to_m": 114.0 + (0.25 + spans) * SPAN},
         "rig": {"model": model, **rig}}
    return scenario.from_dict(d)


@pytest.fixture(scope="module")
def fmus():
    """The FMUs of both rigs' runs: the catenary, the pantograph, both rigs' default builds."""
    return {**hil.ensure_fmus(_sc("python")), **hil.ensure_fmus(_sc("native"))}


def both(fmus, rig: dict, **kw):
    """One coupled HIL run per rig model on the same scenario and rig parameters."""
    return [hil.couple(_sc(m, **kw), fmus, rig) for m in ("python", "native")]


# --- ports and the scenario word -----------------------------------------------------------------

def test_ports_are_the_pythonfmu_rigs_and_every_parameter_but_n_strips_is_fixed(tmp_path_factory, tmp_path):
    md = read_model_description(str(unzip(native_rig(tmp_path_factory), tmp_path / "u")), validate=True)
    assert md.coSimulation.needsExecutionTool is False and md.coSimulation.canSerializeFMUstate
    assert md.buildConfigurations[0].sourceFileSets[0].sourceFiles == list(rb.codegen.LAYER_SOURCES +
                                                                            rb.MODEL_SOURCES)
    ports = HilRigFmu.PORTS
    assert [(v.name, v.valueReference, v.type, v.unit or "") for v in md.modelVariables] == \
        [(p.name, vr, p.type, p.unit if p.type == "Real" else "") for vr, p in enumerate(ports)]
    fixed = {v.name for v in md.modelVariables if (v.causality, v.variability) == ("local", "constant")}
    assert fixed == {p.name for p in ports if p.causality == "parameter"} - {"n_strips"}


def test_the_scenario_picks_the_rig_by_its_registry_word():
    assert registry.model("rig", registry.DEFAULT_RIG).fmu == "hil_rig"
    assert registry.model("rig", registry.model("rig", registry.DEFAULT_RIG).native).fmu == rb.MODEL_IDENTIFIER
    sc = _sc("native", actuator_frequency=60.0)
    assert sc.rig_model == "native" and sc.rig == {"actuator_frequency": 60.0}
    assert scenario.from_dict(sc.to_dict()).rig_model == "native"
    with pytest.raises(scenario.ScenarioError, match=r"\[rig\] model = 'c': one of python, native"):
        _sc("c")


def test_a_rig_file_may_pick_the_rig_model(tmp_path):
    sc, f = _sc("python", shoe_mass=2.0), tmp_path / "rig.toml"
    f.write_text('[rig]\nmodel = "native"\ntransport_delay = 0.001\n')
    assert hil.rig_table(sc, str(f)) == {"shoe_mass": 2.0, "transport_delay": 0.001} and sc.rig_model == "native"
    f.write_text('model = "fortran"\n')
    with pytest.raises(scenario.ScenarioError, match=r"rig.model = 'fortran': one of python, native"):
        hil.rig_table(sc, str(f))


# --- parity in the coupled run -------------------------------------------------------------------

@pytest.mark.parametrize("rig, n_strips", [({"ramp_time": 0.0}, 1), ({"ramp_time": 0.0, **COMPENSATED}, 1),
                                           ({"computation_delay": 2, "inertia_from_model": True, **COMPENSATED}, 2),
                                           ({"actuator_frequency": 60.0, "identify": True, "ramp_time": 0.0,
                                             **COMPENSATED}, 1)],
                         ids=["uncompensated", "compensated", "two-strips-delay-2-ramped", "identified"])
def test_a_coupled_hil_run_gives_the_pythonfmu_rigs_numbers_bit_for_bit(fmus, rig, n_strips):
    py, c = both(fmus, rig, n_strips=n_strips)
    assert py.status == c.status == "completed", (py.reason, c.reason)
    for name in ("time", "x", "force", "z", "force_catenary", "energy_real", "energy_virtual"):
        assert np.array_equal(getattr(c, name), getattr(py, name)), name
    assert c.cell_max_N == py.cell_max_N and c.accel_max == py.accel_max
    assert c.stable and py.stable and c.identified == py.identified
    assert py.force.std() > 1.0  # a real loop: the force moves with the span
    assert abs(py.force_catenary - py.force).max() > 0.1  # and the rig is in it: the catenary gets the cell


@pytest.mark.parametrize("rig, watch", [({"force_limit": 170.0, "ramp_time": 0.0}, "beyond force_limit 170 N"),
                                        ({"tracking_limit": 2e-4, "actuator_frequency": 60.0, "nominal_frequency": 80.0},
                                         "beyond tracking_limit 0.2 mm")])
def test_the_safety_chain_stops_the_same_sample_with_the_same_message(fmus, rig, watch):
    py, c = both(fmus, rig)
    assert py.status == c.status == "error"
    why = [r.reason[r.reason.index("rig safety stop"):] for r in (py, c)]
    assert why[0] == why[1] and watch in why[0], why
    assert np.array_equal(c.time, py.time) and np.array_equal(c.force, py.force)  # the samples before the stop


def test_the_stability_observer_stops_a_running_away_loop_the_same_way(fmus):
    """A 40 Hz servo behind 1 ms of delay, uncompensated (tests/test_hil_study.py): the observer finds
    the loop running away; both rigs stop at the same sample with the same verdict and numbers."""
    py, c = both(fmus, {"actuator_frequency": 40.0, "transport_delay": 0.001, "ramp_time": 0.0}, spans=1.75)
    assert py.status == c.status == "error" and not py.stable and not c.stable
    why = [r.reason[r.reason.index("rig safety stop"):] for r in (py, c)]
    assert why[0] == why[1] and RUNAWAY in why[0], why
    assert np.array_equal(c.time, py.time) and np.array_equal(c.energy_virtual, py.energy_virtual)


# --- refusals ------------------------------------------------------------------------------------

def test_a_parameter_the_build_fixes_takes_only_its_value(tmp_path_factory, tmp_path):
    inst = Instance(str(unzip(native_rig(tmp_path_factory), tmp_path / "u")), "rig")
    inst.fmu.setupExperiment(startTime=0.0)
    inst.setv("force_limit", 4000.0)  # the build's value: accepted
    inst.setv("inverse", False)
    for name, value, said in (("force_limit", 170.0, "170"), ("inverse", True, "inverse"),
                              ("n_strips", 3, "1..2"), ("strip[1].z_wire", 6.0, "5")):
        inst.log.clear()
        assert inst.status(inst.setv, name, value) == 3, name
        assert name in inst.errors() and said in inst.errors(), inst.errors()
    inst.log.clear()
    assert inst.status(inst.setv, "force_limit", 170.0) == 3
    assert "catenary-hil build --only hil_rig_native --set" in inst.errors(), inst.errors()
    inst.init(n_strips=1)
    inst.log.clear()
    assert inst.status(inst.fmu.doStep, currentCommunicationPoint=0.0, communicationStepSize=0.7e-3) == 3
    assert "0.0007" in inst.errors() and "1 / sample_rate" in inst.errors(), inst.errors()
    inst.close()


def test_build_parameters_are_read_by_the_rigs_rules():
    with pytest.raises(NativeBuildError, match=r"actuator_frequency = -5.0 must be a finite positive number"):
        rb.model(overrides={"actuator_frequency": -5.0})
    with pytest.raises(NativeBuildError, match=r"force_noise = 2.0 N: the native rig has no noise generator"):
        rb.model(overrides={"force_noise": 2.0})
    with pytest.raises(NativeBuildError, match=r"override 'bandwidth': not a parameter"):
        rb.model(overrides={"bandwidth": 5.0})


def test_a_bad_native_rig_parameter_is_one_error_line_of_hil(tmp_path, capsys):
    sc_file = tmp_path / "s.toml"
    sc_file.write_text(scenario.shipped()["default"].read_text() + '\n[rig]\nmodel = "native"\nforce_noise = 2.0\n')
    rc = cli.main(["hil", str(sc_file), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("error: "), err
    assert "force_noise = 2.0 N" in err[0] and "pythonfmu hil_rig" in err[0]


# --- builds, state, without Python ---------------------------------------------------------------

def drive(fmu, seconds: float = 0.3, step: float = H) -> np.ndarray:
    """The rig alone under a moving wire and a pulsing contact force, communication step `step`."""
    t = np.arange(0.0, seconds + step / 2, step)
    u = np.zeros(len(t), dtype=[("time", float), ("x_train", float), ("strip[1].z_wire", float),
                                ("strip[1].vz_wire", float), ("contact[1].force", float)])
    u["time"], u["x_train"] = t, 60.0 + 83.0 * t  # up the slider from -A towards +A at 114 m
    u["strip[1].z_wire"] = 0.02 * np.sin(2 * np.pi * 2.6 * t) + 0.003 * np.sin(2 * np.pi * 17.0 * t)
    u["strip[1].vz_wire"] = 0.02 * 2 * np.pi * 2.6 * np.cos(2 * np.pi * 2.6 * t)
    u["contact[1].force"] = 150.0 + 60.0 * np.sin(2 * np.pi * 9.0 * t)
    return fmpy.simulate_fmu(str(fmu), stop_time=seconds, step_size=step, output_interval=step, input=u,
                             output=["strip[1].force", "contact[1].z", "contact[1].vz", "contact[1].y",
                                     "interface[1].energy_real"])


def test_a_step_of_several_samples_holds_the_inputs_as_the_pythonfmu_rig_does(tmp_path_factory, fmus):
    """A 2 ms communication step is 4 rig samples: the wire extrapolated by its rate, the slider
    moved by the speed, within the step; the ramp-in running (the default rig)."""
    a, b = drive(fmus["hil_rig"], step=4 * H), drive(native_rig(tmp_path_factory), step=4 * H)
    for name in a.dtype.names:
        assert np.array_equal(a[name], b[name]), name
    assert np.ptp(a["contact[1].y"]) > 0.1 and np.ptp(a["contact[1].z"]) > 0.01


@pytest.mark.parametrize("kw", [{"fmi_version": 3}, {"embedded": True}], ids=["fmi3", "embedded"])
def test_fmi3_and_embedded_builds_give_the_fmi2_numbers(tmp_path_factory, kw):
    a, b = drive(native_rig(tmp_path_factory)), drive(native_rig(tmp_path_factory, **kw))
    for name in a.dtype.names:
        assert np.array_equal(a[name], b[name]), name
    assert np.ptp(a["strip[1].force"]) > 50.0 and np.ptp(a["contact[1].y"]) > 0.1


def test_an_fmu_state_repeats_the_run(tmp_path_factory, tmp_path):
    i = Instance(str(unzip(native_rig(tmp_path_factory), tmp_path / "u")), "rig")
    i.init(n_strips=1, **{"contact[1].force": 120.0})

    def run(k0, k1):
        rows = []
        for k in range(k0, k1):
            i.setv("strip[1].z_wire", 0.01 * np.sin(0.02 * k))
            i.setv("contact[1].force", 120.0 + 40.0 * np.sin(0.1 * k))
            i.fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
            rows.append([float(i.get(n)) for n in ("strip[1].force", "contact[1].z", "interface[1].energy_virtual")])
        return np.array(rows)

    run(0, 300)
    state = i.fmu.serializeFMUstate(i.fmu.getFMUstate())
    a = run(300, 700)
    i.fmu.setFMUstate(i.fmu.deSerializeFMUstate(state))
    b = run(300, 700)
    assert np.array_equal(a, b) and np.ptp(a[:, 0]) > 10.0
    i.close()


def test_the_linux64_binary_needs_no_python_and_glibc_2_17_at_most(tmp_path_factory, tmp_path):
    so = unzip(native_rig(tmp_path_factory), tmp_path / "u") / "binaries" / "linux64" / "hil_rig_native.so"
    data = so.read_bytes()
    assert b"_Py_" not in data and b"libpython" not in data
    if shutil.which("readelf") is None or compiler.zig_compiler() is None:
        pytest.skip("readelf or zig missing")
    from test_native_binaries import glibc_versions
    versions = glibc_versions(so)
    assert versions and max(versions) <= (2, 17), sorted(versions)


def test_cross_platform_build_and_the_sources_compile_alone(tmp_path):
    """The one cross-platform build of the rig: linux64 (zig, glibc 2.17), win64 and darwin64
    binaries; the sources/ compile alone with strict warnings into a binary that gives the shipped
    numbers."""
    import subprocess

    from fmus.common.native.codegen import PLATFORMS
    if compiler.zig_compiler() is None:
        pytest.skip("the ziglang package is not installed")
    fmu = rb.build(tmp_path / "all", overrides=COMPENSATED, platforms=tuple(PLATFORMS))
    d = unzip(fmu, tmp_path / "u")
    suffix = {"linux64": ".so", "win64": ".dll", "darwin64": ".dylib"}
    for plat in PLATFORMS:
        assert (d / "binaries" / plat / f"hil_rig_native{suffix[plat]}").stat().st_size > 1000, plat
    src = d / "sources"
    cmd = compiler.host_compiler()
    lib = d / "binaries" / "linux64" / "hil_rig_native.so"
    files = [str(src / f) for f in rb.codegen.LAYER_SOURCES + rb.MODEL_SOURCES]
    proc = subprocess.run(cmd + rb.codegen.CFLAGS + ["-fPIC", "-fvisibility=hidden", f"-I{src}"] + files +
                          ["-o", str(lib), "-lm"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    a, b = drive(fmu), drive(d)
    for name in a.dtype.names:
        assert np.array_equal(a[name], b[name]), name
