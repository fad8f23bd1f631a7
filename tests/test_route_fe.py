"""FE static design of a route (fmus/catenary_fe/route.py), every section its own mesh: the same
design as the FE's for a line when the route is that line's section repeated; the string design
(fmus/common/route.py) as its limit without bending stiffness, at first order in the element
length (the Hermite elements' slope continuity smears each kink over one element); with bending
stiffness within the rounding of the messenger's kinks over sqrt(EJ / T)."""

from __future__ import annotations

import numpy as np
import pytest

from fmus.catenary_fe import route as fe_route
from fmus.common.fe import static as fe_static
from fmus.common.fe.assembly import assemble
from fmus.common.fe.parameters import FEParameters
from fmus.common import route as R
from fmus.common.line import GRAVITY, load as load_line

TOL_M, TOL_N = 1e-9, 1e-6  # one sparse solve per wire, heights ~1 m: round-off ~1e-12


@pytest.mark.parametrize("name", ["en50318", "highspeed-27kn-65m"])  # droppers by k, by EA
def test_a_route_of_a_line_section_repeated_is_the_fe_design_of_that_line(name):
    line = load_line(name)
    L = line.span_length
    t = {"name": "same", "line": name, "section": [{"name": k, "position": i * 9 * L, "n_spans": 12}
                                                   for i, k in enumerate("AB")]}
    ref = fe_static.design(line.with_overrides(n_spans=12))
    for s in fe_route.route_statics(R.from_table(t)):
        np.testing.assert_allclose(s.dropper_length, ref.dropper_length, atol=TOL_M, rtol=0)
        np.testing.assert_allclose(s.dropper_tension, ref.dropper_tension, atol=TOL_N, rtol=0)
        np.testing.assert_allclose(s.steady_arm_force, ref.steady_arm_force, atol=TOL_N, rtol=0)
        np.testing.assert_allclose(s.messenger_support_force, ref.messenger_support_force, atol=TOL_N, rtol=0)
        np.testing.assert_allclose(s.mesh.x - s.section.start, assemble(
            line.with_overrides(n_spans=12), FEParameters()).mesh.x, atol=1e-9)


@pytest.mark.parametrize("name", ["en50318", "highspeed-27kn-65m"])
def test_the_fe_system_of_a_repeated_section_is_the_lines(name):
    line = load_line(name)
    n = line.n_spans
    sec = R.Section(name="S", line=line, position=0.0, spans=(line.span_length,) * n, height_offset=(0.0,) * (n + 1),
                    encumbrance=(line.encumbrance,) * (n + 1))
    a, b = fe_route.assemble_section(sec), assemble(line, FEParameters())
    for m in ("M", "K", "C", "K_wires"):
        assert abs(getattr(a, m) - getattr(b, m)).max() <= 1e-9 * abs(getattr(b, m)).max(), m
    np.testing.assert_allclose(a.dropper_e0, b.dropper_e0, atol=TOL_M, rtol=0)


def test_a_wire_raised_with_its_messenger_has_the_flat_wires_linear_dynamics():
    # a linear ramp of both wires changes no dropper (test_route.py), and the matrices do not see heights
    line = load_line("highspeed-27kn-65m")
    flat = R.Section(name="S", line=line, position=0.0, spans=(65.0, 58.0, 70.0, 65.0), height_offset=(0.0,) * 5,
                     encumbrance=(1.6,) * 5)
    up = R.Section(name="S", line=line, position=0.0, spans=flat.spans, height_offset=(0.0, 0.0, 0.15, 0.5, 0.5),
                   encumbrance=flat.encumbrance)
    a, b = fe_route.assemble_section(flat), fe_route.assemble_section(up)
    for m in ("M", "K", "C"):
        assert abs(getattr(a, m) - getattr(b, m)).max() <= 1e-9 * abs(getattr(a, m)).max(), m
    # kept level instead, the droppers shorten and the EA droppers stiffen: K changes there only
    kept = R.Section(name="S", line=line, position=0.0, spans=flat.spans, height_offset=up.height_offset,
                     encumbrance=tuple(1.6 - h for h in up.height_offset))
    c = fe_route.assemble_section(kept)
    stiffer = c.dropper_k / a.dropper_k
    raised = np.interp(kept.dropper_x(), kept.support_x, kept.height_offset) > 0
    assert np.all(stiffer[raised] > 1) and np.allclose(stiffer[~raised], 1, rtol=1e-9)


def test_without_bending_stiffness_the_fe_design_converges_to_the_string_design_at_first_order():
    line = load_line("en50318").with_overrides(**{"contact_wire.bending_stiffness": 0.0,
                                                  "messenger.bending_stiffness": 0.0})
    sec = R.Section(name="S", line=line, position=0.0, spans=(60.0, 54.0, 63.0, 60.0),
                    height_offset=(0.0, 0.1, 0.35, 0.1, 0.0), encumbrance=(1.2,) * 5,
                    stitch=R.Stitch(length=16.0, tension=2800.0, mass_per_length=0.31, supports=(1, 2, 3)))
    d = R.design(sec)
    errors = []
    for h in (0.25, 0.125, 0.0625):
        s = fe_route.section_statics(sec, FEParameters(element_length=h))
        # the FE lumps the steady arm's weight on the wire; the string design gives the force on the wire
        arm = s.steady_arm_force[1:-1] - line.steady_arm_mass * GRAVITY
        errors.append([np.max(np.abs(s.dropper_length - d.dropper_length)),
                       np.max(np.abs(s.dropper_tension - d.dropper_tension)),
                       np.max(np.abs(arm - d.steady_arm_force[1:-1]))])
    errors = np.array(errors)
    order = np.log2(errors[:-1] / errors[1:])
    # first order: halving the element halves each error (observed order 1 within 0.1)
    assert np.all(np.abs(order - 1.0) < 0.1), order
    assert errors[-1, 0] < 1e-3  # m at 6 cm elements


def test_with_bending_stiffness_the_fe_droppers_are_within_the_kink_rounding_of_the_string_design():
    route = R.load("en50318-3sections")
    for s in fe_route.route_statics(route):
        d = R.design(s.section)
        m = s.section.line.messenger
        # the beam rounds the messenger's kink over sqrt(EJ / T); the kink is the support force / T
        bound = np.max(d.messenger_support_force[1:-1]) / m.tension * np.sqrt(m.bending_stiffness / m.tension)
        diff = np.max(np.abs(s.dropper_length - d.dropper_length))
        assert diff < bound, (diff, bound)
        # the contact wire is held at the design height at every hanger in both
        np.testing.assert_allclose(s.contact[s.mesh.dropper_nodes, 0], d.contact_height, atol=TOL_M, rtol=0)
        np.testing.assert_allclose(s.contact[s.mesh.support_nodes, 0], s.section.height_offset, atol=TOL_M, rtol=0)


def test_the_fe_stitch_wire_carries_its_droppers_and_refuses_a_slack_design():
    sec = R.Section(name="S", line=load_line("en50318"), position=0.0, spans=(60.0,) * 4, height_offset=(0.0,) * 5,
                    encumbrance=(1.2,) * 5, stitch=R.Stitch(18.0, 3500.0, 0.31, (1, 2, 3)))
    s = fe_route.section_statics(sec)
    d = R.design(sec)
    for (x, z), st in zip(s.stitches, d.stitches):
        # its droppers hang from it, and the whole wire hangs below its clamps on the messenger
        idx = np.searchsorted(x, d.dropper_x[st.droppers])
        np.testing.assert_allclose(z[idx], s.dropper_upper_height[st.droppers], atol=TOL_M, rtol=0)
        assert np.all(z[1:-1] < min(z[0], z[-1]))
    slack = R.Section(name="S", line=load_line("en50318"), position=0.0, spans=(60.0,) * 4, height_offset=(0.0,) * 5,
                      encumbrance=(1.2,) * 5, stitch=R.Stitch(18.0, 200.0, 0.31, (1, 2, 3)))
    with pytest.raises(R.RouteError, match="non-positive length"):
        fe_route.section_statics(slack)


def test_the_static_stiffness_of_a_repeated_section_is_the_line_fe_models():
    line = load_line("en50318")
    n = line.n_spans
    sec = R.Section(name="S", line=line, position=0.0, spans=(60.0,) * n, height_offset=(0.0,) * (n + 1),
                    encumbrance=(1.2,) * (n + 1))
    x = fe_static.middle_span(line) + np.linspace(0.0, 60.0, 9)
    k_route = fe_route.section_stiffness(fe_route.assemble_section(sec), x, 100.0)
    k_line = fe_static.stiffness(line, x, 100.0)  # FECatenary.static_response: the same droppers slacken
    np.testing.assert_allclose(k_route, k_line, rtol=1e-9)


def test_the_stiffness_along_the_reference_route_through_its_overlaps():
    route = R.load("en50318-3sections")
    x = np.array([330.0, 360.0, 630.0, 690.0, 900.0])
    k = fe_route.stiffness(route, x, 100.0)
    a, b = k[0], k[1]
    assert np.isnan(k[0, 4]) and np.isnan(k[1, 0]) and np.all(np.isnan(k[2]))  # outside the sections
    # a wire raised together with its messenger keeps its flat stiffness: sections A and B differ only in
    # their raised supports, so at their support 6 (A at 360 m, B at 900 m) they are the same to round-off
    assert b[4] == pytest.approx(a[1], rel=1e-9)
    assert a[1] > a[0]  # stiffer at a support than at mid-span
    # near its pinned end the outgoing wire stiffens: at mid-span of its last but one span (690 m) more
    # than in the middle of the section
    assert a[3] > 1.02 * a[0]
    # in the overlap's middle span both wires are there to be pushed
    assert np.isfinite(a[2]) and np.isfinite(b[2])


def test_catenary_hil_route_stiffness_writes_each_wires_stiffness(tmp_path):
    import subprocess
    import sys

    f = tmp_path / "short.toml"
    f.write_text('[route]\nline = "en50318"\n'
                 '[[route.section]]\nname = "A"\nposition = 0.0\nn_spans = 5\nheight_offset = [0, 0, 0, 0, 0.15, 0.5]\n'
                 '[[route.section]]\nname = "B"\nposition = 120.0\nn_spans = 5\nheight_offset = [0.5, 0.15, 0, 0, 0, 0]\n')
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "orchestrator.cli", "route", str(f), "--out", str(out), "--stiffness", "100"],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    data = np.loadtxt(out / "stiffness.csv", delimiter=",", skiprows=1)
    assert (out / "stiffness.csv").read_text().splitlines()[0] == "x_m,stiffness_A_N_per_m,stiffness_B_N_per_m"
    x, k = data[:, 0], data[:, 1:].T
    np.testing.assert_allclose(x, np.arange(0.0, 420.0 + 1e-9, 2.0))
    assert np.all(np.isnan(k[0][x >= 300])) and np.all(np.isnan(k[1][x <= 120]))
    sel = (x > 140) & (x < 280)  # both wires there
    np.testing.assert_allclose(k[:, sel], fe_route.stiffness(R.load(f), x[sel], 100.0), rtol=1e-6)  # CSV: 6 decimals
    assert (out / "stiffness.png").stat().st_size > 10_000
    p = subprocess.run([sys.executable, "-m", "orchestrator.cli", "route", str(f), "--out", str(out), "--stiffness", "-5"],
                       capture_output=True, text=True)
    assert p.returncode == 2 and p.stderr == "error: --stiffness = -5.0 N must be a positive number (the static contact force)\n"
