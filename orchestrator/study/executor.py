"""One way of running many independent jobs: the paper study, its convergence sweep, `validate`
and `catenary-hil sweep` all hand their work to `execute()`.

A job is data (`Job`: a top-level function, its keyword arguments, a label and a folder), not a
positional tuple. Two backends run the same list of jobs:

- `local`: each job in a fresh worker process of its own ('spawn' start, a single-worker
  ProcessPoolExecutor per job, as many at a time as asked): every job loads its own FMUs, and a
  crash inside an FMU or a native library takes down only its job;
- `dask`: a `dask.distributed` cluster: a LocalCluster on the cores there are (one single-threaded
  worker process per core) by default, or the running cluster whose scheduler address is given
  (`dask scheduler` / `dask worker ADDRESS`, see orchestrator/README.md). On the local cluster a
  job whose worker dies is tried once more on a fresh worker, then recorded as failed (a running
  cluster applies its own `distributed.scheduler.allowed-failures`).

Run folders are content addressed: `Job.digest` is a SHA-256 of the function's name and its
resolved inputs (the keyword arguments, plus whatever the caller adds in `key`, e.g. the digests
of the FMU files), and `make_job(..., root)` names its folder after it. A job that completes
writes `job.json` (digest, status, its return value) into its folder; `execute()` skips every job
whose folder already holds a completed `job.json` of the same digest and returns the recorded value,
so a study stopped and started again redoes only what was not finished. A job that raises, or whose
process dies, is recorded with its reason (`job.json` status `error`) and the others go on; it is
tried again the next time the study starts.

Job functions must be importable top-level functions (workers import them by name) and return a
JSON-serialisable dict; when the job has a folder, the function gets it as the keyword `folder`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

JOB_FILE = "job.json"
BACKENDS = ("local", "dask")
WORKER_WAIT_S = 60.0  # how long a running cluster may take to have its first worker


@dataclass(frozen=True)
class Job:
    """One unit of work. `function(**kwargs, folder=folder)` (folder only when given) returns a
    JSON-serialisable dict. `key`: extra resolved inputs that enter the digest but are not passed
    (e.g. the SHA-256 of the FMU files the job loads). `recover(folder)`, when given, reads a
    result back from the folder after the job's process died (a run that streams its results to
    disk may have completed before the crash)."""

    function: Callable[..., dict]
    kwargs: dict = field(default_factory=dict)
    label: str = ""
    folder: Path | None = None
    key: dict = field(default_factory=dict)
    recover: Callable[[Path], dict | None] | None = None
    unkeyed: tuple[str, ...] = ()  # kwargs that are locations, not inputs (their content is in `key`)

    @property
    def digest(self) -> str:
        return digest(self.function, {k: v for k, v in self.kwargs.items() if k not in self.unkeyed}, self.key)


@dataclass
class Outcome:
    """How one job ended: status 'completed' (value = its return value) or 'error' (reason)."""

    job: Job
    status: str
    value: dict | None = None
    reason: str = ""
    resumed: bool = False  # read back from a completed job.json, not run again
    wall_s: float = 0.0

    @property
    def ok(self) -> bool:
        return self.status == "completed"


class ExecutorError(ValueError):
    """Settings the executor cannot run with; the message names the setting and the rule."""


# --- content addressing ----------------------------------------------------------------------

def _canonical(o):
    if dataclasses.is_dataclass(o) and not isinstance(o, type):
        return {"__dataclass__": type(o).__qualname__, **_canonical(dataclasses.asdict(o))}
    if isinstance(o, dict):
        return {str(k): _canonical(v) for k, v in sorted(o.items(), key=lambda kv: str(kv[0]))}
    if isinstance(o, (list, tuple)):
        return [_canonical(v) for v in o]
    if isinstance(o, Path):
        return str(o)
    if isinstance(o, np.ndarray):
        return _canonical(o.tolist())
    if isinstance(o, (np.integer, np.floating, np.bool_)):
        return o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return repr(o)
    if o is None or isinstance(o, (str, int, float, bool)):
        return o
    raise TypeError(f"job input of type {type(o).__name__} has no canonical form for the digest")


def digest(function: Callable, kwargs: dict, key: dict | None = None) -> str:
    """SHA-256 (hex) of the function's qualified name and its resolved inputs."""
    doc = {"function": f"{function.__module__}.{function.__qualname__}", "kwargs": _canonical(kwargs),
           "key": _canonical(key or {})}
    return hashlib.sha256(json.dumps(doc, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def file_digest(path: str | Path) -> str:
    """SHA-256 of a file's bytes (an FMU a job loads: a rebuilt FMU is a different input)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def make_job(function: Callable, kwargs: dict, label: str, root: str | Path | None = None,
             key: dict | None = None, recover: Callable | None = None, prefix: str = "",
             unkeyed: tuple[str, ...] = ()) -> Job:
    """A Job whose folder (when `root` is given) is named after its digest."""
    job = Job(function, dict(kwargs), label, None, dict(key or {}), recover, tuple(unkeyed))
    if root is None:
        return job
    return dataclasses.replace(job, folder=Path(root) / f"{prefix}{job.digest[:16]}")


# --- the job record --------------------------------------------------------------------------

def _jsonable(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _write_record(job: Job, outcome: dict) -> None:
    if job.folder is None:
        return
    folder = Path(job.folder)
    folder.mkdir(parents=True, exist_ok=True)
    rec = {"label": job.label, "digest": job.digest, "function": f"{job.function.__module__}.{job.function.__qualname__}",
           "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"), **outcome}
    tmp = folder / (JOB_FILE + ".tmp")
    tmp.write_text(json.dumps(rec, indent=1, default=_jsonable))
    os.replace(tmp, folder / JOB_FILE)  # atomic: a study killed while writing leaves no half record


def completed_record(job: Job) -> dict | None:
    """The job's completed record in its folder, if one of the same digest is there."""
    if job.folder is None:
        return None
    path = Path(job.folder) / JOB_FILE
    try:
        rec = json.loads(path.read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None
    if rec.get("status") == "completed" and rec.get("digest") == job.digest:
        return rec
    return None


def run_job(job: Job) -> dict:
    """Run one job where it is (a worker process): its outcome as a plain dict, recorded in its
    folder. Exceptions become status 'error' with the reason: one failed job never loses the others."""
    t0 = time.perf_counter()
    kwargs = dict(job.kwargs)
    if job.folder is not None:
        Path(job.folder).mkdir(parents=True, exist_ok=True)
        kwargs["folder"] = str(job.folder)
    try:
        value = job.function(**kwargs)
        out = {"status": "completed", "value": json.loads(json.dumps(value, default=_jsonable)), "reason": ""}
    except Exception as e:  # a failed job is data: recorded with its reason, the study goes on
        out = {"status": "error", "value": None, "reason": f"{type(e).__name__}: {e}"}
    out["wall_s"] = time.perf_counter() - t0
    _write_record(job, out)
    return out


def _died(job: Job, why: str) -> dict:
    """The outcome of a job whose worker process died: read back from its folder when it can be."""
    if job.recover is not None and job.folder is not None:
        try:
            value = job.recover(Path(job.folder))
        except Exception:  # a folder without a finished run: the crash stands as the reason
            value = None
        if value is not None:
            out = {"status": "completed", "value": value, "reason": "", "wall_s": 0.0,
                   "note": f"read back from its folder: {why} after the run completed"}
            _write_record(job, out)
            return out
    out = {"status": "error", "value": None, "reason": why, "wall_s": 0.0}
    _write_record(job, out)
    return out


# --- backends --------------------------------------------------------------------------------

def default_workers() -> int:
    """The cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


DIED = ("its worker process died (a crash inside an FMU or a native library; run it alone with "
        "`python -X faulthandler` to see where)")


def _local(jobs: list[Job], workers: int, done: Callable[[int, dict], None]) -> None:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    ctx = multiprocessing.get_context("spawn")  # no fork of a process holding threads and loaded FMUs

    def one(i: int) -> dict:
        try:
            with ProcessPoolExecutor(max_workers=1, mp_context=ctx) as pool:
                return pool.submit(run_job, jobs[i]).result()
        except BrokenProcessPool:
            return _died(jobs[i], DIED)

    with ThreadPoolExecutor(max_workers=max(1, min(workers, len(jobs)))) as threads:
        futs = {threads.submit(one, i): i for i in range(len(jobs))}
        for fut in as_completed(futs):
            done(futs[fut], fut.result())


def _dask(jobs: list[Job], workers: int, scheduler: str | None, done: Callable[[int, dict], None]) -> None:
    import dask
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as e:
            raise ExecutorError(f"--scheduler {scheduler}: no Dask scheduler answers there ({e}); start one "
                                f"with `dask scheduler` and workers with `dask worker {scheduler}`") from None
        try:
            client.wait_for_workers(1, timeout=WORKER_WAIT_S)
        except TimeoutError:
            client.close()
            raise ExecutorError(f"--scheduler {scheduler}: the scheduler has no worker after {WORKER_WAIT_S:g} s; "
                                f"start one with `dask worker {scheduler}`") from None
    else:
        # a task goes to a worker only when its thread is free (saturation 1.0), so a worker that dies
        # holds one job; that job is tried once more elsewhere (allowed-failures 1), then recorded as failed
        with dask.config.set({"distributed.scheduler.allowed-failures": 1,
                              "distributed.scheduler.worker-saturation": 1.0}):
            # one single-threaded process per core: FMUs and numba kernels are not shared between jobs;
            # the workers' own Python warnings and logs stay out of the study's output
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=":0", silence_logs=50)
            client = Client(cluster)
    try:
        # one task group ("job"): the scheduler queues them and hands a worker one at a time
        futures = {client.submit(run_job, job, key=f"job-{job.digest[:16]}-{i}", pure=False): i
                   for i, job in enumerate(jobs)}
        for fut in as_completed(futures):
            i = futures[fut]
            try:
                out = fut.result()
            except Exception as e:  # KilledWorker, a lost connection: that job failed, the others go on
                out = _died(jobs[i], f"{DIED}: {type(e).__name__}: {e}")
            done(i, out)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def execute(jobs: list[Job], backend: str = "local", workers: int | None = None, scheduler: str | None = None,
            progress: bool = True, desc: str = "jobs") -> list[Outcome]:
    """Run the jobs (skipping those completed before in their folders); outcomes in job order.

    backend 'local' (a fresh process per job, `workers` at a time) or 'dask' (a LocalCluster of
    `workers` processes, or the cluster at `scheduler`; giving a scheduler implies 'dask')."""
    if scheduler:
        backend = "dask"
    if backend not in BACKENDS:
        raise ExecutorError(f"backend = {backend!r} is not one of {', '.join(BACKENDS)}")
    workers = default_workers() if workers is None else int(workers)
    if workers < 1:
        raise ExecutorError(f"workers = {workers}: at least one worker is needed")
    results: list[Outcome | None] = [None] * len(jobs)
    pending = []
    for i, job in enumerate(jobs):
        rec = completed_record(job)
        if rec is not None:
            results[i] = Outcome(job, "completed", rec.get("value"), resumed=True, wall_s=float(rec.get("wall_s", 0.0)))
        else:
            pending.append(i)
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(jobs), initial=len(jobs) - len(pending), desc=desc, unit="job", file=sys.stderr)

    def done(j: int, out: dict) -> None:
        i = pending[j]
        results[i] = Outcome(jobs[i], out["status"], out.get("value"), out.get("reason", ""),
                             wall_s=float(out.get("wall_s", 0.0)))
        if bar is not None:
            bar.set_postfix_str(jobs[i].label + ("" if out["status"] == "completed" else " failed"), refresh=False)
            bar.update()

    try:
        if pending:
            sub = [jobs[i] for i in pending]
            if backend == "local":
                _local(sub, workers, done)
            else:
                _dask(sub, workers, scheduler, done)
    finally:
        if bar is not None:
            bar.close()
    return results
