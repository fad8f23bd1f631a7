"""The EN 50318:2002 acceptance test of the FE reference catenary, through the project's own
validation (orchestrator.study.validate.run_en50318: the shipped en50318-250/-300 scenarios, the FE and
pantograph FMUs coupled by the master, contact force low-pass filtered at 20 Hz over the central
spans). Every row of the standard's ranges must hold at both speeds."""

import pytest

from orchestrator.study.validate import run_en50318, table


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    return run_en50318(catenary="fe", out=tmp_path_factory.mktemp("en50318"))


@pytest.mark.parametrize("speed", [250, 300])
def test_fe_catenary_is_within_every_en50318_range(result, speed):
    rows = [r for r in result["rows"] if r["speed"] == speed]
    assert len(rows) == 8
    missed = [f"{r['quantity']}: {r['value']:.2f} {r['unit']} not in [{r['low']:g}, {r['high']:g}]"
              for r in rows if not r["ok"]]
    assert not missed, f"{speed} km/h misses EN 50318:\n" + "\n".join(missed) + "\n\n" + table(result)


def test_the_run_is_physical(result):
    # no loss of contact, and the pantograph's mean force stays near its 120 N static force
    for speed in ("250", "300"):
        st = result["stats"][speed]["pantograph1"]
        assert st["loss_of_contact_pct"] == 0.0
        assert 110.0 < st["mean_N"] < 121.0
