"""The FE moving window over a route (fmus/catenary_fe_window/route_model.py) against the full FE of
the route (fmus/catenary_fe/route_model.py): a window per section under the pantograph, sections
entering at their first support and leaving past their last, the window shifting inside a section
and stopping at its pinned end."""

from __future__ import annotations

import numpy as np
import pytest

from fmus.catenary_fe.route_model import FERouteCatenary
from fmus.catenary_fe_window.model import FEWindowError
from fmus.catenary_fe_window.parameters import WindowParameters
from fmus.catenary_fe_window.route_model import FERouteWindowCatenary
from fmus.common import route as R
from fmus.common.ports import MAX_WIRE_HEIGHT
from fmus.pantograph_lumped.model import LumpedPantograph
from fmus.pantograph_lumped.parameters import preset as pantograph_preset
from orchestrator.analysis.stats import force_stats

V, H = 300 / 3.6, 0.5e-3
X0, X1 = 500.0, 800.0  # section A's last spans, overlap AB, section B's first
WINDOW = WindowParameters(window_spans=5, spans_ahead=2)  # shifts in B from 720 m; A's window ends at its anchor


def coupled(cat):
    """The EN 50318 pantograph as a head with one strip on each wire, pantograph-first at H."""
    o = cat.outputs()
    pan = LumpedPantograph(pantograph_preset("en50318", n_strips=2), [o["contact[1].z"], o["contact[1].z2"]], V)
    xs, f = [], []
    while cat.x_train < X1:
        o = cat.outputs()
        pan.advance(1, [o["contact[1].z"], o["contact[1].z2"]], [o["contact[1].vz"], o["contact[1].vz2"]], V)
        cat.advance(H, V, [pan.force[0]], [pan.force[1]])
        xs.append(cat.x_train)
        f.append(float(pan.force.sum()))
    return np.array(xs), np.array(f)


def test_the_route_window_is_the_full_route_fe_within_the_goal_in_every_band():
    xf, ff = coupled(FERouteCatenary("en50318-3sections", x_start=X0, speed=V))
    win = FERouteWindowCatenary("en50318-3sections", window=WINDOW, x_start=X0, speed=V)
    xw, fw = coupled(win)
    np.testing.assert_array_equal(xf, xw)
    # A entered at the start, B at its first support; A left past its last (720 m); B's window shifted
    assert [j for j, _ in win.entered] == [0, 1] and win.entered[1][1] == pytest.approx(540.0, abs=V * H)
    assert win.left == {0} and sorted(win.windows) == [1] and win.windows[1].shifts >= 1
    # the goal: the window within 1 % of the full FE in the standard deviation and every band (0-2, 7-18,
    # 0-20 Hz) over the overlap and the start of B
    for a, b in ((540.0, 720.0), (720.0, 800.0)):
        m = (xf >= a) & (xf <= b)
        sf, sw = force_stats(ff, 1 / H, m), force_stats(fw, 1 / H, m)
        for key in ("std_N", *(k for k in sf.__dataclass_fields__ if k.startswith("rms_"))):
            assert getattr(sw, key) == pytest.approx(getattr(sf, key), rel=0.01), (a, b, key)


def test_a_route_section_of_other_spans_than_its_lines_is_refused_naming_it_before_the_run():
    t = {"name": "mixed", "line": "en50318", "section": [{"name": "A", "position": 0.0, "n_spans": 8},
                                                          {"name": "B", "position": 420.0, "n_spans": 8,
                                                           "span_length": [60.0] + [58.0] * 7}]}
    route = R.from_table(t)
    # every section's window is assembled with the model, so a section far ahead is refused at the start
    with pytest.raises(FEWindowError, match=r"section 'B': spans \[58.0, 60.0\] m differ from the span of its line 'en50318' \(60 m\)"):
        FERouteWindowCatenary(route, window=WINDOW, x_start=100.0, speed=V)


def test_a_run_into_the_last_span_of_the_route_is_refused():
    with pytest.raises(FEWindowError, match=r"outside \[0, 1740\] m"):
        FERouteWindowCatenary("en50318-3sections", window=WINDOW, x_start=1750.0)
    w = FERouteWindowCatenary("en50318-3sections", window=WINDOW, x_start=1739.99, speed=V)
    w.outputs()
    with pytest.raises(FEWindowError, match=r"contact point 1 at x = 1740.03\d m at t = 0.0005 s is outside"):
        w.advance(H, V, [100.0], [0.0])


def coupled_pair(cat, x_end):
    """Two EN 50318 pantographs, each a head with one strip on each wire of its contact point."""
    o = cat.outputs()
    pans = [LumpedPantograph(pantograph_preset("en50318", n_strips=2),
                             [o[f"contact[{k}].z"], o[f"contact[{k}].z2"]], V) for k in (1, 2)]
    xs, f = [], []
    while cat.x_train < x_end:
        o = cat.outputs()
        for k, p in enumerate(pans, 1):
            p.advance(1, [o[f"contact[{k}].z"], o[f"contact[{k}].z2"]], [o[f"contact[{k}].vz"], o[f"contact[{k}].vz2"]],
                      V)
        cat.advance(H, V, [p.force[0] for p in pans], [p.force[1] for p in pans])
        xs.append(cat.x_contacts.copy())
        f.append([float(p.force.sum()) for p in pans])
    return np.array(xs), np.array(f)


def test_two_pantographs_200_m_apart_on_a_route_are_each_within_2_percent_of_the_full_route_fe():
    """The leader 700 -> 1000 m, the trailer 200 m behind through overlap AB into B; each section's window (5 / 2)
    grown behind by ceil(200 / 60) = 4 spans, so each pantograph sees the other's waves; the goal: each one's
    standard deviation over its own path within 2 % of the full route FE."""
    kw = dict(n_contacts=2, offsets=[0.0, -200.0], x_start=700.0, speed=V)
    xf, ff = coupled_pair(FERouteCatenary("en50318-3sections", **kw), 1000.0)
    win = FERouteWindowCatenary("en50318-3sections", window=WINDOW, **kw)
    xw, fw = coupled_pair(win, 1000.0)
    np.testing.assert_array_equal(xf, xw)
    assert {j: w.window.window_spans for j, w in win.windows.items()} == {1: 9} and win.windows[1].shifts >= 1
    for k, (a, b) in enumerate(((720.0, 1000.0), (540.0, 800.0))):
        m = (xf[:, k] >= a) & (xf[:, k] <= b)
        sf, sw = force_stats(ff[:, k], 1 / H, m), force_stats(fw[:, k], 1 / H, m)
        print(f"pantograph {k + 1}: std {sf.std_N:.3f} N, window {100 * (sw.std_N / sf.std_N - 1):+.3f} %")
        assert sw.std_N == pytest.approx(sf.std_N, rel=0.02), (k + 1, sf.std_N, sw.std_N)


def repeated_route(n_b: int = 3) -> R.Route:
    """A route A, B-1 ... B-n, C of 8 spans of 60 m every 300 m (3 shared spans), B one repeated section."""
    return R.from_table({"name": "repeated", "line": "en50318", "section": [
        {"name": "A", "position": 0.0, "n_spans": 8, "height_offset": [0.0] * 7 + [0.15, 0.5]},
        {"name": "B", "position": 300.0, "n_spans": 8, "height_offset": [0.5, 0.15] + [0.0] * 5 + [0.15, 0.5],
         "repeat": n_b, "pitch": 300.0},
        {"name": "C", "position": 300.0 * (n_b + 1), "n_spans": 8, "height_offset": [0.5, 0.15] + [0.0] * 7}]})


class FreshWindows(FERouteWindowCatenary):
    """The route window that builds a new window at every entry once the windows built with it are used."""

    def _release(self, j):
        del self.windows[j]


def test_identical_sections_share_one_assembly_and_a_reused_window_is_a_new_one_bit_for_bit():
    route = repeated_route(3)
    assert [s.name for s in route.sections] == ["A", "B-1", "B-2", "B-3", "C"]
    win = FERouteWindowCatenary(route, window=WINDOW, x_start=700.0, speed=V)  # in B-1 and B-2
    # one system per geometry (A, B, C), all assembled with the model
    assert len(win._systems) == 5 and win._systems[1] is win._systems[2] is win._systems[3]
    assert len({id(s) for s in win._systems.values()}) == 3
    ref = FreshWindows(route, window=WINDOW, x_start=700.0, speed=V)
    built, fw, ff = set(), [], []
    for cat, out in ((win, fw), (ref, ff)):
        pan = LumpedPantograph(pantograph_preset("en50318", n_strips=2), [cat.outputs()["contact[1].z"]] * 2, V)
        while cat.x_train < 960.0:
            o = cat.outputs()
            pan.advance(1, [o["contact[1].z"], o["contact[1].z2"]], [o["contact[1].vz"], o["contact[1].vz2"]], V)
            cat.advance(H, V, [pan.force[0]], [pan.force[1]])
            out.append(float(pan.force.sum()))
            if cat is win:
                built |= {id(w) for w in win.windows.values()}
    # B-3 enters at 900 m in the window B-1 left at 780 m: 3 sections entered, 2 windows built
    assert [j for j, _ in win.entered] == [1, 2, 3] and win.left == {1} and sorted(win.windows) == [2, 3]
    assert len(built) == 2 and ref.entered == win.entered
    # the reused window starts at rest as a new one does: the same contact forces, bit for bit
    np.testing.assert_array_equal(np.array(fw), np.array(ff))
    # the windows kept: those built with the model (A and C one each, B two: B-1 and B-2 are open at
    # once), whatever the length of the route
    assert sum(len(v) for v in win._spare.values()) + len(win.windows) == 4
    longer = FERouteWindowCatenary(repeated_route(12), window=WINDOW, x_start=700.0, speed=V)
    assert sum(len(v) for v in longer._spare.values()) + len(longer.windows) == 4



class ResetAtEntry(FERouteWindowCatenary):
    """The route window that sets a window back to rest only when its section enters."""

    def _prepare(self, dx, shifted):
        pass


def run_loaded(cat, x_to, save_at=np.inf):
    """Steps to x_to with 120 N on wire 1 and 30 N on wire 2 where there is one: the outputs of every step,
    and (number of steps, state, sections with a window made ready) when the train first passes save_at."""
    rows, saved = [], None
    while cat.x_train < x_to:
        o = cat.outputs()
        rows.append([o[k] for k in sorted(o)])
        cat.advance(H, V, [120.0], [30.0 if o["contact[1].z2"] < MAX_WIRE_HEIGHT else 0.0])
        if saved is None and cat.x_train >= save_at:
            saved = (len(rows), cat.get_state(), sorted(cat._ready))
    return np.array(rows), saved


def test_a_window_made_ready_before_its_entry_steps_as_one_reset_at_the_entry_also_from_a_restored_state():
    route = repeated_route(3)  # B-3 enters at 900 m in the window B-1 left at 780 m
    ref = ResetAtEntry(route, window=WINDOW, x_start=760.0, speed=V)
    win = FERouteWindowCatenary(route, window=WINDOW, x_start=760.0, speed=V)
    rows_ref, _ = run_loaded(ref, 930.0)
    rows, (n, saved, ready) = run_loaded(win, 930.0, save_at=900.0 - 2 * V * H)
    assert ready == [3] and win.preparation_steps == 2 and ref.preparation_steps == 0  # zeroed, placed
    assert [j for j, _ in win.entered] == [1, 2, 3] and win.left == {1} and win.entered == ref.entered
    z2 = rows_ref[:, sorted(win.outputs()).index("contact[1].z2")]
    assert np.any(z2 < MAX_WIRE_HEIGHT)  # B-3's wire reached and loaded
    np.testing.assert_array_equal(rows, rows_ref)
    a, b = win.get_state(), ref.get_state()
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(np.asarray(a[k]), np.asarray(b[k]), err_msg=k)
    # the state taken while B-3's window waits at rest, restored in the same model and in a new one
    for cat in (win, FERouteWindowCatenary(route, window=WINDOW, x_start=760.0, speed=V)):
        cat.set_state(saved)
        again, _ = run_loaded(cat, 930.0)
        np.testing.assert_array_equal(again, rows[n:])
        assert cat.entered == ref.entered
