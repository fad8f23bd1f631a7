"""Fixtures every test module may share.

`fmu_cache`: the one FMU folder of a test session, the folder the runs build into and read from
(orchestrator.run.fmu_dir). fmus.build.ensure keys each FMU there by its sources and build options
(`out/<name>.fmu` for the default options, `out/variants/<name>-<digest>/` for others, a SHA-256
stamp beside each), so a module that asks for an FMU gets the build a fresh folder would give, and
each FMU of each set of options is built once a session (once a checkout, while its sources stay).
A test of the build itself (a fresh build, the build command, the stamps) builds in its own folder.
"""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def fmu_cache() -> Path:
    from orchestrator.run import fmu_dir

    return fmu_dir().absolute()  # a test that changes folder still builds here


@pytest.fixture(scope="session")
def dask_scheduler():
    """The address of one local Dask cluster for the session's studies, made as
    orchestrator.study.executor makes its own (a single-threaded worker process per core, a job
    tried once more after its worker dies, a worker handed one job at a time). A study given it
    runs as on a cluster started by hand: its workers outlive a study, so each imports the
    project and loads the numba kernels once a session, not once a study or once a job."""
    import dask
    from distributed import LocalCluster

    from orchestrator.study.executor import default_workers

    with dask.config.set({"distributed.scheduler.allowed-failures": 1,
                          "distributed.scheduler.worker-saturation": 1.0}):
        cluster = LocalCluster(n_workers=default_workers(), threads_per_worker=1, processes=True,
                               dashboard_address=":0", silence_logs=50)
    try:
        yield cluster.scheduler_address
    finally:
        cluster.close()
