"""A third-party engine runs our coupled system: libcosim (libcosimpy) loads the SSP that
`catenary-hil export-ssp` writes (FMUs, connections, parameters) and its contact force agrees with
our master's.

libcosim's fixed-step algorithm steps every FMU from the outputs of the previous communication
point, i.e. the Jacobi scheme: it must reproduce our Jacobi run to round-off, and our
Gauss-Seidel run to within the difference between our two schemes.
"""

from pathlib import Path

import numpy as np
import pytest
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver

from orchestrator import scenario
from orchestrator.analysis import results
from orchestrator.cosim import master
from orchestrator.exports import ssp
from orchestrator.run import ensure_fmus


def _scenario(catenary: str) -> scenario.Scenario:
    sc = scenario.load("default").with_changes(catenary=catenary)
    sc.catenary_preset = None  # the FMU's default (3s-75-115): no rebuild of the native FMU
    sc.x_end_m = sc.x_start_m + 57.0  # one span: a short run
    sc.analysis_from_m, sc.analysis_to_m = sc.x_start_m, sc.x_end_m
    return sc


def _libcosim(path: Path, sc: scenario.Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Run the SSP with libcosim step by step; the pantograph's strip force and the catenary's
    contact height at every communication point after t = 0."""
    log_output_level(CosimLogLevel.WARNING)
    h_ns = int(round(sc.step_s * 1e9))
    ex = CosimExecution.from_ssp_file(str(path), step_size=h_ns)
    pan = ex.slave_index_from_instance_name("pantograph1")
    cat = ex.slave_index_from_instance_name("catenary")
    pv = {v.name.decode(): v.reference for v in ex.slave_variables(pan)}
    cv = {v.name.decode(): v.reference for v in ex.slave_variables(cat)}
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    F, z = np.empty(sc.n_steps), np.empty(sc.n_steps)
    for n in range(sc.n_steps):
        assert ex.step(), f"libcosim step {n} failed"
        F[n] = obs.last_real_values(pan, [pv["strip[1].force"]])[0]
        z[n] = obs.last_real_values(cat, [cv["contact[1].z"]])[0]
    return F, z


@pytest.mark.parametrize("catenary", ["native", "modal"])
def test_libcosim_runs_the_exported_system_like_our_master(tmp_path, catenary):
    sc = _scenario(catenary)
    fmus = ensure_fmus(sc)
    path = ssp.export(sc, fmus, tmp_path / "system.ssp")
    F_cosim, z_cosim = _libcosim(path, sc)

    ours = {}
    for coupling in ("jacobi", "gauss-seidel"):
        s = _scenario(catenary).with_changes(coupling=coupling)
        out = tmp_path / coupling
        rep = master.run(s, fmus, out=out, progress=False)
        assert rep.ok, rep.reason
        d = results.read(out)
        ours[coupling] = (d["pantograph1.strip[1].force"][1:], d["catenary.contact[1].z"][1:])

    F_ja, z_ja = ours["jacobi"]
    F_gs, _ = ours["gauss-seidel"]
    rms = lambda a: float(np.sqrt(np.mean(a**2)))  # noqa: E731
    # the same scheme: the same numbers (to round-off of the time points)
    assert rms(F_cosim - F_ja) < 1e-6 * rms(F_ja), rms(F_cosim - F_ja)
    assert rms(z_cosim - z_ja) < 1e-6 * rms(z_ja)
    # the other scheme: within the difference between our two schemes
    scheme = rms(F_gs - F_ja)
    assert scheme > 0
    assert rms(F_cosim - F_gs) <= 1.05 * scheme + 1e-9
    assert rms(F_cosim - F_gs) < 0.05 * np.mean(F_gs)


def test_libcosim_runs_the_native_ssp_with_our_jacobi_numbers(tmp_path):
    """The SSP of Python-free FMUs only (`export-ssp --native`): libcosim's run is our Jacobi run of
    the same scenario, step for step, to 1e-9 N (the same scheme on the same FMUs: round-off)."""
    sc = scenario.load("default").with_changes(coupling="jacobi")
    sc.x_end_m = sc.x_start_m + 0.4 * sc.speed  # 0.4 s: 800 steps
    sc.analysis_from_m, sc.analysis_to_m = sc.x_start_m, sc.x_end_m
    sc = ssp.native_scenario(sc)
    assert sc.catenary_fmu_name == "catenary_modal_native"
    assert Path(sc.pantographs[0].fmu).name == ssp.NATIVE_PANTOGRAPH + ".fmu"
    fmus = ensure_fmus(sc)
    path = ssp.export(sc, fmus, tmp_path / "native.ssp")
    F_cosim, z_cosim = _libcosim(path, sc)
    rep = master.run(sc, fmus, out=tmp_path / "ours", progress=False)
    assert rep.ok, rep.reason
    d = results.read(tmp_path / "ours")
    F_ours, z_ours = d["pantograph1.strip[1].force"][1:], d["catenary.contact[1].z"][1:]
    assert np.max(np.abs(F_cosim - F_ours)) < 1e-9
    assert np.max(np.abs(z_cosim - z_ours)) < 1e-12  # metres: heights of centimetres, round-off 1e-17 m
    assert np.ptp(F_ours) > 10.0  # a live pantograph


def test_export_ssp_native_refuses_a_catenary_without_a_native_build(tmp_path, capsys):
    """--native with the FE catenary: one error line naming the model and the models that have one."""
    import argparse
    args = argparse.Namespace(scenario="default", catenary="fe", native=True, out=str(tmp_path / "x.ssp"))
    assert ssp.main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: catenary.model = 'fe'"), err
    for word in ssp.native_catenaries():
        assert word in err[0]
    assert set(ssp.native_catenaries().values()) == {"native", "fe-window-native"}
    assert not (tmp_path / "x.ssp").exists()
