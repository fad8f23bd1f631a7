"""Stitch wires in the FE (fmus/catenary_fe/route.py, fmus/common/fe/assembly.add_strings): the FE
static design's stitch wire against the closed form of a string under its tension (its strings of
linear elements are exact at the nodes, so the check holds to round-off at any element length);
the dynamics' system (its mass, its string stiffness, the droppers it carries, the kernels' band
solve at half-bandwidth 6, the stitch wire's own frequencies as a taut string's at second order in
the element length); the static stiffness evened at the supports; the full FE on a stitched
route at rest and under a force (the FE window on stitched routes: tests/test_stitched_window.py)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from fmus.catenary_fe import route as fe_route
from fmus.catenary_fe.route_model import FERouteCatenary
from fmus.common import route as R
from fmus.common.fe.assembly import WM
from fmus.common.fe.kernels_loader import kernels
from fmus.common.fe.newmark import bandwidth, build_integrator
from fmus.common.fe.parameters import FEParameters
from fmus.common.line import GRAVITY, load as load_line

TOL_M = 1e-9  # m: sparse solves of heights ~1 m, round-off ~1e-12
STITCH = R.Stitch(length=18.0, tension=2800.0, mass_per_length=0.31, supports=(1, 2, 3))


def section(stitch=STITCH, spans=(60.0, 54.0, 63.0, 60.0), offsets=(0.0, 0.1, 0.35, 0.1, 0.0), line="en50318"):
    return R.Section(name="S", line=load_line(line), position=0.0, spans=spans, height_offset=offsets,
                     encumbrance=(1.2,) * (len(spans) + 1), stitch=stitch)


def closed_form(x, xa, za, xb, zb, w, T, xp, P):
    """Height at x of a string of tension T between (xa, za) and (xb, zb) under its weight w per metre
    and point loads P at xp: the chord minus M(x) / T, M the simply supported beam's moment."""
    l, s = xb - xa, np.asarray(x) - xa
    M = 0.5 * w * s * (l - s)
    for xj, pj in zip(xp, P):
        sj = xj - xa
        M = M + pj * np.where(s <= sj, s * (l - sj), sj * (l - s)) / l
    return za + (zb - za) * s / l - M / T


@pytest.mark.parametrize("h", [0.25, 0.1])
@pytest.mark.parametrize("line", ["en50318", "highspeed-27kn-65m"])  # droppers by k, by EA
def test_the_fe_stitch_wire_sags_under_its_tension_as_the_closed_form(h, line):
    spans = (60.0, 54.0, 63.0, 60.0) if line == "en50318" else (65.0, 58.0, 70.0, 65.0)
    sec = section(spans=spans, line=line)
    s = fe_route.section_statics(sec, FEParameters(element_length=h))
    mm = sec.per_dropper("messenger_clamp_mass")
    xd = sec.dropper_x()
    for (x, z), idx, k in zip(s.stitches, sec.stitched_droppers(), STITCH.supports):
        assert x[0] == pytest.approx(sec.support_x[k] - 9.0) and x[-1] == pytest.approx(sec.support_x[k] + 9.0)
        # its clamps sit on the messenger (hinged: the messenger's height there)
        a, b = np.searchsorted(s.mesh.x, [x[0] - 1e-9, x[-1] - 1e-9])
        assert z[0] == s.messenger[a, 0] and z[-1] == s.messenger[b, 0]
        P = s.dropper_tension[idx] + mm[idx] * GRAVITY
        zc = closed_form(x, x[0], z[0], x[-1], z[-1], STITCH.mass_per_length * GRAVITY, STITCH.tension, xd[idx], P)
        np.testing.assert_allclose(z, zc, atol=TOL_M, rtol=0)
        # the sag below the chord at the support is several cm: the check sees the stitch wire's own sag
        chord = 0.5 * (z[0] + z[-1])
        assert chord - np.interp(sec.support_x[k], x, z) > 0.05
        # and its droppers are cut to hang the contact wire at its design height from it
        np.testing.assert_allclose(s.dropper_upper_height[idx], closed_form(
            xd[idx], x[0], z[0], x[-1], z[-1], STITCH.mass_per_length * GRAVITY, STITCH.tension, xd[idx], P),
            atol=TOL_M, rtol=0)
    law = fe_route.section_law(sec, FEParameters(element_length=h))
    np.testing.assert_allclose(s.dropper_length, s.dropper_upper_height - sec.design_height(xd)
                               - law.elongation(s.dropper_tension), atol=TOL_M, rtol=0)
    np.testing.assert_allclose(s.contact[s.mesh.dropper_nodes, 0], sec.design_height(xd), atol=TOL_M, rtol=0)


def test_the_stitched_system_adds_the_stitch_wires_mass_and_hangs_its_droppers_from_them():
    st, un = fe_route.assemble_section(section()), fe_route.assemble_section(section(stitch=None))
    n_own = sum(nodes.size - 2 for nodes, _ in st.strings)
    assert st.n == un.n + n_own and bandwidth(st.K) == 6 and bandwidth(un.K) == 5
    # a unit vertical translation of every wire: 1^T M 1 is the mass carried on the free dofs; the stitch
    # wires add their own, their droppers' messenger clamps only move from the messenger to them
    def translated(sysm):
        t = np.zeros(sysm.n)
        for col in (0, WM):
            d = sysm.dof[:, col]
            t[d[d >= 0]] = 1.0
        for _, d in sysm.strings:
            t[d] = 1.0
        return t
    ts, tu = translated(st), translated(un)
    added = ts @ (st.M @ ts) - tu @ (un.M @ tu)
    assert added == pytest.approx(len(STITCH.supports) * STITCH.length * STITCH.mass_per_length, rel=1e-12)
    # a string moving rigidly with the messenger it hangs from is unloaded
    for _, d in st.strings:
        np.testing.assert_allclose((st.K_wires @ ts)[d[1:-1]], 0.0, atol=1e-9 * STITCH.tension)
    # the carried droppers pull on the stitch wire's own dofs, the others on the messenger
    carried = np.concatenate(section().stitched_droppers())
    own = np.concatenate([d[1:-1] for _, d in st.strings])
    assert np.all(np.isin(st.drop_m[carried], own))
    rest = np.setdiff1d(np.arange(st.drop_m.size), carried)
    np.testing.assert_array_equal(st.drop_m[rest], st.dof[st.mesh.dropper_nodes[rest], WM])


def test_the_step_solves_the_stitched_band_as_a_sparse_solve():
    st = fe_route.assemble_section(section())
    ig = build_integrator(st, st.params.step)
    assert ig.chol_R.shape[1] == 7
    p = st.params
    a = ig.a
    K_eff = (st.K + a[0] * st.M + a[1] * st.C).tocsc()
    b = np.random.default_rng(1).standard_normal(st.n)
    ref = spla.spsolve(K_eff, b)
    for solve in (kernels().band6_solve, kernels().band_solve):
        x = b.copy()
        solve(ig.chol_R, ig.chol_C, ig.chol_invd, x)
        # K_eff is well conditioned (a0 M dominates at a 0.5 ms step): both solves agree to round-off
        assert np.max(np.abs(x - ref)) <= 1e-10 * np.max(np.abs(ref)), (solve, p)


def test_stitch_wires_even_the_static_stiffness_along_the_span():
    # EN 50318 line, 8 spans of 60 m, stitched at every interior support; the middle spans
    spans = (60.0,) * 8
    flat = (0.0,) * 9
    st = section(stitch=R.Stitch(18.0, 2800.0, 0.31, tuple(range(1, 8))), spans=spans, offsets=flat)
    un = section(stitch=None, spans=spans, offsets=flat)
    x = 240.0 + np.linspace(0.0, 60.0, 25)
    ks = fe_route.section_stiffness(fe_route.assemble_section(st), x, 100.0)
    ku = fe_route.section_stiffness(fe_route.assemble_section(un), x, 100.0)
    # the stitch wire is softer at the support than the messenger clamp it replaces ...
    assert ks[0] < 0.8 * ku[0] and ks[-1] < 0.8 * ku[-1]
    # ... so the variation along the span, (max - min) / (max + min), drops (measured 0.41 -> 0.20, at the support 0.60 of the unstitched stiffness)
    def variation(k):
        return (k.max() - k.min()) / (k.max() + k.min())
    assert variation(ks) < 0.6 * variation(ku)


def test_the_full_fe_on_a_stitched_route_rests_and_lifts_the_stitch_wire_under_a_force():
    route = R.load("en50318-stitched")
    m = FERouteCatenary(route, n_contacts=1, x_start=300.0, speed=80.0)
    assert m.dof_kind is not None and m.dof_kind.size == m.u.size
    # no force: the static design is the dynamics' equilibrium, the state stays exactly zero
    m.advance(0.05, 80.0, [0.0])
    assert not np.any(m.u)
    # a steady 150 N under the support lifts the contact wire by F / k of the static stiffness there
    m2 = FERouteCatenary(route, n_contacts=1, x_start=300.0, speed=0.0)
    m2.start_in_static_equilibrium([150.0])
    z0 = FERouteCatenary(route, n_contacts=1, x_start=300.0).contact_state()[1][0]
    k = fe_route.section_stiffness(m2.sections[0].system, [300.0], 150.0)[0]
    assert m2.contact_state()[1][0] - z0 == pytest.approx(150.0 / k, rel=1e-9)
    # and the stitch wire above it rises with it: its own dofs move
    own = np.concatenate([d[1:-1] for _, d in m2.sections[0].system.strings])
    assert np.max(m2.u[own]) > 0


def test_the_stitch_wire_between_held_clamps_vibrates_as_a_taut_string_converging_at_second_order():
    # the system's own dofs of one stitch wire, its clamps and droppers held: a string fixed at both ends,
    # f_n = n / (2 l) sqrt(T / m); linear elements with consistent mass err by O(h^2)
    import scipy.linalg as sla

    sec = section()
    mm = sec.per_dropper("messenger_clamp_mass")
    exact = np.arange(1, 4) / (2 * STITCH.length) * np.sqrt(STITCH.tension / STITCH.mass_per_length)
    errors = []
    for h in (0.5, 0.25, 0.125):
        sysm = fe_route.assemble_section(sec, FEParameters(element_length=h))
        own = sysm.strings[1][1][1:-1]
        K = sysm.K_wires[own][:, own].toarray()
        M = sysm.M[own][:, own].toarray()
        carried = sec.stitched_droppers()[1]
        at = np.searchsorted(own, sysm.drop_m[carried])
        M[at, at] -= mm[carried]  # the droppers' clamps are lumped on it: the bare wire without them
        f = np.sqrt(sla.eigh(K, M, eigvals_only=True)[:3]) / (2 * np.pi)
        errors.append(np.abs(f - exact) / exact)
    errors = np.array(errors)
    assert np.all(errors[-1] < 1e-3), errors
    order = np.log2(errors[:-1] / errors[1:])
    assert np.all(np.abs(order - 2.0) < 0.2), order
