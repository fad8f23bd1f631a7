"""A coupled run's start from the static equilibrium of the pantograph pressed on the line
([run] start = "equilibrium", the catenaries' contact[k].static_force).

Closed forms: the static start is a fixed point of each catenary's integrator (at speed 0 under the
same force the wire stays put); its height at the contact is F / k_static of that model's static
stiffness there; the modal window, a restriction of the FE's continuous problem, is stiffer, so it
deflects less, by the ratio of the two stiffnesses. Coupled: the contact force at t = 0 is the
pantograph's uplift at the start speed (static + c_aero v^2), the wire starts deflected by F / k_FE,
and the contact force's deviation from the uplift over the first metres is smaller than from rest."""

import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from fmus.common.fe import static as fe_static
from fmus.catenary_fe.model import FECatenary
from fmus.catenary_modal import static as modal_static
from fmus.catenary_modal.model import ModalCatenary
from fmus.catenary_modal.parameters import ModalParameters
from fmus.common.line import preset as line_preset
from fmus.pantograph_lumped.parameters import preset as pantograph_preset
from orchestrator import scenario
from orchestrator.analysis import results
from orchestrator.cosim import master
from orchestrator.run import run_scenario

sys.path.insert(0, str(Path(__file__).parent))
from reference_runs import scenarios  # noqa: E402

V = 300.0 / 3.6
F = 70.0 + 0.00097 * 3.6**2 * V**2  # 3mass-hs uplift at 300 km/h: the EN 50367 mean force, 157.3 N
X = 114.0  # two spans into C270: a support, where the models differ most


@pytest.fixture(scope="module")
def fe_start():
    fe = FECatenary("c270", x_start=X)
    z_rest = fe.contact_state()[1][0]
    fe.start_in_static_equilibrium([F])
    return fe, float(fe.contact_state()[1][0] - z_rest)


@pytest.fixture(scope="module")
def modal_start():
    m = ModalCatenary(ModalParameters.preset("3s-75-115", line=line_preset("c270"), x_start=X))
    z_rest = m.contact_z[0]
    m.start_in_static_equilibrium([F])
    return m, float(m.contact_z[0] - z_rest)


def test_uplift_is_the_closed_form():
    assert pantograph_preset("3mass-hs").uplift(V) == pytest.approx(F, rel=1e-12)
    assert scenario.load("default").static_forces() == pytest.approx([F], rel=1e-12)


def test_fe_static_start_is_f_over_its_static_stiffness_and_stays_put(fe_start):
    fe, dz = fe_start
    k = fe_static.stiffness(fe.line, [X], F)[0]
    assert dz == pytest.approx(F / k, rel=1e-9)  # measured: equal to the last digits
    z0 = fe.contact_state()[1][0]
    fe.advance(0.05, 0.0, [F])
    assert abs(fe.contact_state()[1][0] - z0) < 1e-9 * dz  # measured 3e-12 relative over 0.1 s


def test_modal_static_start_is_f_over_its_static_stiffness_and_stays_put(modal_start):
    m, dz = modal_start
    k = modal_static.stiffness(line_preset("c270"), [X], F)[0]
    assert dz == pytest.approx(F / k, rel=1e-9)
    z0 = m.contact_z[0]
    m.set_speed(0.0)
    m.advance_steps(100)
    assert abs(m.contact_z[0] - z0) < 1e-9 * dz  # measured 1e-14 relative over 0.1 s


def test_modal_and_fe_start_heights_differ_by_their_static_stiffness(fe_start, modal_start):
    (fe, dz_fe), (_, dz_modal) = fe_start, modal_start
    k_fe = fe_static.stiffness(fe.line, [X], F)[0]
    k_modal = modal_static.stiffness(line_preset("c270"), [X], F)[0]
    assert dz_modal < dz_fe  # the modal window is a restriction: stiffer (minimum potential energy)
    assert dz_fe / dz_modal == pytest.approx(k_modal / k_fe, rel=1e-9)
    assert dz_fe / dz_modal - 1 < 0.11  # README: modal 3s-75-115 at most 11 % stiffer on C270 (at supports)


def test_two_contacts_superpose_in_the_static_start():
    """Two strips 2 m apart at 80 N each: the modal start under both is the sum of the two single
    responses while no dropper slackens (the static problem is linear then)."""
    line = line_preset("c270")

    def start(forces):
        m = ModalCatenary(ModalParameters.preset("3s-75-115", line=line, x_start=X + 20.0, n_contacts=2,
                                                 offsets=(1.0, -1.0, 0.0, 0.0)))
        z = m.contact_z.copy()
        m.start_in_static_equilibrium(forces)
        assert m.n_slack == 0
        return m.contact_z - z

    both = start([80.0, 80.0])
    np.testing.assert_allclose(both, start([80.0, 0.0]) + start([0.0, 80.0]), rtol=1e-10)


def _run(sc, start, tmp_path):
    sc.start = start
    out = tmp_path / start
    res = run_scenario(sc, out, plots=False, progress=False)
    assert res.report.ok, res.report.reason
    return results.read(out)


@pytest.fixture(scope="module")
def fe_runs(tmp_path_factory):
    sc = scenarios()["fe_short"]  # FE on C270, 20 m from x = 114 m at 300 km/h
    tmp = tmp_path_factory.mktemp("start")
    return {s: _run(scenarios()["fe_short"], s, tmp) for s in ("rest", "equilibrium")}, sc


def test_coupled_fe_run_starts_at_the_uplift_on_the_deflected_wire(fe_runs):
    runs, sc = fe_runs
    eq, rest = runs["equilibrium"], runs["rest"]
    assert eq["pantograph1.strip[1].force"][0] == pytest.approx(F, rel=1e-12)
    dz = eq["catenary.contact[1].z"][0] - rest["catenary.contact[1].z"][0]
    k = fe_static.stiffness(sc.line_obj(), [X], F)[0]
    assert dz == pytest.approx(F / k, rel=1e-9)


def test_coupled_start_transient_is_smaller_from_equilibrium(fe_runs):
    """r.m.s. of F - F_uplift over the first 20 m: measured 43.8 N from rest, 28.9 N from equilibrium."""
    runs, _ = fe_runs
    rms = {s: float(np.sqrt(np.mean((d["pantograph1.strip[1].force"] - F) ** 2))) for s, d in runs.items()}
    assert rms["equilibrium"] < 0.75 * rms["rest"], rms  # measured ratio 0.66


def test_rest_start_sets_no_static_force():
    """Today's start: no static force reaches the catenary (the reference runs stay as they were)."""
    sc = scenario.load("default")
    assert sc.start == "rest"
    assert not any("static_force" in k for k in sc.catenary_fmu_parameters())
    assert "start" not in sc.to_dict()["run"]


def test_unknown_start_is_refused(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('[run]\nstart = "moving"\n')
    with pytest.raises(scenario.ScenarioError, match=r"\[run\] start = 'moving' is not one of rest, equilibrium"):
        scenario.check(scenario.load(f))


def test_equilibrium_start_refused_on_a_catenary_without_static_force():
    """A catenary FMU that does not declare contact[k].static_force (the native builds) cannot start
    deflected: the master says which FMU and what to use instead."""
    inst = SimpleNamespace(vars={"contact[1].force": object()}, path=Path("catenary_modal_native.fmu"),
                           md=SimpleNamespace(modelName="catenary_modal_native"), role="catenary")
    with pytest.raises(master.MasterError, match=r"start = 'equilibrium'.*catenary_modal_native.*start = 'rest'"):
        master._check_static_start(inst, {"contact[1].static_force": 157.3})
    master._check_static_start(inst, {})  # a start from rest asks nothing of it


def test_fast_loop_starts_from_equilibrium_as_the_master(tmp_path):
    sc = scenario.load("default")
    sc.x_end_m, sc.analysis_from_m, sc.analysis_to_m = 150.0, 114.0, 150.0
    sc.start = "equilibrium"
    force = {}
    for loop in ("master", "fast"):
        res = run_scenario(sc, tmp_path / loop, plots=False, progress=False, loop=loop)
        assert res.report.ok, res.report.reason
        force[loop] = results.read(tmp_path / loop)["pantograph1.strip[1].force"]
    assert force["master"][0] == pytest.approx(F, rel=1e-12)
    np.testing.assert_array_equal(force["fast"], force["master"])


def test_equilibrium_start_on_the_fe_window_is_refused_before_it_runs(tmp_path):
    sc = scenario.load("default").with_changes(catenary="fe-window")
    sc.catenary_preset = None
    sc.start = "equilibrium"
    with pytest.raises(master.MasterError, match=r"catenary_fe_window.*does not declare contact\[1\]\.static_force"):
        run_scenario(sc, tmp_path, plots=False, progress=False)
