"""FE catenary: mesh convergence of the contact-force statistics of a coupled run.

The EN 50318 line and 2-mass reference pantograph at 300 km/h, coupled by the project's master
(orchestrator) through the FMUs, over a short run (60 -> 300 m, statistics over 180 - 300 m), with
elements of 2, 1, 0.5 and 0.25 m: the statistics settle as the elements shrink (the 0.25 m default
is converged to a fraction of a percent) while the coarsest mesh is visibly off, so the check can
see a discretisation error."""

import copy

import pytest

from orchestrator.run import run_scenario
from orchestrator.scenario import from_dict, load

LENGTHS = (2.0, 1.0, 0.5, 0.25)
KEYS = ("mean_N", "std_N", "max_N", "min_N", "rms_7_18_N")


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = load("en50318-300").to_dict()
    out = {}
    for h in LENGTHS:
        d = copy.deepcopy(base)
        d["name"] = f"fe-mesh-{h:g}"
        d["catenary"]["model"] = "fe"
        d["catenary"]["parameters"] = {"element_length": h}
        d["run"]["x_end_m"] = 300.0
        d["analysis"] = {"x_from_m": 180.0, "x_to_m": 300.0}
        d["outputs"]["plots"] = False
        res = run_scenario(from_dict(d), tmp_path_factory.mktemp(f"mesh{h:g}"), progress=False, plots=False)
        assert res.report.ok, res.report.reason
        st = res.stats["pantograph1"]
        out[h] = {k: st[k] for k in KEYS} | {"uplift_mm": res.stats["uplift_at_support_max_mm"]}
    return out


def test_contact_force_statistics_converge_with_element_length(runs):
    ref = runs[LENGTHS[-1]]
    for key in KEYS + ("uplift_mm",):
        err = [abs(runs[h][key] - ref[key]) for h in LENGTHS[:-1]]
        scale = max(abs(ref[key]), 1.0)
        # the error falls from the coarsest mesh to the next, and 0.5 m is within 1 % of 0.25 m
        assert err[1] < err[0] or err[0] < 1e-3 * scale, (key, err)
        assert err[-1] < 0.01 * scale, (key, err, runs)
    # the dropper-passing content is what a coarse mesh gets wrong: 2 m elements overstate it visibly
    assert abs(runs[2.0]["std_N"] - ref["std_N"]) > 0.02 * ref["std_N"]
    assert abs(runs[1.0]["std_N"] - ref["std_N"]) < 0.25 * abs(runs[2.0]["std_N"] - ref["std_N"])
