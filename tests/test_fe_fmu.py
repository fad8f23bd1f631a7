"""catenary_fe.fmu end to end through fmpy: validation and the shared port contract, the default
experiment, parity with the model used directly (with a line override and an FE parameter), FMU
state, and the error paths (fmi2Error with a log message that says what and why)."""

from __future__ import annotations


import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException

from fmus.catenary_fe.model import FECatenary
from fmus.common.fe.parameters import FEParameters
from fmus.common.line import preset
from fmus.common.ports import MAX_WIRE_HEIGHT, catenary_ports, catenary_route_ports, static_force_ports

from fmu_instance import Instance, fmu_fixtures

V = 300 / 3.6


fmu, unzipped = fmu_fixtures("catenary_fe")


def test_model_description_adds_the_fe_parameters_after_the_shared_ports(fmu):
    # validation and the shared ports' attributes: tests/test_fmu_contract.py
    md = read_model_description(str(fmu))
    assert md.modelName == "catenary_fe"
    names = [v.name for v in md.modelVariables]
    shared = [p.name for p in catenary_ports()]
    assert names[:len(shared)] == shared
    assert names[len(shared):] == ["element_length", "n_spans", "newmark_gamma"] + [p.name for p in static_force_ports()] \
        + [p.name for p in catenary_route_ports()]


def test_default_experiment_is_a_constant_force_on_c270(fmu):
    res = simulate_fmu(str(fmu), output_interval=0.01)
    t = res["time"]
    assert t[-1] == pytest.approx(5.0)
    np.testing.assert_allclose(res["x_train"], 2 * 57.0 + V * t, rtol=1e-12)
    z = res["contact[1].z"][t > 0.5]
    assert 0.01 < z.mean() < 0.06 and z.min() > 0  # tens of mm of uplift under 120 N
    assert res["uplift_support"].max() > 0.002
    assert len(np.unique(res["x_support"])) >= 7  # the nearest support follows the force along the line


def test_fmu_gives_the_same_numbers_as_the_model(fmu):
    start = {"line": "en50318", "contact[1].force": 150.0, "speed": 250 / 3.6, "contact_wire.tension": 22000.0,
             "element_length": 0.5, "n_spans": 6, "x_start": 70.0}
    res = simulate_fmu(str(fmu), stop_time=1.0, output_interval=0.005, start_values=start)
    line = preset("en50318").with_overrides(**{"contact_wire.tension": 22000.0, "n_spans": 6})
    m = FECatenary(line, FEParameters(element_length=0.5), x_start=70.0)
    z, up, ns = [m.outputs()["contact[1].z"]], [0.0], [0]
    for _ in range(len(res) - 1):
        m.advance(0.005, 250 / 3.6, [150.0])
        o = m.outputs()
        z.append(o["contact[1].z"])
        up.append(o["uplift_support"])
        ns.append(o["n_slack"])
    np.testing.assert_allclose(res["contact[1].z"], z, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(res["uplift_support"], up, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(res["n_slack"], ns)


def test_fmu_state_restores_the_model_arrays(unzipped):
    a = Instance(unzipped)
    try:
        a.init(line="en50318", element_length=1.0, n_spans=5)
        for _ in range(20):
            a.step(0.005)
        first, again = a.again_from_state("contact[1].z", steps=20)
        assert again == first
    finally:
        a.close()


def test_speed_above_the_wave_speed_is_an_fmi_error_with_reason(unzipped):
    a = Instance(unzipped)
    try:
        a.init(line="en50318", element_length=1.0, n_spans=5)
        a.setv("speed", 130.0)
        with pytest.raises(FMICallException):
            a.step(0.001)
        assert "wave speed" in a.errors() and "130" in a.errors()
    finally:
        a.close()


def test_bad_parameter_is_an_fmi_error_naming_it(unzipped):
    a = Instance(unzipped)
    try:
        with pytest.raises(FMICallException):
            a.init(line="en50318", element_length=-0.25)
        assert "element_length" in a.errors()
    finally:
        a.close()


def test_run_into_the_last_span_is_an_fmi_error(unzipped):
    a = Instance(unzipped)
    try:
        a.init(line="en50318", element_length=1.0, n_spans=4, x_start=170.0)  # last span from 180 m
        a.setv("speed", 100.0)
        a.step(0.05)
        with pytest.raises(FMICallException):
            a.step(0.1)
        assert "last span" in a.errors()
    finally:
        a.close()


# --- on a route (the route parameter: fmus/catenary_fe/route_model.py) ----------------------------------

def test_fmu_on_a_route_gives_the_same_numbers_as_the_model_with_both_wires(unzipped):
    from fmus.catenary_fe.route_model import FERouteCatenary

    a = Instance(unzipped)
    try:
        # in overlap AB from 640 m: B in running is wire 1, A rising to +0.15 m at 660 m wire 2
        a.init(route="en50318-3sections", element_length=1.0, x_start=640.0, speed=V)
        m = FERouteCatenary("en50318-3sections", FEParameters(element_length=1.0), x_start=640.0, speed=V)
        m.outputs()
        for i in range(40):
            a.setv("contact[1].force", 120.0)
            a.setv("contact[1].force2", 30.0)
            a.step(0.005)
            m.advance(0.005, V, [120.0], [30.0])
            o = m.outputs()
            for name in ("contact[1].z", "contact[1].vz", "contact[1].z2", "contact[1].vz2", "uplift_support"):
                assert a.get(name) == pytest.approx(o[name], rel=1e-12, abs=1e-15), (i, name)
        assert a.get("contact[1].z2") < 1.0 and a.get("contact[2].z2") == MAX_WIRE_HEIGHT
        first, again = a.again_from_state("contact[1].z2")  # the state restores the run
        assert again == first
    finally:
        a.close()


def test_fmu_on_a_stitched_route_gives_the_models_numbers_and_restores_its_state(unzipped):
    from fmus.catenary_fe.route_model import FERouteCatenary

    a = Instance(unzipped)
    try:
        # under a stitched support at 300 m: the state holds the stitch wires' own dofs beside the 4 per node
        a.init(route="en50318-stitched", element_length=1.0, x_start=290.0, speed=V)
        m = FERouteCatenary("en50318-stitched", FEParameters(element_length=1.0), x_start=290.0, speed=V)
        assert m.u.size % 4 != 0
        m.outputs()
        for i in range(20):
            a.setv("contact[1].force", 150.0)
            a.step(0.005)
            m.advance(0.005, V, [150.0])
            assert a.get("contact[1].z") == pytest.approx(m.outputs()["contact[1].z"], rel=1e-12, abs=1e-15), i
        first, again = a.again_from_state("contact[1].z")  # the state restores the run
        assert again == first
    finally:
        a.close()


def test_fmu_on_a_line_reaches_no_second_wire(unzipped):
    a = Instance(unzipped)
    try:
        a.init(line="en50318", element_length=1.0, n_spans=5)
        a.step(0.005)
        assert [a.get(f"contact[{k}].z2") for k in (1, 2)] == [MAX_WIRE_HEIGHT] * 2
        assert a.get("contact[1].vz2") == 0.0
    finally:
        a.close()


def test_fmu_on_a_route_refuses_line_overrides_naming_them(unzipped):
    a = Instance(unzipped)
    try:
        with pytest.raises(FMICallException):
            a.init(route="en50318-3sections", n_spans=5)
        assert "route = 'en50318-3sections' with n_spans set" in a.errors()
    finally:
        a.close()
