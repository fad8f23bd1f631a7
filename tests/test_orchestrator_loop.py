"""The master's one stepping loop (orchestrator/cosim/stepper.py, loop_kernels.py) and a study's record.

A study run (`run_scenario(..., loop="fast")`, master.run(record="statistics")) records only the
statistics' columns, the same values to the bit as the full record (the master's record is
float64, as the FMUs give them): on the default scenario with the native catenary (and the
pythonfmu modal one), under both coupling schemes; its stats.json and spectra.json are the full
run's; two pantographs and two strips map to their contacts; a signal (SIGINT, SIGTERM) stops the
run between blocks of steps with every completed step kept and run.json saying why; an FMU's
refusal and an undeclared parameter stop the run with the master's message; an FMU error inside a
block of steps keeps every step before it.
"""

import json
import os
import signal

import numpy as np
import pytest

from orchestrator import scenario
from orchestrator.analysis import results, stats
from orchestrator.cosim import master
from orchestrator.study import jobs
from orchestrator.run import ensure_fmus, run_scenario


def _scenario(coupling="gauss-seidel", seconds=0.3, catenary="native"):
    sc = scenario.load("default").with_changes(catenary=catenary, coupling=coupling)
    sc.duration_s, sc.x_end_m = seconds, None
    sc.analysis_from_m = sc.analysis_to_m = None
    return sc


@pytest.fixture(scope="module")
def fmus():
    return ensure_fmus(_scenario())


def _study(sc, fmus, out, **kw):
    """A study's run (only the statistics' columns) and its record."""
    rep = master.run(sc, fmus, out=out, progress=False, record="statistics", overwrite=True, **kw)
    return rep, results.read(out)


@pytest.mark.parametrize("catenary, coupling", [("native", "gauss-seidel"), ("native", "jacobi"),
                                                ("modal", "gauss-seidel")])
def test_a_studys_record_is_the_full_records_columns(tmp_path, catenary, coupling):
    sc = _scenario(coupling, catenary=catenary)  # modal: a pythonfmu catenary, Python inside both FMUs
    fmus = ensure_fmus(sc)
    rep, fast = _study(sc, fmus, tmp_path / "f")
    assert rep.ok, rep.reason
    assert rep.steps == sc.n_steps == 600
    ref_rep = master.run(sc, fmus, out=tmp_path / "m", progress=False)
    assert ref_rep.ok, ref_rep.reason
    ref = results.read(tmp_path / "m")
    assert fast.dtype.names[0] == "time" and len(fast.dtype.names) < len(ref.dtype.names)
    assert set(fast.dtype.names) >= {"x_train", "catenary.uplift_support", "pantograph1.strip[1].force"}
    assert len(fast) == len(ref) == sc.n_steps + 1
    for name in fast.dtype.names:
        np.testing.assert_array_equal(fast[name], ref[name], err_msg=name)
    assert fast["pantograph1.strip[1].force"].std() > 1.0  # a dynamic run, not a constant
    assert results.read_meta(tmp_path / "f")["recorded"] == "statistics"


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_a_recorded_input_is_the_fmus_own_value_of_it(tmp_path, fmus, coupling):
    """Inputs are recorded as the loop set them (a linked one) or as read at t = 0 (one the loop never
    sets, the speed): every row equals what the FMU itself returns for each input after that step,
    read through fmpy between the steps (the native catenary and the pythonfmu pantograph)."""
    sc = _scenario(coupling, seconds=0.05)
    seen = []

    def inject(step, insts):
        values = {}
        for inst in insts:
            for n, v in inst.vars.items():
                if v.causality == "input" and v.type in ("Real", "Integer", "Boolean"):
                    get = {"Real": inst.fmu.getReal, "Integer": inst.fmu.getInteger, "Boolean": inst.fmu.getBoolean}
                    values[f"{inst.role}.{n}"] = float(get[v.type]([v.valueReference])[0])
        seen.append(values)

    rep = master.run(sc, fmus, out=tmp_path / "r", progress=False, inject=inject)
    assert rep.ok, rep.reason
    rec = results.read(tmp_path / "r")
    inputs = [c for c in rec.dtype.names if c in seen[0]]
    assert {"catenary.speed", "catenary.contact[1].force", "pantograph1.speed", "pantograph1.strip[1].z_wire",
            "pantograph1.strip[1].vz_wire"} <= set(inputs), inputs
    assert len(seen) == sc.n_steps and len(rec) == sc.n_steps + 1
    for c in inputs:
        fmu = np.array([v[c] for v in seen])
        assert fmu.tobytes() == rec[c][:-1].tobytes(), c  # row s: after step s - 1, as seen before step s
    assert np.ptp(rec["pantograph1.strip[1].z_wire"]) > 0 and np.ptp(rec["catenary.contact[1].force"]) > 0


def test_record_every_and_interruption(tmp_path, fmus):
    sc = _scenario()
    sc.record_every = 7
    _, full = _study(_scenario(), fmus, tmp_path / "full")
    _, thin = _study(sc, fmus, tmp_path / "thin")
    # rows at steps 0, 7, 14, ... and the last step
    steps = np.rint(thin["time"] / sc.step_s).astype(int)
    assert list(steps[:3]) == [0, 7, 14] and steps[-1] == sc.n_steps
    np.testing.assert_array_equal(thin["pantograph1.strip[1].force"], full["pantograph1.strip[1].force"][steps])
    cut, d = _study(_scenario(), fmus, tmp_path / "cut", stop_at_step=123)
    assert cut.status == "interrupted" and cut.steps == 123 and len(d) == 124
    np.testing.assert_array_equal(d["pantograph1.strip[1].force"], full["pantograph1.strip[1].force"][:124])


def test_an_fmu_error_stops_the_run_and_names_the_call(tmp_path, fmus):
    sc = _scenario()
    # a pantograph step the FMU refuses at initialisation: the system cannot start
    sc.pantographs[0].parameters = {"step": 0.3}
    with pytest.raises(master.MasterError, match="pantograph1"):
        _study(sc, fmus, tmp_path / "f")


def _two_pantographs(rear_m: float) -> scenario.Scenario:
    sc = _scenario(seconds=0.5)
    sc.pantographs = [scenario.Pantograph(n_strips=2, strip_spacing_m=0.6),
                      scenario.Pantograph(position_m=rear_m, preset="en50318")]
    sc.analysis_from_m, sc.analysis_to_m = 115.0, 134.0
    return sc


def test_two_pantographs_and_two_strips_map_to_their_contacts(tmp_path, fmus):
    sc = _two_pantographs(-20.0)
    rep, fast = _study(sc, fmus, tmp_path / "f")
    assert rep.ok, rep.reason
    ref_rep = master.run(sc, fmus, out=tmp_path / "m", progress=False)
    assert ref_rep.ok, ref_rep.reason
    ref = results.read(tmp_path / "m")
    names = fast.dtype.names
    assert "pantograph1.strip[2].force" in names and "pantograph2.strip[1].force" in names
    for name in names:
        np.testing.assert_array_equal(fast[name], ref[name], err_msg=name)
    # the two pantographs press differently (3mass-hs 157 N, en50318 120 N at t = 0)
    assert fast["pantograph2.strip[1].force"][0] == pytest.approx(120.0)


def test_the_fmus_own_refusal_reaches_the_message(tmp_path, fmus):
    # 30.3 m between the first and the last contact: more than the 3-span window's central part
    sc = _two_pantographs(-30.0)
    sc.analysis_to_m = 125.0
    with pytest.raises(master.MasterError, match="contact offsets spread over 30.3 m"):
        _study(sc, fmus, tmp_path / "f")


def test_an_undeclared_parameter_is_refused(tmp_path, fmus):
    sc = _scenario()
    sc.pantographs[0].parameters = {"no_such_parameter": 1.0}
    with pytest.raises(master.MasterError, match="does not declare a parameter of that name"):
        _study(sc, fmus, tmp_path / "f")


def test_interruption_keeps_every_step_and_run_json_says_so(tmp_path, fmus, monkeypatch):
    _, full = _study(_scenario(), fmus, tmp_path / "full")
    cut, disk = _study(_scenario(), fmus, tmp_path / "int", stop_at_step=123)
    assert cut.status == "interrupted" and cut.steps == 123 and cut.exit_code == 128 + signal.SIGINT
    meta = results.read_meta(tmp_path / "int")
    assert meta["status"] == "interrupted" and meta["rows"] == 124
    assert meta["stopped_at"]["step"] == 123 and "SIGINT" in meta["reason"] and "123 steps kept" in meta["reason"]
    for name in disk.dtype.names:
        np.testing.assert_array_equal(disk[name], full[name][:124], err_msg=name)
    # a real SIGTERM, raised during the third block of steps: the run ends after that block
    blocks = []
    run = master.Stepper.run

    def run_and_signal(self, step0, n, *args):
        out = run(self, step0, min(n, 100), *args)
        blocks.append(out[0])
        if len(blocks) == 3:
            os.kill(os.getpid(), signal.SIGTERM)
        return out

    monkeypatch.setattr(master.Stepper, "run", run_and_signal)
    term, d = _study(_scenario(), fmus, tmp_path / "term")
    done = sum(blocks)
    assert len(blocks) == 3 and 3 <= done <= 300
    assert term.status == "interrupted" and term.steps == done and term.exit_code == 128 + signal.SIGTERM
    meta = results.read_meta(tmp_path / "term")
    assert meta["status"] == "interrupted" and "SIGTERM" in meta["reason"] and meta["rows"] == done + 1
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # the handler is put back
    np.testing.assert_array_equal(d["pantograph1.strip[1].force"], full["pantograph1.strip[1].force"][:done + 1])


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_a_study_runs_statistics_are_the_full_runs(tmp_path, fmus, coupling):
    sc = _scenario(coupling, seconds=1.0)
    run_scenario(sc, tmp_path / "m", plots=False, progress=False, fmus=fmus, loop="master")
    assert results.read_meta(tmp_path / "m")["recorded"] == "all"
    # the sweep's job, as a worker runs it: only the statistics' columns
    job = jobs.scenario_job(sc.to_dict(), str(tmp_path / "f"), {k: str(v) for k, v in fmus.items()}, source=sc.source)
    assert results.read_meta(tmp_path / "f")["recorded"] == "statistics"
    assert job["stats"]["pantograph1"]["mean_N"] > 100.0  # a pressed pantograph, not an empty table
    assert json.loads(json.dumps(job["stats"])) == json.loads((tmp_path / "m" / "stats.json").read_text())
    for name in ("stats.json", "spectra.json"):  # bit for bit
        assert json.loads((tmp_path / "f" / name).read_text()) == json.loads((tmp_path / "m" / name).read_text())
    ours = stats.analyse(results.read(tmp_path / "f"), results.read_meta(tmp_path / "f"))
    assert ours["pantograph1"]["mean_N"] == job["stats"]["pantograph1"]["mean_N"]


def test_realtime_paces_the_one_loop(tmp_path, fmus):
    sc = _scenario(seconds=0.05)
    res = run_scenario(sc, tmp_path / "rt", realtime=True, plots=False, progress=False, fmus=fmus, loop="fast")
    assert res.report.ok
    meta = results.read_meta(tmp_path / "rt")
    assert meta["realtime"]["steps"] == sc.n_steps
    # paced: the wall time is at least the simulated time
    assert res.report.wall_s >= sc.n_steps * sc.step_s


def test_an_fmu_error_half_way_keeps_the_steps(tmp_path):
    from test_orchestrator_master import _scenario as double  # the test doubles: a wire failing at 0.25 s

    sc = double(duration=0.5, wire_params={"fail_at": 0.25})
    rep = master.run(sc, {}, out=tmp_path / "m", progress=False)  # the failing step inside a block of steps
    one = master.run(sc, {}, out=tmp_path / "one", progress=False, inject=lambda step, insts: None)  # step by step
    assert rep.status == one.status == "error" and one.steps == rep.steps == 499
    assert one.reason == rep.reason and "fail_at = 0.25 s reached" in rep.reason  # the FMU's own message
    meta = results.read_meta(tmp_path / "m")
    assert meta["status"] == "error" and meta["stopped_at"]["step"] == 499 and meta["rows"] == 500
    ref, disk = results.read(tmp_path / "one"), results.read(tmp_path / "m")
    for name in disk.dtype.names:
        np.testing.assert_array_equal(disk[name], ref[name], err_msg=name)
