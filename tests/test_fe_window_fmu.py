"""catenary_fe_window.fmu end to end, and the window's agreement with the full FE on a coupled run.

FMU: validation and the shared port contract, the default experiment alone, parity with the
model used directly (a line override and the window parameters set), FMU state across a shift,
refusals as fmi2Error with the reason. Coupled: the 3-mass pantograph on C270 at 300 km/h with the
recommended window against the full FE (catenary_fe), models coupled in Python as the master
couples the FMUs (Gauss-Seidel), and a short run through the master with the scenario word."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException

from fmus.catenary_fe.model import FECatenary
from fmus.common.fe.parameters import FEParameters
from fmus.catenary_fe_window.model import FEWindowCatenary
from fmus.catenary_fe_window.parameters import WindowParameters
from fmus.common.line import preset
from fmus.common.ports import MAX_WIRE_HEIGHT, catenary_ports, catenary_route_ports

from fmu_instance import Instance, fmu_fixtures, step_times_in_a_fresh_process

V = 300 / 3.6
L = 57.0
H = 0.5e-3


fmu, unzipped = fmu_fixtures("catenary_fe_window")


def test_model_description_adds_the_window_parameters_after_the_shared_ports(fmu):
    # validation and the shared ports' attributes: tests/test_fmu_contract.py
    md = read_model_description(str(fmu))
    assert md.modelName == "catenary_fe_window"
    names = [v.name for v in md.modelVariables]
    shared = [p.name for p in catenary_ports()]
    assert names[:len(shared)] == shared
    assert names[len(shared):] == ["window_spans", "spans_ahead", "element_length", "n_spans", "newmark_gamma"] \
        + [p.name for p in catenary_route_ports()]


def test_default_experiment_runs_alone_and_shifts_along_c270(fmu):
    res = simulate_fmu(str(fmu), output_interval=0.01)
    t = res["time"]
    assert t[-1] == pytest.approx(5.0)
    np.testing.assert_allclose(res["x_train"], 2 * L + V * t, rtol=1e-12)
    z = res["contact[1].z"][t > 0.5]
    assert 0.01 < z.mean() < 0.06 and z.min() > 0
    assert len(np.unique(res["x_support"])) >= 7


def test_fmu_gives_the_same_numbers_as_the_model(fmu):
    start = {"line": "en50318", "contact[1].force": 150.0, "speed": 250 / 3.6, "contact_wire.tension": 22000.0,
             "element_length": 1.0, "n_spans": 8, "x_start": 70.0, "window_spans": 4, "spans_ahead": 1}
    res = simulate_fmu(str(fmu), stop_time=3.0, output_interval=0.005, start_values=start)
    line = preset("en50318").with_overrides(**{"contact_wire.tension": 22000.0, "n_spans": 8})
    m = FEWindowCatenary(line, FEParameters(element_length=1.0), WindowParameters(window_spans=4, spans_ahead=1),
                         x_start=70.0)
    z, up = [m.outputs()["contact[1].z"]], [0.0]
    for _ in range(len(res) - 1):
        m.advance(0.005, 250 / 3.6, [150.0])
        z.append(m.outputs()["contact[1].z"])
        up.append(m.outputs()["uplift_support"])
    assert m.shifts >= 2
    np.testing.assert_allclose(res["contact[1].z"], z, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(res["uplift_support"], up, rtol=1e-12, atol=1e-15)


def test_fmu_state_restores_the_window_across_a_shift(unzipped):
    a = Instance(unzipped)
    try:
        a.init(line="en50318", element_length=1.0, n_spans=8, window_spans=3, spans_ahead=1, x_start=115.0)
        for _ in range(10):
            a.step(0.005)
        state = a.fmu.getFMUstate()
        t0 = a.t
        for _ in range(40):  # 0.2 s at 300 km/h: past the support at 120 m, the window shifts
            a.step(0.005)
        z1 = a.get("contact[1].z")
        a.fmu.setFMUstate(state)
        a.t = t0
        for _ in range(40):
            a.step(0.005)
        assert a.get("contact[1].z") == z1
        a.fmu.freeFMUstate(state)
    finally:
        a.close()


def test_first_step_is_not_slower_than_the_others(fmu):
    """In a fresh process (kernels not yet loaded): the first doStep within 20 times the median of the
    next 100, or under 5 ms. The window is placed so that it shifts in the first step (a support 1 mm
    ahead), so the shift kernels run too. Measured (1 m elements): first step 0.2-0.3 ms, median 35 us;
    with the kernels loaded in the first doStep instead (numba's cache warm), 33 ms."""
    times = step_times_in_a_fresh_process(fmu, {"element_length": 1.0, "x_start": 5 * L - 1e-3})
    first, median = times[0], float(np.median(times[1:]))
    assert first < 20 * median or first < 5e-3, (first, median)


@pytest.mark.parametrize("params, words", [
    (dict(window_spans=9), ("window_spans = 9", "3..7")),
    (dict(window_spans=5, spans_ahead=5), ("spans_ahead = 5",)),
    (dict(n_spans=4, window_spans=5), ("window_spans = 5", "4 spans")),
])
def test_bad_window_is_an_fmi_error_naming_it(unzipped, params, words):
    a = Instance(unzipped)
    try:
        with pytest.raises(FMICallException):
            a.init(line="c270", element_length=1.0, **params)
        for w in words:
            assert w in a.errors()
    finally:
        a.close()


def test_a_trailing_pantograph_200_m_behind_grows_the_window_and_the_log_says_so(unzipped):
    """C270, 7 spans with 3 ahead, contact points 200 m apart: the window grows behind by ceil(200 / 57) = 4 spans."""
    a = Instance(unzipped)
    try:
        a.init(line="c270", element_length=1.0, n_contacts=2, x_start=400.0, **{"contact[2].offset": -200.0})
        a.step(5e-3)
        assert a.get("contact[2].x") == pytest.approx(200.0 + V * 5e-3)
        assert any("window of 11 spans = 7 + 4 for the contact points' spread" in m for _, m in a.log), a.log
    finally:
        a.close()


# --- agreement with the full FE on a coupled run ------------------------------------------------

def coupled_force(cat, x_end):
    from fmus.pantograph_lumped.model import LumpedPantograph
    from fmus.pantograph_lumped.parameters import preset as pantograph

    o = cat.outputs()
    pan = LumpedPantograph(pantograph("3mass-hs"), z_wire=[o["contact[1].z"]], speed=V)
    n = int(math.ceil((x_end - cat.x_train) / V / H - 1e-6))
    force, x = np.empty(n), np.empty(n)
    f = [float(pan.force[0])]
    for i in range(n):
        cat.advance(H, V, f)
        o = cat.outputs()
        pan.advance(1, [o["contact[1].z"]], [o["contact[1].vz"]], V)
        f[0] = force[i] = float(pan.force[0])
        x[i] = o["contact[1].x"]
    return force, x


def test_recommended_window_agrees_with_the_full_fe_on_a_coupled_run():
    """C270 (16-span section), 3mass-hs, 300 km/h, 1 m elements (the FE's statistics are converged there
    to 0.1 %), start 2 spans in, statistics over spans 4-10. Measured differences of the default window
    (7 spans, 3 ahead) to the full FE: mean -0.03 %, std -0.06 %, 0-2 Hz -0.90 %, 7-18 Hz -0.06 %,
    max and min 0.00 %. Bounds: 0.25 % on mean, std, 7-18 Hz, max, min; 1.5 % on 0-2 Hz."""
    from orchestrator.analysis.stats import force_stats

    line = preset("c270").with_overrides(n_spans=16)
    fe = FEParameters(element_length=1.0)
    stats = {}
    for name, cat in (("fe", FECatenary(line, fe, x_start=2 * L, speed=V)),
                      ("window", FEWindowCatenary(line, fe, WindowParameters(), x_start=2 * L, speed=V))):
        force, x = coupled_force(cat, 10 * L)
        stats[name] = force_stats(force, 1 / H, (x >= 4 * L) & (x <= 10 * L)).as_dict()
    assert cat.shifts >= 4
    d = {k: stats["window"][k] / stats["fe"][k] - 1 for k in ("mean_N", "std_N", "rms_7_18_N", "max_N", "min_N",
                                                            "rms_0_2_N")}
    for k in ("mean_N", "std_N", "rms_7_18_N", "max_N", "min_N"):
        assert abs(d[k]) < 0.0025, d
    assert abs(d["rms_0_2_N"]) < 0.015, d


def test_the_windows_default_element_length_is_converged_to_the_full_fe():
    """The paper run (C270, 20 spans, 3mass-hs, 300 km/h, 114 -> 912 m, statistics over 228 - 912 m): the
    default window (7 spans, 3 ahead, ELEMENT_LENGTH = 0.5 m) and the full FE at 0.5 m, each against the full
    FE at its 0.25 m, in std and the 0-2, 7-18, 0-20 Hz r.m.s. Measured (bench_fe_window.py --convergence):
    window +0.17 / +0.23 / +0.00 / +0.17 %, full FE +0.21 / +0.05 / +0.29 / +0.21 %. Bound: half the
    window's 1 % goal in every band (the other half the margin for runs the choice was not made on), the
    rule ELEMENT_LENGTH was chosen by; the halving from 0.5 to 0.25 m moves the FE less than the bound."""
    from fmus.catenary_fe_window.parameters import ELEMENT_LENGTH, default_fe
    from orchestrator.analysis.stats import force_stats

    line = preset("c270")
    assert default_fe().element_length == ELEMENT_LENGTH == 0.5
    assert FEWindowCatenary("c270").params.element_length == ELEMENT_LENGTH
    stats = {}
    for name, cat in (("fe 0.25", FECatenary(line, FEParameters(element_length=0.25), x_start=2 * L, speed=V)),
                      ("fe 0.5", FECatenary(line, FEParameters(element_length=0.5), x_start=2 * L, speed=V)),
                      ("window", FEWindowCatenary(line, None, WindowParameters(), x_start=2 * L, speed=V))):
        force, x = coupled_force(cat, 16 * L)
        stats[name] = force_stats(force, 1 / H, (x >= 4 * L) & (x <= 16 * L)).as_dict()
    assert cat.params.element_length == ELEMENT_LENGTH and cat.shifts >= 10
    for name in ("window", "fe 0.5"):
        d = {k: 100 * (stats[name][k] / stats["fe 0.25"][k] - 1) for k in ("std_N", "rms_0_2_N", "rms_7_18_N",
                                                                            "rms_0_20_N")}
        assert max(abs(v) for v in d.values()) <= 0.5, (name, d)


def test_scenario_word_fe_window_runs_through_the_master(tmp_path, fmu):
    from orchestrator.run import run_scenario
    from orchestrator.scenario import Pantograph, Scenario

    sc = Scenario(name="fe-window", catenary_model="fe-window", line="c270", pantographs=[Pantograph()],
                  catenary_parameters={"element_length": 1.0}, x_start_m=2 * L, x_end_m=4 * L,
                  analysis_from_m=3 * L, analysis_to_m=4 * L, plots=False)
    res = run_scenario(sc, tmp_path / "run", progress=False)
    assert res.report.ok, res.report.reason
    assert 120 < res.stats["pantograph1"]["mean_N"] < 200


def test_scenario_check_keeps_fe_window_runs_off_the_last_span():
    from orchestrator.scenario import Pantograph, Scenario, ScenarioError, check

    sc = Scenario(name="long", catenary_model="fe-window", line="c270", pantographs=[Pantograph()],
                  x_start_m=2 * L, x_end_m=19.5 * L, plots=False)
    with pytest.raises(ScenarioError, match="before its last span"):
        check(sc)
    assert sc.catenary_fmu_name == "catenary_fe_window"


# --- on a route (a window per section under the pantograph: route_model.py) ---------------------------

def test_fmu_on_a_route_gives_the_route_windows_numbers_and_restores_its_state(unzipped):
    from fmus.catenary_fe_window.route_model import FERouteWindowCatenary

    a = Instance(unzipped)
    try:
        # from 520 m in section A into overlap AB: section B enters at 540 m
        a.init(route="en50318-3sections", element_length=1.0, window_spans=5, spans_ahead=2, x_start=520.0, speed=V)
        m = FERouteWindowCatenary("en50318-3sections", FEParameters(element_length=1.0),
                                  WindowParameters(window_spans=5, spans_ahead=2), x_start=520.0, speed=V)
        m.outputs()
        for i in range(60):
            o = m.outputs()
            f2 = 30.0 if o["contact[1].z2"] < MAX_WIRE_HEIGHT else 0.0
            a.setv("contact[1].force", 120.0)
            a.setv("contact[1].force2", f2)
            a.step(0.005)
            m.advance(0.005, V, [120.0], [f2])
            o = m.outputs()
            for name in ("contact[1].z", "contact[1].vz", "contact[1].z2", "contact[1].vz2", "uplift_support"):
                assert a.get(name) == pytest.approx(o[name], rel=1e-12, abs=1e-15), (i, name)
        assert sorted(m.windows) == [0, 1] and a.get("contact[1].z2") < 1.0
        first, again = a.again_from_state("contact[1].z2")  # the state restores the run
        assert again == first
    finally:
        a.close()
