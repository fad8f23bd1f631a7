"""FE static design of a route (fmus/catenary_fe/route.py), every section its own mesh: the same
design as the FE's for a line when the route is that line's section repeated; the string design
(fmus/common/route.py) as its limit without bending stiffness, at first order in the element
length (the Hermite elements' slope continuity smears each kink over one element); with bending
stiffness within the rounding of the messenger's kinks over sqrt(EJ / T)."""

from __future__ import annotations

import numpy as np
import pytest

from fmus.catenary_fe import route as fe_route
from fmus.catenary_fe import static as fe_static
from fmus.catenary_fe.assembly import assemble
from fmus.catenary_fe.parameters import FEParameters
from fmus.common import route as R
from fmus.common.line import GRAVITY, load as load_line

TOL_M, TOL_N = 1e-9, 1e-6  # one sparse solve per wire, heights ~1 m: round-off ~1e-12


def test_a_route_of_a_line_section_repeated_is_the_fe_design_of_that_line():
    line = load_line("en50318")
    t = {"name": "same", "line": "en50318", "section": [{"name": k, "position": i * 540.0, "n_spans": 12}
                                                        for i, k in enumerate("AB")]}
    ref = fe_static.design(line.with_overrides(n_spans=12))
    for s in fe_route.route_statics(R.from_table(t)):
        np.testing.assert_allclose(s.dropper_length, ref.dropper_length, atol=TOL_M, rtol=0)
        np.testing.assert_allclose(s.dropper_tension, ref.dropper_tension, atol=TOL_N, rtol=0)
        np.testing.assert_allclose(s.steady_arm_force, ref.steady_arm_force, atol=TOL_N, rtol=0)
        np.testing.assert_allclose(s.messenger_support_force, ref.messenger_support_force, atol=TOL_N, rtol=0)
        np.testing.assert_allclose(s.mesh.x - s.section.start, assemble(
            line.with_overrides(n_spans=12), FEParameters()).mesh.x, atol=1e-9)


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
