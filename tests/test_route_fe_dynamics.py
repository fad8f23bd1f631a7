"""The FE over a whole route (fmus/catenary_fe/route_model.py): every section its own mesh, touching
only through the pantograph, two wires per contact point in the overlaps.

Groups: the block-diagonal system (a section's response to its own forces is the single section's,
the others stay at their static design); the contact contract (wire 1 the lower, wire 2 out of reach
where there is none, the forces on the wires of the step's start); a route of identical sections
against the single section with a pantograph touching both wires; the refusals."""

from __future__ import annotations

import numpy as np
import pytest

from fmus.catenary_fe.model import FECatenary, FECatenaryError
from fmus.catenary_fe.route_model import FERouteCatenary
from fmus.common import route as R
from fmus.common.line import load as load_line
from fmus.common.ports import MAX_WIRE_HEIGHT
from fmus.pantograph_lumped.model import LumpedPantograph
from fmus.pantograph_lumped.parameters import preset as pantograph_preset

V, H = 300 / 3.6, 0.5e-3
LINE = load_line("en50318")
L = LINE.span_length
N, OVERLAP = 8, 2  # identical sections of 8 spans sharing 2


def identical_route(n_sections: int = 2) -> R.Route:
    """Sections of the en50318 line, N spans each, overlapping by OVERLAP spans, no height offsets."""
    return R.from_table({"name": "identical", "line": "en50318",
                         "section": [{"name": k, "position": i * (N - OVERLAP) * L, "n_spans": N}
                                     for i, k in enumerate("ABC"[:n_sections])]})


@pytest.fixture(scope="module")
def reference():
    return FERouteCatenary("en50318-3sections", x_start=500.0, speed=V)


# --- the block-diagonal system ----------------------------------------------------------------------

def test_a_section_under_its_own_forces_moves_as_the_single_section_and_the_others_stay_at_rest():
    route = identical_route()
    b0 = route.sections[1].start
    x0 = route.sections[0].end + 0.5 * L  # over B alone
    rc = FERouteCatenary(route, x_start=x0, speed=V)
    lc = FECatenary(LINE.with_overrides(n_spans=N), x_start=x0 - b0, speed=V)
    for _ in range(400):  # 0.2 s: the wave front travels 24 m, inside B
        rc.outputs()
        rc.advance(H, V, [150.0], [0.0])
        lc.advance(H, V, [150.0])
    a, b = rc.sections
    assert not a.live and not np.any(a.u) and not np.any(a.v)  # A never stepped: exactly its static design
    # same matrices up to the round-off of B's mesh shifted by 360 m (1e-13 m on 0.25 m elements,
    # tests/test_route_fe.py: 1e-9 relative), through a stable, damped step: far below 1e-6 of the peak
    peak = np.abs(lc.u).max()
    assert peak > 1e-3
    np.testing.assert_allclose(b.u, lc.u, rtol=0, atol=1e-6 * peak)
    (_, z, vz), (_, zl, vzl) = rc.contact_state(), lc.contact_state()
    assert z[0] == pytest.approx(zl[0], abs=1e-6 * peak) and vz[0] == pytest.approx(vzl[0], abs=1e-6 * abs(vzl[0]) + 1e-9)


def test_the_static_start_is_the_single_sections_and_leaves_the_other_section_at_its_design():
    route = identical_route()
    b0 = route.sections[1].start
    x0 = route.sections[0].end + 0.5 * L  # over B alone
    rc = FERouteCatenary(route, x_start=x0, speed=V)
    lc = FECatenary(LINE.with_overrides(n_spans=N), x_start=x0 - b0, speed=V)
    rc.start_in_static_equilibrium([150.0])
    lc.start_in_static_equilibrium([150.0])
    a, b = rc.sections
    assert not a.live and not np.any(a.u) and b.live
    np.testing.assert_array_equal(b.seg, lc.seg)  # the same droppers slack
    # one sparse solve of the same matrices (1e-9 relative, the mesh shifted by 360 m): round-off level
    np.testing.assert_allclose(b.u, lc.u, rtol=0, atol=1e-9 * np.abs(lc.u).max())


# --- the contact contract -------------------------------------------------------------------------

def test_wire_1_is_the_lower_and_at_a_mast_the_heights_are_the_offsets(reference):
    m = reference
    # the masts of overlap AB (A's supports 9..12 are B's 0..3): A at 0, 0, +0.15, +0.5 m, B at +0.5, +0.15,
    # 0, 0; a wire is held at its design height at its supports, so the static heights there are the
    # offsets (to round-off), the lower one wire 1
    for x, (z1, z2), secs in ((540.0, (0.0, 0.5), (0, 1)), (600.0, (0.0, 0.15), (0, 1)),
                              (660.0, (0.0, 0.15), (1, 0)), (720.0, (0.0, 0.5), (1, 0))):
        m.x_train = x
        xc, z, vz, zz2, vz2, assign = m.contact_wires()
        assert z[0] == pytest.approx(z1, abs=1e-9) and zz2[0] == pytest.approx(z2, abs=1e-9), x
        assert tuple(assign[0]) == secs, x
    for x in np.linspace(540.0, 720.0, 37):  # across the overlap: z <= z2 everywhere
        m.x_train = float(x)
        _, z, _, zz2, _, assign = m.contact_wires()
        assert z[0] <= zz2[0] and assign[0, 1] >= 0
    m.x_train = 500.0  # in A alone: no second wire
    o = m.outputs()
    assert o["contact[1].z2"] == MAX_WIRE_HEIGHT and o["contact[1].vz2"] == 0.0
    assert o["contact[2].z2"] == MAX_WIRE_HEIGHT  # an inactive contact point reaches no wire either


def test_the_forces_go_to_the_wires_output_at_the_step_start():
    m = FERouteCatenary("en50318-3sections", x_start=640.0, speed=V)
    o = m.outputs()  # at 640 m: B (in running) is wire 1, A (rising to +0.15 m at 660 m) wire 2
    assert tuple(m._assign[0]) == (1, 0)
    m.advance(10 * H, V, [0.0], [100.0])  # a force on wire 2 only
    assert m.sections[0].live and not m.sections[1].live and not m.sections[2].live
    assert np.any(m.sections[0].u) and not np.any(m.sections[1].u)
    assert o["contact[1].z2"] > o["contact[1].z"]


def test_a_force_on_a_second_wire_that_does_not_exist_is_refused(reference):
    m = FERouteCatenary("en50318-3sections", x_start=300.0, speed=V)
    m.outputs()
    with pytest.raises(FECatenaryError, match=r"contact\[1\]\.force2 = 50.0 N at x = 300.000 m: only one contact wire"):
        m.advance(H, V, [100.0], [50.0])


def test_a_run_into_the_last_span_of_the_route_is_refused():
    with pytest.raises(FECatenaryError, match=r"outside \[0, 1740\] m"):
        FERouteCatenary("en50318-3sections", x_start=1750.0)


# --- a route of identical sections and the single section ------------------------------------------

def coupled(cat, pan, x_end: float, two_wires: bool):
    """Pantograph-first coupling over the communication step H (the pantograph moves on the wires
    output at the step's start; the catenary takes the forces the pantograph ends the step with)."""
    xs, f = [], []
    while cat.x_train < x_end:
        o = cat.outputs()
        if two_wires:
            pan.advance(1, [o["contact[1].z"], o["contact[1].z2"]], [o["contact[1].vz"], o["contact[1].vz2"]], V)
            cat.advance(H, V, [pan.force[0]], [pan.force[1]])
        else:
            pan.advance(1, [o["contact[1].z"]], [o["contact[1].vz"]], V)
            cat.advance(H, V, [pan.force[0]])
        xs.append(cat.x_train)
        f.append(float(pan.force.sum()))
    return np.array(xs), np.array(f)


def test_identical_sections_give_the_single_section_result_in_a_section_middle():
    # The EN 50318 pantograph as a head with two strips, one on each wire (the head carries their sum):
    # in the overlaps of this route both wires are in running. In the middle spans of section B the
    # contact force's mean and standard deviation are those of B alone, within the spread of B alone
    # itself over where the pantograph enters it (runs started 1, 2 and 3 spans in: the history a
    # result in a section's middle keeps; the route is one more history, the overlap).
    route = identical_route()
    b0 = route.sections[1].start
    mid = (b0 + (N // 2 - 1) * L, b0 + (N // 2 + 1) * L)
    cat = FERouteCatenary(route, x_start=L, speed=V)
    o = cat.outputs()
    pan = LumpedPantograph(pantograph_preset("en50318", n_strips=2), [o["contact[1].z"], o["contact[1].z2"]], V)
    xr, fr = coupled(cat, pan, mid[1], two_wires=True)
    inside = (xr >= mid[0]) & (xr <= mid[1])
    route_stats = np.array([fr[inside].mean(), fr[inside].std()])
    single = []
    for start in (1, 2, 3):
        lc = FECatenary(LINE.with_overrides(n_spans=N), x_start=start * L, speed=V)
        o = lc.outputs()
        pan = LumpedPantograph(pantograph_preset("en50318"), [o["contact[1].z"]], V)
        xl, fl = coupled(lc, pan, mid[1] - b0, two_wires=False)
        m = (xl + b0 >= mid[0]) & (xl + b0 <= mid[1])
        single.append([fl[m].mean(), fl[m].std()])
    single = np.array(single)
    spread = single.max(axis=0) - single.min(axis=0)
    assert np.all(spread > 0)
    assert np.all(np.abs(route_stats - np.median(single, axis=0)) <= spread), (route_stats, single)


def test_a_route_beyond_the_fe_size_limits_as_a_whole_is_refused_before_anything_is_assembled():
    from fmus.common.fe.parameters import MAX_DOFS, FEParameterError, FEParameters, size_estimate

    route = R.load("en50318-48sections")
    # every section fits on its own; the 48 together do not (the full FE holds them all at once)
    per = [size_estimate(s.line.with_overrides(n_spans=s.n_spans), FEParameters())[0] for s in route.sections]
    assert max(per) < MAX_DOFS < sum(per)
    with pytest.raises(FEParameterError) as e:
        FERouteCatenary(route)
    msg = str(e.value)
    assert "\n" not in msg and f"about {int(sum(per)):,} dofs" in msg
    for words in ("route 'en50318-48sections': 48 sections (1008 spans, 52020 m)", "element_length = 0.25 m",
                  "at most 200,000 dofs", "fe-window"):
        assert words in msg, msg
