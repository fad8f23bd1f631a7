"""Bad scenario and command-line inputs: each ends in one `error:` line naming the key, the value
and the rule, never a traceback, and nothing runs (no FMU is built or loaded: every case is
refused while reading or checking the scenario). Through orchestrator.cli.main, stderr captured."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from orchestrator import cli
from orchestrator.scenario import shipped

BASE = shipped()["default"].read_text()


def edit(old: str, new: str) -> str:
    assert old in BASE, old
    return BASE.replace(old, new, 1)


def run(capsys, tmp_path, text: str | bytes | None = None, out: str | None = None, scenario: Path | None = None):
    if scenario is None:
        scenario = tmp_path / "s.toml"
        if isinstance(text, bytes):
            scenario.write_bytes(text)
        else:
            scenario.write_text(text if text is not None else BASE)
    rc = cli.main(["run", str(scenario), "--no-plots", "--out", out or str(tmp_path / "out")])
    err = capsys.readouterr().err
    return rc, err


# (case, scenario text, key and value the message must name, its rule)
SCENARIO_CASES = [
    ("speed a string", edit("speed_kmh = 300.0", 'speed_kmh = "fast"'), "speed_kmh = 'fast'", "a finite number"),
    ("speed a list", edit("speed_kmh = 300.0", "speed_kmh = [300]"), "speed_kmh = [300]", "a finite number"),
    ("speed a boolean", edit("speed_kmh = 300.0", "speed_kmh = true"), "speed_kmh = True", "a finite number"),
    ("x_start a string", edit("x_start_m = 114.0", 'x_start_m = "a"'), "x_start_m = 'a'", "a finite number"),
    ("x_end infinite", edit("x_end_m = 684.0", "x_end_m = inf"), "x_end_m = inf", "a finite number"),
    ("duration infinite", edit("x_end_m = 684.0", "duration_s = inf"), "duration_s = inf", "a finite number"),
    ("pantograph not a table", edit('[[pantograph]]\npreset = "3mass-hs"\nn_strips = 1\nposition_m = 0.0\n',
                                    ""), "", ""),  # replaced below: pantograph = [1] at the top level
    ("tension a string", edit("[run]", '[catenary.parameters]\n"contact_wire.tension" = "abc"\n\n[run]'),
     "contact_wire.tension = 'abc'", "a finite number"),
    ("tension a table", edit("[run]", '[catenary.parameters]\n"contact_wire.tension" = {value = 1}\n\n[run]'),
     "contact_wire.tension = {'value': 1}", "a finite number"),
    ("name a number", edit('name = "default"', "name = 5"), "name = 5", "a plain name"),
    ("name an absolute path", edit('name = "default"', 'name = "/abs/path"'), "name = '/abs/path'", "a plain name"),
    ("plots a string", edit("plots = true", 'plots = "no"'), "plots = 'no'", "true or false"),
    ("every a fraction", edit("every = 1", "every = 1.5"), "every = 1.5", "a whole number"),
    ("filter order a fraction", edit("x_to_m = 684.0", "x_to_m = 684.0\nfilter_order = 4.5"), "filter_order = 4.5",
     "a whole number"),
    ("unknown key", edit("coupling = ", "speed = 300.0\ncoupling = "), "speed", "speed_kmh"),
    ("line file missing", edit('line = "c270"', 'line = "lines/nowhere.toml"'), "lines/nowhere.toml",
     "neither a line preset"),
    # the FE models the tension section itself (the modal window is periodic and runs past it)
    ("run beyond the line", edit("x_end_m = 684.0", "x_end_m = 1130.0").replace('model = "modal"', 'model = "fe"', 1),
     "x = 1130.0 m", "before its last span"),
]
SCENARIO_CASES[6] = ("pantograph not a table", "pantograph = [1]\n" + SCENARIO_CASES[6][1], "[[pantograph]] 1 = 1",
                     "must be a table")


@pytest.mark.parametrize("case, text, names, rule", SCENARIO_CASES, ids=[c[0] for c in SCENARIO_CASES])
def test_bad_scenario_value_is_one_error_line(capsys, tmp_path, case, text, names, rule):
    rc, err = run(capsys, tmp_path, text)
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert names in lines[0] and rule in lines[0], lines[0]
    assert "Traceback" not in err


def _fake_fmu(tmp_path):
    bad = tmp_path / "not_an.fmu"
    bad.write_text("this is text, not a zip archive")
    return bad


def _out_cases(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("x")
    taken = {}
    for name in ("results.arrows", "results.csv", "run.json", "stats.json"):
        d = tmp_path / f"taken-{name}"
        (d / name).mkdir(parents=True)
        taken[name] = d
    return [("--out is a file", str(afile), "is a file, not a folder"),
            ("--out under a file", str(afile / "sub"), "is a file, not a folder"),
            ("--out into /proc", "/proc/catenary-hil-out", "cannot write results there"),
            *((f"{name} is a folder", str(d), f"{name} there is a folder") for name, d in taken.items())]


@pytest.mark.parametrize("index", range(7))
def test_bad_results_folder_is_one_error_line(capsys, tmp_path, index):
    case, out, rule = _out_cases(tmp_path)[index]
    rc, err = run(capsys, tmp_path, out=out)
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("error: "), (case, err)
    assert f"--out = {out!r}" in lines[0] and rule in lines[0], (case, lines[0])


def test_binary_scenario_file_and_a_folder_are_one_error_line(capsys, tmp_path):
    rc, err = run(capsys, tmp_path, text=bytes(range(256)) * 4)
    assert rc == 2 and err.count("\n") == 1 and err.startswith("error: ") and "not UTF-8 text" in err, err
    folder = tmp_path / "dir.toml"
    folder.mkdir()
    rc, err = run(capsys, tmp_path, scenario=folder)
    assert rc == 2 and err.count("\n") == 1 and "is a folder" in err, err


def test_an_fmu_path_that_is_not_an_fmu_is_one_error_line(capsys, tmp_path):
    bad = _fake_fmu(tmp_path)
    rc, err = run(capsys, tmp_path, edit('preset = "3s-75-115"', f'preset = "3s-75-115"\nfmu = "{bad}"'))
    assert rc == 2 and err.count("\n") == 1, err
    assert f"catenary.fmu = {str(bad)!r} is not an FMU" in err


def test_the_last_net_turns_an_unexpected_exception_into_one_line(capsys, monkeypatch):
    import orchestrator.scenario as scenario

    def boom(args):
        raise RuntimeError("something\nunforeseen")

    monkeypatch.setattr(scenario, "main", boom)
    monkeypatch.delenv("CATENARY_HIL_TRACEBACK", raising=False)
    assert cli.main(["scenarios"]) == 2
    err = capsys.readouterr().err
    assert err == "error: scenarios: RuntimeError: something unforeseen\n"
    assert os.environ.get("CATENARY_HIL_TRACEBACK") is None


@pytest.mark.parametrize("argv", [
    ["validate", "en50318"], ["paper"], ["paper", "--sweep"], ["hil", "default"], ["rt-bench", "--seconds", "1"],
    ["route", "en50318-3sections"], ["sweep", str(Path(__file__).resolve().parents[1] / "orchestrator" / "studies" / "en50318-speed-quick.toml")],
], ids=lambda a: " ".join(a[:2]))
def test_every_command_refuses_an_out_that_is_a_file_before_it_runs(capsys, tmp_path, argv):
    """--out naming a file: one error line with the option, the value and the rule, nothing run."""
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    rc = cli.main(argv + ["--out", str(blocker)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0 and len(err) >= 1, err
    # paper --sweep writes into <out>/sweep: the same rule, on that folder
    assert err[-1].startswith(f"error: --out = {str(blocker)!r}") or err[-1].startswith(
        f"error: --out = {str(blocker / 'sweep')!r}"), err
    assert err[-1].endswith(f"{str(blocker)!r} is a file, not a folder; the results go into a folder: give a folder path")
    assert "Traceback" not in "\n".join(err) and blocker.read_text() == ""


@pytest.mark.parametrize("speed, rule", [("1e308", "at or above the wave speed of the contact wire"),
                                         ("540.0", "at or above the wave speed of the contact wire"),
                                         ("nan", "must be a positive number of km/h"),
                                         ("-5.0", "must be a positive number of km/h")])
def test_line_refuses_the_speed_run_refuses(capsys, tmp_path, speed, rule):
    out = tmp_path / "line"
    rc = cli.main(["line", "c270", "--speed", speed, "--no-plots", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and err.startswith(f"error: --speed = {float(speed):g} ") and rule in err, err
    assert not (out / "line.json").exists()
    rc, run_err = run(capsys, tmp_path, out=str(tmp_path / "run"), text=edit("speed_kmh = 300.0", f"speed_kmh = {speed}"))
    # run refuses the same speed (a NaN already when the file is read: "must be a finite number")
    assert rc == 2 and "[run] speed_kmh = " in run_err and (rule in run_err or "finite" in run_err), run_err
