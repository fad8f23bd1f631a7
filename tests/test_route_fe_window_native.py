"""The C route window (fmus/catenary_fe_window/native/src/fewin_route.c) against the numba route window
it ports (fmus/catenary_fe_window/route_model.py: FERouteWindowCatenary): the step data of every
distinct section window assembled in Python (build.route_windows), the same forces on both wires,
the outputs, the wire assignment, the open sections and each window's state step by step over the
reference route's section B entering and overlap AB, and the numba window's refusals."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from fmus.catenary_fe_window.native import build
from fmus.catenary_fe_window.native.binding import (NativeBuildError, NativeRouteWindow, compile_library,
                                                     load_library)
from fmus.catenary_fe_window.parameters import WindowParameters
from fmus.catenary_fe_window.route_model import FERouteWindowCatenary
from fmus.common import route as R
from fmus.common.native.codegen import NativeBuildError as BuildRefusal
from fmus.common.ports import MAX_WIRE_HEIGHT

V = 300 / 3.6
DT = 2e-3
WINDOW = WindowParameters(window_spans=5, spans_ahead=2)


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    try:
        return load_library(compile_library(tmp_path_factory.mktemp("fewin_route")))
    except NativeBuildError as e:
        if "no C compiler" in str(e):
            pytest.skip(str(e))
        raise


def pair(lib, x_start, **kw):
    py = FERouteWindowCatenary("en50318-3sections", window=WINDOW, x_start=x_start, speed=V, **kw)
    systems, index = build.route_windows(py.route, py.params, py.window)
    c = NativeRouteWindow(py.route, py.params, py.window, systems, index, lib, x_start=x_start, speed=V,
                          no_wire=MAX_WIRE_HEIGHT, n_contacts=py.n_contacts, offsets=py.offsets)
    return py, c


def test_identical_sections_share_one_assembled_window():
    route = R.load("en50318-3sections")
    t = {"name": "same", "line": "en50318", "section": [{"name": n, "position": 540.0 * i, "n_spans": 12}
                                                         for i, n in enumerate("ABCD")]}
    systems, index = build.route_windows(R.from_table(t), *pair_parameters())
    assert len(systems) == 1 and index.tolist() == [0, 0, 0, 0]
    # the reference route's A, B and C differ in their height offsets: three static designs, one per section
    systems, index = build.route_windows(route, *pair_parameters())
    assert index.tolist() == [0, 1, 2]


def pair_parameters():
    m = FERouteWindowCatenary("en50318-3sections", window=WINDOW, x_start=100.0, speed=V)
    return m.params, m.window


def test_c_route_window_steps_as_the_numba_one_through_an_entry_and_overlap_ab(lib):
    # from before B's first support (540 m) until A has left (every contact point past 720 m)
    x0 = 500.0
    py, c = pair(lib, x0)
    zmax = vmax = 0.0
    seen = set()
    two_wires = 0
    n = int((735.0 - x0) / V / DT)
    for i in range(n):
        _, z, vz, z2, vz2, assign = py.contact_wires()
        py._assign = assign
        cz, cvz, cz2, cvz2, cassign = c.contact_wires()
        np.testing.assert_array_equal(cassign, assign)
        assert c.open_sections() == sorted(py.windows)
        seen.add(tuple(sorted(py.windows)))
        zmax, vmax = max(zmax, np.abs(z).max()), max(vmax, np.abs(vz).max())
        # round-off of two operation orders (fewin.h), as the line window's parity test bounds it
        np.testing.assert_allclose(cz, z, rtol=0, atol=1e-10 * max(zmax, 1e-3))
        np.testing.assert_allclose(cvz, vz, rtol=0, atol=1e-9 * max(vmax, 1e-2))
        second = z2 < MAX_WIRE_HEIGHT
        two_wires += int(second[0])
        np.testing.assert_array_equal(cz2 < MAX_WIRE_HEIGHT, second)
        np.testing.assert_allclose(cz2[second], z2[second], rtol=0, atol=1e-10 * max(zmax, 1e-3))
        np.testing.assert_allclose(cvz2[second], vz2[second], rtol=0, atol=1e-9 * max(vmax, 1e-2))
        f1 = [150.0 + 50.0 * math.sin(2 * math.pi * 2 * i * DT)]
        # the strip leans on the second wire once it comes within 50 mm of the first
        f2 = [40.0 if second[0] and z2[0] - z[0] < 0.05 else 0.0]
        py.advance(DT, V, f1, f2)
        assert c.advance(DT, V, f1, f2) == 0
    assert seen >= {(0,), (0, 1), (1,)}  # A alone, B entered (overlap AB), A left
    assert two_wires > 100  # the overlap's middle span, both wires under the strip
    for j in py.windows:
        s0, u, v, acc = c.state(j)
        w = py.windows[j]
        assert s0 == w.s0
        np.testing.assert_allclose(u, w.u, rtol=0, atol=1e-10 * np.abs(w.u).max())
        np.testing.assert_allclose(v, w.v, rtol=0, atol=1e-9 * np.abs(w.v).max())
    assert c.r.entries == 2  # A at the start, B at its first support
    assert [c.r.rest[i] for i in range(4) if c.r.slot_sec[i] == 1] == [0]  # B stepped once the strip reached it


def test_a_left_sections_slot_is_zeroed_before_the_next_entry_not_in_the_step_it_leaves(lib):
    """A leaves at 720 m (its state left in its slot: the leave step writes nothing), the read-ahead within a
    span of C's first support (1080 m) zeroes the slot, and C enters it at rest: the outputs through C's entry
    are the numba window's to round-off."""
    x0, dt = 600.0, 5e-3  # A carries the strip until the handover in the overlap's middle span
    py, c = pair(lib, x0)
    zmax = vmax = 0.0
    left = zeroed = None
    rested = 0
    for i in range(int((1090.0 - x0) / V / dt)):
        before = c.open_sections()
        _, z, vz, _, _, assign = py.contact_wires()
        py._assign = assign
        cz, cvz, _, _, _ = c.contact_wires()
        if before == [0, 1] and c.open_sections() == [1]:  # A left in this step's update
            left = c.r.x_train
            assert c.r.dirty[0] == 1 and np.any(c._work[0]["u0"] != 0.0)
        if before == [1] and c.open_sections() == [1, 2]:  # C entered the slot A left, zeroed beforehand
            zeroed = [bool(np.all(c._work[0][a] == 0.0)) for a in ("v0", "acc0")]
            assert c.r.slot_sec[0] == 2 and c.r.dirty[0] == 0
        if before == [1] and c.r.warm_sec == 2 and c.r.dirty[0] == 0 and zeroed is None:
            assert all(np.all(c._work[0][a] == 0.0) for a in ("u0", "v0", "acc0"))  # at rest before the entry
            rested += 1
        zmax, vmax = max(zmax, np.abs(z).max()), max(vmax, np.abs(vz).max())
        np.testing.assert_allclose(cz, z, rtol=0, atol=1e-10 * max(zmax, 1e-3))
        np.testing.assert_allclose(cvz, vz, rtol=0, atol=1e-9 * max(vmax, 1e-2))
        f1 = [150.0 + 50.0 * math.sin(2 * math.pi * 2 * i * dt)]
        py.advance(dt, V, f1, [0.0])
        c.advance(dt, V, f1, [0.0])
    assert left is not None and 720.0 <= left < 725.0 and zeroed == [True, True] and rested > 0
    assert sorted(py.windows) == c.open_sections() == [1, 2]
    # C's wire is raised at its first support: no force on it yet, so its window only moved its clock (the
    # numba window stepped it: exactly at rest too); B, carrying the strip, steps
    assert c.r.rest[0] == 1 and c.r.rest[1] == 0
    assert np.all(py.windows[2].u == 0.0) and np.all(c.state(2)[1] == 0.0) and c.state(2)[0] == py.windows[2].s0


def test_a_force_on_a_second_wire_where_none_reaches_is_refused_as_the_numba_window_refuses_it(lib):
    py, c = pair(lib, 300.0)
    py.outputs()
    c.contact_wires()
    with pytest.raises(ValueError, match=r"contact\[1\].force2 = 10.0 N: only one contact wire reaches"):
        py.advance(DT, V, [100.0], [10.0])
    x = c.r.x_train
    assert c.advance(DT, V, [100.0], [10.0]) == -1  # contact point 1's force2, nothing stepped
    assert c.r.x_train == x


def test_a_section_of_other_spans_than_its_line_is_refused_by_the_build_naming_it():
    t = {"name": "mixed", "line": "en50318", "section": [{"name": "A", "position": 0.0, "n_spans": 8},
                                                          {"name": "B", "position": 420.0, "n_spans": 8,
                                                           "span_length": [60.0] + [58.0] * 7}]}
    with pytest.raises(BuildRefusal, match=r"route 'mixed': section 'B': spans \[58.0, 60.0\] m differ from the span "
                                           r"of its line 'en50318' \(60 m\)"):
        build.route_windows(R.from_table(t), *pair_parameters())


# --- the FMU on a route ------------------------------------------------------------------------

@pytest.fixture(scope="module")
def route_fmu(tmp_path_factory):
    from fmus.common.compiler import CompilerError, host_compiler
    try:
        host_compiler()
    except CompilerError as e:
        pytest.skip(str(e))
    return build.build(tmp_path_factory.mktemp("route-fmu"), overrides={"route": "en50318-3sections"},
                       platforms=("linux64",))


def test_the_route_fmu_steps_as_the_numba_route_window_through_an_entry_and_overlap_ab(route_fmu, tmp_path):
    from fmpy import extract

    from fmu_instance import Instance
    from fmus.catenary_fe_window.parameters import WindowParameters as W

    c = Instance(extract(str(route_fmu), str(tmp_path / "a")))
    assert c.vr["route"].variability == "constant" and c.vr["route"].start == "en50318-3sections"
    c.init(x_start=500.0, speed=V)
    py = FERouteWindowCatenary("en50318-3sections", window=W(), x_start=500.0, speed=V)
    names = ["contact[1].z", "contact[1].vz", "contact[1].z2", "contact[1].vz2", "uplift_support"]
    scale, worst = np.zeros(5), np.zeros(5)
    both = 0
    for i in range(int((735.0 - 500.0) / V / 5e-3)):
        o = py.outputs()
        got = np.array([c.get(n) for n in (*names, "x_support")])
        want = np.array([o[n] for n in names])
        assert got[-1] == o["x_support"]
        second = o["contact[1].z2"] < MAX_WIRE_HEIGHT
        both += int(second)
        scale = np.maximum(scale, np.abs(np.where([1, 1, second, second, 1], want, 0.0)))
        worst = np.maximum(worst, np.abs(got[:-1] - want))
        f1, f2 = 150.0, 40.0 if second and o["contact[1].z2"] - o["contact[1].z"] < 0.05 else 0.0
        py.advance(5e-3, V, [f1], [f2])
        c.setv("contact[1].force", f1)
        c.setv("contact[1].force2", f2)
        c.step(5e-3)
    assert both > 20 and sorted(py.windows) == [1]
    # round-off of two operation orders, as the C core's own parity (z 1e-10, rates 1e-9 of their scale)
    assert np.all(worst[[0, 2, 4]] <= 1e-10 * np.maximum(scale[[0, 2, 4]], 1e-3)), (worst, scale)
    assert np.all(worst[[1, 3]] <= 1e-9 * np.maximum(scale[[1, 3]], 1e-2)), (worst, scale)
    c.close()


def test_the_route_fmu_refuses_as_the_numba_route_window_does(route_fmu, tmp_path):
    from fmpy import extract

    from fmu_instance import Instance as Logged

    c = Logged(extract(str(route_fmu), str(tmp_path / "a")))
    c.init(x_start=300.0, speed=V)
    assert c.get("contact[1].z2") == MAX_WIRE_HEIGHT  # section A alone: no second wire
    c.setv("contact[1].force", 100.0)
    c.setv("contact[1].force2", 10.0)
    assert c.status(c.step, 5e-3) == 3
    assert "contact[1].force2 = 10 N: finite, and 0 where one contact wire only reaches" in c.errors()
    c.close()
    c = Logged(extract(str(route_fmu), str(tmp_path / "b")))
    assert c.status(c.init, x_start=1750.0, speed=V) == 3
    assert "contact point 1 at x = 1750.000 m at the start is outside [0, 1740] m" in c.errors()
    c.close()
    c = Logged(extract(str(route_fmu), str(tmp_path / "c")))  # the numba window's spread refusal
    assert c.status(c.init, n_contacts=2, **{"contact[2].offset": -200.0}, x_start=400.0, speed=V) == 3
    assert "contact points 200.000 m apart do not fit one window" in c.errors()
    c.close()


# --- two pantographs 200 m apart: a build sized for its contact points ---------------------------

SPREAD = {"n_contacts": 2, "contact[2].offset": -200.0}


def two_pantograph_scenario():
    """The reference route's scenario with a trailing pantograph 200 m behind and a 5 / 2 window."""
    from dataclasses import replace

    from orchestrator.scenario import load

    sc = load("en50318-route")
    return replace(sc, pantographs=[sc.pantographs[0], replace(sc.pantographs[0], position_m=-200.0)],
                   catenary_parameters={"window_spans": 5, "spans_ahead": 2})


@pytest.fixture(scope="module")
def spread_fmu(tmp_path_factory):
    """The route build the registry makes for two pantographs 200 m apart, extracted."""
    from fmpy import extract

    from fmus import registry
    from fmus.common.compiler import CompilerError, host_compiler
    try:
        host_compiler()
    except CompilerError as e:
        pytest.skip(str(e))
    options = registry.by_fmu("catenary_fe_window_native").build_options(two_pantograph_scenario())
    assert {k: options["overrides"][k] for k in SPREAD} == SPREAD  # the build is given its contact points
    out = tmp_path_factory.mktemp("spread-fmu")
    path = build.build(out, overrides=options["overrides"], platforms=("linux64",))
    return extract(str(path), str(out / "x"))


def spread_instance(folder, name="spread", x_start=500.0):
    from fmu_instance import Instance

    c = Instance(folder, name)
    c.init(x_start=x_start, speed=V, **SPREAD)
    return c


def test_two_pantographs_200_m_apart_run_in_a_native_route_build_sized_for_them_as_the_numba_window(spread_fmu):
    """The default build refuses them (test above); the build for them grows every section's 5 / 2 window behind
    by ceil(200 / 60) = 4 spans as the numba window grows, so both see each other's waves, and steps as the
    numba window does (which is within 2 % of the full route FE in std for each pantograph:
    tests/test_route_fe_window.py) from the leader at 500 m through B's entry to 800 m."""
    c = spread_instance(spread_fmu)
    assert c.vr["window_spans"].start == "5" and c.get("contact[2].x") == 300.0
    py = FERouteWindowCatenary("en50318-3sections", window=WINDOW, n_contacts=2, offsets=[0.0, -200.0],
                               x_start=500.0, speed=V)
    names = [f"contact[{k}].{f}" for k in (1, 2) for f in ("z", "vz")]
    worst, scale = np.zeros(4), np.zeros(4)
    for i in range(int(300.0 / V / 5e-3)):
        o = py.outputs()
        want = np.array([o[n] for n in names])
        worst = np.maximum(worst, np.abs(np.array([c.get(n) for n in names]) - want))
        scale = np.maximum(scale, np.abs(want))
        f = [150.0 + 30.0 * math.sin(0.05 * i), 120.0 + 20.0 * math.sin(0.031 * i)]
        py.advance(5e-3, V, f, [0.0, 0.0])
        for k in (1, 2):
            c.setv(f"contact[{k}].force", f[k - 1])
        c.step(5e-3)
    assert {j: w.window.window_spans for j, w in py.windows.items()} == {0: 9, 1: 9} and py.entered[1][0] == 1
    # round-off of two operation orders over 3600 steps of two 9-span windows: measured 3e-11 - 1.1e-10 of the
    # scale for z, 2e-10 - 5e-10 for vz (the line window's parity over shorter runs: 1e-10, 1e-9)
    assert np.all(worst <= 1e-9 * np.maximum(scale, [1e-3, 1e-2, 1e-3, 1e-2])), (worst, scale)
    c.close()


# --- FMU state of a route build --------------------------------------------------------------------

def state_run(c, n, f0=150.0):
    rows = []
    for i in range(n):
        for k in (1, 2):
            c.setv(f"contact[{k}].force", f0 + 20.0 * math.sin(0.07 * i + k))
        c.step(5e-3)
        rows.append([c.get(f"contact[{k}].{f}") for k in (1, 2) for f in ("z", "vz", "z2")] + [c.get("x_support")])
    return np.array(rows)


def test_a_serialised_state_of_a_route_build_repeats_the_run_across_a_section_entry_bit_for_bit(spread_fmu):
    s = spread_instance(spread_fmu)
    state_run(s, 60)  # the leader at 525 m, section A alone
    blob = bytes(s.fmu.serializeFMUstate(s.fmu.getFMUstate()))
    t = s.t
    first = state_run(s, 60)  # B enters at 540 m: two windows, the leader on both wires in the overlap
    assert first[0, 2] == MAX_WIRE_HEIGHT and np.any(first[:, 2] < MAX_WIRE_HEIGHT)
    st = s.fmu.deSerializeFMUstate(blob)
    s.fmu.setFMUstate(st)
    s.fmu.freeFMUstate(st)
    s.t = t
    assert np.array_equal(state_run(s, 60), first)
    b = spread_instance(spread_fmu, "b", x_start=900.0)  # another instance, elsewhere on the route
    st = b.fmu.deSerializeFMUstate(blob)
    b.fmu.setFMUstate(st)
    b.fmu.freeFMUstate(st)
    b.t = t
    assert np.array_equal(state_run(b, 60), first)
    b.close()
    s.close()


def model_doubles(folder):
    """(the route's model doubles, which close a state, n_sections, slot size, the slots' dofs) of the build
    (fewin_model.c: the route's head of 23 doubles, the sections' status, 4 slots of 6 + 3 n + nd)."""
    from fmus.common.native import stepdata

    sd = stepdata.read(f"{folder}/resources/catenary_fe_window.bin")
    nw = int(sd["n_windows"])
    n, nd = (max(int(sd[f"w{i}:{k}"]) for i in range(nw)) for k in ("n", "nd"))
    ns = int(sd["n_sections"])
    head = 7 + 3 * 4 + 4
    slot = 6 + 3 * n + nd
    return head + ns + 4 * slot, ns, slot, n


@pytest.mark.parametrize("where,value,message", [
    ("slot0", -1.0, "has 1 open sections and 0 windows"),
    ("slot0", 2.0, "holds section 2, which is not open"),
    ("status0", 3.0, "section 0 status 3 is not one of"),
    ("s0", 0.5, "first span 0.5 (a whole number"),
    ("seg", 9.0, "law segment 9 is not a whole number"),
])
def test_a_crafted_state_of_a_route_build_is_refused_and_changes_nothing(spread_fmu, where, value, message):
    from fmpy.fmi1 import FMICallException

    from test_fe_window_native_fmu import reseal

    s = spread_instance(spread_fmu)
    state_run(s, 20)
    blob = bytearray(s.fmu.serializeFMUstate(s.fmu.getFMUstate()))
    total, ns, slot, n = model_doubles(spread_fmu)
    first = len(blob) - 8 * total
    assert struct.unpack_from("<d", blob, first + 8 * (7 + 12))[0] == 0.0  # slot 0 holds section A
    at = {"slot0": 7 + 12, "status0": 23, "s0": 23 + ns, "seg": 23 + ns + 6 + 3 * n}[where]
    struct.pack_into("<d", blob, first + 8 * at, value)
    names = [f"contact[{k}].{f}" for k in (1, 2) for f in ("z", "vz")] + ["x_train"]
    before = [s.get(n) for n in names]
    with pytest.raises(FMICallException):
        s.fmu.deSerializeFMUstate(reseal(blob))
    assert message in s.errors(), s.errors()
    assert [s.get(n) for n in names] == before
    assert np.all(np.isfinite(state_run(s, 2)))  # the instance steps on
    s.close()
