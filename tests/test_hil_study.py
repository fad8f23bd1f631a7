"""`catenary-hil hil` end to end on a short run through the FMUs: the rig inserted by its ports, a
rig made ideal reproduces the ideal coupling, the compensation brings the rig back towards it, the
Table 4 / Figures 8-9 outputs, and bad rig input refused with one error line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from orchestrator import cli, scenario
from orchestrator.study import hil

SPAN = 57.0


def _sc(spans=1, **rig):
    """A short run: half a span of start, then `spans` spans analysed."""
    d = {"name": "hil-short", "catenary": {"model": "modal", "line": "c270", "preset": "3s-75-115"},
         "pantograph": [{"preset": "3mass-hs"}],
         "run": {"speed_kmh": 300.0, "x_start_m": 114.0, "x_end_m": 114.0 + (0.5 + spans) * SPAN},
         "analysis": {"x_from_m": 114.0 + 0.5 * SPAN, "x_to_m": 114.0 + (0.5 + spans) * SPAN}}
    if rig:
        d["rig"] = rig
    return scenario.from_dict(d)


@pytest.fixture(scope="module")
def fmus():
    return hil.ensure_fmus(_sc())


def _pct(row, ideal):
    return {k: 100 * (row[k] / ideal[k] - 1) for k, _ in hil.TABLE_KEYS}


def test_an_ideal_rig_reproduces_the_ideal_coupling(fmus):
    """No converters, no shoe mass, no transport delay, a 2 kHz servo: what is left is the one-sample
    force path, which the predictor takes out; then the rig is the ideal coupling to 0.5 % (1 % in
    0-2 Hz: the two-span section holds less than three periods of the span-passing frequency)."""
    sc = _sc(spans=2)
    ideal = hil.case_row("ideal", hil.couple(sc, fmus, None), sc)
    near = {"force_bits": 0, "stroke_bits": 0, "shoe_mass": 0.0, "transport_delay": 0.0,
            "actuator_frequency": 2000.0, "ramp_time": 0.0, "predictor": True}
    rec = hil.couple(sc, fmus, near)
    assert rec.status == "completed", rec.reason
    for k, v in _pct(hil.case_row("rig", rec, sc), ideal).items():
        assert abs(v) < (1.0 if k == "rms_0_2_N" else 0.5), (k, v)


def test_study_writes_table_4_and_the_compensation_helps(fmus, tmp_path, capsys):
    sc_file = tmp_path / "s.toml"
    sc_file.write_text(Path(scenario.shipped()["default"]).read_text()
                       .replace('x_end_m = 684.0', f'x_end_m = {114.0 + 1.5 * SPAN}')
                       .replace('x_from_m = 228.0', f'x_from_m = {114.0 + 0.5 * SPAN}')
                       .replace('x_to_m = 684.0', f'x_to_m = {114.0 + 1.5 * SPAN}'))
    rc = cli.main(["hil", str(sc_file), "--out", str(tmp_path / "out")])
    assert rc == 0
    doc = json.loads((tmp_path / "out" / "hil.json").read_text())
    rows = {r["case"]: r for r in doc["rows"]}
    assert list(rows) == ["ideal", "uncompensated", "compensated"]
    for case in ("uncompensated", "compensated"):
        for key in ("std_N", "rms_0_2_N", "rms_7_18_N", "rms_0_20_N", "pct_std", "pct_0_2", "pct_7_18", "pct_0_20"):
            assert key in rows[case]
        assert rows[case]["pct_7_18"] == pytest.approx(100 * (rows[case]["rms_7_18_N"] / rows["ideal"]["rms_7_18_N"] - 1))
    # the rig's lag moves the dropper band; the compensation takes most of that out
    assert abs(rows["uncompensated"]["pct_0_20"]) > 1.0
    for pct in ("pct_std", "pct_7_18", "pct_0_20"):
        assert abs(rows["compensated"][pct]) < 0.5 * abs(rows["uncompensated"][pct]), pct
    assert set(doc["spectra"]) == {"ideal", "uncompensated", "compensated"}
    assert len(doc["spectra"]["ideal"]["f_Hz"]) == len(doc["spectra"]["ideal"]["force_N"]) > 10
    md = (tmp_path / "out" / "hil.md").read_text()
    assert "| compensated |" in md and "7-18 Hz" in md
    assert (tmp_path / "out" / "hil_spectra.png").stat().st_size > 1000


def test_bad_rig_input_is_one_error_line(fmus, tmp_path, capsys):
    rig = tmp_path / "rig.toml"
    rig.write_text("[rig]\nactuator_frequency = -5.0\n")
    rc = cli.main(["hil", "default", "--rig", str(rig), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and err[0].startswith("error: ")
    assert "actuator_frequency = -5.0 must be a finite positive number" in err[0]
    rig.write_text("[rig]\nbandwidth = 5.0\n")
    rc = cli.main(["hil", "default", "--rig", str(rig), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "bandwidth" in err and err.startswith("error: ")


def test_safety_stop_ends_the_run_with_its_reason(fmus):
    rec = hil.couple(_sc(), fmus, {"force_limit": 170.0, "ramp_time": 0.0})
    assert rec.status == "error"
    assert "rig safety stop" in rec.reason and "beyond force_limit 170 N" in rec.reason
    assert rec.time.size >= 2 and rec.time[-1] < _sc().end_time  # the samples before the stop are kept


def test_open_loop_without_rig_reproduces_the_coupled_run(fmus):
    """Played back without a rig, the numerical run's wire gives the pantograph exactly the force it
    had in the coupled run: the open loop's first iteration is the ideal coupling, and its fixed point."""
    sc = _sc()
    ideal = hil.case_row("ideal", hil.couple(sc, fmus, None), sc)
    rows = hil.open_loop(sc, fmus, None, 1, ideal)
    assert rows[0]["force_change_rms_N"] < 1e-9
    for _, pct in hil.TABLE_KEYS:
        assert abs(rows[0][pct]) < 1e-9


def test_hardware_like_pantograph_runs_on_the_rig_and_feels_the_stagger(fmus):
    """The hardware-like pantograph through its FMU on the compensated rig: the slider's lateral
    position reaches its rolling strips, and its result differs from the plain 3-mass model's."""
    sc = _sc()
    comp = {"ramp_time": 0.0, **{c: True for c in hil.COMPENSATION}}
    plain = hil.case_row("plain", hil.couple(sc, fmus, comp), sc)
    sc_hw = _sc()
    sc_hw.pantographs[0].preset = "3mass-hw"
    rec = hil.couple(sc_hw, fmus, comp)
    assert rec.status == "completed", rec.reason
    hw = hil.case_row("hw", rec, sc_hw)
    no_stagger = hil.couple(sc_hw, fmus, {**comp, "stagger_amplitude": 0.0})
    assert abs(hw["std_N"] / plain["std_N"] - 1) > 0.02
    assert hil.case_row("hw0", no_stagger, sc_hw)["std_N"] != pytest.approx(hw["std_N"], rel=1e-3)


def test_rig_table_from_scenario_and_file(tmp_path):
    sc = _sc(actuator_frequency=60.0, transport_delay=1e-3)
    assert sc.rig == {"actuator_frequency": 60.0, "transport_delay": 1e-3}
    assert scenario.from_dict(sc.to_dict()).rig == sc.rig
    f = tmp_path / "rig.toml"
    f.write_text("[rig]\ntransport_delay = 0.0015\nshoe_mass = 2.0\n")
    assert hil.rig_table(sc, str(f)) == {"actuator_frequency": 60.0, "transport_delay": 1.5e-3, "shoe_mass": 2.0}
    with pytest.raises(scenario.ScenarioError, match=r"\[rig\] must be a table"):
        scenario.from_dict({"rig": 3})
    with pytest.raises(hil.HilError, match="set by the case"):
        hil.study(sc, {}, {"predictor": True})


def test_rig_routes_splice_the_direct_links():
    """Spliced by the routes, the direct coupling of a two-strip pantograph on contacts 3 and 4 becomes
    the rig's links of rig_connections (renumbered): what a master keeping links as data inserts."""
    from fmus.common import ports
    from orchestrator.cosim.hil_coupling import rig_routes
    routes, added = rig_routes([3, 4])
    direct = [lk for lk, _, _ in routes]
    assert ("catenary", "contact[3].z", "pantograph", "strip[1].z_wire") in direct
    assert ("pantograph", "strip[2].force", "catenary", "contact[4].force") in direct
    spliced = set(added)
    for (src, out, dst, inp), rig_in, rig_out in routes:
        spliced |= {(src, out, "rig", rig_in), ("rig", rig_out, dst, inp)}
    ren = {f"contact[{s}].{f}": f"contact[{k}].{f}" for s, k in ((1, 3), (2, 4)) for f in ("z", "vz", "force")}
    expected = {(a, ren.get(b, b) if a == "catenary" else b, c, ren.get(d, d) if c == "catenary" else d)
                for a, b, c, d in ports.rig_connections(2)}
    assert spliced == expected


def test_a_scenario_with_a_rig_table_runs_the_rig_inside_the_master(tmp_path):
    """`catenary-hil run` on a scenario with [rig]: the master runs the plan with the rig inserted
    after the catenary, each spliced link recorded on both sides: the catenary gets the rig's
    measured force, the pantograph the rig's shoe as its wire, the rig the pantograph's force."""
    from orchestrator import run
    from orchestrator.analysis import results
    sc = _sc(actuator_frequency=60.0, ramp_time=0.0, identify=True)
    sc.x_end_m = 114.0 + 0.2 * SPAN
    sc.analysis_from_m, sc.analysis_to_m = 114.0 + 0.05 * SPAN, 114.0 + 0.2 * SPAN
    res = run.run_scenario(sc, tmp_path / "r", plots=False, progress=False)
    assert res.report.ok, res.report.reason
    meta = results.read_meta(tmp_path / "r")
    assert [f for f in meta["fmus"]] == ["catenary", "rig", "pantograph1"]
    links = {(lk["source"], lk["output"], lk["target"], lk["input"]) for lk in meta["links"]}
    assert ("catenary", "x_train", "rig", "x_train") in links
    assert ("rig", "contact[1].y", "pantograph1", "strip[1].y_wire") in links
    assert not any({lk[0], lk[2]} == {"catenary", "pantograph1"} for lk in links)  # every direct link cut
    d = results.read(tmp_path / "r")
    assert (d["catenary.contact[1].force"] == d["rig.strip[1].force"]).all()
    assert (d["pantograph1.strip[1].z_wire"] == d["rig.contact[1].z"]).all()
    assert (d["rig.contact[1].force"] == d["pantograph1.strip[1].force"]).all()
    assert (d["rig.strip[1].z_wire"] == d["catenary.contact[1].z"]).all()
    # the rig identified its 60 Hz servo before the test, with its uncertainty
    assert d["rig.identified.frequency"][0] == pytest.approx(60.0, rel=0.01)
    assert 0 < d["rig.identified.frequency_std"][0] < 0.6
    # the rig starts loaded: the catenary's first step gets the pantograph's force at rest
    assert d["catenary.contact[1].force"][0] == pytest.approx(d["pantograph1.strip[1].force"][0], rel=1e-12)
    assert d["catenary.contact[1].force"][0] > 50.0
    # the rig is not transparent: its 60 Hz servo moves the shoe off the wire
    assert abs(d["rig.contact[1].z"] - d["catenary.contact[1].z"]).max() > 1e-5


def test_bad_rig_files_and_sample_rate_are_one_error_line(fmus, tmp_path, capsys):
    """rig = 5, a folder, a non-UTF-8 file, and a sample rate that does not divide the step: one
    `error:` line each naming what is wrong, before the first step."""
    rig = tmp_path / "rig.toml"
    cases = [("rig = 5\n", "rig = 5 must be a table"), (None, "is a folder"),
             (b"[rig]\nshoe_mass = 1.0 # \xff\xfe\n", "not UTF-8"),
             ("[rig]\nsample_rate = 3000.0\n", "[rig] sample_rate = 3000.0 Hz: the scenario's step [run] step_s")]
    for text, words in cases:
        path = tmp_path / "folder" if text is None else rig
        if text is None:
            path.mkdir(exist_ok=True)
        elif isinstance(text, bytes):
            rig.write_bytes(text)
        else:
            rig.write_text(text)
        rc = cli.main(["hil", "default", "--rig", str(path), "--out", str(tmp_path / "o")])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and err[0].startswith("error: ") and words in err[0], (words, err)
        assert not (tmp_path / "o" / "runs").exists()  # refused before any run


def test_a_stopped_case_is_a_finding_and_the_others_are_kept(fmus, tmp_path):
    """A cell force limit below the static force stops every rig case: each row says why, with its
    loss of contact and stability; the ideal coupling's row is complete; each run keeps its run.json."""
    sc = _sc()
    res = hil.study(sc, fmus, {"force_limit": 100.0}, out=tmp_path)
    rows = {r["case"]: r for r in res["rows"]}
    assert "std_N" in rows["ideal"] and rows["ideal"]["loss_of_contact_pct"] == 0.0
    for case in ("uncompensated", "compensated"):
        r = rows[case]
        assert "std_N" not in r and "beyond force_limit 100 N" in r["stop_reason"], r
        assert "loss_of_contact_pct" in r and r["stable"] is True
    runs = sorted((tmp_path / "runs").iterdir())
    assert len(runs) == 3
    assert all(json.loads((d / "run.json").read_text())["status"] in ("completed", "error") for d in runs)


def test_a_running_away_loop_is_reported_unstable(fmus, tmp_path, capsys):
    """A 40 Hz servo behind 1 ms of delay, uncompensated: the loop runs away (the interface generates
    energy while the contact is lost); the stability observer stops it and says so in hil.json and
    hil.md; the compensated case on the same rig runs to the end and is kept."""
    sc_file = tmp_path / "s.toml"
    sc_file.write_text(Path(scenario.shipped()["default"]).read_text()
                       .replace('x_end_m = 684.0', f'x_end_m = {114.0 + 2.0 * SPAN}')
                       .replace('x_from_m = 228.0', f'x_from_m = {114.0 + 0.5 * SPAN}')
                       .replace('x_to_m = 684.0', f'x_to_m = {114.0 + 2.0 * SPAN}'))
    rig = tmp_path / "rig.toml"
    rig.write_text("[rig]\nactuator_frequency = 40.0\ntransport_delay = 0.001\n")
    rc = cli.main(["hil", str(sc_file), "--rig", str(rig), "--out", str(tmp_path / "out")])
    assert rc == 0
    doc = json.loads((tmp_path / "out" / "hil.json").read_text())
    rows = {r["case"]: r for r in doc["rows"]}
    assert rows["uncompensated"]["stable"] is False and "the loop runs away" in rows["uncompensated"]["stop_reason"]
    assert rows["uncompensated"]["loss_of_contact_pct"] > 1.0
    assert rows["compensated"]["stable"] is True and "pct_std" in rows["compensated"]
    assert "**no**" in (tmp_path / "out" / "hil.md").read_text()
    assert "warning: case uncompensated: loop unstable" in capsys.readouterr().err


def test_each_compensation_alone_is_stable(fmus):
    """Predictor, rolled-off inverse and inertia compensation, each alone on the default rig: every
    case runs to the end with the loop stable, the interface generating less than 5 % of the work
    through it (the inverse rolled off at 8 times the servo without the inertia compensation: over
    300 %, held by the valve's velocity limit)."""
    sc = _sc()
    res = hil.study(sc, fmus, {}, each=True)
    rows = {r["case"]: r for r in res["rows"]}
    for case in ("predictor alone", "inverse alone", "inertia compensation alone", "compensated"):
        assert rows[case]["status"] == "completed" and rows[case]["stable"], rows[case]
        assert rows[case]["loss_of_contact_pct"] == 0.0
    for case in ("predictor alone", "inverse alone"):
        assert abs(rows[case]["energy"]["generated_pct"]) < 5.0, rows[case]["energy"]
