"""FE catenary statics: the design configuration (presag, dropper tensions balancing the weights,
steady-arm preload) and the nonlinear static response with dropper slackening."""

import numpy as np
import pytest

from fmus.common.line import GRAVITY, LineError, preset, static_loads
from fmus.catenary_fe.model import FECatenary
from fmus.common.fe.parameters import FEParameters


@pytest.fixture(scope="module")
def c270_presag():
    line = preset("c270").with_overrides(presag=0.05, n_spans=4)
    return FECatenary(line, FEParameters(element_length=0.5))


@pytest.fixture(scope="module")
def en50318():
    return FECatenary("en50318", FEParameters(element_length=0.5))


def test_contact_wire_has_the_design_presag(c270_presag):
    m = c270_presag
    line = m.line
    xd = line.dropper_x()
    z = m.wire_heights(xd, dynamic=False)
    np.testing.assert_allclose(z, line.design_height(xd), atol=1e-9)
    np.testing.assert_allclose(m.wire_heights(line.support_positions(), dynamic=False), 0.0, atol=1e-9)
    assert np.min(z) == pytest.approx(-line.presag, abs=1e-9)  # C270: a dropper at mid-span (28.5 m)
    # between two droppers the wire sags under its own weight below their chord by w l^2 / (8 T)
    # (a string; the bending stiffness, boundary layer sqrt(EJ / T) = 8 cm at each dropper, takes a few percent)
    a, b = line.span_length + 22.5, line.span_length + 28.5
    chord = 0.5 * (line.design_height(a) + line.design_height(b))
    sag = line.contact_wire.mass_per_length * GRAVITY * (b - a) ** 2 / (8 * line.contact_wire.tension)
    assert chord - m.wire_heights([0.5 * (a + b)], dynamic=False)[0] == pytest.approx(sag, rel=0.06)


def test_dropper_tensions_balance_the_weights(c270_presag):
    m = c270_presag
    line, st = m.line, m.system.statics
    n_drop = line.dropper_x().size
    n_inner = line.n_spans - 1
    contact_weight = (line.contact_wire.mass_per_length * line.length + line.contact_clamp_mass * n_drop
                      + line.steady_arm_mass * n_inner) * GRAVITY
    # droppers + steady arms + the two end terminations carry the contact wire
    assert st.dropper_tension.sum() + st.steady_arm_force.sum() == pytest.approx(contact_weight, rel=1e-9)
    messenger_weight = (line.messenger.mass_per_length * line.length + line.messenger_clamp_mass * n_drop
                        + line.messenger_support_mass * n_inner) * GRAVITY
    assert st.messenger_support_force.sum() == pytest.approx(messenger_weight + st.dropper_tension.sum(), rel=1e-9)
    # an interior span repeats the periodic-span loads of the line description (string between hangers);
    # next to the steady arm, where the presag puts a kink in the wire, its bending stiffness moves a few
    # newtons from the first and last droppers to the steady arm
    ref = static_loads(line)
    interior = st.dropper_tension[9:18]
    np.testing.assert_allclose(interior[1:-1], ref.dropper[1:-1], rtol=3e-3)
    np.testing.assert_allclose(interior[[0, -1]], ref.dropper[[0, -1]], rtol=0.06)
    moved = 2 * (ref.dropper[0] - interior[0])
    assert st.steady_arm_force[2] == pytest.approx(ref.steady_arm + line.steady_arm_mass * GRAVITY + moved, rel=2e-3)
    assert np.all(st.dropper_length > 0)
    np.testing.assert_allclose(m.wire_heights(line.support_positions(), "messenger", dynamic=False),
                               line.encumbrance, atol=1e-9)


def test_en50318_is_level_at_droppers_and_steady_arms(en50318):
    m = en50318
    line = m.line
    assert line.presag == 0.0
    pts = np.concatenate([line.dropper_x(), line.support_positions()])
    np.testing.assert_allclose(m.wire_heights(pts, dynamic=False), 0.0, atol=1e-9)
    # the steady arm preload holds the wire at the support: about the weight of 5 m of wire plus the arm
    st = m.system.statics
    assert np.all(st.steady_arm_force[1:-1] > 0)
    ref = static_loads(line)
    np.testing.assert_allclose(st.steady_arm_force[2:-2], ref.steady_arm + line.steady_arm_mass * GRAVITY, rtol=0.02)


def test_compressive_design_is_refused():
    # a presag so deep that the middle droppers would have to push the wire down
    line = preset("c270").with_overrides(presag=1.0, n_spans=3)
    with pytest.raises(LineError, match="compressive|droppers cannot push"):
        FECatenary(line, FEParameters(element_length=1.0))


def test_high_static_force_slackens_the_droppers_next_to_it(en50318):
    m = en50318
    line = m.line
    xd = line.dropper_x()
    x_first = 4 * line.span_length + line.dropper_positions[0]  # first dropper of span 5
    j = int(np.argmin(np.abs(xd - x_first)))
    low = m.static_response([x_first], [20.0])
    high = m.static_response([x_first], [300.0])
    assert not low.slack.any()
    assert high.slack[j]
    slack_x = xd[high.slack]
    assert np.all(np.abs(slack_x - x_first) < line.span_length / 2), slack_x  # local, around the load
    # equilibrium of the slackened line: no force in a slack dropper, and the displacement is
    # larger than the linear (all taut) response would give: the wire is softer once droppers slacken
    assert np.all(high.dropper_tension[high.slack] == 0.0)
    k_low = m.static_stiffness([x_first], 20.0)[0]
    k_high = m.static_stiffness([x_first], 300.0)[0]
    assert k_high < 0.97 * k_low
    # the stiffness along a span peaks at the supports (paper section 4.1, Figure 4)
    xs = 4 * line.span_length + np.linspace(0.0, line.span_length, 25)
    k = m.static_stiffness(xs, 100.0)
    assert k[0] > 1.5 * k[len(k) // 2] and k[-1] > 1.5 * k[len(k) // 2]
