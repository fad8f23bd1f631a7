"""The pantograph_lumped FMU through fmpy: validation, default experiment, parity with the model,
error paths (fmi2Error with a message)."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from fmus import build
from fmus.pantograph_lumped.model import LumpedPantograph
from fmus.pantograph_lumped.parameters import en50367_mean_force, preset

V300 = 300 / 3.6


@pytest.fixture(scope="module")
def fmu(fmu_cache):
    return build.ensure(["pantograph_lumped"], fmu_cache)["pantograph_lumped"]


_LIVE = []


@pytest.fixture(autouse=True)
def free_leftover_instances():
    """Free what a failing test left alive (see tests/test_fmu_infra.py: pythonfmu at exit)."""
    yield
    while _LIVE:
        try:
            _LIVE.pop().freeInstance()
        except Exception:
            pass


class Pantograph:
    """One FMU instance; log messages collected through fmpy's logger hook."""

    def __init__(self, path, **params):
        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=extract(str(path)),
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName="panto")
        self.fmu.instantiate()
        _LIVE.append(self.fmu)
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for k, v in params.items():
            self.set(k, v)

    def set(self, name, value):
        vr = [self.vr[name]]
        if isinstance(value, str):
            self.fmu.setString(vr, [value])
        elif isinstance(value, int) and not isinstance(value, bool):
            self.fmu.setInteger(vr, [value])
        else:
            self.fmu.setReal(vr, [value])

    def get(self, name):
        return self.fmu.getReal([self.vr[name]])[0]


def test_model_description_adds_the_body_parameters(fmu):
    # validation and the shared ports: tests/test_fmu_contract.py
    md = read_model_description(str(fmu))
    names = [v.name for v in md.modelVariables]
    assert {"static_force", "aero_coefficient", "contact_stiffness", "body[3].damping"} <= set(names)
    assert md.coSimulation.modelIdentifier == "pantograph_lumped"


def test_default_experiment_is_the_static_plus_aerodynamic_uplift(fmu):
    r = simulate_fmu(str(fmu))  # 3mass-hs pressed on a fixed wire at 300 km/h
    assert r["time"][-1] == pytest.approx(2.0)
    assert np.allclose(r["strip[1].force"], en50367_mean_force(V300), rtol=1e-12)  # 157.3 N
    assert np.all(r["strip[1].in_contact"]) and np.all(r["strip[2].force"] == 0.0)


def test_same_numbers_as_the_model(fmu):
    """The FMU with overrides, a moving wire and 2 internal steps per communication step = the model."""
    over = {"static_force": 110.0, "body[1].damping": 5.0}
    p = preset("en50318", n_strips=2, **over)
    fm = Pantograph(fmu, preset="en50318", n_strips=2, **over)
    fm.set("speed", 40.0)
    fm.fmu.exitInitializationMode()
    model = LumpedPantograph(p, [0.0, 0.0], 40.0)
    dt = 1e-3
    for i in range(400):
        t = i * dt
        z = [0.02 * np.sin(2 * np.pi * 3 * t), 0.02 * np.sin(2 * np.pi * 3 * t + 0.3)]
        vz = [0.02 * 2 * np.pi * 3 * np.cos(2 * np.pi * 3 * t), 0.02 * 2 * np.pi * 3 * np.cos(2 * np.pi * 3 * t + 0.3)]
        for s in (1, 2):
            fm.set(f"strip[{s}].z_wire", z[s - 1])
            fm.set(f"strip[{s}].vz_wire", vz[s - 1])
        fm.fmu.doStep(t, dt)
        model.advance(2, z, vz, 40.0)
        assert [fm.get("strip[1].force"), fm.get("strip[2].force")] == list(model.force)
        assert fm.get("z_head") == model.z_head
    assert model.loss_events.sum() > 0  # 20 mm at 3 Hz is enough to lift off: the path was exercised
    fm.fmu.terminate()
    _LIVE.remove(fm.fmu)
    fm.fmu.freeInstance()


def test_extrapolate_wire_false_holds_the_wire_over_the_step(fmu):
    """With extrapolate_wire = false the FMU ignores vz_wire: the model with vz = 0."""
    p = preset("en50318")
    fm = Pantograph(fmu, preset="en50318")
    fm.fmu.setBoolean([fm.vr["extrapolate_wire"]], [False])
    fm.fmu.exitInitializationMode()
    model = LumpedPantograph(p, [0.0], fm.get("speed"))
    for i in range(200):
        t = i * 1e-3
        fm.set("strip[1].z_wire", 0.01 * np.sin(2 * np.pi * 4 * t))
        fm.set("strip[1].vz_wire", 5.0)  # nonsense on purpose: must not be used
        fm.fmu.doStep(t, 1e-3)
        model.advance(2, [0.01 * np.sin(2 * np.pi * 4 * t)], [0.0], fm.get("speed"))
        assert fm.get("strip[1].force") == model.force[0]
    fm.fmu.terminate()
    _LIVE.remove(fm.fmu)
    fm.fmu.freeInstance()


@pytest.mark.parametrize("params, words", [
    ({"preset": "atr95"}, "unknown pantograph preset 'atr95'"),
    ({"preset": "en50318", "body[3].mass": 4.0}, "this preset has 2 bodies"),
    ({"step": 0.05}, "exceeds the stability bound"),
    ({"contact_stiffness": -5.0}, "contact_stiffness = -5.0"),
    ({"n_strips": 3}, "n_strips = 3"),
])
def test_bad_parameters_are_fmi2_error_with_message(fmu, params, words):
    messages = []
    r = None
    with pytest.raises(FMICallException) as e:
        r = simulate_fmu(str(fmu), start_values=params, stop_time=0.01,
                         logger=lambda env, name, status, cat, msg: messages.append((status, msg.decode())))
    assert r is None and e.value.status == 3
    assert any(s == 3 and words in m for s, m in messages), messages


def test_nan_wire_height_is_refused(fmu):
    messages = []
    with pytest.raises(FMICallException) as e:
        simulate_fmu(str(fmu), start_values={"strip[1].z_wire": float("nan")}, stop_time=0.01,
                     logger=lambda env, name, status, cat, msg: messages.append((status, msg.decode())))
    assert e.value.status == 3
    assert any("strip[1].z_wire = nan" in m for s, m in messages), messages


def test_fmu_state_restores_the_bodies_and_the_contact_counters(fmu):
    fm = Pantograph(fmu, preset="en50318")
    fm.fmu.exitInitializationMode()
    dt, t = 0.5e-3, 0.0

    def go(n):
        nonlocal t
        out = []
        for _ in range(n):
            fm.set("strip[1].z_wire", 0.03 * np.sin(2 * np.pi * 5 * t))  # lifts off now and then
            fm.fmu.doStep(t, dt)
            t += dt
            out.append((fm.get("strip[1].force"), fm.get("z_head")))
        return out

    go(300)
    saved, t0 = fm.fmu.getFMUstate(), t
    ref = go(600)
    assert min(f for f, _ in ref) == 0.0  # the restored run goes through losses of contact
    fm.fmu.setFMUstate(saved)
    t = t0
    assert go(600) == ref  # bit for bit, through losses of contact
    fm.fmu.freeFMUstate(saved)
    fm.fmu.terminate()
    _LIVE.remove(fm.fmu)
    fm.fmu.freeInstance()
