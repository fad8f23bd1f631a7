"""Lumped pantograph model (fmus/pantograph_lumped): statics, modes, stability, contact.

Analytic references: series springs for the static force change under an imposed wire height,
the 2-DOF eigenvalue formula for the free frequencies, 2 / omega_max for the undamped stability
bound of semi-implicit Euler. No FMU here (see test_pantograph_fmu.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmus.pantograph_lumped import assembly
from fmus.pantograph_lumped.model import LumpedPantograph, head_height_at_rest
from fmus.pantograph_lumped.parameters import (PantographParameterError, en50367_mean_force, en50318, preset,
                                                three_mass_hs)

V300 = 300 / 3.6


def series(*k):
    return 1.0 / sum(1.0 / x for x in k)


def run(m: LumpedPantograph, seconds: float, z_wire, speed, vz_wire=None) -> None:
    n = round(seconds / m.params.step)
    m.advance(n, z_wire, np.zeros(m.ns) if vz_wire is None else vz_wire, speed)


def record(m, seconds, z_wire, speed, chunk=1):
    """Force of strip 1 and body displacements after every `chunk` steps."""
    n = round(seconds / (m.params.step * chunk))
    f, x = np.empty(n), np.empty((n, m.n))
    for i in range(n):
        m.advance(chunk, z_wire, np.zeros(m.ns), speed)
        f[i], x[i] = m.force[0], m.x
    return f, x


# ---- statics ----------------------------------------------------------------------------------

def test_initial_state_is_static_equilibrium_at_the_uplift():
    for p, speed in ((en50318(), 0.0), (three_mass_hs(), V300)):
        m = LumpedPantograph(p, [0.0], speed)
        f0 = p.uplift(speed)
        assert m.force[0] == pytest.approx(f0, rel=1e-14)
        assert m.z_head == pytest.approx(f0 / p.contact_stiffness, rel=1e-14)  # penetration F / k_c
        run(m, 1.0, [0.0], speed)
        assert m.force[0] == pytest.approx(f0, rel=1e-12) and np.max(np.abs(m.v)) < 1e-12


def test_force_settles_at_static_against_a_raised_rigid_wire():
    p = en50318()
    m = LumpedPantograph(p, [0.0], 0.0)
    dz = 0.002  # the wire steps up 2 mm and stays there
    run(m, 30.0, [dz], 0.0)
    f, _ = record(m, 1.0, [dz], 0.0, chunk=10)
    # the wire end is lifted through contact, head and frame springs in series: F drops by k_s dz
    expected = p.static_force - series(p.contact_stiffness, *p.stiffness) * dz
    assert np.mean(f) == pytest.approx(expected, abs=1e-4)
    assert np.ptp(f) < 1e-3  # settled, not just right on average


def test_mean_force_follows_en50367_with_aerodynamic_uplift():
    p = three_mass_hs()
    m = LumpedPantograph(p, [0.0], 0.0)  # raised at standstill: 70 N
    assert m.force[0] == pytest.approx(70.0)
    run(m, 20.0, [0.0], V300)  # train at 300 km/h: the aerodynamic uplift comes in
    f, _ = record(m, 20.0, [0.0], V300)
    d_up = p.aero_coefficient * V300 ** 2
    # the lowest spring (0.1 N/m) takes a little of the extra uplift, in series with the others
    expected = p.static_force + d_up / (1 + p.stiffness[-1] / series(p.contact_stiffness, *p.stiffness[:-1]))
    assert np.mean(f) == pytest.approx(expected, rel=5e-4)
    assert np.mean(f) == pytest.approx(en50367_mean_force(V300), rel=5e-4)  # 157.3 N
    assert en50367_mean_force(V300) == pytest.approx(0.00097 * 300 ** 2 + 70)


def test_two_strips_share_the_force_and_a_higher_wire_is_not_touched():
    p = en50318().with_overrides(n_strips=2)
    m = LumpedPantograph(p, [0.0, 0.0], 0.0)
    assert m.force == pytest.approx([60.0, 60.0])
    run(m, 2.0, [0.0, 0.0], 0.0)
    assert m.force == pytest.approx([60.0, 60.0], rel=1e-12)
    # second wire 1 cm higher than the first: only the first strip reaches its wire
    z, active = head_height_at_rest(p, [0.0, 0.01], 120.0)
    assert list(active) == [True, False] and z == pytest.approx(120.0 / p.contact_stiffness)
    m = LumpedPantograph(p, [0.0, 0.01], 0.0)
    assert m.force == pytest.approx([120.0, 0.0]) and list(m.in_contact) == [True, False]
    # wires 1 mm apart (less than the 2.4 mm penetration): both touch, forces differ by k_c * 1 mm
    m = LumpedPantograph(p, [0.0, 0.001], 0.0)
    assert m.force.sum() == pytest.approx(120.0) and m.force[0] - m.force[1] == pytest.approx(50.0)


# ---- modes and stability ----------------------------------------------------------------------

def two_dof_frequencies(m1, m2, k1, k2, kc=0.0):
    """Analytic eigenfrequencies (Hz) of head m1 (contact spring kc to a rigid wire, k1 to the frame)
    on frame m2 (k2 to the roof): roots of det(K - lambda M) = 0."""
    a = m1 * m2
    b = -(m1 * (k1 + k2) + m2 * (k1 + kc))
    c = (k1 + kc) * (k1 + k2) - k1 * k1
    disc = math.sqrt(b * b - 4 * a * c)
    lam = sorted(((-b - disc) / (2 * a), (-b + disc) / (2 * a)))
    return [math.sqrt(x) / (2 * math.pi) for x in lam]


def test_assembled_frequencies_match_the_2dof_formula():
    p = en50318()
    m1, m2 = p.mass
    k1, k2 = p.stiffness
    assert assembly.natural_frequencies(p, 0) == pytest.approx(two_dof_frequencies(m1, m2, k1, k2), rel=1e-12)
    assert assembly.natural_frequencies(p, 1) == pytest.approx(
        two_dof_frequencies(m1, m2, k1, k2, p.contact_stiffness), rel=1e-12)


def test_free_vibration_frequencies_in_simulation():
    """Undamped, out of contact: each modal coordinate oscillates at its analytic frequency."""
    p = en50318().with_overrides(**{"body[1].damping": 0.0, "body[2].damping": 0.0})
    m = LumpedPantograph(p, [0.0], 0.0)
    far = [100.0]  # the wire is lifted far away: no contact, free vibration about a new equilibrium
    _, x = record(m, 40.0, far, 0.0)
    mass, K, _ = assembly.matrices(p)
    x_eq = np.linalg.solve(K, np.array([p.static_force, 0.0]))  # preload on the head, uplift balanced below
    lam, phi = np.linalg.eigh(np.diag(mass ** -0.5) @ K @ np.diag(mass ** -0.5))
    q = (x - x_eq) @ np.diag(mass ** 0.5) @ phi  # modal coordinates
    t = np.arange(1, len(q) + 1) * p.step
    expected = two_dof_frequencies(*p.mass, *p.stiffness)
    for j in range(2):
        s = q[:, j]
        i = np.nonzero(np.sign(s[:-1]) != np.sign(s[1:]))[0]
        tc = t[i] - s[i] * (t[i + 1] - t[i]) / (s[i + 1] - s[i])  # interpolated zero crossings
        f = (len(tc) - 1) / (2 * (tc[-1] - tc[0]))
        assert len(tc) > 10
        # semi-implicit Euler's phase error is (omega h)^2 / 24: far below 1e-4 here
        assert f == pytest.approx(expected[j], rel=1e-4)


def test_stability_bound_and_refusal():
    p = en50318().with_overrides(**{"body[1].damping": 0.0, "body[2].damping": 0.0})
    # the stiffest case: the strip on two wires (an overlap), two penalty springs on the head
    w_max = 2 * math.pi * assembly.natural_frequencies(p, 2)[-1]
    assert assembly.stability_bound(p) == pytest.approx(2.0 / w_max, rel=1e-6)  # undamped: h < 2 / omega
    for name in ("en50318", "3mass-hs"):
        q = preset(name)
        bound = assembly.stability_bound(q)
        assert q.step < bound  # the default 0.5 ms is far inside
        assert assembly.spectral_radius(q, 0.999 * bound, 2 * q.n_strips) <= 1 + 1e-9
        assert assembly.spectral_radius(q, 1.01 * bound, 2 * q.n_strips) > 1
        with pytest.raises(PantographParameterError, match=r"step = .* exceeds the stability bound .* s"):
            LumpedPantograph(q.with_overrides(step=1.01 * bound))


# ---- contact -----------------------------------------------------------------------------------

def test_loss_of_contact_when_the_wire_is_pulled_away():
    p = en50318()
    m = LumpedPantograph(p, [0.0], 0.0)
    h = p.step
    forces, flags = [], []
    z = 0.0
    for _ in range(round(0.05 / h)):  # the wire is pulled up at 1 m/s for 50 ms (5 cm)
        m.advance(1, [z], [1.0], 0.0)
        z += h
        forces.append(m.force[0])
        flags.append(m.in_contact[0])
    for _ in range(round(2.0 / h)):  # then held: the pantograph catches up
        m.advance(1, [z], [0.0], 0.0)
        forces.append(m.force[0])
        flags.append(m.in_contact[0])
    forces, flags = np.array(forces), np.array(flags)
    assert forces.min() >= 0.0  # never pulls the wire down
    assert not flags.all() and np.all(forces[~flags] == 0.0)  # separated: no force at all
    assert m.loss_events[0] >= 1 and m.time_out_of_contact[0] > 0.01
    assert m.time_out_of_contact[0] == pytest.approx((~flags).sum() * h, abs=1e-12)
    run(m, 30.0, [z], 0.0)
    assert m.in_contact[0]
    expected = p.static_force - series(p.contact_stiffness, *p.stiffness) * z
    assert m.force[0] == pytest.approx(expected, abs=1e-3)


def test_energy_is_bounded_undamped_in_contact():
    """No damping, strip on a fixed wire: semi-implicit Euler keeps the energy bounded (no drift)."""
    p = en50318().with_overrides(**{"body[1].damping": 0.0, "body[2].damping": 0.0})
    m = LumpedPantograph(p, [0.0], 0.0)
    m.v[:] = [0.05, -0.02]  # kick the bodies (small: the strip stays on the wire)
    e = []
    for _ in range(200):
        run(m, 0.1, [0.0], 0.0)
        e.append(m.energy() + 0.5 * p.contact_stiffness * m.x[0] ** 2)  # + contact spring
    e = np.array(e)
    assert m.in_contact[0]
    # the scheme conserves a modified energy: the true one wobbles by O(omega h), never drifts
    wh = 2 * math.pi * assembly.natural_frequencies(p, 1)[-1] * p.step
    assert np.ptp(e) / np.mean(e) < 2 * wh
    assert abs(np.mean(e[-50:]) - np.mean(e[:50])) / np.mean(e) < 2e-3


# ---- parameters --------------------------------------------------------------------------------

@pytest.mark.parametrize("overrides, words", [
    ({"body[1].mass": -1.0}, "body[1].mass = -1.0"),
    ({"body[3].mass": 2.0}, "this preset has 2 bodies"),
    ({"contact_stiffness": 0.0}, "contact_stiffness = 0.0"),
    ({"static_force": float("nan")}, "static_force = nan"),
    ({"n_strips": 3}, "n_strips = 3"),
    ({"body[1].stiffness": 0.0}, "must be held by a spring"),
    ({"wheels": 4}, "unknown parameter 'wheels'"),
])
def test_bad_parameters_name_parameter_value_and_rule(overrides, words):
    with pytest.raises(PantographParameterError) as e:
        preset("en50318", **overrides)
    assert words in str(e.value)


def test_unknown_preset_lists_the_known_ones():
    with pytest.raises(PantographParameterError, match="known: en50318, 3mass-hs"):
        preset("atr95")


def test_bad_inputs_are_refused():
    m = LumpedPantograph(en50318(), [0.0], 0.0)
    with pytest.raises(PantographParameterError, match="z_wire = nan"):
        m.advance(1, [float("nan")], [0.0], 0.0)
    with pytest.raises(PantographParameterError, match="speed = -1"):
        m.advance(1, [0.0], [0.0], -1.0)
    with pytest.raises(PantographParameterError, match="2, 1 values given for 1 strip"):
        m.advance(1, [0.0, 0.0], [0.0], 0.0)
