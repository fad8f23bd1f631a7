"""FE catenary model (fmus/catenary_fe/model.py) without FMI: port contract, quasi-static agreement
of the dynamics with the static solution, state save/restore, and refused inputs."""

import numpy as np
import pytest

from fmus.common.line import preset
from fmus.common.ports import catenary_ports
from fmus.catenary_fe.model import FECatenary, FECatenaryError
from fmus.common.fe.parameters import FEParameterError, FEParameters


@pytest.fixture(scope="module")
def short_line():
    return preset("en50318").with_overrides(n_spans=4)


def make(line, **kw):
    return FECatenary(line, FEParameters(element_length=0.5), **kw)


def test_outputs_are_exactly_the_catenary_output_ports(short_line):
    m = make(short_line)
    outputs = [p.name for p in catenary_ports() if p.causality == "output"]
    assert list(m.outputs()) == outputs
    assert m.outputs()["x_train"] == pytest.approx(2 * short_line.span_length)  # x_start < 0: two spans in


def test_slow_moving_force_follows_the_static_solution(short_line):
    # a 300 N force ramped up smoothly next to the first dropper of span 2, then moving at 0.5 m/s (dropper passing at 0.08 Hz, far below the
    # line's first modes near 1 Hz): the wire is in quasi-static equilibrium, the contact point height
    # equals the nonlinear static deflection there (droppers slack included)
    m = make(short_line, x_start=63.0)
    F, V, ramp = 300.0, 0.5, 4.0
    for i in range(400):
        t = (i + 1) * 0.01
        m.advance(0.01, 0.0, [F * 0.5 * (1 - np.cos(np.pi * t / ramp))])
    heights, statics = [], []
    for _ in range(10):
        m.advance(0.4, V, [F])
        x = m.x_contacts[0]
        heights.append(m.outputs()["contact[1].z"])
        sol = m.static_response([x], [F])
        statics.append(m.wire_heights([x], dynamic=False)[0] + m.wire_displacements([x], vec=sol.u)[0])
    heights, statics = np.array(heights), np.array(statics)
    assert np.max(statics) > 0.05  # a real uplift (m)
    assert sol.slack.sum() >= 1 and np.array_equal(m.slack, sol.slack)  # the same droppers slack
    np.testing.assert_allclose(heights, statics, rtol=0.015)


def test_uplift_output_is_the_support_displacement(short_line):
    m = make(short_line, x_start=115.0)
    for _ in range(20):
        m.advance(0.005, 80.0, [150.0])
    o = m.outputs()
    assert o["x_support"] == pytest.approx(120.0)
    assert o["uplift_support"] == pytest.approx(m.wire_displacements([120.0])[0], abs=1e-12)
    assert o["uplift_support"] > 0.005


def test_state_round_trip_reproduces_the_run(short_line):
    m = make(short_line, n_contacts=2, offsets=[0.0, -8.0], x_start=70.0)
    for _ in range(50):
        m.advance(0.001, 80.0, [150.0, 90.0])
    saved = m.get_state()
    for _ in range(50):
        m.advance(0.001, 80.0, [150.0, 90.0])
    first = m.outputs()
    m.set_state(saved)
    for _ in range(50):
        m.advance(0.001, 80.0, [150.0, 90.0])
    assert m.outputs() == first


def test_per_step_cost_does_not_depend_on_history(short_line):
    # the kernel keeps only the current state: the state's size stays what it was at the start
    m = make(short_line, x_start=70.0)
    size0 = sum(np.asarray(v).nbytes for v in m.get_state().values())
    m.advance(0.5, 80.0, [120.0])
    assert sum(np.asarray(v).nbytes for v in m.get_state().values()) == size0


@pytest.mark.parametrize("speed", [121.8, -130.0, np.nan])
def test_speed_at_or_above_the_wave_speed_is_refused(short_line, speed):
    m = make(short_line)
    with pytest.raises(FECatenaryError, match="speed"):
        m.advance(0.001, speed, [120.0])


def test_nan_force_is_refused_and_leaves_the_state_alone(short_line):
    m = make(short_line)
    before = m.get_state()
    with pytest.raises(FECatenaryError, match=r"contact\[1\]\.force = nan"):
        m.advance(0.001, 80.0, [np.nan])
    np.testing.assert_array_equal(m.get_state()["u"], before["u"])


def test_contact_reaching_the_last_span_is_refused(short_line):
    m = make(short_line, x_start=170.0)  # last span starts at 180 m
    m.advance(0.1, 80.0, [120.0])  # to 178 m
    with pytest.raises(FECatenaryError, match="last span"):
        m.advance(0.1, 80.0, [120.0])
    with pytest.raises(FECatenaryError, match="outside"):
        make(short_line, x_start=10.0, n_contacts=2, offsets=[0.0, -20.0])


def test_bad_settings_are_refused(short_line):
    with pytest.raises(FEParameterError, match="element_length"):
        FEParameters(element_length=0.0)
    with pytest.raises(FEParameterError, match="newmark_beta"):
        FEParameters(newmark_gamma=0.6, newmark_beta=0.25)
    with pytest.raises(FECatenaryError, match="n_contacts"):
        make(short_line, n_contacts=5)
    m = make(short_line)
    with pytest.raises(FECatenaryError, match="multiple of step"):
        m.advance(0.00075, 80.0, [120.0])


def test_contact_velocity_is_the_rate_of_the_height_under_the_moving_point(short_line):
    # vz = dw/dt + V dz/dx: the velocity of the wire height the pantograph rides, so that z(t) + vz tau
    # extrapolates the height at the moving point (the Newmark trapezoid: z' - z = dt (vz + vz') / 2)
    m = make(short_line, x_start=70.0, speed=80.0)
    z, vz = [], []
    for _ in range(400):
        m.advance(0.0005, 80.0, [150.0])
        o = m.outputs()
        z.append(o["contact[1].z"])
        vz.append(o["contact[1].vz"])
    z, vz = np.array(z), np.array(vz)
    fd = np.diff(z) / 0.0005
    trap = 0.5 * (vz[1:] + vz[:-1])
    assert np.max(np.abs(vz)) > 0.1
    np.testing.assert_allclose(trap[50:], fd[50:], atol=0.02 * np.max(np.abs(fd)))
    # the material velocity alone would miss the convected slope term
    material = m.wire_displacements([m.x_contacts[0]], vec=m.v)[0]
    assert abs(material - vz[-1]) > 0.05 * abs(vz[-1])


def test_static_start_is_an_equilibrium_of_the_dynamics(short_line):
    m = make(short_line, x_start=63.0)
    m.start_in_static_equilibrium([300.0])
    assert m.n_slack >= 1
    z0 = m.outputs()["contact[1].z"]
    for _ in range(100):
        m.advance(0.001, 0.0, [300.0])
    assert m.outputs()["contact[1].z"] == pytest.approx(z0, abs=1e-6 * abs(z0))
    assert np.max(np.abs(m.v)) < 1e-6


def test_disturbances_travel_along_the_contact_wire_at_its_wave_speed():
    # a 2 ms force pulse on the EN 50318 contact wire (droppers, messenger and all): its front passes
    # stations 20 m apart at sqrt(T / rho A) (121.7 m/s); the droppers disperse what follows the front
    line = preset("en50318")
    m = FECatenary(line, FEParameters(element_length=0.25, step=1e-4), x_start=150.0)
    stations = np.array([170.0, 190.0, 210.0])
    dt, pulse = 1e-4, 2e-3
    n = 5200
    rec = np.zeros((n, stations.size))
    for s in range(n):
        t = (s + 1) * dt
        m.advance(dt, 0.0, [1000.0 * np.sin(np.pi * t / pulse) ** 2 if t < pulse else 0.0])
        rec[s] = m.wire_displacements(stations)
    times = (np.arange(n) + 1) * dt
    level = 0.1 * rec[:, 0].max()
    arrivals = [times[np.flatnonzero(rec[:, j] >= level)[0]] for j in range(stations.size)]
    assert np.polyfit(arrivals, stations, 1)[0] == pytest.approx(line.wave_speed(), rel=0.015)


def test_undamped_free_vibration_keeps_its_energy(short_line):
    # Newmark's average acceleration conserves the energy 1/2 v'Mv + 1/2 u'Ku of a linear undamped
    # system exactly: after a 20 ms force pulse (too small to slacken a dropper) it stays constant
    line = short_line.with_overrides(damping_alpha=0.0, damping_beta=0.0)
    m = make(line, x_start=70.0)
    M, K = m.system.M, m.system.K

    def energy():
        return 0.5 * m.v @ (M @ m.v) + 0.5 * m.u @ (K @ m.u)

    for i in range(40):
        t = (i + 1) * 0.0005
        m.advance(0.0005, 0.0, [20.0 * np.sin(np.pi * t / 0.02) ** 2])
    assert m.n_slack == 0
    e0 = energy()
    assert e0 > 0
    for _ in range(10):
        m.advance(0.1, 0.0, [0.0])
        assert energy() == pytest.approx(e0, rel=1e-7)
    assert m.n_slack == 0
