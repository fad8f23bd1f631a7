"""End-to-end coupled runs through the master with the project's FMUs (built by fmus.build.ensure):
pantograph static force against a rigid wire, the mean contact force over a long run, Gauss-Seidel
and Jacobi converging together, `--catenary fe` on a modal scenario, and the command line
(run -> results, stats.json, plots; compare; export-ssp)."""

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from orchestrator import cli, scenario
from orchestrator.analysis import results, stats
from orchestrator.cosim import master
from orchestrator.run import ensure_fmus, fmu_dir
from test_orchestrator_doubles import build

STATIC, AERO = 70.0, 0.0125712  # set explicitly below: N, N s^2/m^2
V = 300 / 3.6


def _fmus(*names):
    from fmus import build as fb
    return {k: Path(v) for k, v in fb.ensure(list(names), fmu_dir()).items()}


def _sc(catenary="modal", spans=2.0, step=0.5e-3, coupling="gauss-seidel", pantograph=None, **cat):
    pan = {"preset": "3mass-hs", "parameters": {"static_force": STATIC, "aero_coefficient": AERO}}
    pan.update(pantograph or {})
    x0 = 114.0
    return scenario.from_dict({
        "name": "coupled", "catenary": {"model": catenary, "line": "c270", **cat},
        "pantograph": [pan],
        "run": {"speed_kmh": 300.0, "x_start_m": x0, "x_end_m": x0 + 57.0 * spans, "step_s": step,
                "coupling": coupling},
        "analysis": {"x_from_m": x0 + 57.0 * min(2.0, spans / 2), "x_to_m": x0 + 57.0 * spans}})


@pytest.mark.parametrize("preset, params, expected", [
    ("3mass-hs", {"static_force": STATIC, "aero_coefficient": AERO}, STATIC + AERO * V**2),
    ("en50318", {}, 120.0),  # the EN 50318 reference pantograph: 120 N, no aerodynamic force
])
def test_pantograph_on_rigid_wire_settles_at_static_plus_aero(tmp_path, preset, params, expected):
    fm = _fmus("pantograph_lumped")
    sc = scenario.from_dict({"catenary": {"model": "modal", "fmu": str(build("rigid_wire")),
                                          "parameters": {"z_level": 0.01}},
                             "pantograph": [{"preset": preset, "parameters": params}],
                             "run": {"speed_kmh": 300.0, "x_start_m": 100.0, "duration_s": 3.0}})
    rep = master.run(sc, fm, out=tmp_path)
    assert rep.ok, rep.reason
    d = results.read(tmp_path)
    F = d["pantograph1.strip[1].force"]
    assert F[-1] == pytest.approx(expected, rel=1e-4)
    assert np.all(d["pantograph1.strip[1].in_contact"][-100:] == 1)


def test_long_coupled_run_mean_force_is_static_plus_aero(tmp_path):
    """Over 16 spans of C270 (real-time modal catenary, native build where it exists: the same model,
    faster) the mean contact force over the analysis section is the pantograph's uplift to 1 %:
    in the mean, the catenary can only take what the pantograph pushes."""
    fm = {**_fmus("pantograph_lumped"), **_fmus("catenary_modal_native")}
    sc = _sc("native", spans=16)
    sc.record_every = 1
    rep = master.run(sc, fm, out=tmp_path)
    assert rep.ok, rep.reason
    st = stats.analyse(results.read(tmp_path), results.read_meta(tmp_path))["pantograph1"]
    uplift = STATIC + AERO * V**2
    assert st["mean_N"] == pytest.approx(uplift, rel=0.01), (st["mean_N"], uplift)
    assert st["loss_of_contact_pct"] == 0.0
    # the span-passing and dropper-passing content is there, and the bands add up
    assert st["rms_0_2_N"] > 1.0 and st["rms_7_18_N"] > 1.0
    assert st["rms_0_20_N"] == pytest.approx(st["std_N"], rel=1e-6)
    assert st["rms_0_2_N"] < st["rms_0_20_N"] and st["rms_7_18_N"] < st["rms_0_20_N"]


def test_gauss_seidel_and_jacobi_agree_as_the_step_shrinks_modal(tmp_path):
    """Native modal catenary + 3-mass pantograph over one span: the two schemes' contact forces
    come together as the communication (and internal) step shrinks."""
    fm = {**_fmus("pantograph_lumped"), **_fmus("catenary_modal_native")}
    diffs = []
    for h in (0.5e-3, 0.25e-3, 0.125e-3):
        F = {}
        for c in ("gauss-seidel", "jacobi"):
            out = tmp_path / f"{c}-{h}"
            rep = master.run(_sc("native", spans=1.0, step=h, coupling=c), fm, out=out)
            assert rep.ok, rep.reason
            F[c] = results.read(out)["pantograph1.strip[1].force"][:: int(round(0.5e-3 / h))]
        n = min(len(F["gauss-seidel"]), len(F["jacobi"]))
        diffs.append(np.sqrt(np.mean((F["gauss-seidel"][:n] - F["jacobi"][:n]) ** 2)))
    assert diffs[0] > diffs[1] > diffs[2], diffs
    assert diffs[2] < 0.6 * diffs[1], diffs
    assert diffs[2] < 0.02 * (STATIC + AERO * V**2), diffs


def test_fe_catenary_runs_a_modal_scenario(tmp_path):
    """`--catenary fe` on the default (modal) scenario: the modal preset goes with the modal model and
    the FE model runs the same ports."""
    sc = scenario.load("default").with_changes(catenary="fe")
    assert sc.catenary_preset is None
    sc.x_end_m, sc.analysis_from_m, sc.analysis_to_m = 114.0 + 20.0, 114.0, 134.0
    fm = ensure_fmus(sc)
    rep = master.run(sc, fm, out=tmp_path)
    assert rep.ok, rep.reason
    d = results.read(tmp_path)
    F = d["pantograph1.strip[1].force"]
    assert np.all(np.isfinite(F)) and F.mean() > 0


def test_cli_run_writes_results_stats_plots_and_compare(tmp_path, capsys):
    toml = tmp_path / "short.toml"
    toml.write_text("""
name = "short"
[catenary]
model = "native"
line = "c270"
preset = "3s-75-115"
[[pantograph]]
preset = "3mass-hs"
[run]
speed_kmh = 300.0
x_start_m = 114.0
x_end_m = 228.0
[analysis]
x_from_m = 171.0
x_to_m = 228.0
""")
    out = tmp_path / "a"
    assert cli.main(["run", str(toml), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "mean (N)" in printed and "r.m.s. 7-18 Hz" in printed and "real-time factor" in printed
    st = json.loads((out / "stats.json").read_text())
    assert set(st["pantograph1"]) == set(stats.STAT_KEYS)
    assert "uplift_at_support_max_mm" in st and "Butterworth" in st["filter"]
    for png in ("force.png", "displacement.png", "spectra.png"):
        assert (out / png).stat().st_size > 10_000
    # the same scenario at another speed, and the comparison of both
    out2 = tmp_path / "b"
    assert cli.main(["run", str(toml), "--out", str(out2), "--speed", "250", "--no-plots"]) == 0
    assert not (out2 / "force.png").exists()
    assert results.read_meta(out2)["speed_m_s"] == pytest.approx(250 / 3.6)
    assert cli.main(["compare", str(out), str(out2), "--out", str(tmp_path / "cmp")]) == 0
    assert (tmp_path / "cmp" / "compare_spectra.png").stat().st_size > 10_000
    # a bad scenario is refused with a message and exit code 2, nothing run
    assert cli.main(["run", str(toml), "--out", str(tmp_path / "c"), "--speed", "-5"]) == 2
    assert "speed_kmh = -5 must be a positive number of km/h" in capsys.readouterr().err
    assert not (tmp_path / "c").exists()


def test_cli_export_ssp(tmp_path):
    ssp = tmp_path / "default.ssp"
    assert cli.main(["export-ssp", "default", "--catenary", "native", "--out", str(ssp)]) == 0
    with zipfile.ZipFile(ssp) as z:
        names = set(z.namelist())
        ssd = z.read("SystemStructure.ssd").decode()
    assert {"SystemStructure.ssd", "resources/catenary_modal_native.fmu", "resources/pantograph_lumped.fmu"} <= names
    assert 'startElement="pantograph1" startConnector="strip[1].force" endElement="catenary" ' \
           'endConnector="contact[1].force"' in ssd
    assert '<ssv:Parameter name="preset"><ssv:String value="3mass-hs"/>' in ssd


@pytest.mark.parametrize("where, preset, known", [("pantograph", "atr95", "3mass-hs"),
                                                   ("catenary", "4s-60-120", "3s-75-115")])
def test_unknown_preset_of_a_real_fmu_fails_before_the_first_step(tmp_path, where, preset, known):
    """The master knows no model's presets: the FMU refuses an unknown one at initialisation and its
    message (which names the known ones) is in the error; nothing is stepped or written."""
    sc = _sc("modal", spans=1.0)
    if where == "pantograph":
        sc.pantographs[0].preset = preset
    else:
        sc.catenary_preset = preset
    fm = ensure_fmus(sc)
    with pytest.raises(master.MasterError, match=rf"cannot start.*{where}.*{preset}.*{known}"):
        master.run(sc, fm, out=tmp_path / "out")
    assert not (tmp_path / "out" / "results.csv").exists()
