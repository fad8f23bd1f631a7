"""What the modal catenary's contact outputs mean (fmus/common/ports.py), checked against the
shared static profile (fmus.common.line.Line.static_height) and the FE catenary:

- `contact[k].z` at rest is the static profile: design height at the hangers, straight between
  them, plus the bay sag -w (s - a)(b - s) / (2 T) of the wire's own weight;
- the static dropper tensions (static_loads) are exactly the hanger balance of that profile;
- the FE's static configuration is the same profile up to its bending stiffness;
- `contact[k].vz` is the rate of change of z along the run, dz/dt + speed dz/dx.
"""

from __future__ import annotations

import numpy as np
import pytest

from fmus.catenary_fe.model import FECatenary
from fmus.common.fe.parameters import FEParameters
from fmus.catenary_modal.assembly import shapes
from fmus.catenary_modal.model import ModalCatenary, kernels
from fmus.catenary_modal.parameters import ModalParameters
from fmus.common.line import GRAVITY, preset, static_loads

V = 300 / 3.6


def lines():
    # C270 as the paper (no presag) and with a presag, so the chords between hangers are not level
    return [preset("c270"), preset("c270").with_overrides(presag=0.05), preset("en50318")]


@pytest.mark.parametrize("line", lines(), ids=lambda l: f"{l.name}-presag{l.presag:g}")
def test_static_height_is_the_hanger_chords_plus_the_bay_sag(line):
    """Design height at every hanger, and in the middle of each bay w l^2 / (8 T) below the chord
    (C270: 1.99 mm in a 6 m bay); every span the same."""
    hx, hz = line.hangers()
    L = line.span_length
    for span in (0, 3):
        np.testing.assert_allclose(line.static_height(span * L + hx[:-1]), line.design_height(hx[:-1]), atol=1e-15)
        mid = 0.5 * (hx[:-1] + hx[1:])
        chord = 0.5 * (hz[:-1] + hz[1:])
        sag = line.contact_wire.mass_per_length * GRAVITY * np.diff(hx) ** 2 / (8 * line.contact_wire.tension)
        np.testing.assert_allclose(chord - line.static_height(span * L + mid), sag, rtol=1e-12)
    if line.name == "c270" and line.presag == 0.0:
        assert line.static_height(L + 0.5 * (10.5 + 16.5)) == pytest.approx(-1.98652e-3, abs=1e-8)
    # the slope is the derivative of the height (central difference inside a bay)
    s = np.linspace(0.01, L - 0.01, 2000)
    s = s[np.min(np.abs(s[:, None] - hx[None, :]), axis=1) > 2e-4]
    e = 1e-5
    np.testing.assert_allclose(line.static_slope(s), (line.static_height(s + e) - line.static_height(s - e)) / (2 * e),
                               atol=1e-9)


@pytest.mark.parametrize("line", lines(), ids=lambda l: f"{l.name}-presag{l.presag:g}")
def test_static_dropper_tensions_balance_the_static_profile(line):
    """Vertical balance of each hanger point of the profile: the wire's tension pulls along its
    one-sided slopes, so hanger force = clamp weight + T (slope behind - slope ahead); the bay sag's
    end slopes carry the half bay weights static_loads lumps there, so its tensions are unchanged."""
    hx, _ = line.hangers()
    T, L = line.contact_wire.tension, line.span_length
    e = 1e-7
    behind = line.static_slope(hx - e)  # slope of the bay ending at the hanger
    ahead = line.static_slope(hx)  # of the bay starting there
    st = static_loads(line)
    drop = line.contact_clamp_mass * GRAVITY + T * (behind[1:-1] - ahead[1:-1])
    np.testing.assert_allclose(st.dropper, drop, rtol=1e-6)
    arm = T * (line.static_slope(L - e) - ahead[0])
    assert st.steady_arm == pytest.approx(arm, rel=1e-6)
    # and the span's weight is carried: droppers + one steady arm = wire and clamps
    assert st.dropper.sum() + st.steady_arm == pytest.approx(
        (line.contact_wire.mass_per_length * L + line.contact_clamp_mass * hx[1:-1].size) * GRAVITY, rel=1e-12)


def _modal_static_outputs(p: ModalParameters, s_points):
    """The kernel's contact outputs at rest (q = v = 0) at window coordinates s_points, speed V."""
    m = ModalCatenary(p)
    d = m.data
    n = len(s_points)
    offsets = np.asarray(s_points) + m.x_window - m.x_train
    x, z, vz = np.zeros(n), np.zeros(n), np.zeros(n)
    kernels().outputs(np.zeros(d.n), np.zeros(d.n), m.xs, V, n, offsets, d.nc, d.window_length, d.span,
                      d.hanger_x, d.hanger_z, d.bay_curvature, d.u_c, x, z, vz, np.zeros(2))
    return x, z, vz


@pytest.mark.parametrize("line", lines(), ids=lambda l: f"{l.name}-presag{l.presag:g}")
def test_modal_outputs_at_rest_are_the_static_profile(line):
    """contact z at rest = Line.static_height, contact vz = speed * its slope (the bay ahead at a
    hanger), at points over the window's central spans, hangers included."""
    p = ModalParameters.preset("5s-75-115", line=line)
    L = p.span
    hx, _ = line.hangers()
    s = np.concatenate([np.linspace(1.0 * L, 3.0 * L, 1001), L + hx, 2 * L + hx])
    x, z, vz = _modal_static_outputs(p, s)
    np.testing.assert_allclose(z, line.static_height(x), atol=1e-12)
    np.testing.assert_allclose(vz, V * line.static_slope(x), atol=1e-12)
    assert z.min() < -line.presag - 1e-3  # the bay sag is there (C270: -2 mm in every 6 m bay)


@pytest.mark.parametrize("name", ["c270", "en50318"])
def test_fe_static_configuration_is_the_static_profile_up_to_bending(name):
    """The FE's static equilibrium (tensioned Euler-Bernoulli beam, held at the design height at
    every hanger, clamp masses at the hanger nodes) against Line.static_height at 20 points a metre.

    The beam's bending stiffness rounds the string's kink at each hanger over lc = sqrt(EJ / T)
    (8 cm on C270): at a hanger with slope jump J = w (l_behind + l_ahead) / (2 T) the wire lies
    higher by (lc J / 2) (1 - exp(-|s - hanger| / lc)), so the middle of a bay [a, b] is
    lc (J_a + J_b) / 4 above the string (C270 6 m bay: 0.107 mm, 5 % of its 2 mm sag). Checked in
    the middle of every bay of the interior spans (the end spans are pinned, no kink there) to 5 %:
    the measured ratio is 1.03 (Hermite cubics of 0.25 m, three lc, do not quite resolve the
    boundary layer; 0.5 m elements give 1.28). Everywhere the FE lies above the string and by no
    more than the largest of those offsets + 5 %; the clamp masses sit at prescribed nodes and
    change only the reactions."""
    fe = FECatenary(name, FEParameters(element_length=0.25))
    line = fe.line
    L, n = line.span_length, line.n_spans
    x = np.linspace(0.0, line.length, int(20 * line.length) + 1)
    d = fe.wire_heights(x, dynamic=False) - line.static_height(x)
    hx, _ = line.hangers()
    bays = np.diff(hx)
    lc = np.sqrt(line.contact_wire.bending_stiffness / line.contact_wire.tension)
    q_t = line.bay_curvature
    jump_behind = np.concatenate(([bays[0] + bays[-1]], bays[:-1] + bays[1:])) * q_t / 2  # at hangers 0..nh-2
    jump_ahead = np.concatenate((bays[:-1] + bays[1:], [bays[0] + bays[-1]])) * q_t / 2  # at hangers 1..nh-1
    offset = lc * (jump_behind + jump_ahead) / 4
    for span in range(1, n - 1):
        mid = span * L + 0.5 * (hx[:-1] + hx[1:])
        dm = fe.wire_heights(mid, dynamic=False) - line.static_height(mid)
        np.testing.assert_allclose(dm, offset, rtol=0.05)
    assert d.min() > -1e-9
    assert d.max() < 1.05 * offset.max()
    sag = q_t * bays.max() ** 2 / 8
    assert offset.max() < 0.07 * sag  # the bending correction is small against the sag it corrects


def _run(h: float, duration: float):
    """Contact z, vz, x and the shift count after each step of a run at 300 km/h under a varying force."""
    m = ModalCatenary(ModalParameters.preset("3s-75-115", step=h))
    m.set_speed(V)
    n = int(round(duration / h))
    out = np.empty((n, 4))
    d = m.data
    vmat = np.empty(n)
    for i in range(n):
        m.set_forces([150.0 + 30.0 * np.sin(2 * np.pi * 1.5 * i * h)])
        m.advance_steps(1)
        out[i] = m.contact_z[0], m.contact_vz[0], m.contact_x[0], m.n_shifts
        vmat[i] = shapes(d.nc, m.contact_x[0] - m.x_window, d.window_length)[0] @ m.v[: d.nc]
    return out, vmat, m.params.line


def test_contact_vz_is_the_rate_of_the_contact_height_along_the_run():
    """(z(t + h) - z(t)) / h = vz to O(h) (the error halves with the step), over steps that cross
    no hanger (where the static slope jumps) and no shift; the material velocity dw/dt alone, the
    old output, misses speed * dz/dx (the slope of the static sag and of the dynamic field)."""
    errs = {}
    for h in (5e-4, 2.5e-4):
        out, vmat, line = _run(h, 0.6)
        z, vz, x, shifts = out.T
        hx, _ = line.hangers()
        r0, r1 = x[:-1] % line.span_length, x[1:] % line.span_length
        ok = ((np.searchsorted(hx, r0, side="right") == np.searchsorted(hx, r1, side="right"))
              & (np.diff(shifts) == 0) & (r1 > r0))
        assert ok.mean() > 0.98
        rate = np.diff(z) / h
        errs[h] = np.abs(rate - 0.5 * (vz[1:] + vz[:-1]))[ok].max()
        scale = np.abs(vz).max()
        assert errs[h] < 0.05 * scale, (h, errs[h], scale)
        material = np.abs(rate - vmat[1:])[ok].max()
        assert material > 5 * errs[h], (h, material, errs[h])
    assert errs[5e-4] / errs[2.5e-4] == pytest.approx(2.0, rel=0.1), errs
