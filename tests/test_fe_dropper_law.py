"""FE catenary with a tabulated dropper law (bilinear, or a tabulated force-elongation
curve where one is given): the bilinear law written as a table gives the same run; a two-slope
table keeps the static design (the tensions are set by the weights), and the nonlinear static
solution satisfies equilibrium with every dropper on its own segment of the law."""

import numpy as np
import pytest

from fmus.catenary_fe.model import FECatenary
from fmus.common.fe.parameters import FEParameterError, FEParameters
from fmus.common.line import preset

LINE = preset("en50318").with_overrides(n_spans=4)
# softer up to 0.4 mm (30 N), stiffer beyond: static tensions (70-90 N) sit on the second segment
TWO_SLOPE = ((0.0, 0.0), (0.4e-3, 30.0), (2.4e-3, 330.0))


def test_bilinear_law_as_a_table_gives_the_same_run():
    kd = LINE.dropper_stiffness
    a = FECatenary(LINE, FEParameters(element_length=0.5), x_start=63.0)
    b = FECatenary(LINE, FEParameters(element_length=0.5, dropper_curve=((0.0, 0.0), (0.01, 0.01 * kd))), x_start=63.0)
    for _ in range(200):
        a.advance(0.001, 80.0, [250.0])
        b.advance(0.001, 80.0, [250.0])
    assert a.n_slack > 0
    np.testing.assert_allclose(b.u, a.u, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(b.slack, a.slack)


def test_tabulated_law_keeps_the_design_and_its_static_solution_is_in_equilibrium():
    m = FECatenary(LINE, FEParameters(element_length=0.5, dropper_curve=TWO_SLOPE))
    ref = FECatenary(LINE, FEParameters(element_length=0.5))
    sysm, law = m.system, m.system.dropper_law
    # the design tensions follow from the weights, not from the law; the law sets the lengths
    np.testing.assert_allclose(sysm.statics.dropper_tension, ref.system.statics.dropper_tension, rtol=1e-12)
    np.testing.assert_allclose(law.force(sysm.dropper_e0), sysm.statics.dropper_tension, rtol=1e-12)
    assert np.all(sysm.dropper_seg0 == 1) and np.all(sysm.dropper_k == pytest.approx(300.0 / 2e-3))
    np.testing.assert_allclose(sysm.statics.dropper_length - ref.system.statics.dropper_length,
                               ref.system.dropper_e0 - sysm.dropper_e0, atol=1e-12)
    # a force next to the first dropper of span 2 unloads it onto the soft segment and slackens droppers
    x = 65.0
    sol = m.static_response([x], [300.0])
    assert np.any(sol.segment == 0) and np.any(sol.slack)
    # equilibrium of the nonlinear structure: linear part minus the actual dropper forces
    f = m.point_load_vector([x], [300.0])
    B = sysm.dropper_matrix()
    delta = B.T @ sol.u
    actual = law.force(sysm.dropper_e0 + delta)
    linear = sysm.statics.dropper_tension + sysm.dropper_k * delta
    residual = sysm.K @ sol.u - f - B @ (linear - actual)
    assert np.max(np.abs(residual)) < 1e-9 * np.max(np.abs(f))
    np.testing.assert_allclose(sol.dropper_tension, actual)
    # for a small force every dropper stays on its static segment, whose slope (1.5e5 N/m) is above the
    # bilinear 1e5 N/m: the wire is stiffer at a dropper, by less than the droppers' stiffness ratio
    k_tab, k_bil = m.static_stiffness([x], 20.0)[0], ref.static_stiffness([x], 20.0)[0]
    assert np.all(m.static_response([x], [20.0]).segment == 1)
    assert 1.0 < k_tab / k_bil < 1.5


@pytest.mark.parametrize("curve, rule", [
    (((0.0, 0.0),), "at least two"),
    (((0.001, 0.0), (0.002, 100.0)), "start at"),
    (((0.0, 0.0), (0.002, 100.0), (0.001, 200.0)), "strictly increasing"),
    (((0.0, 0.0), (0.002, 100.0), (0.003, 90.0)), "strictly increasing"),
])
def test_bad_tables_are_refused(curve, rule):
    with pytest.raises(FEParameterError, match=rule):
        FEParameters(dropper_curve=curve)
