"""Contact with two wires on a route, in the master and the statistics.

- Coupling: on a route with overlaps the master links the second wire (contact[k].z2/vz2/force2 <->
  strip[s].z_wire2/vz_wire2/force2) where both sides declare it, and refuses, in one line naming the
  FMU and the port, a chain that lacks it (a third-party single-wire pantograph or catenary); on a
  single line the plan is today's. The HIL rig's two wires: tests/test_rig_overlap.py.
- Statistics per part of the route on a crafted record, against a hand computation: windows, loss
  of contact on the total force, the force on each wire, the handover where the two wires cross,
  the uplift over the supports inside a window.
"""

from __future__ import annotations

import numpy as np
import pytest

from fmus.common import ports, route
from orchestrator.analysis import schema, stats
from orchestrator.cosim import master
from orchestrator.cosim.coupling import plan_for
from orchestrator.cosim.system import compile_system
from orchestrator.scenario import load as load_scenario

WIRE2 = {"contact[1].z2", "contact[1].vz2", "contact[1].force2"}


def _route_scenario():
    sc = load_scenario("default")
    sc.route = "en50318-3sections"  # [catenary] route
    return sc


def _declared(panto: set[str], catenary_wire2: bool = True) -> dict:
    cat = {p.name for p in ports.catenary_ports()}
    if catenary_wire2:
        cat |= {ports.contact(k, f) for k in range(1, ports.MAX_CONTACTS + 1) for f in ("z2", "vz2", "force2")}
    return {"catenary": cat, "pantograph1": panto}


def _two_wire_pantograph() -> set[str]:
    from fmus.pantograph_lumped.fmu import PantographLumped

    return {p.name for p in PantographLumped.PORTS}


def test_on_a_route_with_overlaps_the_second_wire_is_linked_both_ways():
    sc = _route_scenario()
    assert sc.route_obj().overlaps()
    system = compile_system(sc, {})
    plan = master.second_wire_plan(system, plan_for(sc.contacts(), sc.speed), _declared(_two_wire_pantograph()))
    links = {(lk.source, lk.output, lk.target, lk.input) for lk in plan.links}
    assert {("catenary", "contact[1].z2", "pantograph1", "strip[1].z_wire2"),
            ("catenary", "contact[1].vz2", "pantograph1", "strip[1].vz_wire2"),
            ("pantograph1", "strip[1].force2", "catenary", "contact[1].force2")} <= links
    assert master.has_second_wire(plan)


def test_on_a_single_line_the_plan_is_todays():
    sc = load_scenario("default")
    assert sc.route_obj() is None
    plan = plan_for(sc.contacts(), sc.speed)
    system = compile_system(sc, {})
    assert master.second_wire_plan(system, plan, _declared(_two_wire_pantograph())) == plan
    # a single-wire pantograph (another tool's, the rig) is not refused there
    assert master.second_wire_plan(system, plan, _declared({p.name for p in ports.pantograph_ports()})) == plan


def _refusal(sc, plan, declared) -> str:
    with pytest.raises(master.MasterError) as e:
        master.second_wire_plan(compile_system(sc, {}), plan, declared)
    msg = str(e.value)
    assert "\n" not in msg  # one error line
    return msg


def test_a_single_wire_pantograph_on_a_route_with_overlaps_is_refused_naming_the_port():
    sc = _route_scenario()
    msg = _refusal(sc, plan_for(sc.contacts(), sc.speed), _declared({p.name for p in ports.pantograph_ports()}))
    assert msg.startswith("pantograph1 does not declare port strip[1].z_wire2")
    assert "'en50318-3sections' has 2 overlap(s) (the first 540 - 720 m)" in msg


def test_a_single_wire_catenary_on_a_route_with_overlaps_is_refused_naming_its_port():
    sc = _route_scenario()
    msg = _refusal(sc, plan_for(sc.contacts(), sc.speed), _declared(_two_wire_pantograph(), catenary_wire2=False))
    assert msg.startswith("catenary does not declare port contact[1].z2")


def test_the_route_layout_of_run_json():
    lay = schema.route_layout(route.load("en50318-3sections"))
    assert [(o["outgoing"], o["incoming"], o["x_from_m"], o["x_to_m"]) for o in lay["overlaps"]] == \
        [("A", "B", 540.0, 720.0), ("B", "C", 1080.0, 1260.0)]
    a = lay["sections"][0]
    assert a["supports_m"][-1] == 720.0 and a["height_offset_m"][-2:] == [0.15, 0.5]


# --- statistics per part of the route on a crafted record ------------------------------------------

FS, V = 1000.0, 50.0  # Hz, m/s
SUPPORTS = np.arange(0.0, 1021.0, 60.0)
LAYOUT = {"name": "crafted",
          "sections": [{"name": "A", "x_from_m": 0.0, "x_to_m": 600.0, "supports_m": list(SUPPORTS[:11]),
                        "height_offset_m": [0.0] * 9 + [0.15, 0.5]},
                       {"name": "B", "x_from_m": 420.0, "x_to_m": 1020.0, "supports_m": list(SUPPORTS[7:]),
                        "height_offset_m": [0.5, 0.15] + [0.0] * 9}],
          "overlaps": [{"outgoing": "A", "incoming": "B", "x_from_m": 420.0, "x_to_m": 600.0}]}
WINDOWS = [{"name": "first", "x_from_m": 100.0, "x_to_m": 300.0},
           {"name": "overlap", "x_from_m": 420.0, "x_to_m": 600.0}]


def _crafted():
    """A run at 50 m/s from x = 10 to 1010 m over sections A and B overlapping over 420 - 600 m:
    the outgoing wire A rises from 0 at 480 m to 0.15 m at 540 m, the incoming B comes down from
    0.15 m at 480 m to 0 at 540 m (they cross at 510 m); the strip's force passes linearly from A
    to B over 500 - 520 m and is 0 over 200 - 201 m."""
    t = np.arange(20001) / FS
    x = 10.0 + V * t
    sa, sb = LAYOUT["sections"]
    za = np.interp(x, sa["supports_m"], sa["height_offset_m"])
    zb = np.interp(x, sb["supports_m"], sb["height_offset_m"])
    va, vb = V * np.gradient(za, x), V * np.gradient(zb, x)
    inside = (x >= 420.0) & (x <= 600.0)
    lower_a = za <= zb
    z = np.where(inside, np.minimum(za, zb), np.where(x < 420.0, za, zb))
    vz = np.where(inside, np.where(lower_a, va, vb), np.where(x < 420.0, va, vb))
    z2 = np.where(inside, np.maximum(za, zb), ports.MAX_WIRE_HEIGHT)
    vz2 = np.where(inside, np.where(lower_a, vb, va), 0.0)
    share_b = np.clip((x - 500.0) / 20.0, 0.0, 1.0)
    total = 150.0 + 20.0 * np.sin(2 * np.pi * 1.5 * t)
    total[(x >= 200.0) & (x < 201.0)] = 0.0
    f_a, f_b = total * (1 - share_b), total * share_b
    f1 = np.where(inside, np.where(lower_a, f_a, f_b), total)  # wire 1: the lower wire at the contact point
    f2 = np.where(inside, np.where(lower_a, f_b, f_a), 0.0)
    x_support = SUPPORTS[np.argmin(np.abs(x[:, None] - SUPPORTS[None, :]), axis=1)]
    uplift = 1e-5 * x_support
    uplift[x_support == 300.0] = 0.010  # the window's end support: 10 mm
    uplift[x_support == 360.0] = 0.020  # beyond the window
    data = {"time": t, "x_train": x, "catenary.contact[1].x": x, "catenary.contact[1].z": z,
            "catenary.contact[1].vz": vz, "catenary.contact[1].z2": z2, "catenary.contact[1].vz2": vz2,
            "pantograph1.strip[1].force": f1, "pantograph1.strip[1].force2": f2,
            "catenary.uplift_support": uplift, "catenary.x_support": x_support}
    meta = {"contacts": [{"k": 1, "pantograph": 1, "strip": 1}], "second_wire": True, "route": LAYOUT,
            "scenario": {"analysis": {"x_from_m": 100.0, "x_to_m": 900.0, "window": WINDOWS}}}
    return data, meta, {"x": x, "total": total, "f_a": f_a, "f_b": f_b, "f1": f1, "f2": f2}


def test_windowed_statistics_of_a_crafted_record_equal_the_hand_computation():
    data, meta, c = _crafted()
    st = stats.analyse(data, meta)
    p1 = st["pantograph1"]
    x = c["x"]
    fs = stats.sampling_frequency(data["time"])  # the record's, FS up to its last bits
    assert set(stats.STAT_KEYS) <= set(p1) and st["analysis"]["x_from_m"] == 100.0  # today's layout stays
    assert set(p1["windows"]) == {"first", "overlap"}
    for w in WINDOWS:
        mask = (x >= w["x_from_m"]) & (x <= w["x_to_m"])
        got = p1["windows"][w["name"]]
        assert got["samples"] == mask.sum()
        # the statistics of the total force (wire 1 + wire 2) over the window's samples
        assert {k: got[k] for k in stats.STAT_KEYS} == stats.force_stats(c["f1"] + c["f2"], fs, mask).as_dict()
        assert got["wire1_mean_N"] == pytest.approx(np.mean(c["f1"][mask]), rel=1e-12)
        assert got["wire2_max_N"] == pytest.approx(np.max(c["f2"][mask]), rel=1e-12)
    first = p1["windows"]["first"]
    # x 200 - 201 m at 50 m/s and 1 kHz: 20 samples of zero total force in 4001
    assert first["loss_of_contact_pct"] == pytest.approx(100.0 * 20 / 4001, rel=1e-12)
    assert first["wire2_mean_N"] == 0.0 and first["wire2_max_N"] == 0.0
    # uplift: every support in 100 - 300 m, the end one (10 mm) included, the one at 360 m not
    assert first[stats.UPLIFT_KEY] == pytest.approx(10.0, rel=1e-12)
    assert p1["windows"]["overlap"][stats.UPLIFT_KEY] == pytest.approx(1e-2 * 600.0, rel=1e-12)
    # in the overlap: both wires carry force, their sum is the total
    ov_mask = (x >= 420.0) & (x <= 600.0)
    ov = p1["windows"]["overlap"]
    assert ov["wire1_mean_N"] + ov["wire2_mean_N"] == pytest.approx(np.mean(c["total"][ov_mask]), rel=1e-12)


def test_the_handover_is_where_the_incoming_wires_force_first_exceeds_the_outgoing_ones():
    data, meta, c = _crafted()
    (ov,) = stats.analyse(data, meta)["pantograph1"]["overlaps"]
    assert (ov["outgoing"], ov["incoming"]) == ("A", "B")
    # the share passes 1/2 at 510 m, where the wires also cross: wire 1 changes section there, and
    # the sections are followed through the crossing
    assert ov["handover_m"] == pytest.approx(510.0, abs=1e-9)
    mask = (c["x"] >= 420.0) & (c["x"] <= 600.0)
    assert ov["outgoing_mean_N"] == pytest.approx(np.mean(c["f_a"][mask]), rel=1e-12)
    assert ov["incoming_max_N"] == pytest.approx(np.max(c["f_b"][mask]), rel=1e-12)
    assert ov["samples"] == mask.sum()
    table = stats.format_table(stats.analyse(data, meta))
    assert "overlap A -> B (420 - 600 m): handover at 510.00 m" in table and "window overlap (3600 samples" in table


def test_the_handover_with_forces_named_lower_and_other_only_would_be_wrong():
    """Tracking matters: named by lower/other alone the incoming wire's force would never exceed the
    outgoing one's, since the lower wire always carries more (a rigid head on two wires)."""
    _, _, c = _crafted()
    mask = (c["x"] >= 420.0) & (c["x"] <= 600.0)
    assert stats.handover(c["x"][mask], c["f1"][mask], c["f2"][mask]) is None


def test_a_window_outside_a_pantographs_run_is_refused_naming_it():
    from orchestrator.scenario import ScenarioError, check, from_dict as parse

    text = """
[run]
x_start_m = 114.0
x_end_m = 300.0
[[analysis.window]]
name = "far"
x_from_m = 200.0
x_to_m = 400.0
"""
    import tomllib

    sc = parse(tomllib.loads(text), "crafted.toml")
    assert sc.analysis_windows == (("far", 200.0, 400.0),)
    with pytest.raises(ScenarioError, match=r"\[\[analysis.window\]\] 'far' window 200.0 - 400.0 m lies outside the run"):
        check(sc)
    bad = tomllib.loads(text.replace('x_to_m = 400.0', 'x_to_m = 100.0'))
    with pytest.raises(ScenarioError, match=r"'far': x_from_m = 200 must be below x_to_m = 100"):
        parse(bad, "crafted.toml")


def test_a_results_folder_gives_the_same_statistics_one_pantograph_at_a_time_and_its_plots(tmp_path):
    """stats.of_folder reads the wire-2 and support columns it needs; the plots of a run on a route
    draw (the overlaps, the section ends, each wire)."""
    from orchestrator.analysis import results
    from orchestrator.reports import plots

    data, meta, _ = _crafted()
    columns = list(data)
    units = ["s" if c == "time" else "N" if "force" in c else "m/s" if ".vz" in c else "m" for c in columns]
    meta = {**meta, "scenario": {**meta["scenario"], "name": "crafted"}}
    writer = results.ResultsWriter(results.Claim(tmp_path), columns, units, meta, export_csv=False)
    writer.append_columns(np.array([data[c] for c in columns]))
    writer.finish("completed")
    st, _ = stats.of_folder(tmp_path)
    assert st == stats.analyse(data, meta)
    files = plots.plot_run(tmp_path)
    assert all(f.is_file() and f.stat().st_size > 0 for f in files)


# --- through the master: a catenary double with two rigid wires --------------------------------------

TWO_WIRES = '''
"""Test catenary: two rigid, fixed contact wires, wire 1 at z_level and wire 2 gap above it."""
from ..common.fmi import PortSlave
from ..common.ports import MAX_CONTACTS, Port, catenary_ports, contact

WIRE2 = []
for _k in range(1, MAX_CONTACTS + 1):
    WIRE2 += [Port(contact(_k, "force2"), "input", "Real", "N", 0.0, "force on wire 2"),
              Port(contact(_k, "z2"), "output", "Real", "m", 0.0, "height of wire 2", initial="calculated"),
              Port(contact(_k, "vz2"), "output", "Real", "m/s", 0.0, "velocity of wire 2", initial="calculated")]


class TwoWires(PortSlave):
    PORTS = catenary_ports() + [Port("z_level", "parameter", "Real", "m", 0.0, "height of wire 1"),
                                Port("gap", "parameter", "Real", "m", 0.001, "wire 2 above wire 1")] + WIRE2
    description = "two rigid fixed wires (test double with the catenary's second-wire ports)"

    def __init__(self, **kw):
        super().__init__(**kw)
        _hold(kw.get("resources"))

    def setup(self):
        self.x = self.values["x_start"]
        self._write()

    def _write(self):
        v = self.values
        v["x_train"] = self.x
        for k in range(1, MAX_CONTACTS + 1):
            v[contact(k, "x")] = self.x + v[contact(k, "offset")]
            v[contact(k, "z")], v[contact(k, "vz")] = v["z_level"], 0.0
            v[contact(k, "z2")], v[contact(k, "vz2")] = v["z_level"] + v["gap"], 0.0
        v["x_support"] = 60.0 * round(self.x / 60.0)
        v["uplift_support"] = 0.0

    def step(self, t, dt, n_sub):
        self.x += self.values["speed"] * dt
        self._write()

    def get_model_state(self):
        return {"x": self.x}

    def set_model_state(self, s):
        self.x = s["x"]
'''


@pytest.fixture(scope="module")
def two_wires():
    import tempfile
    import textwrap
    from pathlib import Path

    from fmus.common.fmu_build import build_fmu
    from test_orchestrator_doubles import _HOLD

    root = Path(tempfile.mkdtemp(prefix="cathil-two-wires-"))
    (root / "two_wires").mkdir()
    (root / "two_wires" / "fmu.py").write_text(_HOLD + textwrap.dedent(TWO_WIRES).lstrip())
    return build_fmu(root / "two_wires", "TwoWires", root / "out")


def _two_wire_run(two_wires, pantograph: dict, monkeypatch, gap=0.001):
    from orchestrator.scenario import Scenario, from_dict

    monkeypatch.setattr(Scenario, "route_obj", lambda self: route.load("en50318-3sections"))
    return from_dict({"name": "two-wires", "catenary": {"model": "modal", "line": "c270", "fmu": str(two_wires),
                                                        "parameters": {"gap": gap}},
                      "pantograph": [pantograph],
                      "run": {"speed_kmh": 300.0, "x_start_m": 100.0, "duration_s": 0.2},
                      "analysis": {"x_from_m": 102.0, "window": [{"name": "w", "x_from_m": 105.0,
                                                                  "x_to_m": 110.0}]}})


def test_through_the_master_both_wires_carry_the_penalty_forces(two_wires, monkeypatch, tmp_path):
    """The pantograph (en50318, at rest on two rigid wires 1 mm apart) holds the rest split: forces
    add up to the uplift and differ by k_contact * 1 mm; the catenary's force2 input is the
    pantograph's force2 output of each sample; stats.json adds the force on each wire."""
    from orchestrator.analysis import results
    from orchestrator.run import run_scenario

    sc = _two_wire_run(two_wires, {"preset": "en50318"}, monkeypatch)
    res = run_scenario(sc, tmp_path, plots=False, progress=False)
    assert res.report.ok, res.report.reason
    d = results.read(tmp_path)
    f1, f2 = d["pantograph1.strip[1].force"], d["pantograph1.strip[1].force2"]
    assert np.allclose(f1 + f2, 120.0, rtol=1e-12) and np.allclose(f1 - f2, 50000.0 * 0.001, rtol=1e-9)
    assert np.array_equal(d["catenary.contact[1].force2"], f2)
    assert np.allclose(d["pantograph1.strip[1].z_wire2"], 0.001)
    meta = results.read_meta(tmp_path)
    assert meta["second_wire"] is True and meta["route"]["name"] == "en50318-3sections"
    st = res.stats["pantograph1"]
    assert st["wire1_mean_N"] == pytest.approx(85.0, rel=1e-9) and st["wire2_mean_N"] == pytest.approx(35.0, rel=1e-9)
    assert st["windows"]["w"]["mean_N"] == pytest.approx(120.0, rel=1e-9) and st["overlaps"] == []
    assert st["windows"]["w"][stats.UPLIFT_KEY] is None  # no support between 105 and 110 m
    assert st["loss_of_contact_pct"] == 0.0
    # a study's loop records only what the statistics read, the second wire's columns among them
    fast = run_scenario(sc, tmp_path / "fast", plots=False, progress=False, loop="fast")
    assert fast.stats == res.stats


def test_through_the_command_a_single_wire_pantograph_on_a_route_is_one_error_line(two_wires, monkeypatch,
                                                                                   tmp_path, capsys):
    from test_orchestrator_doubles import build

    from orchestrator import run as run_mod

    sc = _two_wire_run(two_wires, {"preset": "test", "fmu": str(build("spring_pantograph"))}, monkeypatch)
    monkeypatch.setattr(run_mod, "load", lambda _: sc)
    args = type("Args", (), {"scenario": "two-wires", "catenary": None, "speed": None, "coupling": None,
                             "out": str(tmp_path / "out"), "realtime": False, "no_plots": True, "overwrite": False,
                             "spread": None})()
    assert run_mod.main(args) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("error: pantograph1 does not declare port strip[1].z_wire2: route "
                                               "'en50318-3sections' has 2 overlap(s)"), err


def test_an_ssp_export_on_a_route_holds_the_second_wires_connections_or_is_refused(two_wires, monkeypatch):
    from test_orchestrator_doubles import build

    from orchestrator.exports import ssp
    from orchestrator.run import ensure_fmus

    sc = _two_wire_run(two_wires, {"preset": "en50318"}, monkeypatch)
    conns = set(ssp.connections(compile_system(sc, ensure_fmus(sc))))
    assert ("pantograph1", "strip[1].force2", "catenary", "contact[1].force2") in conns
    assert ("catenary", "contact[1].z2", "pantograph1", "strip[1].z_wire2") in conns
    single = _two_wire_run(two_wires, {"preset": "test", "fmu": str(build("spring_pantograph"))}, monkeypatch)
    with pytest.raises(master.MasterError, match=r"pantograph1 does not declare port strip\[1\].z_wire2"):
        ssp.connections(compile_system(single, {}))


def test_rt_bench_refuses_a_route_with_overlaps_naming_the_fmu_without_the_second_wire():
    from orchestrator import rtbench

    cat = {p.name: p for p in ports.catenary_ports() + ports.catenary_route_ports()}
    pan = {p.name: p for p in ports.pantograph_ports()}
    with pytest.raises(rtbench.RtBenchError, match=r"route 'en50318-3sections' has 2 overlap\(s\) .*; the pantograph FMU "
                                                   r"does not declare the second wire's ports \(contact\[k\].z2/vz2/force2"):
        rtbench.second_wire(_route_scenario(), cat, pan, 1)
    pan.update({p.name: p for p in ports.pantograph_wire2_ports()})
    assert rtbench.second_wire(_route_scenario(), cat, pan, 1)  # both declare it: the runner couples it


def test_another_tools_pantograph_may_map_the_second_wire_by_its_port_map():
    from orchestrator.cosim import portmap

    entries = portmap.parse({"strip[1].z_wire2": "z_other", "strip[1].vz_wire2": "vz_other",
                             "strip[1].force2": "F_other"}, "pantograph", "[pantograph.ports]")
    assert {p: e.name for p, e in entries.items()} == {"strip[1].z_wire2": "z_other", "strip[1].vz_wire2": "vz_other",
                                                       "strip[1].force2": "F_other"}
    assert portmap.our_ports("pantograph")["strip[1].force2"].unit == "N"
    with pytest.raises(portmap.PortMapError, match=r"'strip\[1\].z_wire3': not a port of our pantograph"):
        portmap.parse({"strip[1].z_wire3": "z"}, "pantograph", "[pantograph.ports]")
