"""The HIL rig on a route with overlaps: both contact wires through one actuator per strip.

- Closed form: the surface the shoe follows and the split of the measured force are the
  pantograph's penalty law on two wires (fmus/pantograph_lumped head_height_at_rest as the
  reference); with the second wire out of reach they are the single-wire rig's values to the bit.
- Coupling: the master links the catenary's second wire to the rig and the rig's (never in reach)
  to a two-wire pantograph; a single-wire pantograph is refused in one line, behind the rig as
  without it.
- End to end on the reference route's overlap A-B (FE catenary, EN 50318 pantograph, 600-660 m:
  the middle span, where the wires cross): the ideal rig gives the direct coupling's force on each
  wire and its handover; the pythonfmu and the native rig agree to the bit; on a single line the
  rig's second wire stays unlinked and carries nothing.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from fmus.common import ports
from fmus.hil_rig.fmu import HilRigFmu
from fmus.hil_rig.model import HilRig, split_force, two_wire_surface
from fmus.hil_rig.parameters import RigParameters
from fmus.pantograph_lumped.model import head_height_at_rest
from fmus.pantograph_lumped.parameters import preset as pantograph_preset
from orchestrator import scenario
from orchestrator.analysis import results, schema, stats
from orchestrator.cosim import master
from orchestrator.cosim.hil_coupling import rig_plan
from orchestrator.cosim.system import compile_system
from orchestrator.study import hil

K = RigParameters().contact_stiffness
SCENARIO = Path(scenario.__file__).with_name("scenarios") / "en50318-route.toml"
# in the middle span of overlap A-B (600-660 m: A rises from 0 to 0.15 m, B comes down from 0.15 m to 0),
# around the handover (near 623.6 m)
X0, X1 = 610.0, 650.0
# no converters, no shoe mass, no transport delay, a 2 kHz servo, a stiff cell: what is left is the
# one-sample force path, which the predictor takes out (tests/test_hil_study.py's ideal rig)
IDEAL = {"force_bits": 0, "stroke_bits": 0, "shoe_mass": 0.0, "transport_delay": 0.0, "actuator_frequency": 2000.0,
         "ramp_time": 0.0, "predictor": True, "load_cell_stiffness": 1e12}


# --- the contact law of the two wires, closed form ---------------------------------------------

def test_the_shoe_and_the_split_are_the_pantographs_penalty_law_on_two_wires():
    """For wires at z1, z2 and a total force F the pantograph's law puts the strip at z_s with
    sum k (z_s - z_i)+ = F: each wire's share is k (z_s - z_i)+, and one penalty spring on the shoe
    puts the strip at the same z_s (shoe + F / k)."""
    law = pantograph_preset("en50318")
    assert law.contact_stiffness == K  # the rig's default is the EN 50318 pantograph's
    rng = np.random.default_rng(7)
    both = 0
    for _ in range(400):
        z1, z2 = rng.uniform(-0.01, 0.01, 2)
        f = rng.uniform(1.0, 400.0)
        z_s, touching = head_height_at_rest(law, [z1, z2], f)
        f1, f2 = split_force(f, z1, z2, K)
        assert f1 + f2 == pytest.approx(f, rel=1e-12)
        assert f1 == pytest.approx(K * max(z_s - z1, 0.0), abs=1e-9 * f)
        assert f2 == pytest.approx(K * max(z_s - z2, 0.0), abs=1e-9 * f)
        z, _ = two_wire_surface(z1, 0.0, z2, 0.0, f, K)
        assert z + f / K == pytest.approx(z_s, abs=1e-15)
        both += int(touching.all())
    assert 50 < both < 350  # both cases drawn: the strip on one wire and on both


def test_with_the_second_wire_out_of_reach_the_rig_takes_the_single_wire_path_to_the_bit():
    """Any force the cell can read (within its full scale) on a wire the rig can follow (within its
    stroke range), the second wire at MAX_WIRE_HEIGHT: the shoe follows wire 1 and wire 1 gets the
    whole force, the very numbers (no arithmetic on them)."""
    p = RigParameters()
    rng = np.random.default_rng(3)
    for z1, v1, f in zip(rng.uniform(-p.stroke_full_scale, p.stroke_full_scale, 200), rng.uniform(-1, 1, 200),
                         rng.uniform(-p.force_full_scale, p.force_full_scale, 200)):
        assert two_wire_surface(z1, v1, ports.MAX_WIRE_HEIGHT, 0.0, f, K) == (z1, v1)
        got = split_force(f, z1, ports.MAX_WIRE_HEIGHT, K)
        assert got[0] == f and got[1] == 0.0
    # the model with the second wire left unset is the model with it out of reach
    a, b = (HilRig(RigParameters(ramp_time=0.0), [0.01], [0.0], [120.0]) for _ in range(2))
    for j in range(200):
        z, v, f = 0.01 * math.sin(j / 20), 0.01 / 20 * math.cos(j / 20) / a.T, 120 + 30 * math.sin(j / 7)
        a.sample([z], [v], [f], 0.0)
        b.sample([z], [v], [f], 0.0, [ports.MAX_WIRE_HEIGHT], [0.0], [0.0])
    for name in HilRig._ARRAYS:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert not a.force2.any()


# --- the rig in the coupling plan ---------------------------------------------------------------

def _route_system():
    sc = scenario.load("default")
    sc.route = "en50318-3sections"
    return sc, compile_system(sc, {})


def test_on_an_overlap_route_the_rig_takes_both_wires_and_gives_the_pantograph_one():
    from fmus.pantograph_lumped.fmu import PantographLumped

    sc, system = _route_system()
    pan = {p.name for p in PantographLumped.PORTS}
    cat = {p.name for p in ports.catenary_ports() + ports.catenary_route_ports()}
    plan = rig_plan(system, {"span_length": 60.0}, pan)
    linked = master.second_wire_plan(system, plan, {"catenary": cat, "pantograph1": pan,
                                                    "rig": {p.name for p in HilRigFmu.PORTS}})
    links = {(lk.source, lk.output, lk.target, lk.input) for lk in linked.links}
    assert {("catenary", "contact[1].z2", "rig", "strip[1].z_wire2"),
            ("catenary", "contact[1].vz2", "rig", "strip[1].vz_wire2"),
            ("rig", "strip[1].force2", "catenary", "contact[1].force2"),
            ("rig", "contact[1].z2", "pantograph1", "strip[1].z_wire2"),
            ("pantograph1", "strip[1].force2", "rig", "contact[1].force2")} <= links
    assert not any(lk.source == "catenary" and lk.target == "pantograph1" for lk in linked.links)
    # a single-wire pantograph (another tool's) behind the rig: the shoe is the one surface it meets, so
    # the rig takes both wires from the catenary and the pantograph gets no second wire
    single = {p.name for p in ports.pantograph_ports()}
    alone = master.second_wire_plan(system, rig_plan(system, {"span_length": 60.0}, single),
                                    {"catenary": cat, "pantograph1": single, "rig": {p.name for p in HilRigFmu.PORTS}})
    links = {(lk.source, lk.output, lk.target, lk.input) for lk in alone.links}
    assert ("catenary", "contact[1].z2", "rig", "strip[1].z_wire2") in links
    assert ("rig", "strip[1].force2", "catenary", "contact[1].force2") in links
    assert not any("wire2" in lk.input or "force2" in lk.output for lk in alone.links if "pantograph1" in (lk.source, lk.target))
    # without the rig the same pantograph is refused on this route, in one line
    with pytest.raises(master.MasterError) as e:
        master.second_wire_plan(system, system.plan, {"catenary": cat, "pantograph1": single})
    assert str(e.value).startswith("pantograph1 does not declare port strip[1].z_wire2") and "\n" not in str(e.value)


# --- end to end on overlap A-B ----------------------------------------------------------------------

def _overlap_scenario(rig_model: str) -> scenario.Scenario:
    d = tomllib.loads(SCENARIO.read_text())
    d["run"]["x_start_m"], d["run"]["x_end_m"] = X0, X1
    d["analysis"] = {"x_from_m": X0 + 5.0, "x_to_m": X1}
    d["rig"] = {"model": rig_model}
    return scenario.from_dict(d, str(SCENARIO))


def _wires(folder) -> dict:
    """The catenary's contact point 1 in a run: heights and rates of both wires, the forces it got."""
    names = {n: schema.contact_column(1, n) for n in ("x", "z", "z2", "vz", "vz2", "force", "force2")}
    data = results.read(folder, list(names.values()))
    return {n: np.asarray(data[c], dtype=float) for n, c in names.items()}


def _handover(w: dict, folder) -> float:
    """overlap A-B's handover by the statistics' rule (orchestrator/analysis/stats.overlap_stats)."""
    meta = results.read_meta(folder)
    sig = schema.Signals(x=w["x"], force=w["force"] + w["force2"], z=w["z"], mask=np.ones(w["x"].size, bool),
                         force1=w["force"], force2=w["force2"],
                         wires={"z": w["z"], "z2": w["z2"], "vz": w["vz"], "vz2": w["vz2"], "f1": w["force"],
                                "f2": w["force2"]})
    (ov,) = stats.overlap_stats(sig, meta["route"], meta["step_s"])
    assert (ov["outgoing"], ov["incoming"]) == ("A", "B")
    return ov["handover_m"]


@pytest.fixture(scope="module")
def overlap_runs(tmp_path_factory):
    """The direct coupling, the pythonfmu and the native ideal rig over overlap A-B's middle span."""
    out = {}
    for case, model, rig in (("direct", "python", None), ("python", "python", IDEAL), ("native", "native", IDEAL),
                             ("uncompensated", "python", {"ramp_time": 0.0})):
        sc = _overlap_scenario(model)
        fmus = hil.ensure_fmus(sc)
        d = tmp_path_factory.mktemp(f"overlap-{case}")
        rec = hil.couple(sc, fmus, None if rig is None else dict(rig), out=d)
        assert rec.status == "completed", rec.reason
        out[case] = (rec, _wires(d), d)
    return out


def test_the_ideal_rig_on_overlap_ab_gives_the_direct_couplings_force_on_each_wire_and_handover(overlap_runs):
    """What the ideal rig leaves of the direct coupling is its force path's sample, which the
    predictor takes out to second order: the rig's force on each wire, sample by sample, stays
    within one sample's largest change of the direct one (a timing error below a sample), the
    handover within one sample of travel, and each end of the span where the strip touches both
    wires within a sample."""
    _, d, fd = overlap_runs["direct"]
    _, r, fr = overlap_runs["python"]
    for n in ("force", "force2"):
        assert np.abs(r[n] - d[n]).max() <= np.abs(np.diff(d[n])).max(), n
    both_d, both_r = int((d["force2"] > 0).sum()), int((r["force2"] > 0).sum())
    assert both_d > 20 and abs(both_r - both_d) <= 2  # the strip on both wires for about 1 m
    ho_d, ho_r = _handover(d, fd), _handover(r, fr)
    assert X0 < ho_d < X1
    v, h = 300.0 / 3.6, 0.5e-3
    assert abs(ho_r - ho_d) <= v * h
    # the shoe is the one surface: the pantograph on the rig touches no second wire
    data = results.read(fr, ["pantograph1.strip[1].force2", "rig.contact[1].z2"])
    assert not np.any(data["pantograph1.strip[1].force2"]) and np.all(data["rig.contact[1].z2"] == ports.MAX_WIRE_HEIGHT)


def test_the_rig_with_its_shoe_mass_passes_the_handover_stable(overlap_runs):
    """The default (uncompensated) rig: 1.5 kg of shoe on an 80 Hz servo. The surface takes the
    contact-force estimate; had it taken the raw cell, the shoe's inertia would close a loop of gain
    m w_n^2 / (2 k) = 3.8 through it and the rig stop at the handover (load cell beyond force_limit).
    The cell stays within a few times the direct coupling's largest contact force."""
    rec, w, _ = overlap_runs["uncompensated"]
    direct, _, _ = overlap_runs["direct"]
    assert rec.stable and w["force2"].max() > 50.0
    p = RigParameters()
    assert p.shoe_mass * (2 * math.pi * p.actuator_frequency) ** 2 / (2 * p.contact_stiffness) > 1
    assert rec.cell_max_N < 3 * direct.force.max()


def test_the_pythonfmu_and_the_native_rig_agree_to_the_bit_on_the_overlap(overlap_runs):
    py, wp, _ = overlap_runs["python"]
    c, wc, _ = overlap_runs["native"]
    for n in wp:
        assert np.array_equal(wp[n], wc[n]), n
    for name in ("force", "z", "force_catenary", "force_catenary2", "energy_real", "energy_virtual"):
        assert np.array_equal(getattr(c, name), getattr(py, name)), name
    assert wp["force2"].max() > 50.0  # the second wire carried force


def test_on_a_single_line_the_rigs_second_wire_is_unlinked_and_carries_nothing(tmp_path):
    """The HIL study's short single-line run (tests/test_hil_study.py): no second-wire link in the
    plan, none of its ports recorded; the rig's force on wire 1 is what the catenary got."""
    sc = scenario.from_dict({"name": "hil-short", "catenary": {"model": "modal", "line": "c270", "preset": "3s-75-115"},
                             "pantograph": [{"preset": "3mass-hs"}],
                             "run": {"speed_kmh": 300.0, "x_start_m": 114.0, "x_end_m": 114.0 + 0.5 * 57.0},
                             "analysis": {"x_from_m": 114.0 + 0.25 * 57.0, "x_to_m": 114.0 + 0.5 * 57.0}})
    rec = hil.couple(sc, hil.ensure_fmus(sc), {"ramp_time": 0.0}, out=tmp_path)
    assert rec.status == "completed" and rec.force_catenary2 is None
    meta = results.read_meta(tmp_path)
    assert not meta.get("second_wire") and not any("2" in lk["output"].split(".")[-1] for lk in meta["links"])
    data = results.read(tmp_path)
    assert not any(n.endswith(("force2", "z_wire2", "vz_wire2", "].z2", "].vz2")) for n in data.dtype.names)
    assert np.array_equal(data["rig.strip[1].force"], data["catenary.contact[1].force"])


def test_a_rig_runs_statistics_give_each_wire_the_force_the_catenary_received(overlap_runs):
    """Behind the rig the pantograph meets one surface (its own wire-2 force is 0), so stats.json's
    force on each wire is the share the rig gave the catenary (wire 2 carries force in the overlap),
    and the handover is the direct run's within one sample of travel."""
    _, r, fr = overlap_runs["python"]
    _, _, fd = overlap_runs["direct"]
    st, _ = stats.of_folder(fr)
    sd, _ = stats.of_folder(fd)
    p = st["pantograph1"]
    a, b = st["analysis"]["x_from_m"], st["analysis"]["x_to_m"]
    sel = (r["x"] >= a) & (r["x"] <= b)
    assert p["wire2_max_N"] == pytest.approx(float(r["force2"][sel].max()), rel=1e-12) and p["wire2_max_N"] > 50.0
    assert p["wire1_mean_N"] == pytest.approx(float(r["force"][sel].mean()), rel=1e-12)
    (ov,), (ovd,) = p["overlaps"], sd["pantograph1"]["overlaps"]
    assert abs(ov["handover_m"] - ovd["handover_m"]) <= 300.0 / 3.6 * 0.5e-3
