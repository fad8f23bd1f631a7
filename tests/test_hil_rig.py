"""The virtual HIL rig against closed forms: actuator frequency response, converter delays, load
cell inertia, stagger, quantisation, safety stops, and the compensation's effect on each error."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmus.hil_rig.model import (Actuators, HilRig, RigSafetyStop, quantise, servo_response, stagger,
                                zoh_response)
from fmus.hil_rig.parameters import RigParameterError, RigParameters

IDEAL_CONVERTERS = dict(force_bits=0, stroke_bits=0, ramp_time=0.0)


def fundamental(x: np.ndarray, t: np.ndarray, f: float) -> complex:
    """Complex amplitude of the frequency-f component (x ~ Re(c exp(j w t))), least squares."""
    w = 2 * np.pi * f
    A = np.column_stack([np.cos(w * t), -np.sin(w * t), np.ones_like(t)])
    a, b, _ = np.linalg.lstsq(A, x, rcond=None)[0]
    return complex(a, b)


@pytest.mark.parametrize("f", [5.0, 10.0, 20.0])
def test_actuator_frequency_response_is_second_order_plus_delay(f):
    """A D/A staircase sin(w t_k) through the servo: its fundamental is G(jw) e^(-jw tau) ZOH(jw)."""
    p = RigParameters()
    T, n_sub = p.sample_period, p.servo_substeps
    act = Actuators(1, p.actuator_frequency, p.actuator_damping, p.servo_step, p.delay_substeps)
    n = int(round(1.5 / T))
    rec = []
    for k in range(n):
        act.advance(np.array([math.sin(2 * np.pi * f * k * T)]), n_sub, rec)
    x = np.array(rec)[:, 0]
    t = (np.arange(x.size) + 1) * p.servo_step
    keep = t > 0.5  # after the start transient (decay time 1 / (zeta w_n) = 2.8 ms)
    keep &= t <= 0.5 + math.floor((t[-1] - 0.5) * f) / f  # whole periods
    c = fundamental(x[keep], t[keep], f) / -1j  # input sin = Re(-j e^(jwt))
    ref = servo_response(f, p.actuator_frequency, p.actuator_damping, p.transport_delay) * zoh_response(f, T)
    assert abs(c) == pytest.approx(abs(ref), rel=1e-5)
    assert np.degrees(np.angle(c / ref)) == pytest.approx(0.0, abs=1e-3)
    # and the size of what the rig does there: at 20 Hz tens of degrees of lag
    lag = -np.degrees(np.angle(ref))
    assert {5.0: 5, 10.0: 10, 20.0: 20}[f] < lag < {5.0: 10, 10.0: 20, 20.0: 40}[f]


def _rig(**kw) -> HilRig:
    return HilRig(RigParameters(**{**IDEAL_CONVERTERS, **kw}), [0.0], [0.0], [100.0])


@pytest.mark.parametrize("d", [1, 2, 3])
def test_force_path_delay_is_the_stated_samples(d):
    """A contact force step given at sample j reaches the catenary's input exactly d samples later."""
    rig = _rig(computation_delay=d, shoe_mass=0.0)
    out = []
    for k in range(10):
        rig.sample([0.0], [0.0], [100.0 if k < 4 else 150.0], 0.0)
        out.append(rig.force[0])
    # the sample of step k is the output after step k for d = 1
    expected = [100.0] * (4 + d - 1) + [150.0] * (10 - 4 - d + 1)
    assert out == expected


@pytest.mark.parametrize("delay_samples", [1, 2])
def test_command_path_delay_is_the_transport_delay(delay_samples):
    """A wire step at sample j: the stroke does not move before the transport delay has passed."""
    p = RigParameters(**IDEAL_CONVERTERS, transport_delay=delay_samples * 0.5e-3, shoe_mass=0.0)
    rig = HilRig(p, [0.0], [0.0], [0.0])
    x = []
    for k in range(8):
        rig.sample([0.01 if k >= 3 else 0.0], [0.0], [0.0], 0.0)
        x.append(rig.act.x[0])
    assert x[:3 + delay_samples] == [0.0] * (3 + delay_samples)
    assert x[3 + delay_samples] > 1e-6


@pytest.mark.parametrize("d", [1, 2])
def test_shoe_inertia_reaches_the_catenary_with_the_contact_force_delay(d):
    """Sinusoidal shoe motion under a constant contact force F. The force held over a sample is the
    pantograph's of its start, so the A/D pairs it with the shoe's mean acceleration over the sample
    before, and the catenary gets it d samples on: after sample k, F - m (v_(k-d+1) - v_(k-d)) / T
    exactly (v_j the shoe's velocity after sample j, at rest before the first). In frequency: the
    inertia term over the stroke is m w^2 ZOH(jw) e^(-jw d T), the contact force's own delay d T
    and the mean's half sample; one sample early it would be 2 degrees ahead at 12 Hz."""
    m, f, F = 1.5, 12.0, 120.0
    rig = HilRig(RigParameters(**IDEAL_CONVERTERS, shoe_mass=m, load_cell_stiffness=1e12, computation_delay=d),
                 [0.0], [0.0], [F])
    T = rig.T
    meas, v, x = [], [], []
    n = int(round(1.0 / T))
    w = 2 * np.pi * f
    for k in range(n):
        rig.sample([0.01 * math.sin(w * k * T)], [0.01 * w * math.cos(w * k * T)], [F], 0.0)
        meas.append(rig.force[0])
        v.append(rig.vz_contact[0])
        x.append(rig.act.x[0])
    meas, v, x = np.array(meas), np.concatenate([[0.0, 0.0], v]), np.array(x)
    k = np.arange(n)
    expected = F - m * (v[k - d + 3 - 1] - v[k - d + 1]) / T  # v[j + 1] is the velocity after sample j
    expected[:d] = F  # the pipe's and the A/D's start at rest
    np.testing.assert_allclose(meas, expected, rtol=0, atol=1e-9)
    t = (k + 1) * T
    keep = (t > 0.25) & (t <= 0.25 + math.floor((t[-1] - 0.25) * f) / f)
    ratio = fundamental(meas[keep] - F, t[keep], f) / fundamental(x[keep], t[keep], f)
    closed = m * w * w * zoh_response(f, T) * np.exp(-1j * w * d * T)
    # to 1 %: the servo's ripple at the sample rate (its response to the D/A staircase) aliases into
    # the sampled velocity; the phase to 0.3 degrees, an eighth of the sample's 2.2 degrees at 12 Hz
    assert abs(ratio) == pytest.approx(abs(closed), rel=1e-2)
    assert abs(np.degrees(np.angle(ratio / closed))) < 0.3


@pytest.mark.parametrize("from_model", [False, True])
def test_inertia_compensation_removes_the_shoe_term(from_model):
    """From the shoe's accelerometer, or from the nominal actuator model when it is the actual one."""
    m, f, F = 1.5, 12.0, 120.0
    errs = {}
    for on in (False, True):
        rig = _rig(shoe_mass=m, inertia_compensation=on, inertia_from_model=from_model)
        e = []
        for k in range(2000):
            w = 2 * np.pi * f
            rig.sample([0.01 * math.sin(w * k * rig.T)], [0.01 * w * math.cos(w * k * rig.T)], [F], 0.0)
            e.append(rig.force[0] - F)
        errs[on] = np.sqrt(np.mean(np.square(e[500:])))
    assert errs[False] > 5.0  # m w^2 X = 1.5 (75 rad/s)^2 0.01 m / sqrt 2: about 60 N r.m.s.
    assert errs[True] < 1e-6 * errs[False]


def test_stagger_is_a_triangle_over_two_spans():
    A, L = 0.2, 57.0
    x = np.array([0.0, L / 4, L / 2, L, 1.5 * L, 2 * L, 2.5 * L, 10 * L + L / 2])
    np.testing.assert_allclose(stagger(x, A, L), [A, A / 2, 0.0, -A, 0.0, A, 0.0, 0.0], atol=1e-12)
    xs = np.linspace(0, 4 * L, 4001)
    y = stagger(xs, A, L)
    slope = np.diff(y) / np.diff(xs)
    np.testing.assert_allclose(np.abs(slope), 2 * A / L, rtol=1e-6, atol=0)  # constant |slope| except at kinks...
    rig = HilRig(RigParameters(stagger_amplitude=A, span_length=L, stagger_x0=10.0), [0.0], [0.0], [0.0], 10.0)
    assert rig.y_contact == pytest.approx(A)


def test_quantisation_step_and_range():
    q = 2 * 1000.0 / 2 ** 16
    assert quantise(0.4 * q, 16, 1000.0) == 0.0
    assert quantise(0.6 * q, 16, 1000.0) == pytest.approx(q)
    assert quantise(123.456, 16, 1000.0) == pytest.approx(round(123.456 / q) * q)
    assert abs(quantise(123.456, 16, 1000.0) - 123.456) <= q / 2
    assert quantise(5000.0, 16, 1000.0) == pytest.approx(1000.0 - q)
    assert quantise(-5000.0, 16, 1000.0) == -1000.0
    assert quantise(1.2345, 0, 1.0) == 1.2345
    # through the rig: a slow force ramp read in steps of q
    rig = HilRig(RigParameters(ramp_time=0.0, shoe_mass=0.0, force_bits=8, force_full_scale=1000.0), [0.0], [0.0], [0.0])
    q8 = 2 * 1000.0 / 256
    seen = set()
    for k in range(200):
        rig.sample([0.0], [0.0], [k * 0.1], 0.0)
        seen.add(round(rig.force[0] / q8, 9))
    assert seen == {0.0, 1.0, 2.0, 3.0}  # up to 19.9 N in steps of 7.8125 N


def test_safety_stops_name_the_limit():
    rig = _rig(force_limit=300.0)
    with pytest.raises(RigSafetyStop, match=r"load cell 1 carries \+400.0 N, beyond force_limit 300 N"):
        rig.sample([0.0], [0.0], [400.0], 0.0)
    rig = _rig(stroke_limit=0.05, stroke_full_scale=0.25, shoe_mass=0.0, saturation_time=1.0)
    with pytest.raises(RigSafetyStop, match=r"actuator 1 stroke \+0.05.* beyond stroke_limit 0.05 m"):
        for _ in range(400):
            rig.sample([0.1], [0.0], [100.0], 0.0)


def test_ramp_in_starts_from_the_static_state():
    rig = HilRig(RigParameters(ramp_time=0.5), [0.02], [0.0], [100.0])
    rig.sample([0.05], [0.0], [100.0], 0.0)
    assert rig.u[0] == pytest.approx(0.02 - 100.0 / rig.p.load_cell_stiffness, abs=2 * 0.5 / 2 ** 16)
    for _ in range(2000):
        rig.sample([0.05], [0.0], [100.0], 0.0)
    assert rig.z_contact[0] == pytest.approx(0.05, abs=1e-5)


def test_velocity_limit_saturates_the_rod():
    rig = _rig(velocity_limit=0.2, stroke_limit=0.2, shoe_mass=0.0, saturation_time=1.0)
    vmax = 0.0
    for _ in range(2000):
        rig.sample([0.15], [0.0], [100.0], 0.0)
        vmax = max(vmax, abs(rig.vz_contact[0]))
    assert vmax == pytest.approx(0.2)
    assert rig.z_contact[0] == pytest.approx(0.15, abs=1e-4)


@pytest.mark.parametrize("f", [5.0, 10.0, 20.0])
def test_predictor_and_inverse_reduce_the_loop_phase_error(f):
    """The rig's extra loop transfer against the ideal coupling: the shoe's samples over the wire's
    (the ideal pantograph gets the wire's samples themselves) times the force path's d samples.
    Uncompensated it is the closed form G e^(-jw tau) ZOH(jw) e^(jwT) e^(-jw d T); each compensation
    takes part of its phase out, both together nearly all of it."""
    A = 0.004  # m: 0.5 m/s at 20 Hz, inside the velocity limit
    res = {}
    # the inverse with the inertia compensation on (no shoe mass here): its roll-off at 8 x the servo
    for name, kw in (("off", {}), ("predictor", {"predictor": True}),
                     ("inverse", {"inverse": True, "inertia_compensation": True}),
                     ("both", {"predictor": True, "inverse": True, "inertia_compensation": True})):
        # the wire starts moving at 0.5 m/s: the rod saturates for a moment, which the test lets pass
        rig = HilRig(RigParameters(**IDEAL_CONVERTERS, shoe_mass=0.0, saturation_time=1.0, **kw), [0.0], [0.0], [0.0])
        T, d = rig.T, rig.p.computation_delay
        w = 2 * np.pi * f
        z = []
        n = int(round(1.5 / T))
        for k in range(n):
            t = (k + 1) * T  # Gauss-Seidel: the catenary gives the wire of the step's end
            rig.sample([A * math.sin(w * t)], [A * w * math.cos(w * t)], [0.0], 0.0)
            z.append(rig.z_contact[0])
        t = (np.arange(n) + 1) * T
        keep = (t > 0.5) & (t <= 0.5 + math.floor((t[-1] - 0.5) * f) / f)
        res[name] = fundamental(np.array(z)[keep], t[keep], f) / (-1j * A) * np.exp(-1j * w * d * T)
    p = RigParameters()
    T, w = p.sample_period, 2 * np.pi * f
    closed = (servo_response(f, p.actuator_frequency, p.actuator_damping, p.transport_delay)
              * zoh_response(f, T) * np.exp(1j * w * T) * np.exp(-1j * w * p.computation_delay * T))
    assert abs(res["off"] / closed - 1) < 1e-4
    ph = {k: abs(np.degrees(np.angle(v))) for k, v in res.items()}
    assert ph["predictor"] < ph["off"] and ph["inverse"] < ph["off"]
    assert ph["both"] < 0.1 * ph["off"]
    assert abs(abs(res["both"]) - 1) < 0.01


def test_bad_parameters_are_refused_with_their_rule():
    with pytest.raises(RigParameterError, match="actuator_frequency = -1.0 must be a finite positive number"):
        RigParameters(actuator_frequency=-1.0)
    with pytest.raises(RigParameterError, match="transport_delay = 0.0003 must be a whole number of servo steps"):
        RigParameters(transport_delay=0.3e-3)
    with pytest.raises(RigParameterError, match="computation_delay = 0 must be a whole number in 1..100"):
        RigParameters(computation_delay=0)
    with pytest.raises(RigParameterError, match="unknown parameter"):
        RigParameters().with_overrides(bandwidth=3.0)


def test_rig_connections_join_outputs_to_inputs_of_the_port_tables():
    """Every link of the rig's insertion goes from an output to an input of the roles' port tables
    (the pantograph's lateral input is its FMU's own port, dropped for a pantograph without it)."""
    from fmus.common import ports
    from fmus.pantograph_lumped.fmu import HARDWARE_PORTS
    tables = {"catenary": ports.by_name(ports.catenary_ports()), "rig": ports.by_name(ports.rig_ports()),
              "pantograph": ports.by_name(ports.pantograph_ports() + HARDWARE_PORTS)}
    links = ports.rig_connections(ports.MAX_STRIPS)
    assert len(links) == 1 + 7 * ports.MAX_STRIPS
    for src, out, dst, inp in links:
        assert tables[src][out].causality == "output", (src, out)
        assert tables[dst][inp].causality == "input", (dst, inp)
        assert tables[src][out].unit == tables[dst][inp].unit, (out, inp)
    # towards each side the rig has the ports of what it replaces
    pan_io = {p.name for p in ports.pantograph_ports() if p.causality in ("input", "output") and "strip" in p.name
              and p.name.split(".")[-1] in ("z_wire", "vz_wire", "force")}
    assert pan_io <= set(tables["rig"])


def test_force_noise_is_seeded_with_its_rms():
    def run(seed):
        rig = _rig(shoe_mass=0.0, force_noise=2.0, noise_seed=seed)
        out = []
        for _ in range(4000):
            rig.sample([0.0], [0.0], [100.0], 0.0)
            out.append(rig.force[0] - 100.0)
        return np.array(out)
    a, b, c = run(7), run(7), run(8)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert np.std(a) == pytest.approx(2.0, rel=0.05)
    assert abs(np.mean(a)) < 0.1


def test_state_round_trip_replays_the_same_samples():
    rig = HilRig(RigParameters(force_noise=1.0, predictor=True, inverse=True, inertia_compensation=True),
                 [0.0], [0.0], [120.0])
    w = 2 * np.pi * 9.0

    def go(k0, n):
        out = []
        for k in range(k0, k0 + n):
            t = k * rig.T
            rig.sample([0.005 * math.sin(w * t)], [0.005 * w * math.cos(w * t)], [120.0 + 10 * math.sin(w * t)], 0.0)
            out.append((rig.force[0], rig.z_contact[0]))
        return out
    go(0, 300)
    st = rig.get_state()
    first = go(300, 200)
    rig.set_state(st)
    assert go(300, 200) == first


# --- the FMU's saved state: the checked format, the rig's own ranges -----------------------------
@pytest.fixture(scope="module")
def rig_fmu(fmu_cache):
    from fmpy import extract
    from fmus import build
    return extract(str(build.ensure(["hil_rig"], fmu_cache)["hil_rig"]))


def _rig_instance(folder):
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).parent))
    from fmu_instance import Instance
    inst = Instance(folder, "hil_rig")
    inst.init(force_noise=1.0)
    return inst


def test_fmu_state_round_trip_and_crafted_states_refused(rig_fmu):
    """A saved rig state restores to the same samples bit for bit (the noise generator included); a
    state whose delay-line position or noise words are out of range, or that the rig could not have
    reached (a stroke beyond its limit, a rod faster than its valve, a force beyond the cell and
    inertia, a time not its sample count, a train beyond any line), is refused with a message, and
    the instance runs on."""
    from fmus.common import fmu_state
    from fmus.hil_rig.fmu import HilRigFmu
    inst = _rig_instance(rig_fmu)
    try:
        inst.setv("contact[1].force", 120.0)

        def go(n):
            out = []
            for _ in range(n):
                inst.step(0.5e-3)
                out.append(inst.get("strip[1].force"))
            return out
        go(20)
        blob = inst.fmu.serializeFMUstate(inst.fmu.getFMUstate())
        t0, ref = inst.t, go(30)
        state = inst.fmu.deSerializeFMUstate(blob)
        inst.fmu.setFMUstate(state)
        inst.fmu.freeFMUstate(state)
        inst.t = t0
        assert go(30) == ref and np.std(ref) > 0.1  # the noise replays too
        ident, build_id = fmu_state.identity(blob)
        for change, words in ((lambda m: m.update(act_pos=10**6), "act_pos = 1000000 is outside the delay line"),
                              (lambda m: m["rng"].__setitem__(0, -1), "noise generator words"),
                              (lambda m: m["act_x"].__setitem__(0, 1e300), "act_x holds 1e+300 m, beyond the 0.2 m"),
                              (lambda m: m["act_v"].__setitem__(0, 5.0), "act_v holds 5 m/s, beyond the 1 m/s"),
                              (lambda m: m["pipe"].__setitem__(0, 1e6), "pipe holds 1e+06 N"),
                              (lambda m: m.update(time=1e300), "is not its sample count"),
                              (lambda m: m.update(k=2 ** 62, time=2.0 ** 62 * 0.5e-3), "at most"),
                              (lambda m: m.update(x_train=1e300), "x_train = 1e+300 m")):
            snap = fmu_state.decode(blob, HilRigFmu.PORTS, ident, build_id)
            change(snap.model)
            bad = inst.fmu.deSerializeFMUstate(fmu_state.encode(snap, HilRigFmu.PORTS, ident, build_id))
            inst.log.clear()
            assert inst.status(inst.fmu.setFMUstate, bad) == 3
            assert words in inst.errors(), inst.errors()
            inst.fmu.freeFMUstate(bad)
        assert len(go(2)) == 2
    finally:
        inst.close()


# --- second pass: roll-off, identification, stability observer, sensor safety, bounds ------------
@pytest.mark.parametrize("f", [20.0, 900.0])
def test_rolled_off_inverse_command_is_its_closed_form_and_bounded(f):
    """The actuator inverse alone on a 40 Hz servo: the D/A command's response to a wire sinusoid is
    1 + L(jw) (a1 jw + a2 jw (1 - e^(-jwT)) / T) (az the backward difference of the wire rate, L the
    bilinear roll-off, at the servo's 40 Hz without inertia compensation); at 900 Hz its gain stays
    below 3, where without the roll-off it is over 100 (the inverse's s^2 term at the Nyquist
    frequency)."""
    from fmus.hil_rig.model import ROLLOFF_DAMPING, compensation_gains, rolloff_response
    kw = dict(actuator_frequency=40.0, inverse=True, shoe_mass=0.0, velocity_limit=1e3,
              stroke_limit=0.2, tracking_limit=1.0, stability_stop=False)
    A = 1e-6
    w = 2 * np.pi * f
    gains = {}
    for ro in (8.0, 0.0):
        rig = HilRig(RigParameters(**IDEAL_CONVERTERS, inverse_rolloff=ro, **kw), [0.0], [0.0], [0.0])
        T = rig.T
        n = 4000
        u = []
        for k in range(n):
            t = (k + 1) * T
            rig.sample([A * math.sin(w * t)], [A * w * math.cos(w * t)], [0.0], 0.0)
            u.append(rig.u[0] + rig.z_off[0])
        t = (np.arange(n) + 1) * T
        keep = t > 0.5
        gains[ro] = fundamental(np.array(u)[keep], t[keep], f) / (-1j * A)
        a1, a2 = compensation_gains(rig.p)
        L = rolloff_response(f, min(ro, 1.0) * 40.0, ROLLOFF_DAMPING, T) if ro else 1.0  # no inertia compensation
        closed = 1 + L * (a1 * 1j * w + a2 * 1j * w * (1 - np.exp(-1j * w * T)) / T)
        assert abs(gains[ro] / closed - 1) < 1e-6
    if f > 500:
        assert abs(gains[8.0]) < 3.0 and abs(gains[0.0]) > 100.0


def test_identification_finds_the_servo_and_the_compensation_uses_it():
    """A 40 Hz servo whose compensation believes 80 Hz: the multisine (within its stroke and half
    the velocity limit) identifies frequency, damping and delay, each within 5 standard deviations
    and 2 % of the actual; the rig then compensates with the identified model."""
    from fmus.hil_rig.model import identify_servo, multisine
    p = RigParameters(actuator_frequency=40.0, nominal_frequency=80.0, transport_delay=1e-3)
    u, f = multisine(p)
    assert np.max(np.abs(u)) <= p.identify_amplitude * (1 + 1e-12)
    assert np.max(np.abs(np.diff(u))) * p.sample_rate <= 0.5 * p.velocity_limit * (1 + 1e-12)
    ide = identify_servo(p)
    for got, sd, true in ((ide.frequency, ide.frequency_std, 40.0), (ide.damping, ide.damping_std, 0.7),
                          (ide.delay, ide.delay_std, 1e-3)):
        assert abs(got - true) < 5 * sd and sd < 0.02 * true and abs(got / true - 1) < 0.02, (got, sd, true)
    rig = HilRig(replace_params(p, identify=True, inverse=True), [0.0], [0.0], [100.0])
    assert rig.identified == ide
    assert rig.p.nominal("frequency") == ide.frequency and rig.p.nominal("delay") == ide.delay


def replace_params(p, **kw):
    from dataclasses import replace
    return replace(p, **kw)


def test_energy_observer_books_the_work_of_the_held_forces():
    """A wire rising 2 mm at constant rate under a constant 100 N, the shoe massless on a stiff cell:
    the work on the catenary is 100 N x 2 mm exactly (the force held over each step), the
    pantograph's work on the shoe 100 N times the shoe's rise, and the two agree once it settles."""
    rig = HilRig(RigParameters(**IDEAL_CONVERTERS, shoe_mass=0.0, load_cell_stiffness=1e12), [0.0], [0.0], [100.0])
    n = 400
    for k in range(n):
        rig.sample([2e-3 * (k + 1) / n], [2e-3 / (n * rig.T)], [100.0], 0.0)
    for _ in range(200):
        rig.sample([2e-3], [0.0], [100.0], 0.0)
    assert rig.obs.w_virtual[0] == pytest.approx(100.0 * 2e-3, rel=1e-12)
    assert rig.obs.w_real[0] == pytest.approx(100.0 * (rig.z_contact[0] - 0.0), rel=1e-9)
    assert rig.obs.w_real[0] == pytest.approx(rig.obs.w_virtual[0], rel=1e-4)
    assert rig.obs.reason == ""


def test_stability_observer_finds_an_active_growing_loop():
    """Windows in which the interface gives the catenary more work than the pantograph put in, while
    the force oscillation grows: a run-away with its reason; the same oscillation passive: none;
    active with the contact lost (or a rod at its velocity limit) window after window: a run-away
    held by loss of contact (or by the valve)."""
    from fmus.hil_rig.model import StabilityObserver
    T, n_win = 0.5e-3, 400

    def drive(grow, active, lose, saturate=False):
        obs = StabilityObserver(1, T, n_win * T)
        amp = 10.0
        for k in range(6 * n_win):
            if k % n_win == 0:
                amp *= grow
            f = 100.0 + amp * math.sin(2 * math.pi * 20 * k * T)
            if lose and k % 10 == 0:
                f = 0.0
            dz = 1e-5 * math.cos(2 * math.pi * 20 * k * T)
            obs.book(np.array([f]), np.array([dz]), np.array([f]), np.array([dz + active * abs(dz)]),
                     saturate and k % 10 == 0)
        return obs.reason
    assert "runs away" in drive(1.5, 0.5, False) and "grew" in drive(1.5, 0.5, False)
    assert drive(1.5, -0.2, False) == "" and drive(1.0, 0.5, False) == ""
    assert "held by loss of contact" in drive(1.0, 0.5, True)
    assert "held by the valve" in drive(1.0, 0.5, False, saturate=True)
    assert drive(1.0, -0.2, False, saturate=True) == ""


def test_safety_chain_watches_rod_speed_and_tracking():
    rig = _rig(velocity_trip=0.1, shoe_mass=0.0)
    with pytest.raises(RigSafetyStop, match=r"rod speed \+0\.1\d\d m/s beyond velocity_trip 0.1 m/s"):
        for _ in range(100):
            rig.sample([0.001], [0.0], [100.0], 0.0)
    # a rod held at its velocity limit: the watch waits saturation_time, brief saturations pass
    rig = _rig(velocity_limit=0.2, saturation_time=0.01, shoe_mass=0.0)
    with pytest.raises(RigSafetyStop, match=r"rod at its velocity_limit 0.2 m/s for 10.5 ms, beyond saturation_time 10 ms"):
        for _ in range(400):
            rig.sample([0.15], [0.0], [100.0], 0.0)
    assert 0.010 < rig.time < 0.03
    # the commands' nominal model believes 80 Hz, the servo is 10 Hz: a step leaves it behind
    rig = _rig(actuator_frequency=10.0, nominal_frequency=80.0, tracking_limit=0.002, shoe_mass=0.0)
    with pytest.raises(RigSafetyStop, match=r"off the stroke its commands give .* beyond tracking_limit 2 mm"):
        for _ in range(100):
            rig.sample([0.01], [0.0], [100.0], 0.0)


def test_rig_starts_loaded_with_start_force():
    """start_force: each cell carries it at rest, the first force handed on is it, not the input's."""
    rig = HilRig(RigParameters(**IDEAL_CONVERTERS, start_force=150.0), [0.01], [0.0], [0.0])
    assert rig.force[0] == 150.0 and rig.z_contact[0] == pytest.approx(0.01, abs=1e-12)
    assert rig.act.x[0] == pytest.approx(0.01 - 150.0 / rig.p.load_cell_stiffness)


@pytest.mark.parametrize("kw, words", [
    ({"sample_rate": 1e12}, "sample_rate = 1000000000000.0 must be at most 100000"),
    ({"transport_delay": 1e6}, "transport_delay = 1000000.0 must be at most 0.05"),
    ({"servo_substeps": 1000, "sample_rate": 1e5, "transport_delay": 0.01}, "needs a delay line of 1000001"),
    ({"identify_time": 1e9}, "identify_time = 1000000000.0 must be at most 60"),
])
def test_sizes_are_bounded_before_allocation(kw, words):
    with pytest.raises(RigParameterError, match=words):
        RigParameters(**kw)
