"""Against the reference: the default run and a short FE run, recorded by
tests/fixtures/record_reference.py into tests/fixtures/reference_runs.json.

The record and the statistics must equal the reference within the spread measured when it was
recorded (reference_runs: the largest deviation of a run perturbed at round-off level), because
that is how far last-bit differences between machines and compiles carry through the run. A rerun
in one process is bit for bit: nothing in a run may depend on what ran before it. The code's
structure may change; the numbers it produces may not, unless the physics changes on purpose and
the reference is recorded again in a commit that says so."""

import json
from pathlib import Path

import numpy as np
import pytest

from orchestrator.analysis import results
from orchestrator.run import run_scenario

from reference_runs import column_sha256, rows, scenarios, stat_items

REFERENCE = json.loads((Path(__file__).parent / "fixtures" / "reference_runs.json").read_text())


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """{name: (folder, record)} of each reference scenario, run once."""
    out = {}
    for name in sorted(REFERENCE):
        d = tmp_path_factory.mktemp(name)
        res = run_scenario(scenarios()[name], d, plots=False, progress=False)
        assert res.report.ok, res.report.reason
        out[name] = (d, results.read(d))
    return out


@pytest.mark.parametrize("name", sorted(REFERENCE))
def test_run_reproduces_the_reference(runs, name):
    ref = REFERENCE[name]
    folder, data = runs[name]
    meta = results.read_meta(folder)
    assert [c["name"] for c in meta["columns"]] == ref["columns"]
    assert [c["unit"] for c in meta["columns"]] == ref["units"]
    assert meta["rows"] == ref["rows"] == len(data)
    keep = rows(ref["rows"])
    for c in ref["columns"]:
        tol = ref["tolerance"]["columns"][c]
        dev = np.max(np.abs(np.asarray(data[c], float)[keep] - np.array(ref["values"][c])))
        assert dev <= tol, f"{c}: {dev:.3g} off the reference, its round-off spread is {tol:.3g}"
    st = stat_items(json.loads((folder / "stats.json").read_text()))
    assert set(st) == set(ref["stats"])
    for k, want in ref["stats"].items():
        assert abs(st[k] - want) <= ref["tolerance"]["stats"][k], (k, st[k], want, ref["tolerance"]["stats"][k])


def test_the_spread_behind_the_tolerances_is_round_off():
    """The tolerances are a few hundred ulps of the force, not a tolerance that hides a change of the
    model: the perturbed repeats stay within 1e-9 N of contact force and 1e-12 m of height (an FE
    or modal change of the physics moves them by millinewtons and micrometres)."""
    for name, ref in REFERENCE.items():
        tol = ref["tolerance"]["columns"]
        assert ref["spread_repeats"] >= 4
        assert 0 < tol["catenary.contact[1].force"] < 1e-9, (name, tol["catenary.contact[1].force"])
        assert 0 < tol["catenary.contact[1].z"] < 1e-12, (name, tol["catenary.contact[1].z"])
        assert tol["time"] == 0.0


def test_a_rerun_in_one_process_is_bit_for_bit(runs, tmp_path):
    folder, data = runs["default"]
    res = run_scenario(scenarios()["default"], tmp_path, plots=False, progress=False)
    assert res.report.ok, res.report.reason
    again = results.read(tmp_path)
    assert {c: column_sha256(again[c]) for c in REFERENCE["default"]["columns"]} == \
        {c: column_sha256(data[c]) for c in REFERENCE["default"]["columns"]}
    assert (tmp_path / "stats.json").read_text() == (folder / "stats.json").read_text()


def test_spread_repeats_differ_in_their_last_bits_and_give_each_statistic_its_range(tmp_path):
    """`run --spread 3`: two repeats perturbed by 1 and 2 ulps (start position, speed, contact wire
    tension); every statistic of stats.json gets min <= nominal <= max and half its range, and on a
    run in contact all along that range is round-off (below 1e-9 N) but not zero: the
    perturbation reaches the dynamics."""
    import numpy as np

    from orchestrator.analysis import stats
    from orchestrator.run import SPREAD_DIR, perturbed

    sc = scenarios()["default"]
    sc.x_end_m, sc.analysis_from_m, sc.analysis_to_m = sc.x_start_m + 30.0, sc.x_start_m + 10.0, sc.x_start_m + 30.0
    tension = sc.line_obj().contact_wire.tension
    p2 = perturbed(sc, 2)
    assert p2.x_start_m == sc.x_start_m + 2 * np.spacing(sc.x_start_m)
    assert p2.speed_kmh == sc.speed_kmh - 2 * np.spacing(sc.speed_kmh)
    assert p2.catenary_parameters["contact_wire.tension"] == tension - 2 * np.spacing(tension)
    assert perturbed(sc, 0) is sc
    res = run_scenario(sc, tmp_path, plots=False, progress=False, spread=3)
    assert res.report.ok, res.report.reason
    sp = res.stats["spread"]
    assert sp["runs"] == 3 and all((tmp_path / SPREAD_DIR / str(k) / "stats.json").is_file() for k in (1, 2))
    for key in stats.STAT_KEYS:
        e, nominal = sp["pantograph1"][key], res.stats["pantograph1"][key]
        assert e["min"] <= nominal <= e["max"] and e["half_range"] == 0.5 * (e["max"] - e["min"]), key
    assert res.stats["pantograph1"]["loss_of_contact_pct"] == 0.0
    assert 0.0 < sp["pantograph1"]["std_N"]["half_range"] < 1e-9
    assert json.loads((tmp_path / "stats.json").read_text())["spread"] == sp
    assert "+- " in stats.format_table(res.stats) and "over 3 runs perturbed" in stats.format_table(res.stats)
