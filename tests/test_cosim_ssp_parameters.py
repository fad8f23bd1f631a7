"""Every engine applies every parameter of the exported SSP: a scenario far from the FMUs' defaults
(250 km/h where the FMUs start at 300, the EN 50318 pantograph where the FMU defaults to 3mass-hs)
run from its SSP file in Ecos (ecospy, in a child process with oneTBB on the loader path) and in
libcosim (libcosimpy) has the scenario's speed and our master's contact force.

Both engines' fixed-step algorithms step every FMU from the outputs of the previous communication
point (the Jacobi scheme), so each must reproduce our Jacobi run to the CSV's precision.
"""

import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description

from orchestrator import scenario
from orchestrator.analysis import results
from orchestrator.cosim import master
from orchestrator.exports import ecos, ssp
from orchestrator.run import ensure_fmus

SPEED_KMH = 250.0


def _scenario() -> scenario.Scenario:
    sc = scenario.load("default").with_changes(catenary="native", speed_kmh=SPEED_KMH, coupling="jacobi")
    sc.catenary_preset = None  # the native FMU's built preset: no rebuild
    sc.pantographs[0].preset = "en50318"
    sc.duration_s, sc.x_end_m = 0.3, None
    sc.analysis_from_m = sc.analysis_to_m = None
    return sc


@pytest.fixture(scope="module")
def system(tmp_path_factory):
    d = tmp_path_factory.mktemp("ssp")
    sc = _scenario()
    fmus = ensure_fmus(sc)
    path = ssp.export(sc, fmus, d / "system.ssp")
    rep = master.run(sc, fmus, out=d / "master", progress=False)
    assert rep.ok, rep.reason
    return sc, fmus, path, results.read(d / "master")


def test_the_scenario_is_not_the_fmus_defaults(system):
    sc, fmus, path, _ = system
    starts = {v.name: v.start for v in read_model_description(str(fmus["pantograph_lumped"])).modelVariables}
    assert float(starts["speed"]) * 3.6 == pytest.approx(300.0)
    assert float(starts["static_force"]) != 120.0  # en50318's static force differs from the FMU's default
    # one parameter set name for every component: the name Ecos is given applies them all
    with zipfile.ZipFile(path) as z:
        root = ET.fromstring(z.read("SystemStructure.ssd"))
    names = {e.get("name") for e in root.iter("{http://ssp-standard.org/SSP1/SystemStructureParameterValues}ParameterSet")}
    assert names == {ssp.PARAMETER_SET}


def _check(sc, data, x_train, speed_inputs, force, label):
    h = sc.step_s
    # the speed: the scenario's, in every FMU's input and in the catenary's kinematics
    for name, v in speed_inputs.items():
        assert v == pytest.approx(sc.speed, rel=1e-12), (label, name, v * 3.6)
    slope = (x_train[-1] - x_train[0]) / ((len(x_train) - 1) * h)
    assert slope * 3.6 == pytest.approx(SPEED_KMH, rel=1e-6), label
    # the contact force: our master's Jacobi run, to the 10 digits of its CSV
    F = data["pantograph1.strip[1].force"][1:]
    assert force.shape == F.shape
    assert np.max(np.abs(force - F)) <= 1e-9 * np.max(np.abs(F)), label
    # the run it agrees with is the scenario's: at t = 0 the pantograph presses with the EN 50318
    # static force, 120 N (the FMU's default pantograph would press with 130.6 N at 250 km/h)
    assert data["pantograph1.strip[1].force"][0] == pytest.approx(120.0, abs=1e-9)


def test_ecos_applies_every_parameter(system):
    sc, _, path, data = system
    sigs = ["catenary::x_train", "catenary::speed", "pantograph1::speed", "pantograph1::strip[1].force"]
    r = ecos.run(path, sc.step_s, sc.n_steps, sigs, parameter_set=ssp.PARAMETER_SET)
    v = r["values"]
    assert r["initial"][3] == pytest.approx(120.0, abs=1e-9)  # Ecos initialised the EN 50318 pantograph
    _check(sc, data, v[:, 0], {"catenary.speed": v[-1, 1], "pantograph1.speed": v[-1, 2]}, v[:, 3], "ecos")


def test_libcosim_applies_every_parameter(system):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    sc, _, path, data = system
    log_output_level(CosimLogLevel.WARNING)
    ex = CosimExecution.from_ssp_file(str(path), step_size=int(round(sc.step_s * 1e9)))
    pan = ex.slave_index_from_instance_name("pantograph1")
    cat = ex.slave_index_from_instance_name("catenary")
    pv = {v.name.decode(): v.reference for v in ex.slave_variables(pan)}
    cv = {v.name.decode(): v.reference for v in ex.slave_variables(cat)}
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    n = sc.n_steps
    F, x, speeds = np.empty(n), np.empty(n), {}
    for i in range(n):
        assert ex.step(), f"libcosim step {i} failed"
        F[i] = obs.last_real_values(pan, [pv["strip[1].force"]])[0]
        x[i] = obs.last_real_values(cat, [cv["x_train"]])[0]
    speeds["catenary.speed"] = obs.last_real_values(cat, [cv["speed"]])[0]
    speeds["pantograph1.speed"] = obs.last_real_values(pan, [pv["speed"]])[0]
    _check(sc, data, x, speeds, F, "libcosim")
