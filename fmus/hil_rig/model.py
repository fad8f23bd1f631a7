"""The virtual HIL rig as plain Python: converters, actuators, load cells, slider, safety, compensation.

One `HilRig.sample(...)` is one sample period T = 1 / sample_rate of the real-time board, from
t_k to t_k+1, per strip s:

1. Command: the catenary's wire height z (and rate vz) with the compensation
   u = z + L[a1 vz + a2 az] (az the backward difference of vz over one sample; L a second-order
   low-pass at inverse_rolloff times the nominal servo frequency when the inverse is on, its lag
   taken out of a2, so that the inverse's gain stays bounded up to the Nyquist frequency), where
   predictor over the loop delay T_l (RigParameters.loop_delay: d T + tau - T/2 against the ideal
   coupling) (exp(s T_l) to second order): a1 += T_l, a2 += T_l^2 / 2;
   inverse of the nominal servo (1 / G_nom to second order, within its bandwidth):
   a1 += 2 zeta / w_n, a2 += 1 / w_n^2; both: the product of the two series to second order.
   During `ramp_time` the command blends from the static height: u = z_0 + r(t) (u - z_0), r a
   smooth step. D/A: quantised, held over the sample (zero-order hold).
2. Actuator: the held command through the transport delay and the closed-loop servo
   x'' = w_n^2 (u(t - tau) - x) - 2 zeta w_n x', stepped exactly (matrix exponential of the
   zero-order-hold input) at T / servo_substeps; the rod speed saturates at velocity_limit.
3. A/D at t_k+1: the load cell carries F_lc = F_c - m_shoe a (F_c the pantograph's contact force
   on the shoe, upward, held over the sample; a the shoe's acceleration, upward: the cell
   accelerates the shoe). The converter integrates over a sample (its anti-aliasing). F_c is the
   pantograph's force of t_k, the answer to the shoe's motion up to t_k, so the reading pairs it
   with the shoe's mean acceleration over the sample that ended at t_k:
   F_c - m_shoe (v(t_k) - v(t_k-1)) / T, plus noise, quantised; contact force and inertia then
   reach the catenary with the same delay. With inertia compensation the board adds m_nom times
   that same mean acceleration, from an accelerometer on the shoe, or (inertia_from_model) from
   its nominal actuator model driven by the same commands. The force handed to the catenary at
   t_k+1 is that sample when computation_delay = 1, the one of d - 1 samples before for d.
4. Outputs at t_k+1: the contact point (the shoe) at z_c = x + F_lc / k_cell (the cell's
   resonance with the shoe, sqrt(k_cell / m_shoe), lies far above the band: quasi-static), its
   rate x', the slider's lateral position y(x_train) = A (4 |frac((x - x0) / 2L) - 1/2| - 1)
   (+A at the support x0, -A one span on), and the measured force.
5. Safety, on the rig's sensors: a stroke beyond stroke_limit, a rod saturated at its velocity
   limit for longer than saturation_time (or faster than velocity_trip where set), a
   cell force beyond force_limit, a stroke more than tracking_limit off the one the nominal servo
   model gives for the same commands, and (stability_stop) a loop the StabilityObserver finds
   running away stop the test (RigSafetyStop, with the watch, strip, time and value).

Two contact wires (an overlap; wire 2 out of reach on a single line): the shoe follows the one
surface the strip's penalty law makes of them (`two_wire_surface`, with the board's newest
contact-force estimate: the A/D sample plus the nominal shoe's inertia), and the force handed to
the catenary is split over the wires it names at that step by the same law (`split_force`); the
observer books the work on each wire. README.md, "Two contact wires", gives the reasoning.

Closed forms the tests check: `servo_response` (G(jw) e^(-jw tau)), `zoh_response`, `stagger`,
`quantise`, `rolloff_response`. `identify_servo` fits the servo from a multisine through the rig.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.linalg import expm

from ..common.numba_cache import KernelsFile
from ..common.ports import MAX_WIRE_HEIGHT, strip_values
from .parameters import IDENTIFY_PERIOD_HZ, RigParameterError, RigParameters

kernels = KernelsFile(__file__)  # the numba kernels through the per-user cache (fmus/common/numba_cache.py)


class RigSafetyStop(RuntimeError):
    """The rig's safety chain stopped the test; the message says which limit, where and when."""


# ---- closed forms ------------------------------------------------------------------------------
def servo_response(f, fn: float, zeta: float, delay: float = 0.0):
    """Complex response of the closed-loop servo with transport delay at frequency f (Hz)."""
    w = 2 * np.pi * np.asarray(f, dtype=float)
    wn = 2 * np.pi * fn
    return wn * wn / (wn * wn - w * w + 2j * zeta * wn * w) * np.exp(-1j * w * delay)


def zoh_response(f, T: float):
    """Fundamental-frequency response of a zero-order hold of period T (Hz in, complex out)."""
    wT = 2 * np.pi * np.asarray(f, dtype=float) * T
    return np.where(wT == 0, 1.0, (1 - np.exp(-1j * wT)) / np.where(wT == 0, 1.0, 1j * wT))


def stagger(x, amplitude: float, span: float, x0: float = 0.0):
    """Lateral wire position (m) over the head at line position x: triangular, period two spans."""
    ph = np.mod((np.asarray(x, dtype=float) - x0) / (2 * span), 1.0)
    return amplitude * (4 * np.abs(ph - 0.5) - 1)


def quantise(value: float, bits: int, full_scale: float) -> float:
    """A converter of `bits` over +-full_scale: rounded to its step 2 FS / 2^bits and clipped; bits 0 = ideal."""
    if bits == 0:
        return value
    q = 2.0 * full_scale / (1 << bits)
    v = round(value / q) * q
    return min(max(v, -full_scale), full_scale - q)


ROLLOFF_DAMPING = 0.7


ROLLOFF_MAX = 0.4  # of the sample rate: the bilinear low-pass's corner stays clear of the Nyquist frequency


def rolloff_frequency(p: RigParameters) -> float:
    """Corner (Hz) of the low-pass on the actuator inverse's correction; 0 when there is none.

    inverse_rolloff times the nominal servo frequency with the inertia compensation on; without
    it at most the servo's own frequency: the shoe's uncompensated inertia, fed to the catenary
    one and a half samples late, closes a loop with the contact wire near 220 Hz on the default
    scenario, which a command wider than the servo drives unstable (the inverse alone rolled off
    at 8 times the servo frequency oscillates there, held by the valve's velocity limit, the
    interface generating 3.4 times the work through it; at 1 times it runs, generating 0.3 %).
    The bilinear low-pass has its zero at the Nyquist frequency, so the command's gain stays
    bounded there."""
    if not p.inverse or p.inverse_rolloff <= 0:
        return 0.0
    factor = p.inverse_rolloff if p.inertia_compensation else min(p.inverse_rolloff, 1.0)
    return min(factor * p.nominal("frequency"), ROLLOFF_MAX * p.sample_rate)


def quantise_array(values: np.ndarray, bits: int, full_scale: float) -> np.ndarray:
    """`quantise` of every value."""
    if bits == 0:
        return np.asarray(values, dtype=float).copy()
    q = 2.0 * full_scale / (1 << bits)
    return np.clip(np.round(np.asarray(values, dtype=float) / q) * q, -full_scale, full_scale - q)


def compensation_gains(p: RigParameters) -> tuple[float, float]:
    """(a1, a2) of the command u = z + L[a1 vz + a2 az] for the switched-on compensation, L the
    roll-off (rolloff_frequency; 1 without): the product P(s) I(s) of predictor and inverse to
    second order, with L's own low-frequency lag 2 zeta_r / w_r taken out of the s^2 term so that
    1 + L (a1 s + a2 s^2) = P I + O(s^3)."""
    T = p.loop_delay() if p.predictor else 0.0
    if p.inverse:
        wn = 2 * math.pi * p.nominal("frequency")
        b1, b2 = 2 * p.nominal("damping") / wn, 1 / wn ** 2
    else:
        b1 = b2 = 0.0
    # (1 + T s + T^2 s^2 / 2)(1 + b1 s + b2 s^2) to second order
    a1, a2 = T + b1, T * T / 2 + T * b1 + b2
    fr = rolloff_frequency(p)
    if fr > 0:
        a2 += a1 * 2 * ROLLOFF_DAMPING / (2 * math.pi * fr)
    return a1, a2


def biquad_lowpass(fc: float, zeta: float, T: float) -> tuple[np.ndarray, np.ndarray]:
    """(b, a) of w_c^2 / (s^2 + 2 zeta w_c s + w_c^2) by the bilinear transform prewarped at fc
    (a[0] = 1): its phase matches the continuous filter's to second order in w T."""
    wc = 2.0 / T * math.tan(math.pi * fc * T)
    k = 2.0 / T
    a0 = k * k + 2 * zeta * wc * k + wc * wc
    b = np.array([wc * wc, 2 * wc * wc, wc * wc]) / a0
    a = np.array([1.0, (2 * wc * wc - 2 * k * k) / a0, (k * k - 2 * zeta * wc * k + wc * wc) / a0])
    return b, a


def rolloff_response(f, fc: float, zeta: float, T: float):
    """Frequency response of biquad_lowpass at f (Hz)."""
    b, a = biquad_lowpass(fc, zeta, T)
    zi = np.exp(-2j * np.pi * np.asarray(f, dtype=float) * T)
    return (b[0] + b[1] * zi + b[2] * zi * zi) / (a[0] + a[1] * zi + a[2] * zi * zi)


# ---- two contact wires ---------------------------------------------------------------------------
def two_wire_surface(z1: float, vz1: float, z2: float, vz2: float, force: float, k: float) -> tuple[float, float]:
    """(height, rate) of the one surface a strip pressing with `force` (N) meets on wires at z1 and
    z2 (m) under the penalty law force_i = k (z_strip - z_i) where positive: the lower wire while
    force / k <= |z2 - z1| (the strip reaches only it); else the strip rests at z_strip = (force / k
    + z1 + z2) / 2 on both, and the single surface giving it that height under the same law is
    z_strip - force / k = (z1 + z2) / 2 - force / (2 k), moving at (vz1 + vz2) / 2."""
    if force / k > abs(z2 - z1):
        return 0.5 * (z1 + z2) - 0.5 * force / k, 0.5 * (vz1 + vz2)
    return (z1, vz1) if z1 <= z2 else (z2, vz2)


def split_force(force: float, z1: float, z2: float, k: float) -> tuple[float, float]:
    """(on wire 1, on wire 2) of a strip's total `force` (N) on wires at z1 and z2 (m) by the penalty
    law force_i = k (z_strip - z_i) where positive, z_strip where the two sum to `force`: all on the
    lower wire while force / k <= |z2 - z1|, else (force + k (z2 - z1)) / 2 and (force - k (z2 - z1)) / 2."""
    d = z2 - z1
    if force / k > abs(d):
        f2 = 0.5 * (force - k * d)
        return force - f2, f2
    return (force, 0.0) if d >= 0 else (0.0, force)


# ---- actuator ----------------------------------------------------------------------------------
class Actuators:
    """n servo actuators in stroke control, stepped exactly at h with the command held over each step."""

    def __init__(self, n: int, fn: float, zeta: float, h: float, delay_steps: int, v_max: float = math.inf):
        wn = 2 * math.pi * fn
        M = np.zeros((3, 3))
        M[0, 1] = 1.0
        M[1, 0], M[1, 1], M[1, 2] = -wn * wn, -2 * zeta * wn, wn * wn
        E = expm(M * h)
        self.p00, self.p01, self.p10, self.p11 = E[0, 0], E[0, 1], E[1, 0], E[1, 1]
        self.g0, self.g1 = E[0, 2], E[1, 2]
        self.wn2, self.c = wn * wn, 2 * zeta * wn
        self.h, self.v_max, self.nd = h, v_max, int(delay_steps)
        self.x, self.v = np.zeros(n), np.zeros(n)
        self.line = np.zeros((n, self.nd + 1))  # ring buffer of the commands entering the delay
        self.pos = 0

    def rest(self, s: int, z: float) -> None:
        self.x[s], self.v[s] = z, 0.0
        self.line[s, :] = z

    def acting(self, s: int) -> float:
        """The command reaching the servo now (the one that entered the delay nd steps ago)."""
        return self.line[s, (self.pos + 1) % (self.nd + 1)] if self.nd else self.line[s, self.pos]

    def acceleration(self, s: int) -> float:
        return self.wn2 * (self.acting(s) - self.x[s]) - self.c * self.v[s]

    def advance(self, u: np.ndarray, n_steps: int, record: list | None = None) -> None:
        """n_steps of h with the commands u (per actuator) entering the delay line."""
        u = np.asarray(u, dtype=float)
        if record is None:
            self.pos = kernels().servo_advance(self.x, self.v, self.line, self.pos, u, int(n_steps), self.p00,
                                               self.p01, self.p10, self.p11, self.g0, self.g1, self.h,
                                               self.v_max, self.nd)
            return
        for _ in range(n_steps):
            self.advance(u, 1)
            record.append(self.x.copy())

    def state(self) -> dict:
        return {"x": self.x.copy(), "v": self.v.copy(), "line": self.line.copy(), "pos": self.pos}

    def set_state(self, st: dict) -> None:
        self.x[:], self.v[:], self.line[:] = st["x"], st["v"], st["line"]
        self.pos = int(st["pos"])


# ---- identification of the actuator -------------------------------------------------------------
@dataclass(frozen=True)
class Identified:
    """The servo identified from a multisine through one actuator: values and standard deviations."""
    frequency: float
    damping: float
    delay: float
    frequency_std: float
    damping_std: float
    delay_std: float
    lines: int
    residual: float  # r.m.s. of |H_measured - H_fitted| over the lines

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("frequency", "damping", "delay", "frequency_std", "damping_std",
                                              "delay_std", "lines", "residual")}


def multisine(p: RigParameters) -> tuple[np.ndarray, np.ndarray]:
    """The identification's command: log-spaced lines on the 1 / IDENTIFY_PERIOD_HZ grid from 2 Hz
    to a quarter of the sample rate, Schroeder phases, scaled to identify_amplitude peak stroke and
    at most half the velocity limit (sample to sample); (u per sample over identify_time, lines Hz)."""
    fs = p.sample_rate
    n_per = int(round(fs / IDENTIFY_PERIOD_HZ))
    top = int(0.25 * fs / IDENTIFY_PERIOD_HZ)
    bins = np.unique(np.round(np.geomspace(2, top, 40)).astype(int))
    f = bins * IDENTIFY_PERIOD_HZ
    t = np.arange(n_per) / fs
    ph = -np.pi * np.arange(1, bins.size + 1) ** 2 / bins.size
    one = np.sin(2 * np.pi * f[:, None] * t[None, :] + ph[:, None]).sum(axis=0)
    scale = p.identify_amplitude / np.max(np.abs(one))
    v_peak = np.max(np.abs(np.diff(np.append(one, one[0])))) * fs * scale
    scale *= min(1.0, 0.5 * p.velocity_limit / v_peak)
    n_periods = int(p.identify_time * IDENTIFY_PERIOD_HZ)
    return np.tile(one * scale, n_periods), f


def identify_servo(p: RigParameters) -> Identified:
    """Drive one actuator of the rig (the actual servo, not the compensation's model) with the
    multisine through the D/A, read its stroke through the stroke sensor (quantised like the D/A),
    average the measured periods after the first, and fit G(jw) e^(-jw tau) ZOH(jw) in (f_n, zeta,
    tau) by least squares on the complex response at the lines (scipy.optimize.least_squares,
    starting from the compensation's model). Standard deviations from the residual and the
    Jacobian: s^2 (J^T J)^-1."""
    from scipy.optimize import least_squares
    u, f = multisine(p)
    T = p.sample_period
    act = Actuators(1, p.actuator_frequency, p.actuator_damping, p.servo_step, p.delay_substeps, p.velocity_limit)
    act.rest(0, 0.0)
    cmd = quantise_array(u, p.stroke_bits, p.stroke_full_scale)
    x = np.empty(u.size)
    act.pos = kernels().servo_drive(act.x, act.v, act.line, act.pos, cmd, p.servo_substeps, act.p00, act.p01,
                                    act.p10, act.p11, act.g0, act.g1, act.h, act.v_max, act.nd, x)
    x = quantise_array(x, p.stroke_bits, p.stroke_full_scale)
    n_per = int(round(p.sample_rate / IDENTIFY_PERIOD_HZ))
    n_periods = u.size // n_per
    xs = x[n_per:n_periods * n_per].reshape(n_periods - 1, n_per).mean(axis=0)
    us = cmd[n_per:n_periods * n_per].reshape(n_periods - 1, n_per).mean(axis=0)
    bins = np.round(f / IDENTIFY_PERIOD_HZ).astype(int)
    # x[i] is the stroke at t_(i+1): one sample after the command u[i] set at t_i
    H = np.fft.rfft(xs)[bins] / np.fft.rfft(us)[bins] * np.exp(-2j * np.pi * f * T)
    zoh = zoh_response(f, T)

    def resid(th):
        e = H - servo_response(f, th[0], th[1], th[2]) * zoh
        return np.concatenate([e.real, e.imag])

    x0 = [p.nominal("frequency"), p.nominal("damping"), min(p.nominal("delay"), 0.04)]
    fit = least_squares(resid, x0, bounds=([0.05, 0.01, 0.0], [0.5 * p.sample_rate, 5.0, 0.05]), x_scale=[10, 0.1, 1e-4])
    r = fit.fun
    dof = max(r.size - 3, 1)
    s2 = float(r @ r) / dof
    try:
        cov = np.linalg.inv(fit.jac.T @ fit.jac) * s2
        sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    except np.linalg.LinAlgError:
        sd = np.full(3, np.inf)
    return Identified(float(fit.x[0]), float(fit.x[1]), float(fit.x[2]), float(sd[0]), float(sd[1]), float(sd[2]),
                      int(f.size), float(np.sqrt(np.mean(np.abs(H - servo_response(f, *fit.x) * zoh) ** 2))))


# ---- loop stability ----------------------------------------------------------------------------
class StabilityObserver:
    """Energy (passivity) observer of the virtual-real interface and the growth of the response.

    Per sample and strip it books the work the pantograph did on the shoe, W_real += F_c dz_c (its
    force held over the sample times the shoe's displacement), and the work the rig did on the
    catenary, W_virtual += F_cat dz_w (the force the catenary held over its step times the wire's
    displacement): an interface that is energy-consistent has W_virtual = W_real; W_virtual -
    W_real > 0 is energy the rig's lags generate. Per window of observer_window it keeps the
    energy generated, the gross work through the port (sum of |F_c dz_c|), the r.m.s. of the
    contact force about its window mean (the response), the share of samples without contact and
    the share with a rod at its velocity limit.

    The loop runs away (`verdict`) when, in each of GROW_WINDOWS windows in a row, the interface
    generates energy (more than ACTIVE_SHARE of the gross work) while the response grows by
    GROWTH per window; or when it goes on generating energy while the contact is lost, or a rod is
    held at its velocity limit, in LOSS_WINDOWS windows in a row (the run-away held by the loss of
    contact or by the valve).
    """

    # On the default scenario the stable uncompensated rig's windows generate between -13 % and +8 %
    # of the gross work, the compensated rig's within +-2 %; the loop that runs away (servo 40 Hz,
    # 1 ms delay) 8-59 %, mostly over 20 %, with contact lost in most windows.
    GROW_WINDOWS = 3
    GROWTH = 1.25
    ACTIVE_SHARE = 0.15
    LOSS_WINDOWS = 3
    LOSS_SHARE = 0.01

    def __init__(self, n: int, T: float, window: float):
        self.n_win = max(int(round(window / T)), 1)
        self.w_real, self.w_virtual = np.zeros(n), np.zeros(n)
        # the last windows, oldest first: (generated J, gross J, response N, loss share); nw: windows closed
        self.win = np.zeros((max(self.GROW_WINDOWS + 1, self.LOSS_WINDOWS), 5))
        self.nw = 0
        self._reset_window()
        self.reason = ""

    def _reset_window(self):
        self.i, self.gen, self.gross, self.fsum, self.f2sum, self.nloss, self.nsat = 0, 0.0, 0.0, 0.0, 0.0, 0, 0

    def book(self, f_c: np.ndarray, dz_c: np.ndarray, f_cat: np.ndarray, dz_w: np.ndarray,
             saturated: bool = False, f_cat2: np.ndarray | None = None, dz_w2: np.ndarray | None = None) -> None:
        """One sample; `f_cat2`, `dz_w2`: the force held on the second wire and its displacement."""
        wr = f_c * dz_c
        wv = f_cat * dz_w if f_cat2 is None else f_cat * dz_w + f_cat2 * dz_w2
        self.w_real += wr
        self.w_virtual += wv
        self.gen += float(np.sum(wv - wr))
        self.gross += float(np.sum(np.abs(wr)))
        ft = float(np.sum(f_c))
        self.fsum += ft
        self.f2sum += ft * ft
        self.nloss += int(ft <= 0.0)
        self.nsat += int(saturated)
        self.i += 1
        if self.i == self.n_win:
            m = self.fsum / self.i
            self.win[:-1] = self.win[1:]
            self.win[-1] = (self.gen, self.gross, math.sqrt(max(self.f2sum / self.i - m * m, 0.0)), self.nloss / self.i,
                            self.nsat / self.i)
            self.nw += 1
            self._reset_window()
            if not self.reason:
                self.reason = self.verdict()

    def verdict(self) -> str:
        """Why the loop is running away ('' while it is not), from the last windows."""
        w = [tuple(r) for r in self.win[len(self.win) - min(self.nw, len(self.win)):]]
        n = self.GROW_WINDOWS
        if len(w) > n:
            last = w[-n - 1:]
            active = all(g > self.ACTIVE_SHARE * max(gr, 1e-30) for g, gr, *_ in last[1:])
            growth = [b[2] / max(a[2], 1e-30) for a, b in zip(last[:-1], last[1:])]
            if active and min(growth) > self.GROWTH:
                return (f"the loop runs away: the contact force's oscillation grew {last[-1][2] / max(last[0][2], 1e-30):.3g}"
                        f" times over {n} windows while the interface generated "
                        f"{sum(g for g, *_ in last[1:]):.3g} J")
        m = self.LOSS_WINDOWS
        if len(w) >= m:
            last = w[-m:]
            active = all(g > self.ACTIVE_SHARE * max(gr, 1e-30) for g, gr, *_ in last)
            share = f"{100 * sum(g for g, *_ in last) / max(sum(r[1] for r in last), 1e-30):.3g} % of the work through it"
            if active and all(r[3] > self.LOSS_SHARE for r in last):
                return (f"the loop runs away, held by loss of contact: contact lost in {100 * np.mean([r[3] for r in last]):.3g} %"
                        f" of {m} windows in a row while the interface generated {sum(g for g, *_ in last):.3g} J ({share})")
            if active and all(r[4] > self.LOSS_SHARE for r in last):
                return (f"the loop runs away, held by the valve: a rod at its velocity limit in "
                        f"{100 * np.mean([r[4] for r in last]):.3g} % of {m} windows in a row while the interface "
                        f"generated {sum(g for g, *_ in last):.3g} J ({share})")
        return ""

    def state(self) -> dict:
        return {"obs_w_real": self.w_real.copy(), "obs_w_virtual": self.w_virtual.copy(), "obs_win": self.win.copy(),
                "obs_acc": np.array([self.gen, self.gross, self.fsum, self.f2sum]), "obs_i": self.i,
                "obs_nloss": self.nloss, "obs_nsat": self.nsat, "obs_nw": self.nw}

    def set_state(self, st: dict) -> None:
        self.w_real[:], self.w_virtual[:] = st["obs_w_real"], st["obs_w_virtual"]
        self.win[:] = st["obs_win"]
        self.gen, self.gross, self.fsum, self.f2sum = (float(v) for v in st["obs_acc"])
        self.i, self.nloss, self.nsat, self.nw = int(st["obs_i"]), int(st["obs_nloss"]), int(st["obs_nsat"]), int(st["obs_nw"])
        self.reason = ""


# ---- the rig -----------------------------------------------------------------------------------
class HilRig:
    """The rig between a catenary (z, vz in; measured force out) and a pantograph (force in; stroke out)."""

    def __init__(self, params: RigParameters, z_wire, vz_wire, force, x_train: float = 0.0, z_wire2=None,
                 vz_wire2=None):
        kernels()  # compiled or loaded from the cache here, not in the first sample
        self.identified = None
        if params.identify:
            self.identified = identify_servo(params)
            params = replace(params, nominal_frequency=self.identified.frequency,
                             nominal_damping=self.identified.damping, nominal_delay=self.identified.delay)
        self.p = p = params
        n = p.n_strips
        self.ns = n
        self.T = p.sample_period
        self.act = Actuators(n, p.actuator_frequency, p.actuator_damping, p.servo_step, p.delay_substeps,
                             p.velocity_limit)
        nd_nom = p.nominal("delay") / p.servo_step
        if self.identified is None and abs(nd_nom - round(nd_nom)) > 1e-6:
            raise RigParameterError(f"rig: nominal_delay = {p.nominal('delay')!r} must be a whole number of servo "
                                    f"steps ({p.servo_step:.6g} s)")
        # an identified delay: the nominal model's delay line holds the nearest whole servo step
        self.nom = Actuators(n, p.nominal("frequency"), p.nominal("damping"), p.servo_step, int(round(nd_nom)),
                             p.velocity_limit)
        self.a1, self.a2 = compensation_gains(p)
        fr = rolloff_frequency(p)
        self.lp = biquad_lowpass(fr, ROLLOFF_DAMPING, self.T) if fr > 0 else None
        self.m_nom = p.nominal("shoe_mass") if p.inertia_compensation else 0.0
        self.rng = np.random.default_rng(p.noise_seed)
        self.u = np.zeros(n)
        self.f_c = np.zeros(n)
        if p.start_force is not None:
            force = [p.start_force] * n
        self.reset(z_wire, vz_wire, force, x_train, z_wire2, vz_wire2)

    def _arr(self, name, values) -> np.ndarray:
        return strip_values(f"rig: {name}", values, self.ns, RigParameterError)

    def _wire2(self, z_wire2, vz_wire2) -> tuple[np.ndarray, np.ndarray]:
        """The second wire per strip (None: out of reach, at rest)."""
        z2 = np.full(self.ns, MAX_WIRE_HEIGHT) if z_wire2 is None else self._arr("z_wire2", z_wire2)
        return z2, np.zeros(self.ns) if vz_wire2 is None else self._arr("vz_wire2", vz_wire2)

    def reset(self, z_wire, vz_wire, force, x_train: float = 0.0, z_wire2=None, vz_wire2=None) -> None:
        """Static state: each shoe at rest at the surface its wires make (two_wire_surface; the wire
        where the strip reaches one), its cell carrying `force`, split over the wires by split_force."""
        zw1, vz1, f = self._arr("z_wire", z_wire), self._arr("vz_wire", vz_wire), self._arr("force", force)
        zw2, vz2 = self._wire2(z_wire2, vz_wire2)
        k = self.p.contact_stiffness
        surf = [two_wire_surface(zw1[s], vz1[s], zw2[s], vz2[s], f[s], k) for s in range(self.ns)]
        zw, vz = np.array([a for a, _ in surf]), np.array([b for _, b in surf])
        self.z0 = zw.copy()
        kc = self.p.load_cell_stiffness
        for s in range(self.ns):
            self.act.rest(s, zw[s] - f[s] / kc)
            self.nom.rest(s, zw[s] - f[s] / kc)
        self.u[:] = zw - f / kc
        self.z_off = f / kc  # cell deflection at rest, carried by the command's reference
        self.vz_prev = vz.copy()  # the rate of the surface the shoe follows
        self.z_prev, self.z2_prev = zw1.copy(), zw2.copy()  # the wires, for the split and the observer
        self.v_prev, self.vn_prev = np.zeros(self.ns), np.zeros(self.ns)
        self.a_prev, self.an_prev = np.zeros(self.ns), np.zeros(self.ns)
        self.lp_in, self.lp_out = np.zeros((self.ns, 2)), np.zeros((self.ns, 2))  # roll-off's last two in / out
        self.f_c[:] = f
        self.saturated = np.zeros(self.ns, dtype=np.int64)  # samples in a row at the velocity limit
        self.f_lc = f.copy()
        d = self.p.computation_delay
        self.pipe = np.tile(f, (d, 1))  # A/D samples waiting for the catenary, oldest first
        self.f_est = f.copy()
        self.f_out, self.f_out2 = np.empty(self.ns), np.empty(self.ns)
        for s in range(self.ns):
            self.f_out[s], self.f_out2[s] = split_force(float(f[s]), zw1[s], zw2[s], k)
        self.zc_prev = self.z_contact
        self.obs = StabilityObserver(self.ns, self.T, self.p.observer_window)
        self.x_train = float(x_train)
        self.k = 0
        self.time = 0.0

    # ---- one sample ---------------------------------------------------------------------------
    def _adc(self, f_c: np.ndarray) -> np.ndarray:
        """A/D of the cells. The contact force held over the sample is the pantograph's of t_k, which
        it gave for the shoe's motion up to t_k: the converter pairs it with the shoe's mean
        acceleration over the sample that ended at t_k (from the shoe's velocities), so that the
        inertia term reaches the catenary with the same computation delay as the contact force. The
        board's contact-force estimate for the two-wire surface (`f_est`) always adds the nominal
        shoe's inertia back: the raw cell would close a loop of gain m_shoe w_n^2 / (2 k) through the
        surface (3.8 on the defaults)."""
        p, T, out = self.p, self.T, np.empty(self.ns)
        m_est = p.nominal("shoe_mass")
        for s in range(self.ns):
            a = (self.act.v[s] - self.v_prev[s]) / T
            a_nom = (self.nom.v[s] - self.vn_prev[s]) / T
            self.v_prev[s], self.vn_prev[s] = self.act.v[s], self.nom.v[s]
            self.f_lc[s] = f_c[s] - p.shoe_mass * a  # the cell now (its deflection places the shoe)
            meas = f_c[s] - p.shoe_mass * self.a_prev[s]
            meas += p.force_noise * self.rng.standard_normal() if p.force_noise > 0 else 0.0
            meas = quantise(meas, p.force_bits, p.force_full_scale)
            a_board = self.an_prev[s] if p.inertia_from_model else self.a_prev[s]
            out[s] = meas + self.m_nom * a_board
            self.f_est[s] = meas + m_est * a_board
            self.a_prev[s], self.an_prev[s] = a, a_nom
        return out

    def ramp(self, t: float) -> float:
        """Blend factor of the command: a smooth step from 0 at t = 0 to 1 at ramp_time."""
        if t >= self.p.ramp_time:
            return 1.0
        r = t / self.p.ramp_time
        return r * r * (3 - 2 * r)

    def _rolled_off(self, s: int, c: float) -> float:
        if self.lp is None:
            return c
        (b0, b1, b2), (_, a1, a2) = self.lp
        xi, yo = self.lp_in[s], self.lp_out[s]
        y = b0 * c + b1 * xi[0] + b2 * xi[1] - a1 * yo[0] - a2 * yo[1]
        xi[1], xi[0] = xi[0], c
        yo[1], yo[0] = yo[0], y
        return y

    def sample(self, z_wire, vz_wire, f_contact, x_train: float, z_wire2=None, vz_wire2=None, f_contact2=None) -> None:
        """One sample; the second wire None: out of reach; `f_contact2` None: 0."""
        p, T, k = self.p, self.T, self.p.contact_stiffness
        if z_wire2 is None:
            z_wire2, vz_wire2 = self._wire2(None, None)
        f_contact2 = np.zeros(self.ns) if f_contact2 is None else f_contact2
        f_sent, f_sent2 = self.f_out.copy(), self.f_out2.copy()  # what the catenary held over the step that gave z_wire
        self.f_c[:] = np.asarray(f_contact, dtype=float) + np.asarray(f_contact2, dtype=float)  # the shoe carries both
        f_new = self.f_est.copy()  # the board's newest contact-force estimate, for the surface
        r = self.ramp(self.time)
        dz_w, dz_w2 = np.empty(self.ns), np.empty(self.ns)
        for s in range(self.ns):
            z1, z2 = float(z_wire[s]), float(z_wire2[s])
            z, vz = two_wire_surface(z1, float(vz_wire[s]), z2, float(vz_wire2[s]), float(f_new[s]), k)
            az = (vz - self.vz_prev[s]) / T
            self.vz_prev[s] = vz
            dz_w[s], dz_w2[s] = z1 - self.z_prev[s], z2 - self.z2_prev[s]
            self.z_prev[s], self.z2_prev[s] = z1, z2
            u = z + self._rolled_off(s, self.a1 * vz + self.a2 * az)
            u = self.z0[s] + r * (u - self.z0[s]) - self.z_off[s]
            self.u[s] = quantise(u, p.stroke_bits, p.stroke_full_scale)
        self.act.advance(self.u, p.servo_substeps)
        self.nom.advance(self.u, p.servo_substeps)
        self.k += 1
        self.time = self.k * T
        self.x_train = float(x_train)
        self.pipe[:-1] = self.pipe[1:]
        self.pipe[-1] = self._adc(self.f_c)
        for s in range(self.ns):  # over the wires as the catenary names them now, which it applies the forces to
            self.f_out[s], self.f_out2[s] = split_force(float(self.pipe[0, s]), self.z_prev[s], self.z2_prev[s], k)
        zc = self.z_contact
        self.obs.book(self.f_c, zc - self.zc_prev, f_sent, dz_w, bool(np.any(
            np.abs(self.act.v) >= p.velocity_limit * (1 - 1e-12))), f_sent2, dz_w2)
        self.zc_prev = zc
        self._check()

    def advance(self, n_samples: int, z_wire, vz_wire, f_contact, x_train: float, speed: float = 0.0,
                z_wire2=None, vz_wire2=None, f_contact2=None) -> None:
        """n samples with the inputs held (the train moving at `speed` for the slider); the second
        wire None: out of reach; `f_contact2` None: 0."""
        zw = self._arr("z_wire", z_wire)
        vz = self._arr("vz_wire", vz_wire)
        fc = self._arr("contact force", f_contact)
        zw2, vz2 = self._wire2(z_wire2, vz_wire2)
        fc2 = np.zeros(self.ns) if f_contact2 is None else self._arr("contact force2", f_contact2)
        for j in range(n_samples):
            t = j * self.T
            self.sample(zw + vz * t if j else zw, vz, fc, x_train + speed * (j + 1) * self.T,
                        zw2 + vz2 * t if j else zw2, vz2, fc2)

    def _check(self) -> None:
        """The safety chain on the rig's own sensors (stroke, rod speed, cell force, stroke against
        the commands' nominal stroke) and, with stability_stop, the stability observer."""
        p, t = self.p, self.time
        for s in range(self.ns):
            x, v = self.act.x[s], self.act.v[s]
            if abs(x) > p.stroke_limit:
                raise RigSafetyStop(f"rig safety stop at t = {t:.6g} s: actuator {s + 1} stroke "
                                    f"{x:+.4f} m beyond stroke_limit {p.stroke_limit:g} m")
            if p.velocity_trip is not None and abs(v) > p.velocity_trip:
                raise RigSafetyStop(f"rig safety stop at t = {t:.6g} s: actuator {s + 1} rod speed "
                                    f"{v:+.3f} m/s beyond velocity_trip {p.velocity_trip:g} m/s")
            self.saturated[s] = self.saturated[s] + 1 if abs(v) >= p.velocity_limit * (1 - 1e-12) else 0
            if self.saturated[s] * self.T > p.saturation_time:
                raise RigSafetyStop(f"rig safety stop at t = {t:.6g} s: actuator {s + 1} rod at its velocity_limit "
                                    f"{p.velocity_limit:g} m/s for {self.saturated[s] * self.T * 1e3:.3g} ms, beyond "
                                    f"saturation_time {p.saturation_time * 1e3:g} ms")
            if abs(self.f_lc[s]) > p.force_limit:
                raise RigSafetyStop(f"rig safety stop at t = {t:.6g} s: load cell {s + 1} carries "
                                    f"{self.f_lc[s]:+.1f} N, beyond force_limit {p.force_limit:g} N")
            err = x - self.nom.x[s]
            if abs(err) > p.tracking_limit:
                raise RigSafetyStop(f"rig safety stop at t = {t:.6g} s: actuator {s + 1} stroke {x:+.4f} m is "
                                    f"{err * 1e3:+.1f} mm off the stroke its commands give ({self.nom.x[s]:+.4f} m), "
                                    f"beyond tracking_limit {p.tracking_limit * 1e3:g} mm")
        if p.stability_stop and self.obs.reason:
            raise RigSafetyStop(f"rig safety stop at t = {t:.6g} s: {self.obs.reason}")

    # ---- outputs ------------------------------------------------------------------------------
    @property
    def z_contact(self) -> np.ndarray:
        return self.act.x + self.f_lc / self.p.load_cell_stiffness

    @property
    def vz_contact(self) -> np.ndarray:
        return self.act.v.copy()

    @property
    def force(self) -> np.ndarray:
        """The force handed to the catenary (N)."""
        return self.f_out.copy()

    @property
    def force2(self) -> np.ndarray:
        """The force handed to the catenary's second wire (N)."""
        return self.f_out2.copy()

    @property
    def y_contact(self) -> float:
        p = self.p
        return float(stagger(self.x_train, p.stagger_amplitude, p.span_length, p.stagger_x0))

    # ---- state --------------------------------------------------------------------------------
    def get_state(self) -> dict:
        """Everything that evolves, as {name: numpy array or float/int} (the noise generator's 128-bit
        state as four 32-bit words)."""
        st = {"k": self.k, "time": self.time, "x_train": self.x_train}
        for name in self._ARRAYS:
            st[name] = getattr(self, name).copy()
        for tag, a in (("act", self.act), ("nom", self.nom)):
            st[f"{tag}_x"], st[f"{tag}_v"], st[f"{tag}_line"] = a.x.copy(), a.v.copy(), a.line.copy()
            st[f"{tag}_pos"] = a.pos
        st.update(self.obs.state())
        g = self.rng.bit_generator.state
        st["rng"] = np.array([(g["state"]["state"] >> (32 * i)) & 0xFFFFFFFF for i in range(4)]
                             + [(g["state"]["inc"] >> (32 * i)) & 0xFFFFFFFF for i in range(4)]
                             + [g["has_uint32"], g["uinteger"]], dtype=np.int64)
        return st

    def set_state(self, st: dict) -> None:
        for name in self._ARRAYS:
            getattr(self, name)[...] = st[name]
        for tag, a in (("act", self.act), ("nom", self.nom)):
            a.x[:], a.v[:], a.line[:] = st[f"{tag}_x"], st[f"{tag}_v"], st[f"{tag}_line"]
            a.pos = int(st[f"{tag}_pos"])
        self.obs.set_state(st)
        self.k, self.time, self.x_train = int(st["k"]), float(st["time"]), float(st["x_train"])
        w = [int(v) for v in st["rng"]]
        g = self.rng.bit_generator.state
        g["state"]["state"] = sum(w[i] << (32 * i) for i in range(4))
        g["state"]["inc"] = sum(w[4 + i] << (32 * i) for i in range(4))
        g["has_uint32"], g["uinteger"] = w[8], w[9]
        self.rng.bit_generator.state = g

    _ARRAYS = ("u", "vz_prev", "z_prev", "v_prev", "vn_prev", "a_prev", "an_prev", "lp_in", "lp_out", "f_c", "f_lc",
               "f_out", "zc_prev", "z0", "z_off", "pipe", "saturated", "z2_prev", "f_out2", "f_est")
