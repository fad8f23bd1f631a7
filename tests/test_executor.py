"""The one executor of many runs (orchestrator.study.executor): jobs as data, a failed or crashed job
recorded with its reason while the others go on, content-addressed folders that a restarted study
skips, the same jobs on the local process backend and on a Dask local cluster."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import executor_jobs as J
from orchestrator.study import executor as ex


def _jobs(root: Path, functions=(J.square, J.square, J.refuse, J.die, J.square)):
    return [ex.make_job(fn, {"x": float(i)}, f"{fn.__name__} {i}", root) for i, fn in enumerate(functions)]


def _calls(job) -> int:
    p = Path(job.folder) / "calls.txt"
    return len(p.read_text().split()) if p.exists() else 0


@pytest.mark.parametrize("backend", ["local", "dask"])
def test_failures_are_recorded_and_the_others_go_on(tmp_path, backend):
    jobs = _jobs(tmp_path)
    out = ex.execute(jobs, backend=backend, workers=2, progress=False)
    assert [o.job.label for o in out] == [j.label for j in jobs]  # job order, whatever the finishing order
    assert [o.status for o in out] == ["completed", "completed", "error", "error", "completed"]
    assert [o.value["y"] for o in out if o.ok] == [0.0, 1.0, 16.0]
    assert out[2].reason == "ValueError: x = 2.0 refused: must be below 0"
    assert "worker process died" in out[3].reason
    rec = json.loads((Path(jobs[2].folder) / ex.JOB_FILE).read_text())  # the reason is on disk too
    assert rec["status"] == "error" and "refused" in rec["reason"] and rec["digest"] == jobs[2].digest
    if backend == "local":  # a fresh process per job
        assert len({o.value["pid"] for o in out if o.ok}) == 3


def test_a_restart_skips_completed_jobs_and_retries_failed_ones(tmp_path):
    jobs = _jobs(tmp_path)
    ex.execute(jobs, workers=2, progress=False)
    mtimes = {j.label: (Path(j.folder) / ex.JOB_FILE).stat().st_mtime_ns for j in jobs}
    again = ex.execute(_jobs(tmp_path), workers=2, progress=False)  # the same study started again
    assert [o.resumed for o in again] == [True, True, False, False, True]
    assert [o.value["y"] for o in again if o.ok] == [0.0, 1.0, 16.0]
    assert [_calls(j) for j in jobs] == [1, 1, 0, 0, 1]  # completed jobs were not run again
    for j, o in zip(jobs, again):
        same = (Path(j.folder) / ex.JOB_FILE).stat().st_mtime_ns == mtimes[j.label]
        assert same == o.resumed, j.label  # failed jobs were tried again and their record rewritten


def test_folders_are_named_after_the_inputs():
    a = ex.make_job(J.square, {"x": 1.0}, "a", "/r")
    assert a.folder == ex.make_job(J.square, {"x": 1.0}, "other label", "/r").folder  # the label is no input
    assert a.folder != ex.make_job(J.square, {"x": 2.0}, "a", "/r").folder
    assert a.folder != ex.make_job(J.refuse, {"x": 1.0}, "a", "/r").folder
    assert a.folder != ex.make_job(J.square, {"x": 1.0}, "a", "/r", key={"fmu": "sha..."}).folder
    # a location whose content enters the key does not change the folder
    b1 = ex.make_job(J.square, {"x": 1.0, "fmu": "/a/x.fmu"}, "b", "/r", key={"fmu": "d1"}, unkeyed=("fmu",))
    b2 = ex.make_job(J.square, {"x": 1.0, "fmu": "/b/x.fmu"}, "b", "/r", key={"fmu": "d1"}, unkeyed=("fmu",))
    assert b1.folder == b2.folder


def test_a_completed_record_of_other_inputs_is_not_taken(tmp_path):
    job = ex.make_job(J.square, {"x": 3.0}, "x", tmp_path)
    ex.execute([job], workers=1, progress=False)
    forged = ex.Job(J.square, {"x": 4.0}, "x", job.folder)  # other inputs pointed at the same folder
    (o,) = ex.execute([forged], workers=1, progress=False)
    assert not o.resumed and o.value["y"] == 16.0


def test_bad_settings_are_refused():
    with pytest.raises(ex.ExecutorError, match="backend = 'threads'"):
        ex.execute([], backend="threads")
    with pytest.raises(ex.ExecutorError, match="workers = 0"):
        ex.execute([], workers=0)


def test_paper_jobs_are_data_and_sweep_is_dispatched_by_the_cli(tmp_path, capsys):
    import subprocess
    import sys

    from orchestrator import cli
    from orchestrator.study import paper

    study = paper.Study()
    fmu = tmp_path / "x.fmu"
    fmu.write_bytes(b"fmu bytes")
    jobs = paper.run_jobs(study, [("FEM", "fe", None, None), ("3s-75-115", "modal", "3s-75-115", None)],
                          {"catenary_fe": str(fmu)}, tmp_path / "runs")
    assert [j.label for j in jobs] == ["FEM", "3s-75-115"] and jobs[0].kwargs["scenario"].catenary_model == "fe"
    assert jobs[0].folder.name.startswith("FEM-") and jobs[0].folder.name.endswith(jobs[0].digest[:16])
    fmu.write_bytes(b"rebuilt fmu")  # another FMU is another input: another folder
    again = paper.run_jobs(study, [("FEM", "fe", None, None)], {"catenary_fe": str(fmu)}, tmp_path / "runs")
    assert again[0].folder != jobs[0].folder
    # `paper --sweep` goes to orchestrator.study.paper_sweep from the CLI; orchestrator.study.paper does not import it
    assert cli.main(["paper", "--sweep", "--jobs", "0"]) == 2
    assert "paper --sweep: --jobs = 0" in capsys.readouterr().err
    code = "import sys, orchestrator.study.paper; sys.exit('orchestrator.study.paper_sweep' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
