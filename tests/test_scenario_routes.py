"""Scenarios on routes: `[catenary] route` names a route (a preset or a file beside the scenario),
the shipped `en50318-route` is the reference route's run, a catenary that takes no route refuses it
with one `error:` line giving the reason (the registry's), and the route's rules and the analysis
windows are checked before anything is built."""

from __future__ import annotations

import pytest

from fmus import registry
from fmus.common import route as R
from orchestrator import cli
from orchestrator import scenario as S

BASE = S.shipped()["en50318-route"].read_text()


def edit(old: str, new: str) -> str:
    assert old in BASE, old
    return BASE.replace(old, new, 1)


def run(capsys, tmp_path, text: str, *extra: str):
    path = tmp_path / "s.toml"
    path.write_text(text)
    rc = cli.main(["run", str(path), "--no-plots", "--out", str(tmp_path / "out"), *extra])
    return rc, capsys.readouterr().err


def test_the_shipped_scenario_is_the_reference_routes_run():
    s = S.load("en50318-route")
    assert S.check(s) == []
    assert (s.catenary_model, s.route, s.speed_kmh) == ("fe", "en50318-3sections", 300.0)
    assert [p.preset for p in s.pantographs] == ["en50318"]
    assert (s.x_start_m, s.x_end) == (60.0, pytest.approx(1740.0, abs=s.speed * s.step_s))
    assert list(s.analysis_windows) == [
        ("overlap-AB", 540.0, 720.0), ("section-B", 780.0, 1020.0), ("overlap-BC", 1080.0, 1260.0), ("all", 120.0, 1680.0)]
    route = s.route_obj()
    assert [sec.start for sec in route.sections] == [0.0, 540.0, 1080.0]
    params = s.catenary_fmu_parameters()
    assert params["route"] == "en50318-3sections" and "line" not in params
    # run.json's scenario reads back to the same scenario
    back = S.from_dict(s.to_dict(), s.source)
    assert (back.route, back.analysis_windows) == (s.route, s.analysis_windows)


@pytest.mark.parametrize("word", [m.word for m in registry.models("catenary") if not m.routes])
def test_a_catenary_that_takes_no_route_refuses_it_with_one_error_line(capsys, tmp_path, word):
    rc, err = run(capsys, tmp_path, BASE, "--catenary", word)
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("error: "), err
    assert "[catenary] route = 'en50318-3sections'" in lines[0] and registry.model("catenary", word).no_route in lines[0]
    assert not (tmp_path / "out" / "run.json").exists()


def test_the_modal_catenary_says_it_is_periodic_by_construction(capsys, tmp_path):
    rc, err = run(capsys, tmp_path, BASE, "--catenary", "modal")
    assert rc == 2 and "periodic by construction" in err


CASES = [
    ("a route and a line", edit('route = "en50318-3sections"', 'route = "en50318-3sections"\nline = "en50318"'),
     "both [catenary] route = 'en50318-3sections' and [catenary] line = 'en50318'"),
    ("no such route", edit('route = "en50318-3sections"', 'route = "nowhere"'), "route = 'nowhere'"),
    ("a line override", edit("[[pantograph]]", '[catenary.parameters]\n"contact_wire.tension" = 21000.0\n\n[[pantograph]]'),
     "[catenary.parameters] contact_wire.tension with [catenary] route"),
    ("into the last span", edit("x_end_m = 1740.0", "x_end_m = 1750.0"), "before the last span of its last section"),
    ("a window off the route", edit("x_to_m = 1260.0", "x_to_m = 1900.0"),
     "[[analysis.window]] 'overlap-BC' x_to_m = 1900 m is not on route 'en50318-3sections'"),
    ("a window outside the run", edit("x_from_m = 540.0", "x_from_m = 30.0"), "lies outside the run of pantograph 1"),
    ("a window reversed", edit("x_to_m = 720.0", "x_to_m = 500.0"), "x_from_m = 540 must be below x_to_m = 500"),
    ("a window twice", edit('name = "section-B"', 'name = "overlap-AB"'), "name = 'overlap-AB' is given twice"),
    ("a window key unknown", edit('name = "all"', 'name = "all"\nfrom = 1.0'), "unknown key(s) ['from'] in [analysis.window]"),
]


@pytest.mark.parametrize("case, text, names", CASES, ids=[c[0] for c in CASES])
def test_a_bad_route_scenario_is_one_error_line(capsys, tmp_path, case, text, names):
    rc, err = run(capsys, tmp_path, text)
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("error: ") and names in lines[0], err


def test_a_route_file_is_read_beside_the_scenario(tmp_path):
    route = R.load("en50318-3sections")
    (tmp_path / "mine.toml").write_text(route.to_toml().replace('name = "en50318-3sections"', 'name = "mine"', 1))
    (tmp_path / "s.toml").write_text(edit('route = "en50318-3sections"', 'route = "mine.toml"'))
    s = S.load(tmp_path / "s.toml")
    S.check(s)
    assert s.route_obj().name == "mine"
    # not the preset: the FMU gets the route's text, every section's line written out in it
    assert R.load(s.catenary_fmu_parameters()["route"]).sections == route.sections


def test_the_reference_route_runs_with_the_fe_through_the_master_over_an_overlap(tmp_path):
    # a short stretch of en50318-route across the handover of overlap AB (the whole route: the report)
    import numpy as np

    from fmus.common.ports import MAX_WIRE_HEIGHT
    from orchestrator.analysis import results
    from orchestrator.run import run_scenario

    d = S.load("en50318-route").to_dict()
    d["run"].update(x_start_m=560.0, x_end_m=740.0)
    d["analysis"] = {"x_from_m": 600.0, "x_to_m": 740.0, "window": [{"name": "handover", "x_from_m": 600.0,
                                                                      "x_to_m": 660.0}]}
    d["outputs"]["plots"] = False
    s = S.from_dict(d, "en50318-route-short")
    S.check(s)
    outcome = run_scenario(s, tmp_path / "out", progress=False)
    assert outcome.report.ok, outcome.report.reason
    r = results.read_columns(tmp_path / "out", ["catenary.contact[1].x", "catenary.contact[1].z",
                                                 "catenary.contact[1].z2", "catenary.contact[1].vz2"])
    x, z, z2, vz2 = (r[f"catenary.contact[1].{k}"] for k in ("x", "z", "z2", "vz2"))
    over = x <= 720.0
    assert np.all(z[over] <= z2[over]) and np.all(z2[over] < 1.0)  # two wires in the overlap, wire 1 the lower
    assert np.all(z2[~over] == MAX_WIRE_HEIGHT) and np.all(vz2[~over] == 0.0)  # one wire beyond it
    assert outcome.stats is not None and outcome.stats["pantograph1"]["mean_N"] > 0


def test_a_spread_repeat_on_a_route_perturbs_every_sections_tension_in_its_last_bits():
    import numpy as np

    from orchestrator.run import perturbed

    s = S.load("en50318-route")
    p = perturbed(s, 2)
    S.check(p)
    route, base = p.route_obj(), s.route_obj()
    for sec, ref in zip(route.sections, base.sections):
        t = ref.line.contact_wire.tension
        assert sec.line.contact_wire.tension == t - 2 * np.spacing(t)
        assert (sec.position, sec.spans, sec.height_offset) == (ref.position, ref.spans, ref.height_offset)
    assert p.catenary_parameters == {} and R.load(p.catenary_fmu_parameters()["route"]) == route


def test_the_long_route_scenario_is_ten_minutes_at_300_kmh_over_48_sections_in_the_fe_window():
    s = S.load("en50318-long-route")
    assert S.check(s) == []
    assert (s.catenary_model, s.route, s.speed_kmh, s.duration_s) == ("fe-window", "en50318-48sections", 300.0, 600.0)
    route = s.route_obj()
    assert len(route.sections) == 48
    x_end = s.x_start_m + 600.0 * 300 / 3.6
    assert s.x_end == pytest.approx(x_end) and x_end < route.end - route.sections[-1].spans[-1]
    # every window lies on the run and names the sections it covers
    by_name = {sec.name: sec for sec in route.sections}
    for name, a, b in s.analysis_windows:
        assert s.x_start_m < a < b <= x_end, name
        if name.startswith("overlap-"):
            out, inc = name.removeprefix("overlap-").split("-", 1)
            out, inc = (n if n in by_name else f"{n[0]}-{n[1:]}" for n in (out, inc))
            assert (a, b) == (by_name[inc].start, by_name[out].end), name
        elif name.startswith("section-"):
            sec = by_name[f"{name[8]}-{name[9:]}"]
            assert sec.start < a < b < sec.end, name
