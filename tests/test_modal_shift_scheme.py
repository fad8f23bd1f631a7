"""Shift schemes of the modal catenary (fmus/catenary_modal, README "Shift forward").

The paper's 4-5 Hz shift artefact measured against the same model on a window that needs no
shift (shift 'none'), the absorbing end layers that remove it (shift_scheme 'absorbing'), and the
rules of the study window. Groups: the layer against the wave it is designed for, the coupled
spectra against the no-shift reference, energy and continuity, parameter rules.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmus.catenary_modal.assembly import LAYER_DEPTH, LAYER_SPANS, absorbing_layers, assemble, shapes, strip
from fmus.catenary_modal.model import ModalCatenary
from fmus.catenary_modal.parameters import ModalParameterError, ModalParameters
from fmus.common.line import c270

L = 57.0
V = 300 / 3.6
UNDAMPED = dict(damping_alpha=0.0, damping_beta=0.0, messenger_support_damping=0.0, steady_arm_damping=0.0)


# --- the layer against the wave it is designed for ------------------------------------------------

def test_layer_absorbs_a_short_wave_as_its_impedance_design_says():
    """A pulse running along the bare contact wire into the front layer and back after the pinned
    end keeps exp(-2 depth) of its amplitude (WKB through a layer of integral c'/2Z = depth each way),
    i.e. exp(-4 depth) of its energy; without layers the undamped wire keeps all of it."""
    line = c270().with_overrides(**UNDAMPED)
    left = {}
    for scheme in ("classic", "absorbing"):
        p = ModalParameters.preset("3s-75-115", line=line, shift_scheme=scheme)
        m = ModalCatenary(p, strip(assemble(p), droppers=True, supports=True))
        LT, nc, c = p.window_length, p.n_modes_contact, line.contact_wire.wave_speed()
        s = np.linspace(0.0, LT, 20001)
        s0, width = 1.5 * L, 3.0  # a pulse about 12 m long: well inside the 28.5 m layer, resolved by the basis
        g = np.exp(-0.5 * ((s - s0) / width) ** 2)
        phi = shapes(nc, s, LT)
        m.q[:nc] = 2 / LT * np.trapezoid(phi * g[:, None], s, axis=0)
        m.v[:nc] = 2 / LT * np.trapezoid(phi * (c * (s - s0) / width**2 * g)[:, None], s, axis=0)  # running forward
        e0 = m.energy()
        m.advance_steps(int(round(2 * (LT - s0) / c / p.step)))  # to the front end and back
        left[scheme] = m.energy() / e0
    assert left["classic"] == pytest.approx(1.0, abs=1e-3)
    wkb = math.exp(-4 * LAYER_DEPTH)
    assert wkb < left["absorbing"] < 2 * wkb, left


def test_layers_lie_in_the_contact_free_margins_of_every_preset():
    for name in ("3s-75-115", "5s-75-115-tum", "5s-75-115-tms"):
        p = ModalParameters.preset(name, shift_scheme="absorbing")
        d = assemble(p)
        lay = absorbing_layers(d, p.line)
        ell = LAYER_SPANS * p.span
        for s in (lay.s_c, lay.s_m):
            assert np.all((s < ell) | (s > p.window_length - ell))
        # the leading contact stops a span before the front end; every contact stays ell from the rear
        assert p.lead_limit <= p.window_length - p.span + 1e-9
        assert p.shift_position - p.span >= ell


# --- the coupled spectra against the no-shift reference -------------------------------------------

def coupled(**kw):
    """3-mass pantograph on the modal C270 at 300 km/h (Gauss-Seidel, as the master): contact
    force and contact point height over six analysed spans after two lead-in spans."""
    from fmus.pantograph_lumped.model import LumpedPantograph
    from fmus.pantograph_lumped.parameters import preset as pantograph

    x0, a, b = 2 * L, 4 * L, 10 * L
    cat = ModalCatenary(ModalParameters.preset("3s-75-115", x_start=x0, **kw))
    pan = LumpedPantograph(pantograph("3mass-hs"), z_wire=cat.contact_z, speed=V)
    cat.set_speed(V)
    n = int(math.ceil((b - x0) / V / cat.h))
    z, force, x = np.empty(n), np.empty(n), np.empty(n)
    for i in range(n):
        cat.set_forces(pan.force)
        cat.advance_steps(1)
        pan.advance(1, cat.contact_z, cat.contact_vz, V)
        z[i], force[i], x[i] = cat.contact_z[0], pan.force[0], cat.contact_x[0]
    return z, force, (x >= a) & (x <= b), 1.0 / cat.h


@pytest.fixture(scope="module")
def spectra():
    from orchestrator.analysis.stats import band_rms

    bands = {"0-2": (0.0, 2.0), "4-5": (3.98 * 10 ** -0.05, 5.01 * 10 ** 0.05), "7-18": (7.0, 18.0)}
    out = {}
    for label, kw in (("reference", dict(shift="none", n_spans=12)), ("classic", {}),
                      ("absorbing", dict(shift_scheme="absorbing"))):
        z, force, mask, fs = coupled(**kw)
        out[label] = {(sig, band): band_rms(y, fs, lo, hi, mask)
                      for sig, y in (("z", z), ("F", force)) for band, (lo, hi) in bands.items()}
    return out


def rel(spectra, label, key):
    return spectra[label][key] / spectra["reference"][key] - 1.0


def test_absorbing_layers_remove_the_4_5_hz_shift_artefact(spectra):
    """The paper's finding in ours: the classic shifting window over-predicts the 4-5 Hz bands
    (1/3-octave bands 4 and 5 Hz) of contact force and displacement against the same model on a
    window that needs no shift; the absorbing layers bring them back to the reference."""
    for sig in ("z", "F"):
        classic, absorbing = rel(spectra, "classic", (sig, "4-5")), rel(spectra, "absorbing", (sig, "4-5"))
        assert classic > 0.15, (sig, classic)  # the artefact is there: the classic window over-predicts
        assert abs(absorbing) < 0.5 * classic, (sig, classic, absorbing)


def test_absorbing_layers_keep_span_and_dropper_passing(spectra):
    """Span passing (0-2 Hz): the reference level within 10 % with layers, closer than the classic
    window gets; dropper passing (7-18 Hz), a local effect under the pantograph: both within 5 %."""
    c02, a02 = rel(spectra, "classic", ("F", "0-2")), rel(spectra, "absorbing", ("F", "0-2"))
    assert abs(a02) < 0.10 and abs(a02) < abs(c02), (c02, a02)
    for label in ("classic", "absorbing"):
        assert abs(rel(spectra, label, ("F", "7-18"))) < 0.05, (label, spectra[label])


# --- energy and continuity ------------------------------------------------------------------------

def test_layers_only_dissipate_and_the_shift_keeps_the_contact_wire_continuous():
    """Undamped line, constant moving force, through several shifts: with layers the energy stays
    below the classic window's (they only take energy out), and at every shift the contact wire
    height under the force jumps, beyond its local rate, by less than 1 % of its uplift (what the
    truncated basis allows, as test_modal_physics checks for the classic shift)."""
    line = c270().with_overrides(**UNDAMPED)
    peak = {}
    for scheme in ("classic", "absorbing"):
        m = ModalCatenary(ModalParameters.preset("3s-75-115", line=line, shift_scheme=scheme))
        m.set_speed(V)
        m.set_forces([150.0])
        z, uplift, shifted, e = [m.contact_z[0]], [0.0], [], []
        while m.n_shifts < 6:
            n0 = m.n_shifts
            m.advance_steps(1)
            z.append(m.contact_z[0])
            uplift.append(m.wire_displacement(m.contact_x)[0])  # z without the design (presag) height
            e.append(m.energy())
            if m.n_shifts > n0:
                shifted.append(len(z) - 1)  # z[k] is the first sample after shift
        m.advance_steps(1)
        z.append(m.contact_z[0])
        dz = np.diff(z)
        for k in shifted:
            before, across, after = dz[k - 2], dz[k - 1], dz[k]
            excess = abs(across - 0.5 * (before + after))
            assert excess < 0.01 * abs(uplift[k]), (scheme, k, excess, uplift[k])
        assert np.all(np.isfinite(e))
        peak[scheme] = max(e)
    assert peak["absorbing"] < peak["classic"]


# --- parameter rules ------------------------------------------------------------------------------

def test_no_shift_window_keeps_the_preset_density_and_refuses_a_run_that_does_not_fit():
    p = ModalParameters.preset("3s-75-115", shift="none", n_spans=12)
    assert (p.n_modes_contact, p.n_modes_messenger) == (460, 300)  # 115 and 75 per 3 spans
    assert p.min_wavelengths() == pytest.approx(ModalParameters.preset("3s-75-115").min_wavelengths())
    assert p.window_start(500.0) == 0.0 and p.lead_limit == pytest.approx(11 * L)
    m = ModalCatenary(p.with_(n_modes_contact=48, n_modes_messenger=24, x_start=10 * L))
    m.set_speed(V)
    m.advance_steps(int(0.9 * L / V / m.h))
    with pytest.raises(ModalParameterError, match="whole run must fit in the window"):
        m.advance_steps(int(0.2 * L / V / m.h))
    with pytest.raises(ModalParameterError, match="half a span"):
        ModalCatenary(p.with_(n_modes_contact=48, n_modes_messenger=24, x_start=10.0))


@pytest.mark.parametrize("kw, name, rule", [
    (dict(shift_scheme="smooth"), "shift_scheme = 'smooth'", "classic"),
    (dict(shift="none", n_spans=21), "n_spans = 21", "3 to 20 spans"),
    (dict(n_spans=8), "n_spans = 8", "only with shift 'none'"),
    (dict(shift="none", n_spans=12, shift_scheme="absorbing"), "shift_scheme = 'absorbing'", "never shifts"),
])
def test_bad_shift_parameters_name_parameter_value_and_rule(kw, name, rule):
    with pytest.raises(ModalParameterError) as e:
        ModalParameters.preset("3s-75-115", **kw)
    assert name in str(e.value) and rule in str(e.value)
