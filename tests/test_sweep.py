"""`catenary-hil sweep` (orchestrator.study.sweep, orchestrator.analysis.envelope): key paths into the scenario,
seeded Monte Carlo draws, every bad key refused before anything runs, and real studies of the
EN 50318 case over a short section (FE catenary, 1.2-2.2 s simulated a run): the runs table with
one row per run and the contact force spreading with speed, a study killed in a subprocess and
resumed without redoing its finished runs, the same study on a Dask scheduler and worker started
by hand on 127.0.0.1, a failed run recorded with its reason, the acceptance envelope's verdicts."""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from orchestrator import cli
from orchestrator.analysis import envelope, results
from orchestrator.study import sweep

SPEEDS = [200.0, 250.0, 300.0, 350.0]
QUICK = f'''
name = "quick"
base = "en50318-300"
[set]
"run.x_end_m" = 120.0
"analysis.x_from_m" = 40.0
"analysis.x_to_m" = 120.0
"outputs.plots" = false
[grid]
"run.speed_kmh" = {SPEEDS}
'''


def _study(tmp_path: Path, text: str, name: str = "study.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _completed(out: Path) -> list[Path]:
    done = []
    for rec in (out / "runs").glob("*/job.json"):
        try:
            if '"status": "completed"' in rec.read_text():
                done.append(rec.parent)
        except FileNotFoundError:
            pass
    return done


# --- key paths and draws ---------------------------------------------------------------------

def test_key_paths_reach_tables_arrays_and_quoted_names():
    assert sweep.parse_key('catenary.parameters."contact_wire.tension"') == ["catenary", "parameters",
                                                                            "contact_wire.tension"]
    assert sweep.parse_key("pantograph[2].parameters.static_force") == ["pantograph", 1, "parameters", "static_force"]
    d = {"run": {"speed_kmh": 300.0}, "pantograph": [{"preset": "a"}, {"preset": "b"}]}
    sweep.apply(d, "run.speed_kmh", 250.0)
    sweep.apply(d, "pantograph[2].parameters.static_force", 90.0)
    sweep.apply(d, 'catenary.parameters."contact_wire.tension"', 2.0e4)
    assert d == {"run": {"speed_kmh": 250.0}, "catenary": {"parameters": {"contact_wire.tension": 2.0e4}},
                 "pantograph": [{"preset": "a"}, {"preset": "b", "parameters": {"static_force": 90.0}}]}
    for bad, rule in (("run..speed", "cannot read"), ("pantograph[0].preset", "from 1"),
                      ("run.speed_kmh[1]", "does not exist"), ("run.speed_kmh.x", "is a value")):
        with pytest.raises(sweep.StudyError, match=rule):
            sweep.apply({"run": {"speed_kmh": 1.0}, "pantograph": [{}]}, bad, 1.0)
    assert sweep.parameter_name("pantograph[2].parameters.static_force") == ("pantograph", 1, "static_force")
    assert sweep.parameter_name("catenary.model") is None


def test_random_draws_are_seeded_and_shared_by_every_grid_point(tmp_path):
    text = QUICK + '''
[random]
samples = 5
seed = 7
"pantograph[1].parameters.static_force" = { distribution = "normal", mean = 120.0, std = 5.0 }
"catenary.parameters.dropper_stiffness" = { distribution = "uniform", low = 9.0e4, high = 1.1e5 }
'''
    st = sweep.load(_study(tmp_path, text))
    a, b = sweep.draws(st), sweep.draws(sweep.load(_study(tmp_path, text, "again.toml")))
    assert a == b and len(a["pantograph[1].parameters.static_force"]) == 5
    assert all(9.0e4 <= v <= 1.1e5 for v in a["catenary.parameters.dropper_stiffness"])
    runs = sweep.plan(st)
    assert len(runs) == 4 * 5
    force = {(r.values["run.speed_kmh"], r.sample): r.scenario.pantographs[0].parameters["static_force"] for r in runs}
    for j in range(5):  # sample j has the same draw at every speed
        assert len({force[(v, j)] for v in SPEEDS}) == 1
    with pytest.raises(sweep.StudyError, match="takes \\['mean', 'std'\\]"):
        sweep.load(_study(tmp_path, QUICK + '[random]\nsamples = 2\n"run.speed_kmh" = { distribution = "normal", '
                                            'mean = 1.0 }\n', "bad.toml"))


def test_a_grid_over_the_catenary_model_and_a_line_parameter_makes_one_scenario_each(tmp_path):
    text = ('base = "default"\n[grid]\n"catenary.model" = ["modal", "fe"]\n'
            '\'catenary.parameters."contact_wire.tension"\' = [27000.0, 30000.0]\n')
    runs = sweep.plan(sweep.load(_study(tmp_path, text)))
    assert [(r.scenario.catenary_model, r.scenario.catenary_parameters["contact_wire.tension"]) for r in runs] == [
        ("modal", 27000.0), ("modal", 30000.0), ("fe", 27000.0), ("fe", 30000.0)]
    # the tension reaches the line the scenario is checked against (wave speed sqrt(T/rho))
    c = [r.scenario.line_obj().wave_speed() for r in runs[:2]]
    assert c[1] / c[0] == pytest.approx((30000.0 / 27000.0) ** 0.5)


@pytest.mark.parametrize("key, value, message", [
    ("run.sped_kmh", "300.0", "unknown key\\(s\\) \\['sped_kmh'\\] in \\[run\\]"),
    ("pantograph[2].preset", '"en50318"', "pantograph\\[2\\] does not exist"),
    ("pantograph[1].parameters.static_forse", "100.0", "has no parameter 'static_forse'"),
    ("catenary.model", '"beam"', "model = 'beam' is not one of"),
])
def test_a_bad_key_is_one_error_before_anything_runs(tmp_path, capsys, key, value, message):
    text = QUICK.replace("[grid]", f"[grid]\n'{key}' = [{value}]")
    out = tmp_path / "out"
    assert cli.main(["sweep", str(_study(tmp_path, text)), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and key in err[0]
    import re
    assert re.search(message, err[0]), err[0]
    assert not (out / "runs").exists()  # nothing ran


# --- real studies ----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def resumed(tmp_path_factory, dask_scheduler):
    """The quick study started in a subprocess (one worker), killed with its cluster once two runs
    have finished, and started again from this process (on the session's cluster, a worker a
    core, tests/conftest.py) into the same folder."""
    tmp = tmp_path_factory.mktemp("sweep")
    study, out = _study(tmp, QUICK), tmp / "out"
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "sweep", str(study), "--out", str(out),
                             "--jobs", "1"], start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    t0 = time.monotonic()
    try:
        while len(_completed(out)) < 2:
            if proc.poll() is not None:
                raise RuntimeError(f"the study ended before it was killed: {proc.stderr.read().decode()[-2000:]}")
            if time.monotonic() - t0 > 150:
                raise RuntimeError("two runs did not finish within 150 s")
            time.sleep(0.2)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the study and its cluster's processes, at once
        proc.wait()
    before = {f: {n: (f / n).stat().st_mtime_ns for n in ("job.json", results.META)} for f in _completed(out)}
    assert len(before) < len(SPEEDS), "the study finished before it was killed"
    res = sweep.run_study(sweep.load(study), out, scheduler=dask_scheduler, progress=False)
    return {"study": study, "out": out, "before": before, "res": res}


def test_the_table_has_a_row_per_run_and_the_force_spreads_with_speed(resumed):
    out = resumed["out"]
    table = sweep.read_table(out)
    assert [r["run.speed_kmh"] for r in table] == SPEEDS and [r["run"] for r in table] == [0, 1, 2, 3]
    assert all(r["status"] == "completed" and r["reason"] == "" for r in table)
    import pyarrow.csv
    csv = pyarrow.csv.read_csv(out / "runs.csv").to_pylist()
    assert [r["run.speed_kmh"] for r in csv] == SPEEDS
    assert set(table[0]) >= {"pantograph1.mean_N", "pantograph1.std_N", "pantograph1.loss_of_contact_pct",
                             "pantograph1.rms_7_18_N", "uplift_at_support_max_mm", "folder"}
    for r in table:  # the row's statistics are its folder's stats.json
        import json
        st = json.loads((Path(r["folder"]) / "stats.json").read_text())
        assert r["pantograph1.std_N"] == st["pantograph1"]["std_N"]
        assert results.read_meta(r["folder"])["scenario"]["run"]["speed_kmh"] == r["run.speed_kmh"]
    # the faster the train, the more the contact force fluctuates and the more the wire lifts
    std = [r["pantograph1.std_N"] for r in table]
    uplift = [r["uplift_at_support_max_mm"] for r in table]
    assert std == sorted(std) and std[-1] > 1.5 * std[0], std
    assert uplift == sorted(uplift) and uplift[-1] > 1.5 * uplift[0], uplift
    assert (out / "plots" / "pantograph1.std_N.png").is_file() and (out / "envelope.png").is_file()


def test_a_killed_study_resumes_without_redoing_finished_runs(resumed):
    before, res = resumed["before"], resumed["res"]
    by_folder = {Path(o.job.folder): o for o in res["outcomes"]}
    assert all(by_folder[f].resumed for f in before)
    assert sum(o.resumed for o in res["outcomes"]) == len(before)
    for f, mtimes in before.items():  # neither the run nor its record was written again
        assert {n: (f / n).stat().st_mtime_ns for n in mtimes} == mtimes
    assert res["summary"]["completed"] == len(SPEEDS) and res["summary"]["resumed"] == len(before)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_the_same_study_runs_on_a_scheduler_started_by_hand(resumed, tmp_path):
    from distributed import Client

    address = f"tcp://127.0.0.1:{_free_port()}"
    procs = [subprocess.Popen([sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port",
                               address.rsplit(":", 1)[1], "--dashboard-address", ":0"], cwd=tmp_path,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)]
    try:
        procs.append(subprocess.Popen([sys.executable, "-m", "dask", "worker", address, "--nworkers", "2",
                                       "--nthreads", "1", "--dashboard-address", ":0"], cwd=tmp_path,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True))
        for _ in range(100):  # the scheduler takes a moment to listen
            try:
                with Client(address, timeout="2s") as c:
                    c.wait_for_workers(2, timeout=60)
                break
            except OSError:
                time.sleep(0.3)
        out = tmp_path / "remote"
        assert cli.main(["sweep", str(resumed["study"]), "--out", str(out), "--scheduler", address]) == 0
        remote, local = sweep.read_table(out), sweep.read_table(resumed["out"])
        assert not any(r["resumed"] for r in remote)
        for a, b in zip(remote, local):  # the same runs, the same numbers
            assert Path(a["folder"]).name == Path(b["folder"]).name
            assert a["pantograph1.std_N"] == b["pantograph1.std_N"] and a["pantograph1.mean_N"] == b["pantograph1.mean_N"]
    finally:
        for p in reversed(procs):
            os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()


def test_a_failed_run_is_recorded_with_its_reason_and_the_others_go_on(tmp_path):
    text = QUICK.replace(f'"run.speed_kmh" = {SPEEDS}', '"run.speed_kmh" = [300.0]\n'
                         '"pantograph[1].preset" = ["en50318", "no-such-pantograph"]')
    res = sweep.run_study(sweep.load(_study(tmp_path, text)), tmp_path / "out", workers=2, progress=False,
                          backend="local")
    table = sweep.read_table(tmp_path / "out")
    assert [r["pantograph[1].preset"] for r in table] == ["en50318", "no-such-pantograph"]
    assert [r["status"] for r in table] == ["completed", "error"]
    assert "no-such-pantograph" in table[1]["reason"]
    assert math.isnan(table[1]["pantograph1.mean_N"]) and table[0]["pantograph1.mean_N"] > 50.0
    assert res["summary"]["failed"] == 1


# --- the acceptance envelope -----------------------------------------------------------------

def _row(v, fm, sd, loss=0.0, uplift=50.0, status="completed"):
    return {"run": 0, "status": status, "run.speed_kmh": v, "pantograph1.mean_N": fm, "pantograph1.std_N": sd,
            "pantograph1.loss_of_contact_pct": loss, "uplift_at_support_max_mm": uplift}


def test_envelope_verdicts_follow_each_criterion():
    c = envelope.criteria({"uplift_limit_mm": 100.0})
    assert envelope.fm_limit(c, 300.0) == pytest.approx(0.00097 * 300.0 ** 2 + 70.0)
    base = envelope.check_row(c, _row(300.0, 140.0, 30.0))
    assert base["passed"] and base["stat_min_N"] == pytest.approx(50.0)
    failing = {"ok_Fm": _row(300.0, 158.0, 30.0), "ok_sigma": _row(300.0, 140.0, 0.31 * 140.0),
               "ok_loss": _row(300.0, 140.0, 30.0, loss=0.1), "ok_uplift": _row(300.0, 140.0, 30.0, uplift=101.0)}
    for key, row in failing.items():
        r = envelope.check_row(c, row)
        assert not r["passed"] and [k for k in r if k.startswith("ok_") and r[k] is False] == [key]
    assert envelope.check_row(envelope.criteria({"sigma_ratio": 0.4}), _row(300.0, 120.0, 45.0))["ok_stat_min"] is False
    assert not envelope.check_row(c, _row(300.0, math.nan, math.nan, status="error"))["passed"]
    speeds = envelope.per_speed([envelope.check_row(c, r) for r in (_row(250.0, 120.0, 20.0), _row(300.0, 140.0, 30.0),
                                                                   _row(300.0, 158.0, 30.0))])
    assert [(s["speed_kmh"], s["runs"], s["passed_runs"], s["passed"]) for s in speeds] == [(250.0, 1, 1, True),
                                                                                           (300.0, 2, 1, False)]
    with pytest.raises(envelope.EnvelopeError, match="unknown key"):
        envelope.criteria({"fm_limit": 1.0})


def test_envelope_of_the_quick_study_matches_its_table(resumed):
    env = resumed["res"]["envelope"]
    assert [s["speed_kmh"] for s in env["speeds"]] == SPEEDS
    table = sweep.read_table(resumed["out"])
    for s, r in zip(env["speeds"], table):
        fm, sd = r["pantograph1.mean_N"], r["pantograph1.std_N"]
        ok = (fm <= 0.00097 * s["speed_kmh"] ** 2 + 70.0 and sd <= 0.3 * fm and fm - 3 * sd > 0
              and r["pantograph1.loss_of_contact_pct"] <= 0.0)
        assert s["passed"] == ok
    assert "recalled" in (resumed["out"] / "envelope.md").read_text()


# --- statistics per part of a route ------------------------------------------------------------

def test_stat_columns_flatten_the_windows_and_overlaps_of_each_pantograph():
    stats = {"pantograph1": {"mean_N": 117.0, "std_N": 37.0, "samples": 10, "in_contact": True,
                             "windows": {"overlap-AB": {"std_N": 43.5, "wire2_mean_N": 20.0, "samples": 4320,
                                                        "uplift_at_support_max_mm": None},
                                         "all": {"std_N": 37.6, "uplift_at_support_max_mm": 61.0}},
                             "overlaps": [{"outgoing": "A", "incoming": "B", "x_from_m": 540.0, "x_to_m": 720.0,
                                           "samples": 4320, "handover_m": 631.2, "outgoing_max_N": 180.0}]},
             "uplift_at_support_max_mm": 61.0, "analysis": {"x_from_m": 120.0}}
    assert sweep.stat_columns(stats) == {
        "pantograph1.mean_N": 117.0, "pantograph1.std_N": 37.0, "pantograph1.samples": 10.0,
        "pantograph1.windows.overlap-AB.std_N": 43.5, "pantograph1.windows.overlap-AB.wire2_mean_N": 20.0,
        "pantograph1.windows.all.std_N": 37.6, "pantograph1.windows.all.uplift_at_support_max_mm": 61.0,
        "pantograph1.overlaps.A>B.handover_m": 631.2, "pantograph1.overlaps.A>B.outgoing_max_N": 180.0,
        "uplift_at_support_max_mm": 61.0}


ROUTE_BASE = '''
name = "route-stretch"
[catenary]
model = "fe-window"
route = "en50318-3sections"
[[pantograph]]
preset = "en50318"
[run]
speed_kmh = 300.0
x_start_m = 500.0
x_end_m = 790.0
[analysis]
x_from_m = 540.0
x_to_m = 780.0
[[analysis.window]]
name = "overlap-AB"
x_from_m = 540.0
x_to_m = 720.0
[[analysis.window]]
name = "B"
x_from_m = 720.0
x_to_m = 780.0
[outputs]
plots = false
'''


def test_a_study_over_a_route_tabulates_the_statistics_of_each_window(tmp_path, dask_scheduler):
    import json

    (tmp_path / "base.toml").write_text(ROUTE_BASE)
    study = _study(tmp_path, 'name = "route-study"\nbase = "base.toml"\n[grid]\n'
                             '"pantograph[1].parameters.static_force" = [100.0, 150.0]\n')
    out = tmp_path / "out"
    sweep.run_study(sweep.load(study), out, scheduler=dask_scheduler, progress=False)
    table = sweep.read_table(out)
    assert [r["status"] for r in table] == ["completed"] * 2
    ov, sec = "pantograph1.windows.overlap-AB.", "pantograph1.windows.B."
    for r in table:  # every window's statistics are its run's stats.json
        st = json.loads((Path(r["folder"]) / "stats.json").read_text())["pantograph1"]
        for name in ("overlap-AB", "B"):
            for key, v in st["windows"][name].items():
                if key != "samples" and v is not None:
                    assert r[f"pantograph1.windows.{name}.{key}"] == v, (name, key)
        assert r["pantograph1.overlaps.A>B.handover_m"] == st["overlaps"][0]["handover_m"]
        # the strip touches both wires in the overlap only
        assert r[ov + "wire2_mean_N"] > 0.0 and r[sec + "wire2_max_N"] == 0.0
    # a larger static uplift presses harder in every window and loses contact less often in the overlap
    # (over one to three spans the mean is not static + aerodynamic force exactly: the run's dynamics)
    lo, hi = table
    for w in (ov, sec):
        assert hi[w + "mean_N"] > lo[w + "mean_N"] + 25.0, w
    assert lo[ov + "loss_of_contact_pct"] > hi[ov + "loss_of_contact_pct"]
