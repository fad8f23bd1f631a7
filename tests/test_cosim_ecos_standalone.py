"""A co-simulation engine without Python runs our coupled system: the standalone `ecos` binary (from the
ecospy wheel) simulates the SSP of `export-ssp --native` (the native catenary and the native
pantograph) and its contact force is our master's Jacobi run of the same scenario.

Ecos steps every FMU from the outputs of the previous communication point (Jacobi), as our master's
Jacobi coupling does, on the same FMUs with the same parameters: the same numbers. Its CSV prints
6 decimals, so the force is read through a probe connection that carries it times ecos.PROBE_SCALE
(a power of two, exact in binary) into the catenary's unused contact[2].force input: its column
resolves 5e-7 / PROBE_SCALE ~ 6e-8 N (the scale is bounded by the 5 kN the catenary accepts on a
contact input). The agreement is checked to that resolution; libcosim, which hands the values over
in full precision, runs the same SSP with our numbers to 1e-9 N (test_cosim_libcosimpy).
That the probe changes nothing is checked too.
"""

import numpy as np
import pytest

from fmus.common import ports
from orchestrator import scenario
from orchestrator.analysis import results
from orchestrator.cosim import master
from orchestrator.exports import ecos, ssp
from orchestrator.run import ensure_fmus

FORCE = ("pantograph1", "strip[1].force")
PROBE = ("catenary", "contact[2].force")  # unused: the default scenario has one contact point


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
    import zipfile
    with zipfile.ZipFile(system["ssp"]) as z:
        fmus = sorted(n for n in z.namelist() if n.endswith(".fmu"))
    assert fmus == ["resources/catenary_modal_native.fmu", "resources/pantograph_lumped_native.fmu"]


def test_standalone_ecos_runs_it_without_python_and_matches_our_jacobi_run(system):
    sc = system["sc"]
    plain, loaded = _simulate(system, system["ssp"])
    probed, loaded_probed = _simulate(system, ecos.probe(system["ssp"], system["dir"] / "probed.ssp",
                                                         [(*FORCE, *PROBE)]))
    # no Python in the process: the loader's own list of what it mapped, FMUs included
    for libs in (loaded, loaded_probed):
        assert not [lib for lib in libs if "libpython" in lib], libs
        assert any(lib.endswith("/catenary_modal_native.so") for lib in libs), libs
        assert any(lib.endswith("/pantograph_lumped_native.so") for lib in libs), libs
    n = sc.n_steps + 1  # after initialisation, then after every step
    assert len(plain["time"]) == n
    np.testing.assert_allclose(plain["time"], np.arange(n) * sc.step_s, rtol=0, atol=1e-12)
    # the probe is a measuring device only: every real the plain run wrote is unchanged
    for name, values in plain.items():
        if name != "::".join(PROBE):
            assert np.array_equal(values, probed[name]), name
    F_ecos = probed["::".join(PROBE)] / ecos.PROBE_SCALE
    F_ours = system["F"]
    assert len(F_ours) == n
    assert np.max(np.abs(F_ours)) * ecos.PROBE_SCALE < ports.MAX_CONTACT_FORCE  # the probe is inside its range
    assert np.max(np.abs(F_ecos - F_ours)) <= ecos.PROBE_RESOLUTION + 1e-12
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


def test_standalone_ecos_two_pantographs_of_two_presets_starting_mid_span(system, tmp_path):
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
    # the probes go into the catenary's contacts 3 and 4: the scenario uses 1 and 2
    probes = [(f"pantograph{p}", "strip[1].force", "catenary", f"contact[{p + 2}].force") for p in (1, 2)]
    got, _ = ecos.simulate(system["exe"], ecos.probe(path, tmp_path / "probed.ssp", probes), sc.step_s, sc.n_steps,
                           ssp.PARAMETER_SET, tmp_path)
    for p in (1, 2):
        F_ecos = got[f"catenary::contact[{p + 2}].force"] / ecos.PROBE_SCALE
        assert np.max(np.abs(F_ecos - ours[f"pantograph{p}.strip[1].force"])) <= ecos.PROBE_RESOLUTION + 1e-12, p
