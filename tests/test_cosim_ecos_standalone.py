"""A co-simulation engine without Python runs our coupled system: the standalone `ecos` binary (from the
ecospy wheel) simulates the SSP of `export-ssp --native` (the native catenary and the native
pantograph) and its contact force is our master's Jacobi run of the same scenario to 1e-9 N.

Ecos steps every FMU from the outputs of the previous communication point (Jacobi), as our master's
Jacobi coupling does, on the same FMUs with the same parameters: the same numbers. Its CSV prints
every real with 6 decimals (std::to_string; its CSV config selects variables and a decimation, not
digits), so the force is read through a measuring FMU added to the SSP: tests/c/residual_probe.c,
built here with gcc and fmpy's FMI 2.0 headers, takes the pantograph's force as its input and
outputs (force - reference[n]) * GAIN, the reference being our Jacobi run (resources/reference.bin,
float64) and n its step count (an integer column, printed exactly). Its 6-decimal column resolves
the difference to 5e-7 / GAIN = 5e-13 N. That the instrument resolves what it claims is checked with
a second probe whose reference is ours plus a known +-3e-10 N, and that the probes change nothing
by the run without them.
"""

import subprocess
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest

from fmus.common import compiler, ports
from orchestrator import scenario
from orchestrator.analysis import results
from orchestrator.cosim import master
from orchestrator.exports import ecos, ssp
from orchestrator.run import ensure_fmus

FORCE = ("pantograph1", "strip[1].force")
PROBE_C = Path(__file__).parent / "c" / "residual_probe.c"
GAIN = 1e6  # residual_probe.c's GAIN
RESOLUTION = 5e-7 / GAIN  # N: half the last printed digit of the residual column
GUID = "{2b9e7c4a-0d1f-4e8b-a6c3-5f7d9e1b3a20}"
PROBE_XML = f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="residual_probe" guid="{GUID}" generationTool="tests (gcc)"
  variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="residual_probe" canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions><Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit></UnitDefinitions>
  <ModelVariables>
    <ScalarVariable name="force" valueReference="0" causality="input" variability="continuous"
      description="the force measured"><Real unit="N" start="0"/></ScalarVariable>
    <ScalarVariable name="residual" valueReference="1" causality="output" variability="continuous"
      initial="calculated" description="(force - reference[steps]) * 1e6"><Real/></ScalarVariable>
    <ScalarVariable name="steps" valueReference="2" causality="output" variability="discrete"
      initial="calculated" description="steps done: the reference sample compared with"><Integer/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="2" dependencies="1"/><Unknown index="3" dependencies=""/></Outputs>
    <InitialUnknowns><Unknown index="2" dependencies="1"/><Unknown index="3" dependencies=""/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


@pytest.fixture(scope="module")
def probe_library(tmp_path_factory):
    """residual_probe.c as a shared object (strict warnings as errors)."""
    d = tmp_path_factory.mktemp("probe")
    lib = d / "residual_probe.so"
    subprocess.run(compiler.host_compiler() + ["-shared", "-fPIC", "-O2", "-std=c99", "-Wall", "-Wextra", "-Werror",
                    f"-I{Path(fmpy.__file__).parent / 'c-code'}", "-o", str(lib), str(PROBE_C), "-lm"], check=True)
    return lib


def residual_probe(lib: Path, reference: np.ndarray, out: Path) -> Path:
    """The probe FMU comparing its input with `reference` (one value per communication point)."""
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", PROBE_XML)
        z.write(lib, "binaries/linux64/residual_probe.so")
        z.write(PROBE_C, "sources/residual_probe.c")
        z.writestr("resources/reference.bin", np.ascontiguousarray(reference, dtype="=f8").tobytes())
    return out


def measured(got: dict, probe: str, n: int) -> np.ndarray:
    """The probe's residual in N, after checking it compared row i with reference sample i."""
    assert np.array_equal(got[f"{probe}::steps"], np.arange(n)), probe
    return got[f"{probe}::residual"] / GAIN


def _scenario() -> scenario.Scenario:
    sc = scenario.load("default").with_changes(coupling="jacobi")
    sc.x_end_m = sc.x_start_m + 0.4 * sc.speed  # 0.4 s: 800 steps
    sc.analysis_from_m, sc.analysis_to_m = sc.x_start_m, sc.x_end_m
    return ssp.native_scenario(sc)


@pytest.fixture(scope="module")
def system(tmp_path_factory):
    try:
        exe = ecos.standalone_binary(tmp_path_factory.mktemp("bin"))
        ecos.tbb_library_dir()
    except ecos.EcosError as e:
        pytest.skip(str(e))
    d = tmp_path_factory.mktemp("ecos")
    sc = _scenario()
    fmus = ensure_fmus(sc)
    path = ssp.export(sc, fmus, d / "system.ssp")
    rep = master.run(sc, fmus, out=d / "master", progress=False)
    assert rep.ok, rep.reason
    return {"sc": sc, "exe": exe, "ssp": path, "dir": d,
            "F": results.read(d / "master")["pantograph1.strip[1].force"]}


def _simulate(system, path):
    sc = system["sc"]
    return ecos.simulate(system["exe"], path, sc.step_s, sc.n_steps, ssp.PARAMETER_SET, system["dir"])


def test_the_native_ssp_holds_python_free_fmus_only(system):
    with zipfile.ZipFile(system["ssp"]) as z:
        fmus = sorted(n for n in z.namelist() if n.endswith(".fmu"))
    assert fmus == ["resources/catenary_modal_native.fmu", "resources/pantograph_lumped_native.fmu"]


def test_standalone_ecos_runs_it_without_python_and_matches_our_jacobi_run(system, probe_library):
    sc, d = system["sc"], system["dir"]
    F_ours = system["F"]
    n = sc.n_steps + 1  # after initialisation, then after every step
    assert len(F_ours) == n
    # the control probe's reference is ours plus a known series below the 1e-9 N to be shown
    known = 3e-10 * (-1.0) ** np.arange(n)
    probes = [("probe", residual_probe(probe_library, F_ours, d / "probe.fmu")),
              ("control", residual_probe(probe_library, F_ours + known, d / "control.fmu"))]
    probed_ssp = ecos.with_components(system["ssp"], d / "probed.ssp", probes,
                                      [(*FORCE, name, "force") for name, _ in probes])
    plain, loaded = _simulate(system, system["ssp"])
    probed, loaded_probed = _simulate(system, probed_ssp)
    # no Python in the process: the loader's own list of what it mapped, FMUs included
    for libs in (loaded, loaded_probed):
        assert not [lib for lib in libs if "libpython" in lib], libs
        assert any(lib.endswith("/catenary_modal_native.so") for lib in libs), libs
        assert any(lib.endswith("/pantograph_lumped_native.so") for lib in libs), libs
    assert any(lib.endswith("/residual_probe.so") for lib in loaded_probed), loaded_probed
    assert len(plain["time"]) == n
    np.testing.assert_allclose(plain["time"], np.arange(n) * sc.step_s, rtol=0, atol=1e-12)
    # the probes are measuring devices only: every column the plain run wrote is unchanged
    for name, values in plain.items():
        assert np.array_equal(values, probed[name]), name
    residual, control = measured(probed, "probe", n), measured(probed, "control", n)
    # the instrument resolves what it claims: the control reads the known series to its resolution
    assert np.max(np.abs((residual - control) - known)) <= 2 * RESOLUTION + 1e-13
    # Ecos's contact force is our Jacobi run's to 1e-9 N at every communication point
    assert np.max(np.abs(residual)) <= 1e-9, np.max(np.abs(residual))
    # and the 6-decimal column agrees to its rounding
    assert np.max(np.abs(plain["::".join(FORCE)] - F_ours)) <= 5e-7 + 1e-9
    assert np.ptp(F_ours) > 10.0  # a live pantograph: the force moves by tens of newtons


TWO_PRESETS = """
name = "two-presets"
description = "two native pantographs of two presets 10 m apart, starting mid-span"
[catenary]
model = "modal"
[[pantograph]]
preset = "3mass-hs"
position_m = 0.0
[[pantograph]]
preset = "en50318"
position_m = -10.0
[run]
speed_kmh = 300.0
x_start_m = 144.0
x_end_m = 164.0
coupling = "jacobi"
[analysis]
x_from_m = 144.0
x_to_m = 154.0
"""


def test_standalone_ecos_two_pantographs_of_two_presets_starting_mid_span(system, probe_library, tmp_path):
    """Off a support the wire starts deflected: an engine that initialises the pantographs from the
    catenary's outputs read in initialization mode gets the wire height the start gives, as our master."""
    toml = tmp_path / "two.toml"
    toml.write_text(TWO_PRESETS)
    sc = ssp.native_scenario(scenario.load(str(toml)))
    assert len({p.fmu for p in sc.pantographs}) == 2  # one build per preset
    fmus = ensure_fmus(sc)
    path = ssp.export(sc, fmus, tmp_path / "two.ssp")
    rep = master.run(sc, fmus, out=tmp_path / "master", progress=False)
    assert rep.ok, rep.reason
    ours = results.read(tmp_path / "master")
    n = sc.n_steps + 1
    probes = [(f"probe{p}", residual_probe(probe_library, ours[f"pantograph{p}.strip[1].force"],
                                           tmp_path / f"probe{p}.fmu")) for p in (1, 2)]
    path = ecos.with_components(path, tmp_path / "probed.ssp", probes,
                                [(f"pantograph{p}", "strip[1].force", f"probe{p}", "force") for p in (1, 2)])
    got, _ = ecos.simulate(system["exe"], path, sc.step_s, sc.n_steps, ssp.PARAMETER_SET, tmp_path)
    for p in (1, 2):
        assert np.max(np.abs(measured(got, f"probe{p}", n))) <= 1e-9, p
