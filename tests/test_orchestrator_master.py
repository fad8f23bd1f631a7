"""The master's mechanics with test-double FMUs (tests/test_orchestrator_doubles.py): coupling by
ports, static equilibrium, coupling schemes converging together, runs stopped half-way keeping
their results, bad scenarios refused before the first step."""

import errno
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from orchestrator import scenario
from orchestrator.analysis import results, stats
from orchestrator.cosim import coupling, master, session
from test_orchestrator_doubles import build, long_scenario

F0 = 120.0  # the spring pantograph's uplift (N)


def _scenario(wire="spring_wire", duration=0.5, step=0.5e-3, coupling="gauss-seidel", wire_params=None,
              pantographs=None, analysis=None, **run):
    d = {"name": "double",
         "catenary": {"model": "modal", "line": "c270", "fmu": str(build(wire)), "parameters": dict(wire_params or {})},
         "pantograph": pantographs or [{"preset": "test", "fmu": str(build("spring_pantograph"))}],
         "run": {"speed_kmh": 300.0, "x_start_m": 100.0, "duration_s": duration, "step_s": step, "coupling": coupling,
                 **run},
         "analysis": analysis or {"x_from_m": run.get("x_start_m", 100.0) + 83.3 * duration / 2}}
    return scenario.from_dict(d)


def _force(folder, p=1, s=1):
    d = results.read(folder)
    return d["time"], d[f"pantograph{p}.strip[{s}].force"], d


# --- coupling and physics ---------------------------------------------------------------------

def test_rigid_wire_static_force_and_result_layout(tmp_path):
    """Against a rigid wire the pantograph holds its static force; results have time, x_train first,
    every port of both FMUs, and run.json says completed."""
    sc = _scenario("rigid_wire", duration=0.2, wire_params={"z_level": 0.02})
    rep = master.run(sc, {}, out=tmp_path)
    assert rep.ok, rep.reason
    t, F, d = _force(tmp_path)
    assert d.dtype.names[:2] == ("time", "x_train")
    assert "catenary.contact[1].z" in d.dtype.names and "pantograph1.z_head" in d.dtype.names
    assert "catenary.contact[2].z" not in d.dtype.names  # only active contact points
    assert len(d) == sc.n_steps + 1
    assert np.allclose(F, F0, rtol=1e-12)
    assert np.allclose(d["pantograph1.strip[1].z_wire"], 0.02)
    assert np.allclose(d["x_train"], 100.0 + sc.speed * t)
    meta = results.read_meta(tmp_path)
    assert meta["status"] == "completed" and meta["rows"] == len(d)
    assert meta["stopped_at"]["step"] == sc.n_steps


def test_spring_wire_settles_at_static_deflection(tmp_path):
    """Mass-spring wire + one-mass pantograph: the contact force settles at the uplift F0 and the wire
    at F0 / k (static equilibrium of the coupled system)."""
    k = 4000.0
    sc = _scenario(duration=4.0, wire_params={"wire_stiffness": k, "wire_damping": 40.0})
    rep = master.run(sc, {}, out=tmp_path)
    assert rep.ok, rep.reason
    t, F, d = _force(tmp_path)
    late = t > 3.5
    assert np.mean(F[late]) == pytest.approx(F0, rel=1e-3)
    assert np.mean(d["catenary.contact[1].z"][late]) == pytest.approx(F0 / k, rel=1e-3)
    # the catenary's force input at each sample is the pantograph's output of the same sample
    assert np.array_equal(d["catenary.contact[1].force"], F)


def _coupled_force(tmp_path, coupling, step):
    sc = _scenario(duration=1.0, step=step, coupling=coupling,
                   wire_params={"wire_stiffness": 4000.0, "stiffness_variation": 0.3, "preload": F0})
    out = tmp_path / f"{coupling}-{step}"
    rep = master.run(sc, {}, out=out)
    assert rep.ok, rep.reason
    t, F, _ = _force(out)
    return t, F


def test_gauss_seidel_and_jacobi_agree_as_the_step_shrinks(tmp_path):
    """Span-like stiffness variation at 300 km/h: the two schemes differ by one step of lag on the
    wire side, so their difference falls (at least) linearly with the step."""
    diffs = []
    steps = (1e-3, 0.5e-3, 0.25e-3, 0.125e-3)
    for h in steps:
        _, gs = _coupled_force(tmp_path, "gauss-seidel", h)
        _, ja = _coupled_force(tmp_path, "jacobi", h)
        stride = int(round(1e-3 / h))  # compare on the common 1 ms grid
        diffs.append(np.max(np.abs(gs[::stride] - ja[::stride])))
    rates = np.log2(np.array(diffs[:-1]) / np.array(diffs[1:]))
    assert np.all(rates > 0.8), (diffs, rates)
    assert diffs[-1] < 0.01 * F0, diffs


def test_two_pantographs_map_to_contact_points(tmp_path):
    """Pantograph 1's strips are contacts 1.., pantograph 2's follow; offsets from the scenario."""
    pans = [{"preset": "test", "fmu": str(build("spring_pantograph")), "n_strips": 2, "strip_spacing_m": 0.6},
            {"preset": "test", "fmu": str(build("spring_pantograph")), "position_m": -10.0,
             "parameters": {"static_force": 80.0}}]
    sc = _scenario("rigid_wire", duration=0.3, pantographs=pans, x_start_m=200.0,
                   analysis={"x_from_m": 201.0, "x_to_m": 214.0})
    assert [c[:2] for c in sc.contacts()] == [(1, 1), (1, 2), (2, 1)]
    rep = master.run(sc, {}, out=tmp_path)
    assert rep.ok, rep.reason
    d = results.read(tmp_path)
    x = d["x_train"]
    assert np.allclose(d["catenary.contact[1].x"], x + 0.3)
    assert np.allclose(d["catenary.contact[2].x"], x - 0.3)
    assert np.allclose(d["catenary.contact[3].x"], x - 10.0)
    assert np.array_equal(d["catenary.contact[2].force"], d["pantograph1.strip[2].force"])
    assert np.array_equal(d["catenary.contact[3].force"], d["pantograph2.strip[1].force"])
    # each pantograph's total force starts at its own uplift
    assert d["pantograph1.strip[1].force"][0] + d["pantograph1.strip[2].force"][0] == pytest.approx(F0)
    assert d["pantograph2.strip[1].force"][0] == pytest.approx(80.0)
    # statistics per pantograph, each over its own passage of the analysis section
    st = stats.analyse(d, results.read_meta(tmp_path))
    assert set(st) >= {"pantograph1", "pantograph2", "uplift_at_support_max_mm", "filter"}
    assert st["pantograph1"]["mean_N"] == pytest.approx(F0, rel=1e-9)
    assert st["pantograph2"]["mean_N"] == pytest.approx(80.0, rel=1e-9)


def test_undeclared_parameter_is_refused_before_anything_runs(tmp_path):
    """A parameter the FMU does not declare is an error naming it, before any FMU is instantiated."""
    sc = _scenario("rigid_wire", duration=0.05)
    sc.catenary_preset = "3s-75-115"  # the rigid wire declares no `preset` (as the FE catenary)
    _refused(tmp_path, sc, master.MasterError, r"\[catenary\] parameter preset = '3s-75-115': the FMU rigid_wire.fmu "
             r"does not declare a parameter of that name; its parameters: .*z_level")


def test_parameter_of_the_wrong_type_is_refused(tmp_path):
    pans = [{"preset": "test", "fmu": str(build("spring_pantograph")), "parameters": {"mass": "heavy"}}]
    _refused(tmp_path, _scenario(pantographs=pans), master.MasterError,
             r"\[\[pantograph\]\] 1 parameter mass = 'heavy': .* declares it Real")
    pans[0]["parameters"] = {"n_strips": 1.5}
    _refused(tmp_path, _scenario(pantographs=pans), master.MasterError, r"n_strips = 1.5: .* declares it Integer")


def test_catenary_model_switch_drops_the_modal_preset():
    """`--catenary fe` on a modal scenario: the modal preset goes with the modal model."""
    sc = scenario.load("default")
    assert sc.with_changes(catenary="native").catenary_preset == "3s-75-115"
    assert sc.with_changes(catenary="fe").catenary_preset is None


def test_fmu_warnings_reach_the_user_and_run_json(tmp_path):
    """A warning the FMU logs (status warning, logging off) is shown as a warning and kept in run.json."""
    sc = _scenario(duration=0.05, wire_params={"warn_at": 0.01})
    with pytest.warns(session.FmuWarning, match=r"catenary: warn_at = 0.01 s reached"):
        rep = master.run(sc, {}, out=tmp_path)
    assert rep.ok
    assert results.read_meta(tmp_path)["fmu_warnings"] == {"catenary": ["warn_at = 0.01 s reached"]}


def test_a_rig_inserted_between_catenary_and_pantograph_by_the_plan(tmp_path):
    """A third FMU spliced into the three links by ports, without touching the loop: under
    Gauss-Seidel (catenary, rig, pantograph) the wire reaches the pantograph in the same step and
    the force reaches the catenary one step late; the coupled system still settles at F0 / k."""
    k = 4000.0
    sc = _scenario(duration=3.0, wire_params={"wire_stiffness": k, "wire_damping": 40.0})
    plan = coupling.plan_for(sc.contacts(), sc.speed)
    link = {(lk.source, lk.output): lk for lk in plan.links}
    with pytest.raises(master.MasterError, match=r"^rig parameter gain = 2.0: the FMU pass_rig.fmu "
                                                 r"does not declare"):  # an inserted FMU's settings are checked too
        bad = plan.insert("rig", after="catenary", routes=[], constants={"gain": 2.0})
        master.run(sc, {"rig": build("pass_rig")}, out=tmp_path / "bad", plan=bad)
    plan = plan.insert("rig", after="catenary", routes=[
        (link["pantograph1", "strip[1].force"], "force_in", "force_out"),
        (link["catenary", "contact[1].z"], "z_in", "z_out"), (link["catenary", "contact[1].vz"], "vz_in", "vz_out")])
    assert plan.order == ("catenary", "rig", "pantograph1")
    assert coupling.Link("rig", "force_out", "catenary", "contact[1].force") in plan.links
    rep = master.run(sc, {"rig": build("pass_rig")}, out=tmp_path, plan=plan)
    assert rep.ok, rep.reason
    d = results.read(tmp_path)
    assert np.array_equal(d["pantograph1.strip[1].z_wire"], d["catenary.contact[1].z"])
    assert np.array_equal(d["rig.force_in"], d["pantograph1.strip[1].force"])
    assert np.array_equal(d["catenary.contact[1].force"][2:], d["pantograph1.strip[1].force"][1:-1])
    late = d["time"] > 2.5
    assert np.mean(d["catenary.contact[1].z"][late]) == pytest.approx(F0 / k, rel=1e-3)
    assert [lk["source"] for lk in results.read_meta(tmp_path)["links"]].count("rig") == 3


def test_realtime_paces_to_wall_clock(tmp_path):
    sc = _scenario("rigid_wire", duration=0.1)
    t0 = time.perf_counter()
    rep = master.run(sc, {}, out=tmp_path, realtime=True)
    wall = time.perf_counter() - t0
    assert rep.ok and wall >= 0.1
    r = rep.realtime
    assert r["steps"] == sc.n_steps and r["deadline_ms"] == pytest.approx(0.5)
    assert r["step_ms_p50"] <= r["step_ms_p99"] <= r["step_ms_max"]
    assert 0 <= r["overruns"] <= sc.n_steps
    assert results.read_meta(tmp_path)["realtime"]["overruns"] == r["overruns"]


def test_a_compiled_system_runs_as_compiled_whatever_the_scenario_does_after(tmp_path):
    """The master runs the System (cosim.system.compile_system) alone: a scenario changed after its
    compilation changes nothing of the run, which equals the scenario's own master.run bit for bit."""
    from dataclasses import FrozenInstanceError

    from orchestrator.cosim.system import compile_system

    pans = [{"preset": "test", "fmu": str(build("spring_pantograph"))},
            {"preset": "test", "fmu": str(build("spring_pantograph")), "position_m": -2.0}]
    win = {"x_from_m": 104.0, "x_to_m": 106.0}
    sc = _scenario(duration=0.1, coupling="jacobi", pantographs=pans, analysis=win)
    system = compile_system(sc, {})
    assert [c.role for c in system.components] == list(system.plan.order) == ["catenary", "pantograph1", "pantograph2"]
    with pytest.raises(FrozenInstanceError):
        system.coupling = "gauss-seidel"
    sc.speed_kmh, sc.coupling, sc.duration_s = 100.0, "gauss-seidel", 0.2
    sc.pantographs[1].position_m = -4.0
    rep = master.run_system(system, out=tmp_path / "system")
    ref = master.run(_scenario(duration=0.1, coupling="jacobi", pantographs=pans, analysis=win), {},
                     out=tmp_path / "scenario")
    assert rep.ok and ref.ok and rep.steps == ref.steps == 200
    a, b = results.read(tmp_path / "system"), results.read(tmp_path / "scenario")
    assert a.dtype.names == b.dtype.names and all(np.array_equal(a[n], b[n]) for n in a.dtype.names)
    meta = results.read_meta(tmp_path / "system")
    assert meta["coupling"] == "jacobi" and meta["speed_m_s"] == 300.0 / 3.6
    assert meta["contacts"][1]["offset_m"] == -2.0


# --- runs stopped half-way keep their results -------------------------------------------------

def test_interrupted_run_keeps_results(tmp_path):
    sc = _scenario(duration=0.5)
    rep = master.run(sc, {}, out=tmp_path, stop_at_step=500)
    assert rep.status == "interrupted" and rep.steps == 500
    d = results.read(tmp_path)
    assert len(d) == 501 and d["time"][-1] == pytest.approx(0.25)
    meta = results.read_meta(tmp_path)
    assert meta["status"] == "interrupted" and meta["stopped_at"]["step"] == 500
    assert "Ctrl-C" in meta["reason"]


def test_fmu_error_half_way_names_fmu_step_time_and_message(tmp_path):
    sc = _scenario(duration=0.5, wire_params={"fail_at": 0.25})
    rep = master.run(sc, {}, out=tmp_path)
    assert rep.status == "error"
    assert "catenary" in rep.reason and "fmi2DoStep" in rep.reason and "step 499" in rep.reason
    assert "fail_at = 0.25 s reached" in rep.reason  # the FMU's own log message
    d = results.read(tmp_path)
    assert d["time"][-1] == pytest.approx(0.2495) and len(d) == 500
    meta = results.read_meta(tmp_path)
    assert meta["status"] == "error" and meta["stopped_at"]["time_s"] == pytest.approx(0.2495)


def test_an_unexpected_exception_propagates_with_the_results_kept(tmp_path):
    """A bug (here raised by the test hook) is not swallowed: it propagates, and run.json still says
    the run ended in error, why, and keeps the rows written."""
    def inject(step, instances):
        if step == 600:
            raise LookupError("a bug in the loop")

    with pytest.raises(LookupError, match="a bug in the loop"):
        master.run(_scenario("rigid_wire", duration=0.5), {}, out=tmp_path, inject=inject)
    meta = results.read_meta(tmp_path)
    assert meta["status"] == "error" and meta["reason"] == "LookupError: a bug in the loop"
    assert len(results.read(tmp_path)) == meta["rows"] == 601


def test_nan_half_way_stops_and_keeps_results(tmp_path):
    sc = _scenario(duration=0.5, wire_params={"nan_at": 0.3})
    rep = master.run(sc, {}, out=tmp_path)
    assert rep.status == "error" and "catenary.contact[1].z" in rep.reason
    d = results.read(tmp_path)
    assert np.all(np.isfinite(d["catenary.contact[1].z"]))
    assert d["time"][-1] == pytest.approx(0.2995)


def _long_run(tmp_path, out, *extra):
    toml = long_scenario(tmp_path)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "run", str(toml), "--out", str(out),
                             "--no-plots", *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, text=True)


def _wait_for_record(out, size=200_000):
    record = out / results.RECORD
    deadline = time.time() + 60
    while time.time() < deadline and (not record.exists() or record.stat().st_size < size):
        time.sleep(0.1)


@pytest.mark.parametrize("sig, code, name", [(signal.SIGINT, 130, "SIGINT (Ctrl-C)"), (signal.SIGTERM, 143, "SIGTERM")])
def test_a_signal_keeps_every_completed_step(tmp_path, sig, code, name):
    """SIGINT or SIGTERM to `catenary-hil run`: exit 128 + signal, every completed step recorded,
    run.json says interrupted, by what, and how many steps are kept; the CSV is exported. While
    the run goes, a second run into its folder is refused with one error line."""
    out = tmp_path / "out"
    first = _long_run(tmp_path, out)
    _wait_for_record(out)
    second = _long_run(tmp_path, out, "--overwrite")
    _, err2 = second.communicate(timeout=60)
    assert second.returncode == 2, err2
    assert err2.strip().splitlines()[-1].startswith(f"error: results folder {out} is in use by another run (pid "), err2
    first.send_signal(sig)
    _, err = first.communicate(timeout=60)
    assert first.returncode == code, err
    meta = results.read_meta(out)
    assert meta["status"] == "interrupted" and name in meta["reason"]
    steps = meta["stopped_at"]["step"]
    assert steps > 1000 and f"{steps} steps kept" in meta["reason"]
    d = results.read(out)
    assert len(d) == steps + 1 == meta["rows"]  # t = 0 and every completed step
    assert d["time"][-1] == pytest.approx(meta["stopped_at"]["time_s"])
    assert len(results.read(out)) == len(np.loadtxt(out / "results.csv", delimiter=",", skiprows=1))
    assert "interrupted" in err and "kept" in err and "Traceback" not in err


def test_a_full_disk_stops_the_run_with_what_was_written_kept(tmp_path, monkeypatch, capsys):
    """The record's write fails with ENOSPC after two batches: the run ends with status error, one
    error line says why, run.json says so and how many rows are kept; those rows read back."""
    real = results.ResultsWriter._write_batch
    calls = []

    def write_batch(self, cols):
        calls.append(cols.shape[1])
        if len(calls) > 2:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real(self, cols)

    monkeypatch.setattr(results.ResultsWriter, "_write_batch", write_batch)
    toml = tmp_path / "s.toml"
    toml.write_text(f"""
[catenary]
model = "modal"
fmu = "{build('rigid_wire')}"
[[pantograph]]
preset = "test"
fmu = "{build('spring_pantograph')}"
[run]
x_start_m = 100.0
duration_s = 1.0
""")
    from orchestrator import cli
    assert cli.main(["run", str(toml), "--out", str(tmp_path / "out"), "--no-plots"]) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err
    line = [ln for ln in err.splitlines() if ln.startswith("run error")]
    assert len(line) == 1 and "ENOSPC: No space left on device" in line[0], err
    meta = results.read_meta(tmp_path / "out")
    assert meta["status"] == "error" and "No space left on device" in meta["reason"]
    assert meta["rows"] == calls[0] + calls[1] == len(results.read(tmp_path / "out"))


def test_a_finished_run_is_not_overwritten_without_asking(tmp_path):
    sc = _scenario("rigid_wire", duration=0.01)
    assert master.run(sc, {}, out=tmp_path).ok
    before = (tmp_path / results.RECORD).read_bytes()
    with pytest.raises(results.FolderError, match=r"holds the results of an earlier run \(status completed, finished "
                                                   r".*\); give another --out, or --overwrite to replace them"):
        master.run(sc, {}, out=tmp_path)
    assert (tmp_path / results.RECORD).read_bytes() == before
    sc.speed_kmh = 200.0
    assert master.run(sc, {}, out=tmp_path, overwrite=True).ok
    assert results.read_meta(tmp_path)["speed_m_s"] == pytest.approx(200 / 3.6)


def test_a_folder_in_use_is_refused_before_any_fmu_is_loaded(tmp_path):
    claim = results.Claim(tmp_path / "busy")
    try:
        with pytest.raises(results.FolderError, match=r"is in use by another run \(pid \d+"):
            master.run(_scenario("rigid_wire", duration=0.01), {}, out=tmp_path / "busy", overwrite=True)
    finally:
        claim.release()
    assert not (tmp_path / "busy").exists()  # the claim created it and nothing was written


def test_a_record_cut_mid_batch_reads_to_its_last_complete_batch(tmp_path):
    sc = _scenario("rigid_wire", duration=0.6)  # 1201 rows: batches of 500, 500, 201
    master.run(sc, {}, out=tmp_path)
    record = tmp_path / results.RECORD
    whole = record.read_bytes()
    record.write_bytes(whole[:-1000])  # a kill in the middle of the last batch
    d = results.read(tmp_path)
    assert len(d) == 1000 and d["time"][-1] == pytest.approx(999 * 0.5e-3)
    assert results.read(tmp_path, ["time", "x_train"]).dtype.names == ("time", "x_train")


def test_a_csv_only_folder_reads_and_drops_a_partial_last_line(tmp_path):
    """Folders written before the columnar record hold results.csv only."""
    sc = _scenario("rigid_wire", duration=0.01)
    master.run(sc, {}, out=tmp_path)
    n = len(results.read(tmp_path))
    (tmp_path / results.RECORD).unlink()
    with open(tmp_path / results.CSV, "a") as f:
        f.write("0.0105,101.2,83.3")  # a row cut by a kill mid-write
    assert len(results.read(tmp_path)) == n


# --- bad scenarios fail before the first step, saying what to fix ----------------------------

def _refused(tmp_path, sc, exc, match):
    out = tmp_path / "refused"
    with pytest.raises(exc, match=match):
        master.run(sc, {}, out=out)
    assert not (out / "results.csv").exists()


def test_unknown_pantograph_preset(tmp_path):
    sc = _scenario(pantographs=[{"preset": "atr95-typo", "fmu": str(build("spring_pantograph"))}])
    _refused(tmp_path, sc, master.MasterError, r"cannot start.*pantograph1.*initialisation.*'atr95-typo'.*known: test")


def test_unknown_line_preset(tmp_path):
    sc = _scenario()
    sc.line = "c999"
    _refused(tmp_path, sc, scenario.ScenarioError, r"line = 'c999': neither a line preset \(c270, ")


def test_missing_fmu(tmp_path):
    sc = _scenario()
    sc.catenary_fmu = str(tmp_path / "nowhere.fmu")
    _refused(tmp_path, sc, scenario.ScenarioError, r"catenary.fmu = .*nowhere.fmu.*not found.*catenary-hil build")


def test_missing_built_fmu(tmp_path):
    sc = _scenario()
    sc.catenary_fmu = None
    _refused(tmp_path, sc, master.MasterError, r"catenary FMU catenary_modal.fmu not found.*catenary-hil build")


@pytest.mark.parametrize("speed", [-10.0, 0.0])
def test_negative_or_zero_speed(tmp_path, speed):
    sc = _scenario()
    sc.speed_kmh = speed
    _refused(tmp_path, sc, scenario.ScenarioError, r"speed_kmh = .* must be a positive number of km/h")


def test_speed_at_or_above_wave_speed(tmp_path):
    """c270 contact wire: sqrt(30 kN / 1.35 kg/m) = 149.1 m/s = 536.7 km/h."""
    c = np.sqrt(30000 / 1.35) * 3.6
    sc = _scenario()
    sc.speed_kmh = c
    _refused(tmp_path, sc, scenario.ScenarioError, r"at or above the wave speed.*536.7 km/h")
    # a tension override raises the wave speed: the same speed is then allowed (with an advisory)
    sc.catenary_parameters["contact_wire.tension"] = 40000.0
    notes = scenario.check(sc)
    assert any("EN 50119" in n for n in notes)


def test_analysis_section_outside_the_run(tmp_path):
    sc = _scenario(duration=0.5)
    sc.analysis_from_m, sc.analysis_to_m = 90.0, 120.0
    _refused(tmp_path, sc, scenario.ScenarioError, r"\[analysis\] section 90.0 - 120.0 m lies outside the run")


def test_unknown_key_and_speed_unit_hint():
    with pytest.raises(scenario.ScenarioError, match="speed_kmh"):
        scenario.from_dict({"run": {"speed": 300}})


def test_shipped_scenarios_are_valid():
    names = scenario.shipped()
    assert {"default", "en50318-250", "en50318-300", "two-pantographs"} <= set(names)
    for name in names:
        sc = scenario.load(name)
        scenario.check(sc)
    d = scenario.load("default")
    assert (d.catenary_model, d.line, d.catenary_preset, d.speed_kmh) == ("modal", "c270", "3s-75-115", 300.0)
    assert d.pantographs[0].preset == "3mass-hs"
    two = scenario.load("two-pantographs")
    assert two.pantographs[0].position_m - two.pantographs[1].position_m == 200.0


def test_cli_lists_shipped_scenarios(capsys):
    from orchestrator import cli
    assert cli.main(["scenarios"]) == 0
    out = capsys.readouterr().out
    for name in ("default", "en50318-250", "en50318-300", "two-pantographs"):
        assert name in out
    assert "INVALID" not in out


def test_a_file_size_limit_stops_the_run_cleanly(tmp_path):
    """The operating system refuses the write (RLIMIT_FSIZE, as a full disk would with ENOSPC): the
    run ends with status error and the rows written before kept, in a process of its own."""
    script = f"""
import resource, signal, sys
sys.path.insert(0, {str(Path(__file__).parent)!r})
from pathlib import Path
from orchestrator.cosim import master, session
from test_orchestrator_master import _scenario
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # the write then fails with EFBIG instead of killing
sc = _scenario("rigid_wire", duration=2.0)
for fmu in (sc.catenary_fmu, sc.pantographs[0].fmu):  # unpacked before the limit
    session.PROCESS_UNZIP_CACHE.folder(fmu)
resource.setrlimit(resource.RLIMIT_FSIZE, (300_000, 300_000))
rep = master.run(sc, {{}}, out=Path({str(tmp_path / 'out')!r}), progress=False)
print(rep.status, rep.steps)
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split()[0] == "error"
    meta = results.read_meta(tmp_path / "out")
    assert meta["status"] == "error" and "EFBIG" in meta["reason"] and "rows written before are kept" in meta["reason"]
    d = results.read(tmp_path / "out")
    assert 0 < len(d) == meta["rows"] and (tmp_path / "out" / results.RECORD).stat().st_size <= 300_000
    # the CSV export of the kept rows fits under the limit here (the rigid wire's values are short)
    assert meta["csv"] == results.CSV
    assert len(np.loadtxt(tmp_path / "out" / results.CSV, delimiter=",", skiprows=1)) == len(d)
