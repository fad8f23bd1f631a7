"""Any tool's FMU in the loop (orchestrator/cosim/portmap.py): FMUs this project did not generate from
its port table, behind a port map, against our own FMUs.

- Parity: a pythonfmu pantograph (tests/foreign_fmus.py) whose ports are named otherwise and
  scaled in kN, mm, mm/s and km/h, with its height from the rail and its wire velocity downward
  positive, wraps our lumped model; behind the map it gives our pantograph's contact force and
  statistics to round-off, through the master, a study's record (`sweep`'s job) and the HIL rig's
  coupling, and through the commands around them: the `hil` study and its open loop, a `sweep` on
  Dask, and `export-ssp` (their names and units in the SSP, which Ecos runs). A hand-written C FMI
  3.0 pantograph in kN and mm gives the same one-mass model's force behind our ports. An FMI 3.0
  catenary (the native build, its variables renamed) gives the FMI 2.0 build's numbers bit for
  bit, in the full record and a study's.
- Conversion: the units of their model description give the scale of each port (closed form).
- Refusals: every bad map is one `error:` line naming our port and the rule, before any FMU loads;
  so are a `hil` study without the contact point height and an FMI 3.0 FMU in `export-ssp`.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from foreign_fmus import NOMINAL_MM, renamed_fmi3, their_pantograph, their_pantograph_fmi3
from orchestrator import scenario
from orchestrator.analysis import results
from orchestrator.cosim import master, portmap
from orchestrator.study import jobs, sweep
from orchestrator.run import ensure_fmus, run_scenario

MAP = {"strip[1].force": "F_contact",
       "strip[1].z_wire": {"name": "wire_height", "offset": -NOMINAL_MM / 1000},
       "strip[1].vz_wire": {"name": "wire_sink_rate", "sign": -1},
       "strip[1].z": {"name": "head_height", "offset": -NOMINAL_MM / 1000},
       "speed": "v_train", "step": "h_int", "extrapolate_wire": "extrapolate", "preset": "variant"}
# Round-off of the conversions: the offset of 5.3 m rounds each wire height to 5.3 * 2^-52 = 1.2e-15 m;
# through the contact spring (5e4 N/m) that is 6e-11 N per exchange, and the damped system does not
# accumulate it (measured over 2000 steps: 6e-11 N). The bound is 100 times that; statistics of
# forces near 160 N agree to the same relative 1e-10.
FORCE_ATOL = 1e-8  # N
STATS_RTOL = 1e-10


def _scenario(coupling="gauss-seidel", seconds=1.0, catenary="native", pantograph=None, ports=None):
    d = scenario.load("default").with_changes(catenary=catenary, coupling=coupling).to_dict()
    d["run"].pop("x_end_m")
    d["run"]["duration_s"] = seconds
    d["analysis"] = {"x_from_m": 150.0, "x_to_m": 114.0 + 300 / 3.6 * seconds}
    d["outputs"]["plots"] = False
    if pantograph is not None:
        d["pantograph"][0]["fmu"] = str(pantograph)
    if ports is not None:
        d["pantograph"][0]["ports"] = ports
    return scenario.from_dict(d)


@pytest.fixture(scope="module")
def theirs():
    return their_pantograph("kn")


@pytest.fixture(scope="module")
def fmus():
    return ensure_fmus(_scenario())


def _close_stats(a: dict, b: dict) -> None:
    for key, value in a["pantograph1"].items():
        assert value == pytest.approx(b["pantograph1"][key], rel=STATS_RTOL, abs=1e-9), key
    assert a["uplift_at_support_max_mm"] == pytest.approx(b["uplift_at_support_max_mm"], rel=STATS_RTOL)


# --- conversion -----------------------------------------------------------------------------

def test_their_units_give_the_scale_of_each_port(theirs):
    """ours = sign * (factor * theirs + unit offset) + offset: kN -> N is 1000, mm from the rail ->
    m from the nominal wire is 1e-3 and -5.3 m, mm/s downward -> m/s upward is -1e-3, km/h is 1/3.6."""
    from fmpy import read_model_description

    md = read_model_description(str(theirs))
    entries = portmap.parse(MAP, "pantograph", "[pantograph.ports]")
    b = portmap.bind(md, "pantograph", entries, 1, "[[pantograph]] 1", theirs.name)
    v = b.vars
    assert (v["strip[1].force"].scale, v["strip[1].force"].shift) == (1000.0, 0.0)
    assert (v["strip[1].z_wire"].scale, v["strip[1].z_wire"].shift) == (1e-3, -5.3)
    assert (v["strip[1].vz_wire"].scale, v["strip[1].vz_wire"].shift) == (-1e-3, 0.0)
    assert v["speed"].scale == pytest.approx(1 / 3.6, rel=1e-15) and v["step"].scale == 1.0
    assert v["strip[1].force"].unit == "N" and v["strip[1].z_wire"].unit == "m"
    assert not v["extrapolate_wire"].converted and v["preset"].type == "String"
    assert b.mapped["strip[1].force"] == "F_contact" and b.notes == []


# --- parity: the same physics behind our ports and theirs -----------------------------------

@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_their_pantograph_gives_our_contact_force_and_statistics(tmp_path, fmus, theirs, coupling):
    ours = run_scenario(_scenario(coupling), tmp_path / "ours", plots=False, progress=False, fmus=fmus)
    mapped = run_scenario(_scenario(coupling, pantograph=theirs, ports=MAP), tmp_path / "theirs", plots=False,
                          progress=False, fmus=fmus)
    assert ours.report.ok and mapped.report.ok, mapped.report.reason
    a, b = results.read(tmp_path / "ours"), results.read(tmp_path / "theirs")
    for col in ("pantograph1.strip[1].force", "catenary.contact[1].z", "pantograph1.strip[1].z"):
        assert np.max(np.abs(a[col] - b[col])) <= (FORCE_ATOL if col.endswith("force") else 1e-12), col
    assert a["pantograph1.strip[1].force"].max() > 200.0  # a dynamic run, not a flat line
    _close_stats(ours.stats, mapped.stats)
    meta = results.read_meta(tmp_path / "theirs")
    assert meta["fmus"]["pantograph1"]["file"] == str(theirs)
    assert meta["scenario"]["pantograph"][0]["ports"]["strip[1].force"] == "F_contact"
    # the master's own settings their FMU has no port for are said, not silently dropped
    assert any("n_strips" in n and "not set" in n for n in meta["notes"])
    # recorded by our names, in SI: their head height in mm from the rail is our strip height in m
    assert "pantograph1.F_contact" not in b.dtype.names
    assert results.units(meta)["pantograph1.strip[1].force"] == "N"


def test_a_study_run_converts_as_the_full_run(tmp_path, fmus, theirs):
    """The sweep's job (only the statistics' columns) on the mapped pantograph: the full record's
    numbers to the bit, and our pantograph's statistics to round-off."""
    sc = _scenario(pantograph=theirs, ports=MAP)
    fast_rep = master.run(sc, fmus, out=tmp_path / "s", record="statistics")
    assert fast_rep.ok, fast_rep.reason
    fast = results.read(tmp_path / "s")
    ref = master.run(sc, fmus, out=tmp_path / "m")
    m = results.read(tmp_path / "m")
    assert np.array_equal(fast["pantograph1.strip[1].force"], m["pantograph1.strip[1].force"])
    assert np.array_equal(fast["catenary.contact[1].z"], m["catenary.contact[1].z"]) and ref.ok
    job = jobs.scenario_job(sc.to_dict(), str(tmp_path / "f"), {k: str(v) for k, v in fmus.items()}, source=sc.source)
    ours = jobs.scenario_job(_scenario().to_dict(), str(tmp_path / "o"), {k: str(v) for k, v in fmus.items()})
    assert results.read_meta(tmp_path / "f")["recorded"] == "statistics"
    _close_stats(job["stats"], ours["stats"])


def test_the_hil_rig_couples_their_pantograph_as_ours(fmus, theirs):
    """`hil`: the rig between the catenary and their pantograph gives what it gives with ours."""
    from fmus import build
    from orchestrator.run import fmu_dir
    from orchestrator.study import hil

    all_fmus = {**fmus, **build.ensure(["hil_rig"], fmu_dir())}
    a = hil.couple(_scenario(seconds=0.5), all_fmus, rig={})
    b = hil.couple(_scenario(seconds=0.5, pantograph=theirs, ports=MAP), all_fmus, rig={})
    assert a.status == b.status == "completed", b.reason
    assert np.max(np.abs(a.force - b.force)) <= FORCE_ATOL and a.force.max() > 150.0
    assert np.max(np.abs(a.force_catenary - b.force_catenary)) <= FORCE_ATOL


def test_an_fmi3_catenary_of_other_names_gives_the_fmi2_numbers(tmp_path, fmus):
    from fmus.catenary_modal.native import build as nb

    fmi3 = nb.build(tmp_path, "3s-75-115", platforms=("linux64",), fmi_version=3, use_system_compiler=True)
    names = {"contact[1].force": "Fc", "contact[1].z": "zc", "contact[1].vz": "vzc", "contact[1].x": "xc",
             "x_train": "s_train", "uplift_support": "uplift"}
    their = renamed_fmi3(fmi3, names, tmp_path / "their_catenary.fmu")

    def with_catenary(fmu, ports=None):
        sc = _scenario()
        sc.catenary_fmu = str(fmu)
        sc.catenary_ports = portmap.parse(ports, "catenary", "[catenary.ports]") if ports else None
        return sc

    master.run(_scenario(), fmus, out=tmp_path / "fmi2")
    master.run(with_catenary(fmi3), fmus, out=tmp_path / "fmi3")
    rep = master.run(with_catenary(their, names), fmus, out=tmp_path / "theirs")
    assert rep.ok, rep.reason
    ref = results.read(tmp_path / "fmi2")
    for run in ("fmi3", "theirs"):
        d = results.read(tmp_path / run)
        assert d.dtype.names == ref.dtype.names, run
        for col in ref.dtype.names:
            assert np.array_equal(d[col], ref[col]), (run, col)
    fast = master.run(with_catenary(their, names), fmus, out=tmp_path / "fast", record="statistics")
    assert fast.ok, fast.reason
    d = results.read(tmp_path / "fast")
    for col in d.dtype.names:
        assert np.array_equal(d[col], ref[col]), col


# --- refusals: one error line per failure, naming our port and the rule ----------------------

def _errors(theirs, ports) -> list[str]:
    with pytest.raises(scenario.ScenarioError) as e:
        scenario.check(_scenario(pantograph=theirs, ports=ports))
    return f"error: {e.value}".splitlines()


@pytest.mark.parametrize("change, port, rule", [
    ({"strip[1].vz_wire": None}, "strip[1].vz_wire", "not mapped: the run needs it"),
    ({"strip[1].force": "wire_height"}, "strip[1].force", "causality: our strip[1].force is an output, their "
                                                           "wire_height is an input"),
    ({"strip[1].vz_wire": "wire_height"}, "strip[1].vz_wire", "unit: their wire_height is in 'mm' (dimension m), "
                                                              "our strip[1].vz_wire in m/s (dimension m.s-1)"),
    ({"strip[1].force": "F_kontakt"}, "strip[1].force", "unknown variable: their_pantograph_kn.fmu has no variable "
                                                        "'F_kontakt'; did you mean F_contact?"),
    ({"step": "extrapolate"}, "step", "type: our step is Real, their extrapolate is Boolean"),
])
def test_a_bad_map_is_one_error_line_naming_the_port_and_the_rule(theirs, change, port, rule):
    # one variable serves one port: the ports that mapped the variable now used elsewhere are left out
    used = set(change.values())
    ports = {k: v for k, v in MAP.items() if (v if isinstance(v, str) else v["name"]) not in used}
    ports = {k: v for k, v in {**ports, **change}.items() if v is not None}
    lines = _errors(theirs, ports)
    bad = [line for line in lines if f"port {port!r}" in line]
    assert len(bad) == 1 and rule in bad[0], lines
    assert all(line.startswith("error: ") for line in lines)


def test_every_failure_is_its_own_line_and_the_command_says_them_before_running(tmp_path, theirs):
    ports = {k: v for k, v in MAP.items() if k != "strip[1].z"}
    ports.update({"strip[1].force": "F_kontakt", "strip[1].vz_wire": "head_height"})
    sc = _scenario(pantograph=theirs, ports=ports)
    path = tmp_path / "bad.toml"
    path.write_text(_toml(sc.to_dict()))
    res = subprocess.run([sys.executable, "-m", "orchestrator.cli", "run", str(path), "--out", str(tmp_path / "o")],
                         capture_output=True, text=True)
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 2, res.stderr
    assert all(line.startswith("error: ") for line in lines) and "Traceback" not in res.stderr
    assert any("'strip[1].force'" in line and "unknown variable" in line for line in lines)
    assert any("'strip[1].vz_wire'" in line and "causality:" in line for line in lines)
    assert not (tmp_path / "o" / "run.json").exists()


@pytest.mark.parametrize("ports, text", [
    ({"strip[1].forse": "F_contact"}, "'strip[1].forse': not a port of our pantograph (fmus/common/ports.py); "
                                      "did you mean strip[1].force"),
    ({"strip[1].force": {"name": "F_contact", "sign": 2}}, "sign = 2 must be 1 or -1"),
    ({"strip[1].force": {"name": "F_contact", "offset": "0"}}, "offset = '0' must be a finite number in our "
                                                               "port's SI unit (N)"),
    ({"strip[1].force": "F_contact", "strip[1].z": "F_contact"}, "their variable 'F_contact' is mapped from "
                                                                 "'strip[1].force' already"),
])
def test_a_map_that_cannot_be_read_is_refused_with_the_scenario(ports, text):
    d = _scenario().to_dict()
    d["pantograph"][0].update(fmu="x.fmu", ports=ports)
    with pytest.raises(scenario.ScenarioError) as e:
        scenario.from_dict(d)
    assert text in str(e.value)


def test_a_map_without_its_fmu_and_an_undefined_unit_are_refused():
    d = _scenario().to_dict()
    d["pantograph"][0]["ports"] = {"strip[1].force": "F"}
    with pytest.raises(scenario.ScenarioError, match=r"\[pantograph.ports\] of pantograph 1 maps our ports to the "
                                                     r"variables of an FMU of your own: give its file as fmu = PATH"):
        scenario.from_dict(d)
    odd = their_pantograph("kn", extra_units={"wire_height": "furlong"})  # a Unit without its BaseUnit
    lines = _errors(odd, MAP)
    assert len(lines) == 1 and "port 'strip[1].z_wire'" in lines[0]
    assert "unit: their wire_height is in 'furlong', which their model description does not define" in lines[0]


def _toml(d: dict) -> str:
    """A scenario dict as TOML (tables and inline tables; enough for to_dict's layout)."""
    def value(v):
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{json.dumps(k)} = {value(x)}" for k, x in v.items()) + " }"
        if isinstance(v, bool):
            return "true" if v else "false"
        return json.dumps(v)

    out = []
    for key, table in d.items():
        if not isinstance(table, (dict, list)):
            out.append(f"{key} = {value(table)}")
    for key, table in d.items():
        for t in (table if isinstance(table, list) else [table] if isinstance(table, dict) else []):
            out.append(f"[[{key}]]" if isinstance(table, list) else f"[{key}]")
            out += [f"{json.dumps(k)} = {value(v)}" for k, v in t.items()]
    return "\n".join(out) + "\n"


def test_a_start_from_equilibrium_is_refused_with_their_pantograph(theirs):
    """The catenary's static start takes our preset's uplift: not that of their FMU."""
    sc = _scenario(pantograph=theirs, ports=MAP)
    sc.start = "equilibrium"
    with pytest.raises(scenario.ScenarioError, match=r"\[run\] start = 'equilibrium' with \[\[pantograph\]\] 1 "
                                                     r"fmu = .*: the static uplift .* use start = 'rest'"):
        scenario.check(sc)


def test_variability_and_fmi3_types_are_checked(tmp_path):
    """Their output declared constant cannot be our continuous force; an FMI 3.0 Float32 is not our
    Real (the loops exchange Float64)."""
    from fmpy import read_model_description

    md = read_model_description(str(their_pantograph_fmi3(tmp_path)))
    ports = {"strip[1].force": "Fc", "strip[1].z_wire": "zWire", "strip[1].vz_wire": "vWire"}
    entries = portmap.parse(ports, "pantograph", "[pantograph.ports]")
    v = {x.name: x for x in md.modelVariables}
    v["Fc"].variability = "constant"
    v["zWire"].type = "Float32"
    with pytest.raises(portmap.PortMapError) as e:
        portmap.bind(md, "pantograph", entries, 1, "[[pantograph]] 1", "their_pantograph3.fmu")
    assert e.value.lines == [
        "[[pantograph]] 1 port 'strip[1].z_wire' = 'zWire': type: our strip[1].z_wire is Float64, their zWire is "
        "Float32",
        "[[pantograph]] 1 port 'strip[1].force' = 'Fc': variability: their Fc is constant; our output "
        "strip[1].force needs continuous or discrete"]


# --- the commands around the master: hil (and its open loop), sweep, export-ssp ---------------

def _close_rows(a: list[dict], b: list[dict]) -> None:
    """Two tables of hil rows from the same physics: each value to the round-off of the statistics
    (relative STATS_RTOL). A percentage 100 (x / x_ref - 1) or 100 x / x_ref carries the relative
    round-off of both x and x_ref: 2 STATS_RTOL of the ratio, in percentage points; the energy's
    differences of works (generated, mismatch) the round-off of the gross work they are taken from."""
    def close(x, y, key, where, gross=None):
        if isinstance(x, dict):
            for k, v in x.items():
                close(v, y[k], k, where, x.get("gross_J"))
        elif isinstance(x, bool) or not isinstance(x, float):
            assert x == y, (where, key)
        elif key.startswith("pct_") or key.endswith("_pct"):
            assert x == pytest.approx(y, rel=0, abs=200 * STATS_RTOL * (1 + abs(x) / 100) + 1e-9), (where, key)
        elif gross is not None:
            assert x == pytest.approx(y, rel=0, abs=STATS_RTOL * gross), (where, key)
        else:
            assert x == pytest.approx(y, rel=STATS_RTOL, abs=1e-9), (where, key)

    assert [r["case"] for r in a] == [r["case"] for r in b]
    for ra, rb in zip(a, b):
        assert set(ra) == set(rb), ra["case"]
        close(ra, rb, "", ra["case"])


def test_the_hil_study_and_its_open_loop_give_ours_with_their_pantograph(fmus, theirs):
    """`hil` and `hil --open-loop`: the three cases and an open-loop iteration through the rig on their
    pantograph (kN, mm from the rail, downward wire velocity) are our pantograph's to round-off."""
    from fmus import build
    from orchestrator.study import hil
    from orchestrator.run import fmu_dir

    all_fmus = {**fmus, **build.ensure(["hil_rig"], fmu_dir())}
    comp = {"ramp_time": 0.0, **{c: True for c in hil.COMPENSATION}}
    got = {}
    for who, sc in (("ours", _scenario(seconds=0.5)), ("theirs", _scenario(seconds=0.5, pantograph=theirs, ports=MAP))):
        res = hil.study(sc, all_fmus, rig={})
        got[who] = (res, hil.open_loop(sc, all_fmus, comp, 1, res["rows"][0]))
    (ours, ours_open), (mapped, mapped_open) = got["ours"], got["theirs"]
    assert [r["status"] for r in mapped["rows"]] == ["completed"] * 3
    assert mapped["rows"][1]["pct_0_2"] > 100.0  # the uncompensated rig moves the 0-2 Hz band: a live rig
    _close_rows(ours["rows"], mapped["rows"])
    assert "stopped" not in mapped_open[0]
    _close_rows(ours_open, mapped_open)


def test_hil_says_in_one_line_when_their_pantograph_gives_no_contact_point_height(tmp_path, theirs):
    ports = {k: v for k, v in MAP.items() if k != "strip[1].z"}
    path = tmp_path / "no_z.toml"
    path.write_text(_toml(_scenario(seconds=0.5, pantograph=theirs, ports=ports).to_dict()))
    res = subprocess.run([sys.executable, "-m", "orchestrator.cli", "hil", str(path), "--out", str(tmp_path / "o")],
                         capture_output=True, text=True)
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    assert lines[0].startswith("error: [[pantograph]] 1 fmu = ") and "'strip[1].z'" in lines[0]
    assert "map it in [pantograph.ports]" in lines[0]


def _study(tmp_path: Path, name: str, sc) -> Path:
    """A sweep over two speeds from scenario `sc` written beside it, its FMU path relative to the
    study's folder (the sweep runs from there)."""
    d = sc.to_dict()
    d["run"].pop("duration_s", None)
    d["run"]["x_end_m"] = 165.0  # inside the run at either speed
    d["analysis"] = {"x_from_m": 120.0, "x_to_m": 160.0}
    for pan in d["pantograph"]:
        if "fmu" in pan:
            pan["fmu"] = Path(pan["fmu"]).name
    (tmp_path / f"{name}.toml").write_text(_toml(d))
    study = tmp_path / f"{name}-study.toml"
    study.write_text(f'name = "{name}"\nbase = "{name}.toml"\n[grid]\n"run.speed_kmh" = [250.0, 300.0]\n')
    return study


def test_a_sweep_of_their_pantograph_gives_ours(tmp_path, theirs, monkeypatch, fmu_cache, dask_scheduler):
    """`sweep`: the FMU file and its map reach the Dask job (the map in the scenario, the file by its
    absolute path, its content in the job's key); every run's statistics are our pantograph's."""
    import shutil

    shutil.copyfile(theirs, tmp_path / theirs.name)
    monkeypatch.setenv("CATENARY_HIL_FMUS", str(fmu_cache))  # our FMUs: the session's, not a build in tmp_path
    monkeypatch.chdir(tmp_path)
    tables = {}
    for name, sc in (("ours", _scenario()), ("theirs", _scenario(pantograph=tmp_path / theirs.name, ports=MAP))):
        study = sweep.load(_study(tmp_path, name, sc))
        sweep.run_study(study, tmp_path / f"out-{name}", scheduler=dask_scheduler, progress=False)
        tables[name] = sweep.read_table(tmp_path / f"out-{name}")
    ours, mapped = tables["ours"], tables["theirs"]
    assert [r["status"] for r in mapped] == ["completed", "completed"], [r.get("reason") for r in mapped]
    assert mapped[1]["pantograph1.std_N"] > mapped[0]["pantograph1.std_N"]  # the force spreads with speed
    for a, b in zip(ours, mapped):
        assert a["run.speed_kmh"] == b["run.speed_kmh"]
        for col, value in a.items():
            if col.startswith("pantograph1.") or col == "uplift_at_support_max_mm":
                assert value == pytest.approx(b[col], rel=STATS_RTOL, abs=1e-9), col


def test_the_sweep_jobs_key_holds_their_fmus_content_not_its_place(tmp_path, theirs, monkeypatch, fmu_cache):
    import shutil
    import zipfile

    built = []
    monkeypatch.setenv("CATENARY_HIL_FMUS", str(fmu_cache))  # our FMUs: the session's, not a build in tmp_path

    def digests(folder: Path) -> list[str]:
        monkeypatch.chdir(folder)  # the study's relative fmu = "their_pantograph_kn.fmu" is found here
        study = sweep.load(_study(folder, "k", _scenario(pantograph=folder / theirs.name, ports=MAP)))
        runs = sweep.plan(study)
        built[:] = built or jobs.fmus_for([r.scenario for r in runs])  # our FMUs: the same files for both
        made = sweep.jobs_for(study, runs, built, tmp_path / "o")
        assert all(j.kwargs["files"] == {"pantograph1": str((folder / theirs.name).resolve())} for j in made)
        return [j.digest for j in made]

    a, b = tmp_path / "a", tmp_path / "b"
    for d in (a, b):
        d.mkdir()
        shutil.copyfile(theirs, d / theirs.name)
    assert digests(a) == digests(b)  # the same file elsewhere: the same runs
    with zipfile.ZipFile(b / theirs.name, "a") as z:  # another build of their FMU
        z.comment = b"rebuilt"
    assert set(digests(a)).isdisjoint(digests(b))


def test_export_ssp_writes_their_names_and_units_and_ecos_runs_it_as_our_master(tmp_path, fmus, theirs):
    """`export-ssp` of their mapped pantograph: its connectors and parameters by their names, in their
    units, the unit conversions as LinearTransformations (end = factor * start + offset) from the
    model description's units; Ecos and libcosim run that SSP (Jacobi) with our pantograph's contact
    force to round-off."""
    import re
    import zipfile

    from orchestrator.exports import ecos, ssp

    sc = _scenario("jacobi", seconds=0.5, pantograph=theirs, ports=MAP)
    path = ssp.export(sc, fmus, tmp_path / "mapped.ssp")
    ssd = zipfile.ZipFile(path).read("SystemStructure.ssd").decode()
    conns = {m[1]: (float(m[2]), float(m[3])) for m in re.finditer(
        r'endConnector="([^"]+)"><ssc:LinearTransformation factor="([^"]+)" offset="([^"]+)"', ssd)}
    # N <- kN; mm from the rail <- m from the nominal wire; mm/s downward <- m/s upward
    assert conns == {"contact[1].force": (1000.0, 0.0), "wire_height": (1000.0, NOMINAL_MM),
                     "wire_sink_rate": (-1000.0, 0.0)}
    assert '<ssv:Parameter name="v_train"><ssv:Real value="299.99999999999' in ssd  # 300 km/h in their km/h
    try:
        got = ecos.run(path, sc.step_s, sc.n_steps, ["catenary::contact[1].force"], ssp.PARAMETER_SET)
    except ecos.EcosError as e:
        pytest.skip(str(e))
    ours = _scenario("jacobi", seconds=0.5)
    assert master.run(ours, fmus, out=tmp_path / "ours", progress=False).ok
    F = results.read(tmp_path / "ours")["pantograph1.strip[1].force"]
    assert np.max(np.abs(got["values"][:, 0] - F[1:])) <= FORCE_ATOL
    assert abs(got["initial"][0] - F[0]) <= FORCE_ATOL and np.ptp(F) > 100.0
    # libcosim: their force in kN after every step, as its observer reads it
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    ex = CosimExecution.from_ssp_file(str(path), step_size=int(round(sc.step_s * 1e9)))
    pan = ex.slave_index_from_instance_name("pantograph1")
    vr = {v.name.decode(): v.reference for v in ex.slave_variables(pan)}["F_contact"]
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    kn = np.empty(sc.n_steps)
    for n in range(sc.n_steps):
        assert ex.step(), f"libcosim step {n} failed"
        kn[n] = obs.last_real_values(pan, [vr])[0]
    assert np.max(np.abs(1000.0 * kn - F[1:])) <= FORCE_ATOL


def test_export_ssp_refuses_an_fmi3_fmu_in_one_line(tmp_path):
    fmu = their_pantograph_fmi3(tmp_path)
    path = tmp_path / "fmi3.toml"
    ports = {"strip[1].force": "Fc", "strip[1].z_wire": "zWire", "strip[1].vz_wire": "vWire", "strip[1].z": "zHead"}
    path.write_text(_toml(_scenario(pantograph=fmu, ports=ports).to_dict()))
    res = subprocess.run([sys.executable, "-m", "orchestrator.cli", "export-ssp", str(path),
                          "--out", str(tmp_path / "x.ssp")], capture_output=True, text=True)
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    assert lines[0].startswith("error: [[pantograph]] 1 fmu = ") and "is an FMI 3.0 FMU" in lines[0]
    assert not (tmp_path / "x.ssp").exists()
