"""The EN 50318 verdicts (orchestrator.study.validate): each statistic against its range at its speed.
The full runs are the FE catenary's test (tests/test_fe_*); here the comparison itself."""

import pytest

from orchestrator.study import validate


def _stats(**over):
    p = {"mean_N": 115.0, "std_N": 28.0, "stat_max_N": 199.0, "stat_min_N": 31.0, "max_N": 190.0, "min_N": 60.0,
         "loss_of_contact_pct": 0.0}
    p.update({k: v for k, v in over.items() if k != "uplift_at_support_max_mm"})
    return {"pantograph1": p, "uplift_at_support_max_mm": over.get("uplift_at_support_max_mm", 50.0)}


def test_all_inside_passes_and_bounds_are_inclusive():
    rows = validate.rows_for(250, _stats(mean_N=110.0, std_N=31.0))
    assert len(rows) == 8 and all(r["ok"] for r in rows)
    assert {r["key"] for r in rows} >= {"mean_N", "uplift_at_support_max_mm", "loss_of_contact_pct"}
    assert all(set(r) >= {"quantity", "speed", "low", "high", "value", "ok"} for r in rows)


@pytest.mark.parametrize("key, value", [("std_N", 25.99), ("stat_min_N", 40.5), ("uplift_at_support_max_mm", 47.0),
                                        ("loss_of_contact_pct", 0.01)])
def test_a_value_outside_its_range_fails_that_row_only(key, value):
    rows = validate.rows_for(250, _stats(**{key: value}))
    assert [r["key"] for r in rows if not r["ok"]] == [key]


def test_ranges_depend_on_speed():
    # 36 N of standard deviation: too much at 250 km/h (26-31), right at 300 km/h (32-40)
    r250 = {r["key"]: r for r in validate.rows_for(250, _stats(std_N=36.0))}
    r300 = {r["key"]: r for r in validate.rows_for(300, _stats(std_N=36.0))}
    assert not r250["std_N"]["ok"] and r300["std_N"]["ok"]
    assert (r300["stat_min_N"]["low"], r300["stat_min_N"]["high"]) == (-5, 20)


def test_table_and_markdown_show_value_beside_range_and_verdict():
    rows = validate.rows_for(250, _stats(std_N=25.0)) + validate.rows_for(300, _stats(std_N=36.0, stat_max_N=215.0,
                                                                                     stat_min_N=10.0, max_N=200.0,
                                                                                     min_N=40.0,
                                                                                     uplift_at_support_max_mm=60.0))
    result = {"reference": "EN 50318", "catenary": "fe", "rows": rows, "passed": all(r["ok"] for r in rows),
              "runs": {"250": "out/250kmh", "300": "out/300kmh"}}
    text = validate.table(result)
    assert "standard deviation" in text and "26 - 31 N" in text and "25.00" in text and "FAIL" in text
    assert "1 row(s) outside range" in text
    md = validate.markdown(result)
    assert "| standard deviation | 250 | 26 - 31 N | 25.00 N | **FAIL** |" in md
    assert "![contact force](250kmh/force.png)" in md


def test_a_row_carries_its_spread_and_says_when_the_spread_crosses_a_bound():
    # 250 km/h std range 26 - 31 N: a run at 30.99 whose repeats reach 31.02 passes, not over its spread
    rows = {r["key"]: r for r in validate.rows_for(250, _stats(std_N=30.99), [_stats(std_N=31.02), _stats(std_N=30.97)])}
    std = rows["std_N"]
    assert std["ok"] and not std["ok_within_spread"]
    assert std["spread"]["min"] == 30.97 and std["spread"]["max"] == 31.02 and std["spread"]["runs"] == 3
    assert std["spread"]["half_range"] == pytest.approx(0.025)
    assert rows["mean_N"]["ok_within_spread"] and rows["mean_N"]["spread"]["half_range"] == 0.0
    result = {"reference": "EN 50318", "catenary": "fe", "rows": list(rows.values()), "passed": True, "runs": {}}
    text = validate.table(result)
    assert "30.99 +- 0.025" in text and "pass (not over the whole spread)" in text and "over 3 runs" in text
