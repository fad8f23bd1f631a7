"""catenary_modal.fmu end to end through fmpy: validation, the default experiment, parity with the
model used directly, two independent instances in one process, FMU state, and the error paths
(fmi2Error with a log message that says what and why)."""

from __future__ import annotations


import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi2 import (fmi2Error)
from fmpy.fmi1 import FMICallException

from fmus.catenary_modal.model import ModalCatenary
from fmus.catenary_modal.parameters import ModalParameters
from fmus.common.ports import catenary_ports, static_force_ports

from fmu_instance import Instance, fmu_fixtures

V = 300 / 3.6


fmu, unzipped = fmu_fixtures("catenary_modal")


def test_model_description_adds_the_modal_parameters_after_the_shared_ports(fmu):
    # validation and the shared ports' attributes: tests/test_fmu_contract.py
    md = read_model_description(str(fmu))
    assert md.coSimulation.modelIdentifier and md.modelName == "catenary_modal"
    names = [v.name for v in md.modelVariables]
    shared = [p.name for p in catenary_ports()]
    assert names[: len(shared)] == shared
    assert names[len(shared):] == (["preset", "window_spans", "n_modes_contact", "n_modes_messenger", "shift",
                                    "shift_scheme"] + [p.name for p in static_force_ports()])
    assert float(md.defaultExperiment.stopTime) == 3.0


def test_default_experiment_is_a_constant_force_over_several_spans_with_shifts(fmu):
    res = simulate_fmu(str(fmu), output_interval=0.01)
    t, x = res["time"], res["x_train"]
    np.testing.assert_allclose(x, 2 * 57.0 + V * t, rtol=1e-12)
    assert len(np.unique(res["x_support"])) >= 4  # the nearest support moves with the window: shifts
    z = res["contact[1].z"][t > 0.5]
    # a 120 N force on a wire of 3000-6500 N/m static stiffness: tens of millimetres of uplift
    assert 0.01 < z.mean() < 0.05 and z.min() > 0
    assert np.all(np.isfinite(res["uplift_support"])) and res["uplift_support"].max() > 0.002


@pytest.mark.parametrize("scheme", ["classic", "absorbing"])
def test_fmu_gives_the_same_numbers_as_the_model(fmu, scheme):
    start = {"preset": "5s-75-115-tms", "n_modes_contact": 60, "contact[1].force": 150.0, "speed": 250 / 3.6,
             "contact_wire.tension": 27000.0, "shift_scheme": scheme}
    res = simulate_fmu(str(fmu), stop_time=2.0, output_interval=0.005, start_values=start)
    line = ModalParameters.preset("3s-75-115").line.with_overrides(**{"contact_wire.tension": 27000.0})
    m = ModalCatenary(ModalParameters.preset("5s-75-115-tms", line=line, n_modes_contact=60, shift_scheme=scheme))
    m.set_speed(250 / 3.6)
    m.set_forces([150.0])
    z, vz, up, ns = [m.contact_z[0]], [m.contact_vz[0]], [m.uplift_support], [m.n_slack]
    for _ in range(len(res) - 1):
        m.advance(0.005)
        z.append(m.contact_z[0])
        vz.append(m.contact_vz[0])
        up.append(m.uplift_support)
        ns.append(m.n_slack)
    assert m.n_shifts >= 1
    np.testing.assert_allclose(res["contact[1].z"], z, rtol=1e-12, atol=1e-15)
    # vz carries speed dz/dx from the first sample on (the speed input set in initialisation)
    np.testing.assert_allclose(res["contact[1].vz"], vz, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(res["uplift_support"], up, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(res["n_slack"], ns)


def test_two_instances_in_one_process_do_not_disturb_each_other(unzipped):
    def alone(params, force, n):
        a = Instance(unzipped, "alone")
        a.init(**params)
        a.setv("contact[1].force", force)
        out = []
        for _ in range(n):
            a.step(0.001)
            out.append(a.get("contact[1].z"))
        a.close()
        return np.array(out)

    pa = {"n_modes_contact": 40, "n_modes_messenger": 30}
    pb = {"preset": "5s-50-135"}
    ref_a, ref_b = alone(pa, 120.0, 300), alone(pb, 200.0, 300)
    a, b = Instance(unzipped, "a"), Instance(unzipped, "b")
    a.init(**pa)
    b.init(**pb)
    a.setv("contact[1].force", 120.0)
    b.setv("contact[1].force", 200.0)
    za, zb = [], []
    for _ in range(300):
        a.step(0.001)
        b.step(0.001)
        za.append(a.get("contact[1].z"))
        zb.append(b.get("contact[1].z"))
    a.close()
    b.close()
    np.testing.assert_array_equal(za, ref_a)
    np.testing.assert_array_equal(zb, ref_b)
    assert not np.allclose(za, zb)


def test_fmu_state_restores_the_modal_arrays(unzipped):
    a = Instance(unzipped)
    a.init(n_modes_contact=40, n_modes_messenger=30)
    for _ in range(200):
        a.step(0.005)
    state = a.fmu.getFMUstate()
    t0 = a.t
    run1 = []
    for _ in range(200):  # crosses a shift
        a.step(0.005)
        run1.append((a.get("contact[1].z"), a.get("x_support")))
    a.fmu.setFMUstate(state)
    a.t = t0
    run2 = []
    for _ in range(200):
        a.step(0.005)
        run2.append((a.get("contact[1].z"), a.get("x_support")))
    a.fmu.freeFMUstate(state)
    a.close()
    assert len({x for _, x in run1}) > 1
    assert run1 == run2


def _refused(unzipped, params=None, inputs=None, dt=0.001):
    """Run to the first failing call; (the call's status, the FMU's error log)."""
    a = Instance(unzipped)
    status = None
    try:
        a.init(**(params or {}))
        for k, val in (inputs or {}).items():
            a.setv(k, val)
        a.step(dt)
    except FMICallException as e:
        status = e.status
    errors = [msg for st, msg in a.log if st >= fmi2Error]
    a.close()
    return status, " | ".join(errors)


@pytest.mark.parametrize("params, inputs, dt, expect", [
    ({"window_spans": 7}, None, 0.001, "n_spans = 7"),
    ({"preset": "9s-1-1"}, None, 0.001, "preset = '9s-1-1'"),
    ({"line": "nowhere"}, None, 0.001, "line = 'nowhere': neither a line preset (c270, "),
    ({"shift": "tms"}, None, 0.001, "shift = 'tms'"),
    ({"shift_scheme": "smooth"}, None, 0.001, "shift_scheme = 'smooth'"),
    ({"shift": "none", "window_spans": 4, "x_start": 171.0}, None, 0.001, "whole run must fit in the window"),
    ({"n_contacts": 2, "contact[2].offset": -45.0}, None, 0.001, "central part"),
    ({"step": 0.02, "n_modes_contact": 20, "n_modes_messenger": 12}, None, 0.02, "stability bound"),
    ({"speed": 160.0}, None, 0.001, "wave speed"),
    (None, {"speed": 150.0}, 0.001, "wave speed"),
    (None, {"contact[1].force": float("nan")}, 0.001, "contact[1].force = nan"),
    (None, None, 0.0007, "not an integer multiple"),
    ({"contact_wire.tension": -5.0}, None, 0.001, "contact_wire.tension = -5.0"),
])
def test_errors_come_back_as_fmi2error_with_a_message(unzipped, params, inputs, dt, expect):
    status, log = _refused(unzipped, params, inputs, dt)
    assert status == fmi2Error
    assert expect in log, log


def test_a_call_in_the_wrong_state_is_refused_and_the_instance_stays_usable(unzipped):
    a = Instance(unzipped)
    with pytest.raises(FMICallException) as e:
        a.step(0.001)  # doStep before initialisation
    assert e.value.status == fmi2Error
    assert any("fmi2DoStep" in msg and "not allowed" in msg for st, msg in a.log if st >= fmi2Error)
    a.init(n_modes_contact=20, n_modes_messenger=12)
    a.step(0.001)
    assert a.get("x_train") == pytest.approx(2 * 57.0 + V * 0.001)
    a.close()
