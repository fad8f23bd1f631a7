"""The native catenary FMU outside our master: libcosimpy (libcosim, OSP's co-simulation engine) runs
it coupled with the pantograph FMU from the SSP export of a scenario, and the contact force and
wire height match our master's run of the same scenario (Jacobi coupling, which is libcosim's
fixed-step algorithm: every FMU steps from the values of the previous communication point)."""

from __future__ import annotations

import zipfile

import numpy as np
import pytest

from test_native_fmu import native_fmu  # noqa: E402  (one build per session)

libcosimpy = pytest.importorskip("libcosimpy", reason="libcosimpy is in the test extra (pip install -e '.[test]')")


def test_libcosimpy_runs_native_catenary_with_pantograph_like_our_master(fmu_cache, tmp_path):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    from fmus.build import ensure
    from orchestrator import scenario
    from orchestrator.analysis import results
    from orchestrator.cosim import master
    from orchestrator.exports import ssp

    fmus = ensure(["pantograph_lumped"], fmu_cache)
    fmus["catenary_modal_native"] = native_fmu()
    sc = scenario.load("default").with_changes(catenary="native", coupling="jacobi")
    sc.x_end_m = sc.x_start_m + 1.2 * 57.0 * 1.5  # 1.5 spans: through a shift forward
    sc.analysis_from_m = sc.analysis_to_m = None
    sc.plots = False
    report = master.run(sc, fmus, out=tmp_path / "master", progress=False)
    assert report.ok, report.status
    data = results.read(tmp_path / "master")

    d = tmp_path / "ssp"
    with zipfile.ZipFile(ssp.export(sc, fmus, tmp_path / "system.ssp")) as z:
        z.extractall(d)
    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(str(d), step_size=int(round(sc.step_s * 1e9)))  # libcosim counts ns
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    cat = ex.slave_index_from_instance_name("catenary")
    pan = ex.slave_index_from_instance_name("pantograph1")
    cv = {v.name.decode(): v.reference for v in ex.slave_variables(cat)}
    pv = {v.name.decode(): v.reference for v in ex.slave_variables(pan)}
    z, f, xs = [], [], []
    for _ in range(len(data) - 1):
        assert ex.step()
        z.append(obs.last_real_values(cat, [cv["contact[1].z"]])[0])
        xs.append(obs.last_real_values(cat, [cv["x_support"]])[0])
        f.append(obs.last_real_values(pan, [pv["strip[1].force"]])[0])
    z, f, xs = map(np.array, (z, f, xs))
    zm, fm = data["catenary.contact[1].z"][1:], data["pantograph1.strip[1].force"][1:]
    assert np.ptp(xs) >= 57.0, "the run must pass a support (and shift the window)"
    assert np.ptp(fm) > 0.1 * np.mean(fm)  # a dynamic contact force, not a constant
    # same coupled system, same numbers: rounding of the exchanged values is all that differs
    assert np.max(np.abs(z - zm)) <= 1e-8 * np.max(np.abs(zm))
    assert np.max(np.abs(f - fm)) <= 1e-8 * np.max(np.abs(fm))


def test_our_master_gives_the_same_run_with_catenary_native_or_modal(fmu_cache, tmp_path):
    """`--catenary native` switches FMUs, not results: the coupled run with the pantograph is the
    same with the native and the pythonfmu modal catenary (Gauss-Seidel, one span and a half)."""
    from fmus.build import ensure
    from orchestrator import scenario
    from orchestrator.analysis import results
    from orchestrator.cosim import master

    fmus = ensure(["pantograph_lumped", "catenary_modal"], fmu_cache)
    fmus["catenary_modal_native"] = native_fmu()
    runs = {}
    for model in ("native", "modal"):
        sc = scenario.load("default").with_changes(catenary=model)
        sc.x_end_m = sc.x_start_m + 1.5 * 57.0
        sc.analysis_from_m = sc.analysis_to_m = None
        sc.plots = False
        assert master.run(sc, fmus, out=tmp_path / model, progress=False).ok
        runs[model] = results.read(tmp_path / model)
    a, b = runs["native"], runs["modal"]
    assert a.dtype.names == b.dtype.names and len(a) == len(b)
    for name in ("catenary.contact[1].z", "catenary.contact[1].vz", "catenary.uplift_support",
                 "pantograph1.strip[1].force", "catenary.n_slack"):
        scale = max(np.max(np.abs(b[name])), 1e-300)
        assert np.max(np.abs(a[name] - b[name])) <= 1e-9 * scale, name
