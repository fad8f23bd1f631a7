"""The FE moving window on a stitched route (fmus/catenary_fe_window/assembly.py: the FE library's
stitch strings on the window's 5-dof layout) against the full FE of the same route
(fmus/catenary_fe/route_model.py) at the same element length: exactly the full FE while no wave has
reached a window end, within the route goal (1 % in every band) over a run through the section with
the window entering at the section's first support and ending at its last; its static stitch wire
the FE design, the closed form of a string under its tension; its state restored across a shift;
what it still refuses; the native window (src/fewin.c at half-bandwidth 6) and its FMU stepping as the
numba one."""

from __future__ import annotations

import numpy as np
import pytest

from fmus.catenary_fe import route as fe_route
from fmus.catenary_fe.route_model import FERouteCatenary
from fmus.catenary_fe_window.model import FEWindowError
from fmus.catenary_fe_window.parameters import WindowParameters
from fmus.catenary_fe_window.route_model import FERouteWindowCatenary
from fmus.common import route as R
from fmus.common.fe.parameters import FEParameters
from fmus.common.line import GRAVITY
from fmus.pantograph_lumped.model import LumpedPantograph
from fmus.pantograph_lumped.parameters import preset as pantograph_preset
from orchestrator.analysis.stats import force_stats
from test_route_stitch_fe import closed_form  # the stitch wire's sag, the FE test's closed form

V, H = 300 / 3.6, 0.5e-3
ROUTE = "en50318-stitched"  # one section of 12 spans of 60 m from x = 0, stitched at every interior support
WINDOW = WindowParameters(window_spans=5, spans_ahead=2)  # as the unstitched route's test
FE = FEParameters(element_length=0.5)  # both models on one mesh (the window's default element length)
TOL_M = 1e-9  # m: sparse solves of heights ~1 m, round-off ~1e-12


def coupled(cat, x_end):
    """The EN 50318 pantograph (one strip) on the catenary, pantograph-first at H, to x_end."""
    pan = LumpedPantograph(pantograph_preset("en50318", n_strips=1), [cat.outputs()["contact[1].z"]], V)
    xs, f = [], []
    while cat.x_train < x_end:
        o = cat.outputs()
        pan.advance(1, [o["contact[1].z"]], [o["contact[1].vz"]], V)
        cat.advance(H, V, [pan.force[0]])
        xs.append(cat.x_train)
        f.append(float(pan.force[0]))
    return np.array(xs), np.array(f)


def fe_stitch_heights(fe: FERouteCatenary):
    """(x, height) of every stitch wire of the full FE's section: its design plus its displacement."""
    sec = fe.sections[0]
    st = fe_route.section_statics(sec.section, fe.params)
    return [(x, z + sec.u[d]) for (x, z), (_, d) in zip(st.stitches, sec.system.strings)]


def fe_stitch_design(sec):
    """(x, height) of every stitch wire of the FE's static design of section `sec`."""
    return fe_route.section_statics(sec, FE).stitches


def test_the_window_on_a_stitched_route_is_the_full_fe_until_a_wave_reaches_its_ends():
    # the window of spans 2..7 (120 - 420 m) with the pantograph from 240 m: for 0.7 s no wave of any
    # size has come back from a window end (it shifts at 300 m), so the window is the full FE on the same dofs, its stitch
    # wires included, and the two differ by the solves' round-off only (1e-12 a step, grown over 1300
    # steps): contact forces and stitch-wire heights agree far below any physical effect
    fe = FERouteCatenary(ROUTE, FE, x_start=240.0, speed=V)
    win = FERouteWindowCatenary(ROUTE, FE, WINDOW, x_start=240.0, speed=V)
    xf, ff = coupled(fe, 295.0)
    xw, fw = coupled(win, 295.0)
    np.testing.assert_array_equal(xf, xw)
    np.testing.assert_allclose(fw, ff, rtol=0, atol=1e-6 * np.abs(ff).max())
    w = win.windows[0]
    assert w.s0 == 2 and w.shifts == 0
    heights = {round(float(x[0]), 6): (x, z) for x, z in w.stitch_heights()}
    moved = 0.0
    for (x, z), (_, z_static) in zip(fe_stitch_heights(fe), fe_stitch_design(fe.sections[0].section)):
        if 120.0 < x[0] and x[-1] < 420.0:  # every stitch wire wholly inside the window
            xw_, zw = heights[round(float(x[0]), 6)]
            np.testing.assert_array_equal(xw_, x)
            np.testing.assert_allclose(zw, z, rtol=0, atol=1e-7)  # m: 1e-4 of the largest displacement
            moved = max(moved, float(np.max(np.abs(z - z_static))))
    assert moved > 1e-3  # the stitch wires near the pantograph move by mm: the check sees their dynamics


def test_the_window_on_a_stitched_route_is_within_the_goal_of_the_full_fe_in_every_band():
    # from the section's first span (the window's left end the section's anchor) to its last (its right
    # end the section's anchor), shifting between: the goal of the route window, 1 % in the standard
    # deviation and every band (0-2, 7-18, 0-20 Hz), over the scenario's analysis window (spans 3 to 9;
    # past 540 m this 5-span window, stopped at the anchor, strays by several % stitched or not)
    x0, x1 = 100.0, 650.0
    xf, ff = coupled(FERouteCatenary(ROUTE, FE, x_start=x0, speed=V), x1)
    win = FERouteWindowCatenary(ROUTE, FE, WINDOW, x_start=x0, speed=V)
    xw, fw = coupled(win, x1)
    np.testing.assert_array_equal(xf, xw)
    w = win.windows[0]
    assert w.s0 == w.system.max_start_span and w.shifts == w.system.max_start_span  # from span 0 to the end
    m = (xf >= 180.0) & (xf <= 540.0)
    sf, sw = force_stats(ff, 1 / H, m), force_stats(fw, 1 / H, m)
    for key in ("std_N", *(k for k in sf.__dataclass_fields__ if k.startswith("rms_"))):
        assert getattr(sw, key) == pytest.approx(getattr(sf, key), rel=0.01), key


def test_the_windows_static_stitch_wire_is_the_fe_design_and_the_closed_form():
    route = R.load(ROUTE)
    sec = route.sections[0]
    win = FERouteWindowCatenary(route, FE, x_start=300.0, speed=0.0)
    w = win.windows[0]
    design = {round(float(x[0]), 6): z for x, z in fe_stitch_design(sec)}
    st = sec.stitch
    mm = sec.per_dropper("messenger_clamp_mass")
    xd = sec.dropper_x()
    sfe = fe_route.section_statics(sec, FE)
    seen = 0
    for x, z in w.stitch_heights():
        whole = design.get(round(float(x[0]), 6))
        if whole is None or z.size != whole.size:
            continue  # a stitch wire cut by a window end
        np.testing.assert_array_equal(z, whole)  # at rest: the FE's static design, bit for bit
        k = int(np.argmin(np.abs(sec.support_x - 0.5 * (x[0] + x[-1]))))
        idx = sec.stitched_droppers()[st.supports.index(k)]
        P = sfe.dropper_tension[idx] + mm[idx] * GRAVITY
        zc = closed_form(x, x[0], z[0], x[-1], z[-1], st.mass_per_length * GRAVITY, st.tension, xd[idx], P)
        np.testing.assert_allclose(z, zc, atol=TOL_M, rtol=0)
        assert np.max(0.5 * (z[0] + z[-1]) - z) > 0.05  # its own sag (cm), not the chord
        seen += 1
    assert seen >= 4
    # and the window's state layout names its stitch dofs for the FMU's range checks
    assert win.dof_kind is not None and win.dof_kind.size == win.u.size


def stitched_route(supports):
    t = {"name": "part-stitched", "line": "en50318", "section": [
        {"name": "S", "position": 0.0, "n_spans": 8,
         "stitch": {"length": 18.0, "tension": 2800.0, "mass_per_length": 0.31, "supports": supports}}]}
    return R.from_table(t)


def test_a_section_stitched_at_some_supports_only_or_with_pinned_window_ends_is_refused_with_the_reason():
    # droppers by EA (this line's): the stitch wires' shorter droppers are stiffer in the FE than the
    # line's the window repeats
    t = {"name": "ea", "line": "highspeed-27kn-65m", "section": [
        {"name": "S", "position": 0.0, "n_spans": 8,
         "stitch": {"length": 18.0, "tension": 2800.0, "mass_per_length": 0.31}}]}
    with pytest.raises(FEWindowError, match=r"section 'S': its droppers' stiffness \(EA / L of line "
                                            r"'highspeed-27kn-65m'\) changes with the stitch wires' shorter droppers "
                                            r"by up to 2\d %"):
        FERouteWindowCatenary(R.from_table(t), FE, x_start=100.0)
    with pytest.raises(FEWindowError, match=r"section 'S': stitch.supports = \[2, 3\]: the moving window repeats span "
                                            r"by span, so it needs a stitch wire at every interior support"):
        FERouteWindowCatenary(stitched_route([2, 3]), FE, x_start=100.0)
    with pytest.raises(FEWindowError, match=r"window_ends = 'pinned': a pinned window end would cut a stitch wire"):
        FERouteWindowCatenary(stitched_route(list(range(1, 8))), FE, WindowParameters(window_ends="pinned"), x_start=100.0)


def test_a_stitched_windows_state_restored_across_a_shift_repeats_the_run_bit_for_bit():
    # the FMU state of the route window (get_state / set_state) with the stitch dofs and the dummy ones
    # held at rest: restored before a shift, the run through it repeats exactly
    win = FERouteWindowCatenary(ROUTE, FE, WINDOW, x_start=285.0, speed=V)
    coupled(win, 290.0)
    state = win.get_state()
    xa, fa = coupled(win, 310.0)
    assert win.windows[0].shifts == 1
    dead = win.windows[0].config.dead
    assert dead.size and not np.any(win.windows[0].u[dead]) and not np.any(win.windows[0].v[dead])
    win.set_state(state)
    xb, fb = coupled(win, 310.0)
    np.testing.assert_array_equal(xa, xb)
    np.testing.assert_array_equal(fa, fb)


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    from fmus.catenary_fe_window.native.binding import NativeBuildError, compile_library, load_library

    try:
        return load_library(compile_library(tmp_path_factory.mktemp("fewin_stitched")))
    except NativeBuildError as e:
        if "no C compiler" in str(e):
            pytest.skip(str(e))
        raise


def test_the_native_window_steps_a_stitched_route_as_the_numba_window(lib):
    # the C route window (half-bandwidth 6: its rows summed and its twisted factor solved in plain loops)
    # from the section's first span through two shifts (the stitch wire at the left end cut, its dof
    # held at rest), the same forces: z, vz and the state within the round-off bounds of the
    # unstitched route's parity test (tests/test_route_fe_window_native.py)
    import math

    from fmus.catenary_fe_window.native import build
    from fmus.catenary_fe_window.native.binding import NativeRouteWindow
    from fmus.common.ports import MAX_WIRE_HEIGHT

    x0, dt = 100.0, 2e-3
    py = FERouteWindowCatenary(ROUTE, FE, WINDOW, x_start=x0, speed=V)
    systems, index = build.route_windows(py.route, py.params, py.window)
    assert systems[0].dofs_per_node == 5
    c = NativeRouteWindow(py.route, py.params, py.window, systems, index, lib, x_start=x0, speed=V,
                          no_wire=MAX_WIRE_HEIGHT, n_contacts=1, offsets=py.offsets)
    zmax = vmax = 0.0
    for i in range(int((250.0 - x0) / V / dt)):
        _, z, vz, _, _, assign = py.contact_wires()
        py._assign = assign
        cz, cvz, _, _, cassign = c.contact_wires()
        np.testing.assert_array_equal(cassign, assign)
        zmax, vmax = max(zmax, np.abs(z).max()), max(vmax, np.abs(vz).max())
        np.testing.assert_allclose(cz, z, rtol=0, atol=1e-10 * max(zmax, 1e-3))
        np.testing.assert_allclose(cvz, vz, rtol=0, atol=1e-9 * max(vmax, 1e-2))
        f1 = [150.0 + 50.0 * math.sin(2 * math.pi * 2 * i * dt)]
        py.advance(dt, V, f1, [0.0])
        assert c.advance(dt, V, f1, [0.0]) == 0
    w = py.windows[0]
    assert w.shifts == 2
    s0, u, v, acc = c.state(0)
    assert s0 == w.s0
    np.testing.assert_allclose(u, w.u, rtol=0, atol=1e-10 * np.abs(w.u).max())
    np.testing.assert_allclose(v, w.v, rtol=0, atol=1e-9 * np.abs(w.v).max())
    assert not np.any(u[w.config.dead])


def test_the_native_fmu_on_a_stitched_route_steps_as_the_numba_window(tmp_path):
    # the FMU's step data (fewin_model.c: the dofs per node from the sizes, the half-bandwidth from the
    # span blocks, the stitched end configurations' dropper and dummy dofs) through a shift, against
    # the numba window, within the route FMU's parity bounds (tests/test_route_fe_window_native.py)
    from fmpy import extract

    from fmu_instance import Instance
    from fmus.catenary_fe_window.native import build
    from fmus.common.compiler import CompilerError, host_compiler

    try:
        host_compiler()
    except CompilerError as e:
        pytest.skip(str(e))
    fmu = build.build(tmp_path / "fmu", overrides={"route": ROUTE, "element_length": 0.5}, platforms=("linux64",))
    c = Instance(extract(str(fmu), str(tmp_path / "a")))
    x0, dt = 225.0, 5e-3
    c.init(x_start=x0, speed=V)
    py = FERouteWindowCatenary(ROUTE, FE, WindowParameters(), x_start=x0, speed=V)
    names = ["contact[1].z", "contact[1].vz", "uplift_support"]
    scale, worst = np.zeros(3), np.zeros(3)
    for _ in range(int(30.0 / V / dt)):
        o = py.outputs()
        got = np.array([c.get(n) for n in names])
        want = np.array([o[n] for n in names])
        scale, worst = np.maximum(scale, np.abs(want)), np.maximum(worst, np.abs(got - want))
        py.advance(dt, V, [150.0], [0.0])
        c.setv("contact[1].force", 150.0)
        c.step(dt)
    assert py.windows[0].shifts == 1
    assert np.all(worst[[0, 2]] <= 1e-10 * np.maximum(scale[[0, 2]], 1e-3)), (worst, scale)
    assert worst[1] <= 1e-9 * max(scale[1], 1e-2), (worst, scale)
    c.close()
