"""The pantograph's second contact (fmus/pantograph_lumped): a strip that reaches two contact wires
(an overlap) has a penalty contact on each, and the head carries their sum.

Closed forms: at rest, strips on wires at z1 and z2 (both within the penetration) carry
F = k (z_h - z1) + k (z_h - z2), so the forces differ by k (z2 - z1); settled against a second
wire lowered onto the strip, the head is where the chain (springs in series to the roof) and both
penalty springs balance. Parity: a second wire out of reach (the ports' start, MAX_WIRE_HEIGHT)
gives the one-wire pantograph bit for bit, in the model and through the FMU.
"""

from __future__ import annotations

import numpy as np
import pytest

from fmus.common.ports import MAX_WIRE_HEIGHT, pantograph_ports, pantograph_wire2_ports, strip
from fmus.pantograph_lumped.model import pantograph
from fmus.pantograph_lumped.parameters import en50318, preset

V300 = 300 / 3.6


def series(*k):
    return 1.0 / sum(1.0 / x for x in k)


@pytest.mark.parametrize("name", ["en50318", "3mass-hs", "3mass-hw"])
def test_at_rest_on_two_wires_the_forces_split_by_the_penalty_law(name):
    p = preset(name)
    F, k, dz = p.uplift(V300), p.contact_stiffness, 0.001  # 1 mm apart, less than the penetration F / (2 k)
    m = pantograph(p, [0.0], V300, z_wire2=[dz])
    z_h = (F / k + 0.0 + dz) / 2
    assert m.force[0] == pytest.approx(k * z_h, rel=1e-12) and m.force2[0] == pytest.approx(k * (z_h - dz), rel=1e-12)
    assert m.force[0] + m.force2[0] == pytest.approx(F, rel=1e-12)
    assert m.force[0] - m.force2[0] == pytest.approx(k * dz, rel=1e-9)
    # the rest is an equilibrium: a second of wires at rest keeps it
    m.advance(round(1.0 / p.step), [0.0], [0.0], V300, *([[0.0]] if p.hardware is not None else []),
              z_wire2=[dz], vz_wire2=[0.0])
    assert m.force[0] + m.force2[0] == pytest.approx(F, rel=1e-9)
    assert m.force[0] - m.force2[0] == pytest.approx(k * dz, rel=1e-6)
    # a second wire beyond the penetration is not touched: the one-wire rest
    m = pantograph(p, [0.0], V300, z_wire2=[F / k + 0.001])
    assert m.force2[0] == 0.0 and m.force[0] == pytest.approx(F, rel=1e-12)


def test_a_second_wire_lowered_onto_the_strip_settles_where_chain_and_both_contacts_balance():
    """en50318 on wire 1 at 0; wire 2 comes down to 1 mm above it and stays: the head rises by dz_h
    with F0 - k_chain dz_h = k (2 z_h - z1 - z2), k_chain the head and frame springs in series."""
    p = en50318()
    F0, k = p.static_force, p.contact_stiffness
    z1, z2 = 0.0, 0.001
    m = pantograph(p, [z1], 0.0)  # wire 2 out of reach at the start
    assert m.force2[0] == 0.0 and m.force[0] == pytest.approx(F0, rel=1e-12)
    n = round(30.0 / p.step)
    m.advance(n, [z1], [0.0], 0.0, z_wire2=[z2], vz_wire2=[0.0])
    f1, f2 = [], []
    for _ in range(100):  # a second, 10 ms apart: settled, not just right on average
        m.advance(20, [z1], [0.0], 0.0, z_wire2=[z2], vz_wire2=[0.0])
        f1.append(m.force[0])
        f2.append(m.force2[0])
    kp = series(*p.stiffness)
    z_h0 = z1 + F0 / k
    z_h = (F0 + kp * z_h0 + k * (z1 + z2)) / (2 * k + kp)
    assert np.mean(f1) == pytest.approx(k * (z_h - z1), abs=1e-4)
    assert np.mean(f2) == pytest.approx(k * (z_h - z2), abs=1e-4)
    assert np.ptp(f1) < 1e-3 and np.ptp(f2) < 1e-3
    assert np.mean(f1) + np.mean(f2) == pytest.approx(F0 - kp * (z_h - z_h0), abs=2e-4)


@pytest.mark.parametrize("name,n_strips", [("en50318", 1), ("3mass-hs", 2), ("3mass-hw", 2)])
def test_a_second_wire_out_of_reach_is_the_one_wire_pantograph_bit_for_bit(name, n_strips):
    """The ports' start (MAX_WIRE_HEIGHT, at rest) and no second wire give the same bits: the
    penalty sum skips a contact out of reach, so nothing is added to it."""
    p = preset(name, n_strips=n_strips)
    rng = np.random.default_rng(7)
    z0 = [0.001 * s for s in range(n_strips)]
    a = pantograph(p, z0, V300)
    b = pantograph(p, z0, V300, z_wire2=[MAX_WIRE_HEIGHT] * n_strips)
    far = [MAX_WIRE_HEIGHT] * n_strips
    hw = p.hardware is not None
    for _ in range(400):
        z = list(0.02 * rng.standard_normal(n_strips))
        vz = list(0.3 * rng.standard_normal(n_strips))
        y = [list(0.2 * rng.standard_normal(n_strips))] if hw else []
        a.advance(1, z, vz, V300, *y)
        b.advance(1, z, vz, V300, *y, z_wire2=far, vz_wire2=[0.0] * n_strips)
        assert np.array_equal(a.force, b.force) and not b.force2.any()
    sa, sb = a.get_state(), b.get_state()
    for key in sa:
        assert np.array_equal(sa[key], sb[key]), key
    assert a.events.sum() > 0  # the random wire made it lose contact: the comparison saw both branches


def test_the_second_wire_ports_come_after_every_other_port_of_the_fmu():
    """Value references of the ports every pantograph had stay where they were; the second wire's
    start is out of reach."""
    from fmus.pantograph_lumped.fmu import PantographLumped

    names = [q.name for q in PantographLumped.PORTS]
    extra = [q.name for q in pantograph_wire2_ports()]
    assert names[-len(extra):] == extra and names[:len(pantograph_ports())] == [q.name for q in pantograph_ports()]
    starts = {q.name: q.start for q in pantograph_wire2_ports()}
    assert all(starts[strip(s, "z_wire2")] == MAX_WIRE_HEIGHT for s in (1, 2))
