"""Modal catenary parameters and model inputs: presets (paper Table 2) and the error paths, each
naming the parameter, its value and the rule."""

from __future__ import annotations

import numpy as np
import pytest

from fmus.catenary_modal.model import ModalCatenary, ModalInputError
from fmus.catenary_modal.parameters import PRESETS, TABLE2, ModalParameterError, ModalParameters
from fmus.common.line import en50318


def test_presets_are_table_2():
    table2 = {"3s-75-115": (3, 75, 115, 4.56, 2.97), "3s-50-135": (3, 50, 135, 6.84, 2.53),
              "5s-75-115-tum": (5, 75, 115, 7.60, 4.95), "5s-75-115-tms": (5, 75, 115, 7.60, 4.95),
              "5s-50-135": (5, 50, 135, 11.40, 4.22)}
    assert set(TABLE2) == set(table2) and set(PRESETS) == set(table2) | {"rt-best"}
    for name, (ns, nm, nc, lam_m, lam_c) in table2.items():
        p = ModalParameters.preset(name)
        assert (p.n_spans, p.n_modes_messenger, p.n_modes_contact) == (ns, nm, nc)
        lc, lm = p.min_wavelengths()  # eq. 9
        assert lm == pytest.approx(lam_m, abs=0.01) and lc == pytest.approx(lam_c, abs=0.01)
        assert p.shift_scheme == "classic"  # the paper's shift forward
    rt = ModalParameters.preset("rt-best")  # the sweep's recommendation: 4 spans, absorbing window ends
    assert (rt.n_spans, rt.n_modes_messenger, rt.n_modes_contact, rt.shift_scheme) == (4, 304, 456, "absorbing")
    assert ModalParameters.preset("5S-75-115").shift == "tum"  # alias, case-insensitive
    assert ModalParameters.preset("5s-75-115-tms").shift_position == pytest.approx(3.5 * 57)
    assert ModalParameters.preset("3s-75-115").shift_position == pytest.approx(2 * 57)
    assert ModalParameters.preset("3s-75-115", line="en50318").window_length == pytest.approx(180.0)
    assert ModalParameters.preset("3s-75-115", line=en50318(), n_modes_contact=200).n_modes == 275


@pytest.mark.parametrize("kw, name, rule", [
    (dict(n_spans=2), "n_spans = 2", "3 to 5"),
    (dict(n_spans=6), "n_spans = 6", "3 to 5"),
    (dict(n_modes_contact=5), "n_modes_contact = 5", "too few coordinates"),
    (dict(n_modes_messenger=0), "n_modes_messenger = 0", "too few coordinates"),
    (dict(shift="sideways"), "shift = 'sideways'", "tum"),
    (dict(shift="tms"), "shift = 'tms'", "closer than one span"),
    (dict(step=-1e-3), "step = -0.001", "positive"),
    (dict(n_contacts=5, offsets=(0,) * 5), "n_contacts = 5", "1..4"),
    (dict(offsets=(0.0, -40.0)), "offsets = (0.0, -40.0)", "central part"),
    (dict(x_start=float("nan")), "x_start = nan", "finite"),
])
def test_bad_parameters_name_parameter_value_and_rule(kw, name, rule):
    with pytest.raises(ModalParameterError) as e:
        ModalParameters.preset("3s-75-115", **kw)
    assert name in str(e.value) and rule in str(e.value)


def test_two_strips_fit_and_two_pantographs_far_apart_need_five_spans():
    ModalParameters.preset("3s-75-115", offsets=(0.0, -0.5))
    with pytest.raises(ModalParameterError, match="use more spans"):
        ModalParameters.preset("3s-75-115", offsets=(0.0, -60.0))
    ModalParameters.preset("5s-75-115-tms", offsets=(0.0, -100.0))


def test_unknown_preset_lists_the_known_ones():
    with pytest.raises(ModalParameterError, match="3s-75-115"):
        ModalParameters.preset("4s-10-10")


def test_unstable_step_is_refused_with_the_bound_in_the_message():
    p = ModalParameters.preset("3s-75-115", n_modes_contact=20, n_modes_messenger=12, step=0.02)
    with pytest.raises(ModalParameterError) as e:
        ModalCatenary(p)
    msg = str(e.value)
    assert "step = 0.02 s" in msg and "stability bound" in msg
    bound = float(msg.split("stability bound ")[1].split(" s")[0])
    ModalCatenary(p.with_(step=0.99 * bound))  # just inside is accepted
    with pytest.raises(ModalParameterError):
        ModalCatenary(p.with_(step=1.01 * bound))


def test_speed_at_wave_speed_and_bad_forces_are_refused():
    m = ModalCatenary(ModalParameters.preset("3s-75-115", n_modes_contact=20, n_modes_messenger=12))
    c = np.sqrt(30000 / 1.35)
    with pytest.raises(ModalInputError, match="wave speed"):
        m.set_speed(c)
    with pytest.raises(ModalInputError, match="speed = -1"):
        m.set_speed(-1.0)
    with pytest.raises(ModalInputError, match="finite"):
        m.set_forces([float("nan")])
    with pytest.raises(ModalInputError, match="one force per active contact"):
        m.set_forces([1.0, 2.0])
    with pytest.raises(ModalInputError, match="multiple of step"):
        m.advance(0.7e-3)


def test_state_round_trip_repeats_a_run_bit_for_bit():
    m = ModalCatenary(ModalParameters.preset("3s-75-115", n_modes_contact=40, n_modes_messenger=30))
    m.set_speed(83.0)
    m.set_forces([150.0])
    m.advance(0.2)
    s = m.get_state()
    m.advance(0.6)
    z1, q1 = m.contact_z.copy(), m.q.copy()
    m.set_state(s)
    m.advance(0.6)
    assert m.n_shifts >= 1
    np.testing.assert_array_equal(m.q, q1)
    np.testing.assert_array_equal(m.contact_z, z1)
