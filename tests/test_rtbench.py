"""The real-time runner (orchestrator/rtbench): a short periodic run gives a well-formed rt.json,
and its closed loop (the native catenary and the native pantograph FMU, both through the FMI API)
is the system our master couples: the same contact force, step by step, as the master's run of the
native catenary with the pythonfmu pantograph. That proves the native pantograph in the loop: its
parameters come from fmus/pantograph_lumped/parameters.py and its arithmetic is the numba kernel's.
A run longer than the line's tension section runs on the periodic modal window.
"""

import json

import numpy as np
import pytest

from orchestrator import rtbench
from orchestrator.analysis import results
from orchestrator.cosim import master
from orchestrator.run import ensure_fmus
from fmus.pantograph_lumped.parameters import preset

SECONDS = 1.0


@pytest.fixture(scope="module")
def rt_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("rt")
    res = rtbench.run(SECONDS, out, trace=True)
    return out, res


def test_rt_json_is_well_formed_and_plausible(rt_run):
    out, res = rt_run
    on_disk = json.loads((out / "rt.json").read_text())
    assert on_disk == json.loads(json.dumps(res))
    assert res["status"] == "completed"
    assert res["steps"] == round(SECONDS / 0.5e-3)
    assert res["period_us"] == pytest.approx(500.0)
    for key in ("compute_us", "wakeup_us"):
        q = res[key]
        assert list(q) == ["p50", "p99", "p99_9", "p99_99", "max"]
        vals = [q[k] for k in q]
        assert all(np.isfinite(vals)) and vals == sorted(vals), (key, q)  # percentiles ascend to the max
        assert vals[0] >= 0.0
    # a step does real work (a doStep of a 190-mode model) but far less than a second
    assert 0.5 < res["compute_us"]["p50"] < 500.0
    assert 0 <= res["missed_deadlines"] <= res["steps"]
    # a step whose wake-up or compute alone exceeds the period cannot meet its deadline
    assert res["missed_deadlines"] >= max(res["steps_with_wakeup_over_budget"], res["steps_with_compute_over_budget"])
    for what in ("mlockall", "sched_fifo", "cpu_affinity"):
        p = res["permitted"]
        assert isinstance(p[what], bool)
        assert p[what] or p[what + "_error"], f"{what} refused without saying why"
    assert res["machine"]["uname"].startswith("Linux") and res["machine"]["cpu_model"]
    assert (out / "rt_hist.png").stat().st_size > 1000
    # the real-time schedule: the run took at least its simulated time (a free-running one takes ~0.02 of it)
    assert res["seconds"] == pytest.approx(SECONDS)
    assert res["wall_s"] >= SECONDS


def test_closed_loop_force_equals_the_masters_coupled_run(rt_run, tmp_path):
    out, _ = rt_run
    tr = rtbench.read_trace(out)
    sc = rtbench.scenario(seconds=SECONDS)
    fmus = ensure_fmus(sc)
    full = []  # the pantograph's force at full precision, read before each step (after the previous one)

    def inject(step, slaves):
        pan = slaves[1]
        full.append(pan.fmu.getReal([pan.vars["strip[1].force"].valueReference])[0])

    rep = master.run(sc, fmus, out=tmp_path / "master", progress=False, inject=inject)
    assert rep.ok, rep.reason
    d = results.read(tmp_path / "master")
    F_master = d["pantograph1.strip[1].force"][1:]
    F_rt = tr["contact[1].force"]
    assert F_rt.shape == F_master.shape
    np.testing.assert_allclose(tr["time"], d["time"][1:], rtol=0, atol=1e-12)
    # the pantograph is pressed on the wire and the force moves with the span: a real loop, not a constant
    mean = preset("3mass-hs").uplift(sc.speed)
    assert abs(F_rt.mean() - mean) < 0.1 * mean and F_rt.std() > 1.0
    # the same arithmetic: equal to the bit at full precision (steps 1 .. n-1; the last is read by no hook) ...
    np.testing.assert_array_equal(F_rt[:-1], np.array(full[1:]))
    # ... and to the 10 significant digits of the master's CSV over the whole run
    scale = np.max(np.abs(F_master))
    assert np.max(np.abs(F_rt - F_master)) <= 1e-9 * scale
    np.testing.assert_allclose(tr["contact[1].z"], d["catenary.contact[1].z"][1:], rtol=0,
                               atol=1e-9 * np.max(np.abs(d["catenary.contact[1].z"])))


@pytest.mark.parametrize("argv, start", [(["--seconds", "-1"], "error: --seconds"),
                                         (["--scenario", "two-pantographs"], "error: scenario 'two-pantographs': the runner")])
def test_bad_input_is_one_error_line(capsys, tmp_path, argv, start):
    from orchestrator import cli
    assert cli.main(["rt-bench", "--out", str(tmp_path), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(start), err


def test_pantograph_parameters_come_from_the_python_presets(tmp_path):
    """The runner's pantograph is the native FMU built for the scenario's preset: its constants are
    the Python preset's values, and the runner sets only what the build leaves open."""
    from fmpy import read_model_description
    sc = rtbench.scenario(seconds=0.01)
    sc.pantographs[0].preset = "en50318"
    p = preset("en50318", n_strips=1, step=sc.step_s)
    fmu = rtbench.pantograph_fmu(sc)
    by = {v.name: v for v in read_model_description(str(fmu)).modelVariables}
    assert by["preset"].variability == "constant" and by["preset"].start == "en50318"
    assert [float(by[f"body[{i}].mass"].start) for i in (1, 2)] == list(p.mass)
    assert [float(by[f"body[{i}].stiffness"].start) for i in (1, 2)] == list(p.stiffness)
    assert float(by["static_force"].start) == p.static_force
    path = rtbench.write_input(sc, rtbench.catenary_fmu(sc), tmp_path, steps=20, pantograph=fmu)
    pan = [line.split() for line in path.read_text().splitlines() if line.startswith("pan_") and
           line.split()[0] in ("pan_real", "pan_integer", "pan_boolean", "pan_string")]
    set_names = {next(n for n, v in by.items() if v.valueReference == int(vr)): val for _, vr, val in pan}
    assert set_names == {"extrapolate_wire": "0", "n_strips": "1", "step": repr(sc.step_s)}


def test_two_strips_on_the_native_pantograph_equal_the_masters(tmp_path):
    """Two strips 0.6 m apart on the EN 50318 pantograph, free-running (no deadlines): the strips
    share the uplift at rest (model.head_height_at_rest in C) and each follows its own wire."""
    sc = rtbench.scenario(seconds=0.3)
    sc.pantographs[0].preset = "en50318"
    sc.pantographs[0].n_strips, sc.pantographs[0].strip_spacing_m = 2, 0.6
    res = rtbench.run(0.3, tmp_path / "rt", realtime=False, trace=True, cpu=None, system=sc)
    assert res["realtime"] is False and res["missed_deadlines"] == 0
    tr = rtbench.read_trace(tmp_path / "rt")
    rep = master.run(sc, ensure_fmus(sc), out=tmp_path / "m", progress=False)
    assert rep.ok, rep.reason
    d = results.read(tmp_path / "m")
    for s in (1, 2):
        F = d[f"pantograph1.strip[{s}].force"]
        assert np.max(np.abs(tr[f"contact[{s}].force"] - F[1:])) <= 1e-9 * np.max(np.abs(F)), s
    # at rest the two strips carry the 120 N static force between them
    assert d["pantograph1.strip[1].force"][0] + d["pantograph1.strip[2].force"][0] == pytest.approx(120.0)


# --- runs as long as asked ---------------------------------------------------------------------

def test_the_periodic_modal_catenaries_run_past_the_tension_section_and_the_fe_keeps_the_check():
    from orchestrator.scenario import ScenarioError, check
    sc = rtbench.scenario(seconds=600.0)  # 50 km on a 1.14 km section
    line = sc.line_obj()
    assert sc.x_end > 40 * line.length
    for model in ("modal", "native"):
        assert isinstance(check(sc.with_changes(catenary=model)), list)
    for model in ("fe", "fe-window", "fe-window-native"):
        with pytest.raises(ScenarioError, match=r"x = 50114\.0 m but line 'c270' \(20 spans of 57\.0 m\) must be left "
                                                r"before its last span"):
            check(sc.with_changes(catenary=model))


def test_the_closed_loop_runs_past_the_tension_section(tmp_path):
    """14 s at 300 km/h free-running: the contact point leaves c270's 1.14 km section at about 12.3 s
    and the loop goes on over the repeated spans. Periodic by construction: the same run on a c270
    of 40 spans, which it never leaves, gives the same contact force to the bit."""
    res = rtbench.run(14.0, tmp_path / "rt", realtime=False, trace=True, cpu=None)
    assert res["status"] == "completed" and res["steps"] == 28000
    tr = rtbench.read_trace(tmp_path / "rt")
    sc = rtbench.scenario(seconds=14.0)
    line = sc.line_obj()
    assert tr["x_train"][-1] > line.length + sc.speed  # a second beyond the section's end
    F = tr["contact[1].force"]
    mean = preset("3mass-hs").uplift(sc.speed)
    late = tr["x_train"] > line.length
    assert abs(F[late].mean() - mean) < 0.1 * mean and F[late].std() > 1.0
    long = rtbench.scenario(seconds=14.0)
    long.line, long.line_table = "[line]", {"base": "c270", "n_spans": 40}
    assert long.line_obj().length > tr["x_train"][-1] + 2 * line.span_length
    rtbench.run(14.0, tmp_path / "rt40", realtime=False, trace=True, cpu=None, system=long)
    tr40 = rtbench.read_trace(tmp_path / "rt40")
    np.testing.assert_array_equal(tr40["contact[1].force"], F)
    np.testing.assert_array_equal(tr40["contact[1].z"], tr["contact[1].z"])


# --- a route: the native FE window, the second wire coupled --------------------------------------

def test_the_reference_route_through_overlap_ab_with_the_second_wire_equals_the_masters(tmp_path):
    """en50318-route on fe-window-native from 500 m over section B's entry and overlap AB (3 s,
    free-running): the runner couples contact[1].z2/vz2/force2 with the native pantograph's second
    wire, and its wire-1 contact force is the master's run of the same FMUs' (a strip touching both
    wires: without the second wire the force would differ there)."""
    sc = rtbench.scenario("en50318-route", seconds=3.0, catenary="fe-window-native")
    sc.x_start_m = 500.0
    res = rtbench.run(3.0, tmp_path / "rt", realtime=False, trace=True, cpu=None, system=sc)
    assert res["status"] == "completed" and res["steps"] == 6000
    inp = (tmp_path / "rt" / "input.txt").read_text()
    assert "vr_contact2 1 " in inp and "pan_vr_strip2 1 " in inp
    tr = rtbench.read_trace(tmp_path / "rt")
    rep = master.run(sc, ensure_fmus(sc), out=tmp_path / "m", progress=False)
    assert rep.ok, rep.reason
    d = results.read(tmp_path / "m")
    F2 = d["pantograph1.strip[1].force2"]
    assert np.count_nonzero(F2) > 100  # the strip on both wires in the overlap
    F = d["pantograph1.strip[1].force"]
    assert np.max(np.abs(tr["contact[1].force"] - F[1:])) <= 1e-9 * np.max(np.abs(F))


def test_rt_bench_refuses_a_catenary_that_is_not_native():
    with pytest.raises(rtbench.RtBenchError, match=r"--catenary = 'fe-window': the runner loads native FMUs only; "
                                                   r"known: native, fe-window-native"):
        rtbench.scenario("en50318-route", seconds=1.0, catenary="fe-window")
