"""The FE moving window against the full FE model it is cut from (fmus/catenary_fe).

Groups: the discretisation is the FE's (a window holding the whole section is the full FE; the
window's matrices are the FE's on any interior stretch, so one factorisation serves every
position); the shift is a copy (bit for bit) and the window is translation invariant (a window
started one span later, with the load one span later, has the same history); section ends are
the FE's own pinned ends; window ends absorb (measured reflection of a wave packet at each end);
several contact points in one window, and the refusals."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import fmus.common

from fmus.common.fe.assembly import NDOF_NODE
from fmus.catenary_fe.model import FECatenary
from fmus.common.fe.parameters import FEParameterError, FEParameters
from fmus.catenary_fe_window.assembly import assemble_window
from fmus.catenary_fe_window.model import FEWindowCatenary, FEWindowError
from fmus.catenary_fe_window.parameters import WindowParameterError, WindowParameters
from fmus.common.line import load, preset

L = 57.0
V = 300 / 3.6
H = 0.5e-3
FE05 = FEParameters(element_length=0.5)


def c270(n_spans=20):
    return preset("c270").with_overrides(n_spans=n_spans)


def per_dropper_line(n_spans=5):
    """A line file with its own stiffness and clamp masses at each dropper position, and presag."""
    return load(Path(fmus.common.__file__).parent / "lines" / "conventional-12kn-50m-presag.toml").with_overrides(
        n_spans=n_spans)


def embed(fe: FECatenary, vec, s0: int, nn: int) -> np.ndarray:
    """The FE's free-dof vector on the window's node range starting at span s0 (all four dofs per node)."""
    nps = fe.system.mesh.support_nodes[1]
    out = np.zeros(NDOF_NODE * nn)
    d = fe.system.dof[s0 * nps:s0 * nps + nn].ravel()
    out[d >= 0] = vec[d[d >= 0]]
    return out


# --- the discretisation is the FE model's ------------------------------------------------------

def test_a_window_holding_the_whole_section_is_the_full_fe():
    line = c270(5)
    w = FEWindowCatenary(line, FE05, WindowParameters(window_spans=5, spans_ahead=2), x_start=20.0)
    f = FECatenary(line, FE05, x_start=20.0)
    for _ in range(400):  # 1 s, droppers slacken under 160 N
        w.advance(2.5e-3, V, [160.0])
        f.advance(2.5e-3, V, [160.0])
    assert w.shifts == 0 and w.config.left_pinned and w.config.right_pinned
    scale = np.abs(f.u).max()
    np.testing.assert_allclose(w.u, embed(f, f.u, 0, w.system.mesh.n_nodes), rtol=0, atol=1e-10 * scale)
    ow, of = w.outputs(), f.outputs()
    for k in ("contact[1].z", "contact[1].vz", "uplift_support", "x_support", "n_slack"):
        assert ow[k] == pytest.approx(of[k], rel=1e-9, abs=1e-12), k


def test_a_whole_section_window_with_a_tabulated_dropper_law_is_the_full_fe():
    line = c270(4)
    fe = FEParameters(element_length=1.0, dropper_curve=((0.0, 0.0), (0.002, 150.0), (0.01, 1100.0)))
    w = FEWindowCatenary(line, fe, WindowParameters(window_spans=4, spans_ahead=1), x_start=10.0)
    f = FECatenary(line, fe, x_start=10.0)
    for _ in range(200):
        w.advance(5e-3, V, [200.0])
        f.advance(5e-3, V, [200.0])
    assert f.n_slack > 0 or np.any(f.seg != f.system.dropper_seg0)
    np.testing.assert_allclose(w.u, embed(f, f.u, 0, w.system.mesh.n_nodes), rtol=0, atol=1e-10 * np.abs(f.u).max())
    np.testing.assert_array_equal(w.seg, f.seg)


def test_a_whole_section_window_on_a_line_with_per_dropper_stiffness_and_clamps_is_the_full_fe():
    line = per_dropper_line(5)
    assert len(set(line.dropper_k())) > 1 and len(set(line.clamp_masses()[0])) > 1
    w = FEWindowCatenary(line, FE05, WindowParameters(window_spans=5, spans_ahead=2), x_start=20.0)
    f = FECatenary(line, FE05, x_start=20.0)
    np.testing.assert_array_equal(w.system.dropper_k, f.system.dropper_k)
    for _ in range(400):  # 1 s at 300 km/h under 160 N: droppers slacken
        w.advance(2.5e-3, V, [160.0])
        f.advance(2.5e-3, V, [160.0])
    assert w.shifts == 0 and f.n_slack > 0
    np.testing.assert_allclose(w.u, embed(f, f.u, 0, w.system.mesh.n_nodes), rtol=0, atol=1e-10 * np.abs(f.u).max())
    np.testing.assert_array_equal(w.seg, f.seg)
    ow, of = w.outputs(), f.outputs()
    for k in ("contact[1].z", "contact[1].vz", "uplift_support", "n_slack"):
        assert ow[k] == pytest.approx(of[k], rel=1e-9, abs=1e-12), k


def test_a_whole_section_window_with_dropper_stiffness_from_ea_is_the_full_fe():
    # EA / L: each dropper's stiffness from its own unstretched length (longest in mid-span)
    line = c270(4).with_overrides(dropper_axial_stiffness=1.5e5)
    assert np.ptp(line.dropper_k()) > 0.5 * line.dropper_k().min()
    w = FEWindowCatenary(line, FE05, WindowParameters(window_spans=4, spans_ahead=1), x_start=20.0)
    f = FECatenary(line, FE05, x_start=20.0)
    np.testing.assert_array_equal(w.system.dropper_k, f.system.dropper_k)
    for _ in range(200):
        w.advance(5e-3, V, [180.0])
        f.advance(5e-3, V, [180.0])
    np.testing.assert_allclose(w.u, embed(f, f.u, 0, w.system.mesh.n_nodes), rtol=0, atol=1e-10 * np.abs(f.u).max())
    np.testing.assert_array_equal(w.seg, f.seg)


@pytest.mark.parametrize("make, n_spans, s0s", [(c270, 12, (1, 4, 6)), (per_dropper_line, 10, (1, 3, 4))],
                         ids=["c270", "per-dropper"])
def test_window_matrices_are_the_full_fe_matrices_on_any_interior_stretch(make, n_spans, s0s):
    line = make(n_spans)
    sysw = assemble_window(line, FE05, WindowParameters(window_spans=5, spans_ahead=2))
    fe = FECatenary(line, FE05)
    nn, nps = sysw.mesh.n_nodes, sysw.nodes_per_span
    inner = np.arange(NDOF_NODE, NDOF_NODE * (nn - 1))  # the end nodes have elements on one side only
    for s0 in s0s:  # interior stretches (the last, n_spans - 5, would end at the section's pinned end)
        d = fe.system.dof[s0 * nps:s0 * nps + nn].ravel()
        assert np.all(d >= 0)
        for name in ("M", "K", "K_wires"):
            A = getattr(fe.system, name)[d][:, d].tocsr()[inner]
            B = getattr(sysw, name).tocsr()[inner]
            assert abs(B - A).max() <= 1e-9 * abs(A).max(), (name, s0)
        # the window's static slice is the FE's static design there
        st = fe.system.statics
        np.testing.assert_array_equal(sysw.statics.contact[s0 * nps:s0 * nps + nn], st.contact[s0 * nps:s0 * nps + nn])


# --- the shift ------------------------------------------------------------------------------------

def test_the_shift_is_a_copy_and_a_span_at_rest_enters():
    m = FEWindowCatenary(c270(), FE05, WindowParameters(window_spans=5, spans_ahead=2), x_start=5 * L + 10.0)
    m.advance(0.3, V, [170.0])  # 25 m: the contact point is still in its span
    assert m.shifts == 0
    before = m.get_state()
    zs_before = m._zs_w.copy()
    m.shift()
    k = NDOF_NODE * m.system.nodes_per_span
    nd = m.system.droppers_per_span
    for name in ("u", "v", "acc"):
        after = getattr(m, name)
        assert np.array_equal(after[:-k], before[name][k:]), name
        assert not np.any(after[-k:]), name
    assert np.array_equal(m.seg[:-nd], before["seg"][nd:])
    assert np.array_equal(m.seg[-nd:], m.system.dropper_seg0[(m.s0 + 4) * nd:(m.s0 + 5) * nd])
    np.testing.assert_array_equal(m._zs_w[:-k // NDOF_NODE], zs_before[k // NDOF_NODE:])
    assert m.s0 == before["s0"] + 1


def test_a_window_started_one_span_later_has_the_same_history():
    """Translation invariance through shifts: the load path and the window one span further on."""
    line = c270()
    runs = []
    for x0 in (6 * L + 30.0, 7 * L + 30.0):
        m = FEWindowCatenary(line, FE05, WindowParameters(window_spans=5, spans_ahead=2), x_start=x0)
        z = []
        for i in range(1600):  # 0.8 s: 67 m, one shift
            m.advance(H, V, [150.0 + 40.0 * math.sin(2 * math.pi * 5 * i * H)])
            z.append(m.outputs()["contact[1].z"])
        runs.append((m, np.array(z)))
    (a, za), (b, zb) = runs
    assert a.shifts == b.shifts == 1 and b.s0 == a.s0 + 1
    scale = np.abs(a.u).max()
    np.testing.assert_allclose(b.u, a.u, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(zb, za, rtol=0, atol=1e-9 * np.abs(za).max())


# --- section ends -----------------------------------------------------------------------------------

def test_a_section_end_in_the_window_is_the_fe_own_pinned_end():
    """From the first support, nothing has reached an absorbing end for 1 s: the window is the full FE."""
    line = c270()
    w = FEWindowCatenary(line, FE05, WindowParameters(window_spans=7, spans_ahead=3), x_start=0.0)
    f = FECatenary(line, FE05, x_start=0.0)
    assert w.s0 == 0 and w.config.left_pinned and not w.config.right_pinned
    for _ in range(200):
        w.advance(5e-3, V, [150.0])
        f.advance(5e-3, V, [150.0])
    assert w.shifts == 0
    np.testing.assert_allclose(w.u, embed(f, f.u, 0, w.system.mesh.n_nodes), rtol=0, atol=1e-10 * np.abs(f.u).max())


def test_the_window_stops_shifting_at_the_far_section_end():
    line = c270(10)
    w = FEWindowCatenary(line, FE05, WindowParameters(window_spans=5, spans_ahead=2), x_start=6 * L)
    w.advance(round((3 * L - 1.0) / V / H) * H, V, [140.0])  # to 1 m short of the last span
    assert w.s0 == line.n_spans - 5 and w.config.right_pinned and not w.config.left_pinned
    last = NDOF_NODE * (w.system.mesh.n_nodes - 1)
    assert w.u[last] == 0.0 and w.u[last + 2] == 0.0
    with pytest.raises(FEWindowError, match="outside"):
        w.advance(0.05, V, [140.0])


# --- absorbing window ends --------------------------------------------------------------------------

def _pulse_response(cat, n):
    """Contact wire velocity under a stationary 20 ms Gaussian force pulse (50 N down: no dropper slackens)."""
    out = np.empty(n)
    for i in range(n):
        t = (i + 1) * H
        cat.advance(H, 0.0, [-50.0 * math.exp(-((t - 0.06) / 0.015) ** 2)])
        out[i] = cat.outputs()["contact[1].vz"]
    return out


def test_window_ends_absorb_a_wave_packet():
    """Reflection at each end, measured at the source 1.5 spans from that end (3.5 from the other):
    the window's error against the full section (ends 6.5 spans away) until 2.5 s, when the other
    end's reflection would arrive, relative to the same window with pinned ends (total reflection).

    Measured: 0.26 at both ends with the matched dashpots sqrt(T rho A) (0.259 at 0.5 m elements,
    0.261 at 1 m); the ends are mirror images, so the two agree to round-off. The remainder is mostly what the line beyond
    the end (its droppers and supports) would scatter back, which no local end condition holds."""
    line = c270(13)
    xp = 6.5 * L
    n = round(2.5 / H)
    fe = FEParameters(element_length=1.0)
    ref = _pulse_response(FECatenary(line, fe, x_start=xp), n)
    ratio = {}
    for ahead, end in ((1, "front"), (3, "back")):
        err = {}
        for ends in ("absorbing", "pinned"):
            w = FEWindowCatenary(line, fe, WindowParameters(window_spans=5, spans_ahead=ahead, window_ends=ends),
                                 x_start=xp)
            err[ends] = np.abs(_pulse_response(w, n) - ref).max()
        ratio[end] = err["absorbing"] / err["pinned"]
    assert ratio["front"] < 0.35 and ratio["back"] < 0.35, ratio
    assert ratio["front"] == pytest.approx(ratio["back"], rel=1e-6)


# --- several contact points, refusals --------------------------------------------------------------

def test_two_pantographs_share_a_window_when_close_enough():
    line = c270()
    w = FEWindowCatenary(line, FE05, WindowParameters(window_spans=7, spans_ahead=2), n_contacts=2,
                         offsets=[0.0, -140.0], x_start=4 * L)
    f = FECatenary(line, FE05, n_contacts=2, offsets=[0.0, -140.0], x_start=4 * L)
    for _ in range(100):  # 0.5 s, both contact points inside the window, nothing has left it yet
        w.advance(5e-3, V, [150.0, 130.0])
        f.advance(5e-3, V, [150.0, 130.0])
    for k in (1, 2):
        assert w.outputs()[f"contact[{k}].z"] == pytest.approx(f.outputs()[f"contact[{k}].z"], rel=1e-9)
    # 7 spans, 2 ahead: 4 behind, less the 1.5 spans a trailing point keeps behind itself = 142.5 m: not grown
    assert w.window.window_spans == 7 and w.window.spans_trailing == 0
    # two strips 0.6 m apart fit the default window as it is; a 3-span one with 1 behind grows by one span
    assert FEWindowCatenary(line, FE05, WindowParameters(), n_contacts=2, offsets=[0.3, -0.3],
                            x_start=5 * L).window.window_spans == 7
    w3 = FEWindowCatenary(line, FE05, WindowParameters(window_spans=3, spans_ahead=1), n_contacts=2,
                          offsets=[0.3, -0.3], x_start=5 * L)
    assert (w3.window.window_spans, w3.window.spans_ahead, w3.window.spans_trailing) == (4, 1, 1)


@pytest.mark.parametrize("window, d", [(WindowParameters(), 200.0), (WindowParameters(window_spans=7, spans_ahead=2), 200.0),
                                       (WindowParameters(), 90.0), (WindowParameters(window_spans=5, spans_ahead=2), 250.0)])
def test_a_window_grown_for_a_trailing_pantograph_keeps_it_as_far_from_the_end_as_the_leader(window, d):
    """Beyond the room the window grows behind by ceil(d / L) spans: at every position of the leading contact
    point (every phase within a span) the trailing one has at least the chosen spans_behind of window behind
    itself, as the leader has, and the leader keeps its spans_ahead."""
    line = c270(24)
    w = FEWindowCatenary(line, FE05, window, n_contacts=2, offsets=[0.0, -d], x_start=d + 2 * L)
    g = w.window
    assert g.window_spans == window.window_spans + math.ceil(d / L) and g.spans_ahead == window.spans_ahead
    assert g.chosen_spans == window.window_spans
    for x_lead in np.linspace(14 * L, 15 * L, 41)[:-1]:
        s0 = w._start_span(x_lead)
        assert 0 < s0 < w.system.max_start_span
        assert x_lead - d - s0 * L >= window.spans_behind * L - 1e-9  # the trailer's window behind it
        assert (s0 + g.window_spans) * L - x_lead > window.spans_ahead * L  # the leader's ahead


def test_a_grown_window_is_the_full_fe_until_a_wave_leaves_it_and_reaches_the_whole_section_at_most():
    line = c270()
    w = FEWindowCatenary(line, FE05, WindowParameters(), n_contacts=2, offsets=[0.0, -200.0], x_start=8.7 * L)
    f = FECatenary(line, FE05, n_contacts=2, offsets=[0.0, -200.0], x_start=8.7 * L)
    assert w.window.window_spans == 11 and w.s0 == 1  # 7 chosen + ceil(200 / 57) = 4
    # 0.3 s: a shift at 9 L after 0.2 s; a wave from the trailer reaches the absorbing end (>= 182 m behind it)
    # after 1.2 s at the wave speed 149 m/s, one from the leader the front end (188 m ahead) after 1.3 s
    for _ in range(60):
        w.advance(5e-3, V, [150.0, 130.0])
        f.advance(5e-3, V, [150.0, 130.0])
    assert w.shifts == 1
    for k in (1, 2):
        assert w.outputs()[f"contact[{k}].z"] == pytest.approx(f.outputs()[f"contact[{k}].z"], rel=1e-9)
    # a spread wider than the section holds: the window is the whole section (the full FE), no shift
    w12 = FEWindowCatenary(c270(12), FE05, WindowParameters(), n_contacts=2, offsets=[0.0, -400.0], x_start=9 * L)
    assert w12.window.window_spans == 12 and w12.system.max_start_span == 0


def test_a_grown_window_beyond_the_size_limits_is_refused_in_one_line_before_allocating():
    """10 km apart on a 200-span section at 0.25 m: 7 + 176 spans, 1.5e5 dofs x 1464 droppers x 24 bytes > 4 GB."""
    line = c270(200)
    with pytest.raises(FEParameterError) as e:
        FEWindowCatenary(line, FEParameters(element_length=0.25), WindowParameters(), n_contacts=2,
                         offsets=[0.0, -10000.0], x_start=10500.0)
    msg = str(e.value)
    assert "\n" not in msg and "window_spans = 183 spans (7 chosen + spans_trailing = 176" in msg and "GB" in msg, msg


@pytest.mark.parametrize("kw, match", [
    (dict(window_spans=8), "window_spans = 8 must be a whole number in 3..7"),
    (dict(window_spans=2), "window_spans = 2"),
    (dict(window_spans=5, spans_ahead=5), "spans_ahead = 5 must be a whole number in 0..4"),
    (dict(window_ends="open"), "window_ends = 'open'"),
    (dict(absorber_scale=0.0), "absorber_scale = 0.0"),
])
def test_bad_window_parameters_are_refused(kw, match):
    with pytest.raises(WindowParameterError, match=match):
        WindowParameters(**kw)


def test_bad_inputs_are_refused():
    with pytest.raises(ValueError, match="exceeds the 4 spans"):
        FEWindowCatenary(c270(4), FE05, WindowParameters(window_spans=5))
    m = FEWindowCatenary(c270(), FE05, WindowParameters(window_spans=3, spans_ahead=1))
    with pytest.raises(FEWindowError, match="forward only"):
        m.advance(H, -1.0, [100.0])
    with pytest.raises(FEWindowError, match="must be finite"):
        m.advance(H, V, [float("nan")])
    with pytest.raises(FEWindowError, match="integer multiple"):
        m.advance(0.7e-3, V, [100.0])


# --- two pantographs 200 m apart against the full FE ------------------------------------------------

def _coupled_pantographs(cat, x_end: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """n 3mass-hs pantographs on cat's contact points, Gauss-Seidel as the master (the catenary first with the
    pantographs' last forces); (force, x) per step and pantograph."""
    from fmus.pantograph_lumped.model import LumpedPantograph
    from fmus.pantograph_lumped.parameters import preset as pantograph_preset

    o = cat.outputs()
    pans = [LumpedPantograph(pantograph_preset("3mass-hs"), z_wire=[o[f"contact[{k}].z"]], speed=V)
            for k in range(1, n + 1)]
    for k, p in enumerate(pans, 1):
        p.advance(0, [o[f"contact[{k}].z"]], [o[f"contact[{k}].vz"]], V)
    steps = int(math.ceil((x_end - cat.x_train) / V / H - 1e-6))
    force, x = np.empty((steps, n)), np.empty((steps, n))
    f = [float(p.force[0]) for p in pans]
    for i in range(steps):
        cat.advance(H, V, f)
        o = cat.outputs()
        for k, p in enumerate(pans, 1):
            p.advance(1, [o[f"contact[{k}].z"]], [o[f"contact[{k}].vz"]], V)
            f[k - 1] = force[i, k - 1] = float(p.force[0])
            x[i, k - 1] = o[f"contact[{k}].x"]
    return force, x


def test_two_pantographs_200_m_apart_are_each_within_2_percent_of_the_full_fe():
    """The shipped two-pantographs run (C270, two 3mass-hs 200 m apart, 300 km/h, leader 314 -> 770 m, each
    analysed over 342 - 570 m of its own path) in the default window, grown to 11 spans, against the full FE:
    each pantograph's standard deviation and 0-2, 7-18, 0-20 Hz r.m.s. within the 2 % goal. At 0.5 m elements
    (the window's default): the window's truncation does not depend on the element length (trailer std +0.04 %,
    0-2 Hz +0.53 % at 0.25 m; +0.03 / +0.47 % at 0.5 m: benchmarks/bench_fe_window.py --two-pantographs), so
    this run stands for the 0.25 m one. The trailer's force is the leader's waves' doing: alone it is far off
    (more than ten times the goal), so a window that lost them would fail."""
    from orchestrator.analysis.stats import force_stats

    line, d = c270(), 200.0
    keys = ("std_N", "rms_0_2_N", "rms_7_18_N", "rms_0_20_N")
    win = FEWindowCatenary(line, FE05, WindowParameters(), n_contacts=2, offsets=[0.0, -d], x_start=314.0, speed=V)
    assert win.window.window_spans == 11
    runs = {}
    for name, cat in (("fe", FECatenary(line, FE05, n_contacts=2, offsets=[0.0, -d], x_start=314.0, speed=V)),
                      ("window", win)):
        force, x = _coupled_pantographs(cat, 770.0, 2)
        runs[name] = [force_stats(force[:, k], 1 / H, (x[:, k] >= 342.0) & (x[:, k] <= 570.0)).as_dict()
                      for k in range(2)]
    assert win.shifts >= 5  # the window moved with the train
    for k in range(2):
        err = {q: 100 * (runs["window"][k][q] / runs["fe"][k][q] - 1) for q in keys}
        print(f"pantograph {k + 1}: " + ", ".join(f"{q} {e:+.3f} %" for q, e in err.items()))
        assert all(abs(e) <= 2.0 for e in err.values()), (k + 1, err)
    alone, xa = _coupled_pantographs(FEWindowCatenary(line, FE05, x_start=114.0, speed=V), 570.0, 1)
    std_alone = force_stats(alone[:, 0], 1 / H, (xa[:, 0] >= 342.0) & (xa[:, 0] <= 570.0)).std_N
    print(f"trailer std {runs['fe'][1]['std_N']:.3f} N behind the leader, {std_alone:.3f} N alone")
    assert abs(runs["fe"][1]["std_N"] / std_alone - 1) > 10 * 0.02, (runs["fe"][1]["std_N"], std_alone)
