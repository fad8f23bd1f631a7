"""Assembly of the real-time modal catenary: parameters -> the flat step data the kernel consumes.

Implements the paper's section 3.2, eq. 1-8, on the moving window of LT = n_spans * L:
- eq. 1: sine shapes phi_i(s) = sin(i pi s / LT), i = 1..Nc (contact wire) and 1..Nm (messenger);
- eq. 4: modal masses Mc = rho_c A_c LT / 2 I, Mm = rho_m A_m LT / 2 I (rho A = mass per length);
- eq. 5: registration-arm masses Mr = sum_j phi_c(jL) m_r phi_c(jL)^T at the interior supports
  (the end supports sit at nodes of every shape and contribute nothing); the same form carries an
  optional messenger-support mass on the messenger block and the dropper clamp masses of each
  wire (phi(s_d) m_clamp,d phi(s_d)^T, per dropper: fmus.common.line.Line.clamp_masses);
- eq. 6-7: modal stiffness Kc_ii = (EJ_c (i pi/LT)^4 + S_c (i pi/LT)^2) LT/2, Km likewise with Nm
  terms (the paper's eq. 7 writes Nc in the last messenger entry: a typo; Km has Nm entries);
- eq. 8: suspension stiffness Ks = sum_j phi_m(jL) k_s phi_m(jL)^T and, in the same form, the
  suspension dashpots c_s and the steady-arm stiffness/damping on the contact wire;
- proportional (Rayleigh) structural damping of the wires: C_wire = alpha M_wire + beta K_wire on
  the diagonal wire modal matrices (the lumped elements carry their own dashpots);
- droppers (Qd of eq. 2): shape rows phi_c(s_d), phi_m(s_d), static tensions T0 from
  fmus.common.line.static_loads and each dropper's stiffness from Line.dropper_k; the bilinear force itself is evaluated in the kernel;
- the static profile of the outputs (fmus.common.line.Line.static_height): the hangers of one
  span (positions, design heights) and the bay-sag curvature w / T.

Structure kept for speed: M = diag + U^T diag(m) U with U the rows of the lumped masses (supports
and clamps), so M^-1 is applied
by the Woodbury identity with a precomputed (rows x rows) core W = (diag(1/m) + U
D^-1 U^T)^-1; every lumped element (supports, droppers, contacts) is a row of shape values. The
cost of a step is then O(N (droppers + supports + contacts)), never O(N^2).

Shift forward (paper sec. 3.2, ref. [15]): the window moves one span ahead. The new field is the
old one on the overlap and zero (static equilibrium) on the entering span:
    u_new(s) = u_old(s + L) for 0 <= s <= LT - L,   u_new(s) = 0 for LT - L < s <= LT,
projected on the new window's shapes in L2 (the sine basis is orthogonal, so this is the
Fourier-sine coefficient): q_new = P q_old with
    P_ij = (2 / LT) * integral_0^(LT-L) sin(j pi (s + L) / LT) sin(i pi s / LT) ds,
in closed form below. The same P (per wire) applies to displacement and velocity at every shift.
u_old vanishes at s = LT (pinned end), so u_new is continuous; the truncation error is what the
finite basis cannot represent of the kinked field.

Absorbing end layers (shift_scheme 'absorbing', `absorbing_layers`): the pinned ends of a 3-span
window are one to two spans from the contact, and reflect back onto it the waves the pantograph
sends along both wires, with a delay that the shift makes periodic in the span (README "Shift
forward": that is the 4-5 Hz artefact). Each wire gets a viscous layer over the half span at each
end of the window (the margins no contact point enters: parameters.validate), distributed damping
    c'(x) = c0 (1 - x / l)^2,  x = distance from the window end,  0 <= x <= l = L / 2,
    c0 = 6 Z / l,  Z = sqrt(S rho A)  (the wire's characteristic impedance),
so that a wave crossing the layer loses e^-1 of its amplitude, exp(-integral c' / (2 Z) dx)
(e^-2, -17 dB, in and back out after the pinned end): LAYER_DEPTH = 1. The layer is discretised
by point dashpots at the midpoints of ceil(l / lambda_min) equal cells (lambda_min = 2 LT / N of
that wire, eq. 9: no finer than the basis resolves), each c'(x_k) times the cell length; as the
supports and droppers, each is a row of shape values, fixed in window coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from ..common.fe.static import profile_hangers
from ..common.line import static_loads
from .parameters import ModalParameters


@dataclass(frozen=True)
class StepData:
    """The flat bundle the kernel consumes (all float64 C-contiguous unless said). N = nc + nm.

    Index convention of the state q, v (N,): contact-wire coordinates 0..nc-1, messenger nc..N-1.
    """

    nc: int  # contact-wire modes
    nm: int  # messenger modes
    n_spans: int
    span: float  # m, L
    window_length: float  # m, LT
    s_shift: float  # m, window coordinate of the leading contact that triggers the shift
    m_wire: np.ndarray  # (N,) kg, diagonal wire modal masses (eq. 4)
    minv_wire: np.ndarray  # (N,) 1/kg, their inverses
    k_wire: np.ndarray  # (N,) N/m, diagonal wire modal stiffness (eq. 7)
    c_wire: np.ndarray  # (N,) N s/m, Rayleigh damping alpha m + beta k
    support_s: np.ndarray  # (ns,) m, window coordinates of the interior supports, ns = n_spans - 1
    u_c: np.ndarray  # (ns, nc) contact shapes at the supports
    u_m: np.ndarray  # (ns, nm) messenger shapes at the supports
    mass_arm: float  # kg, registration-arm mass m_r per support (eq. 5)
    k_arm: float  # N/m, steady-arm vertical stiffness on the contact wire
    c_arm: float  # N s/m, steady-arm damping
    mass_sup: float  # kg, messenger-support lumped mass
    k_sup: float  # N/m, messenger suspension stiffness k_s (eq. 8)
    c_sup: float  # N s/m, messenger suspension dashpot c_s
    mass_rows_c: np.ndarray  # (nrc, nc) contact shapes at the lumped masses: registration arms, then clamps
    mass_c: np.ndarray  # (nrc,) kg, those masses (rows of zero mass left out)
    mass_rows_m: np.ndarray  # (nrm, nm) messenger shapes at its lumped masses: supports, then clamps
    mass_m: np.ndarray  # (nrm,) kg
    w_c: np.ndarray  # (nrc, nrc) Woodbury core of the contact-wire lumped masses (eq. 5 and the clamps)
    w_m: np.ndarray  # (nrm, nrm) Woodbury core of the messenger lumped masses
    dropper_s: np.ndarray  # (nd,) m, window coordinates of the droppers, nd = n_spans * droppers per span
    pd_c: np.ndarray  # (nd, nc) contact shapes at the droppers
    pd_m: np.ndarray  # (nd, nm) messenger shapes at the droppers
    t0: np.ndarray  # (nd,) N, static dropper tension
    k_dropper: np.ndarray  # (nd,) N/m, stiffness in tension of each dropper (none in compression)
    clamp_c: np.ndarray  # (nd,) kg, contact-wire clamp mass of each dropper (in mass_rows_c, mass_c)
    clamp_m: np.ndarray  # (nd,) kg, messenger clamp mass of each dropper (in mass_rows_m, mass_m)
    shift_c: np.ndarray  # (nc, nc) shift projection of the contact-wire coordinates
    shift_m: np.ndarray  # (nm, nm) shift projection of the messenger coordinates
    hanger_x: np.ndarray  # (nh,) m, hangers of one profile period from x = 0 (Line.profile_hangers; outputs only)
    hanger_z: np.ndarray  # (nh,) m, their heights (design, plus the installation errors at the droppers)
    bay_curvature: float  # 1/m, w / T of the contact wire: static sag between hangers (Line.static_height)

    @property
    def shift_ct(self) -> np.ndarray:
        """P^T of the contact wire, C-contiguous (the numba kernel's layout), computed once."""
        return self._transposed("shift_c")

    @property
    def shift_mt(self) -> np.ndarray:
        return self._transposed("shift_m")

    def _transposed(self, name: str) -> np.ndarray:
        cache = self.__dict__.setdefault("_t_cache", {})
        a = getattr(self, name)
        if name not in cache or cache[name][0] is not a:
            cache[name] = (a, np.ascontiguousarray(a.T))
        return cache[name][1]

    @property
    def n(self) -> int:
        return self.nc + self.nm

    @property
    def n_supports(self) -> int:
        return int(self.support_s.size)

    @property
    def n_droppers(self) -> int:
        return int(self.dropper_s.size)

    def arrays(self) -> dict[str, np.ndarray]:
        return {f.name: getattr(self, f.name) for f in fields(self) if isinstance(getattr(self, f.name), np.ndarray)}


def shapes(n_modes: int, s: np.ndarray | float, window_length: float) -> np.ndarray:
    """Rows phi(s)^T of eq. 1: (len(s), n_modes) values sin(i pi s / LT), i = 1..n_modes."""
    s = np.atleast_1d(np.asarray(s, dtype=float))
    i = np.arange(1, n_modes + 1, dtype=float)
    return np.ascontiguousarray(np.sin(np.outer(s, i) * (np.pi / window_length)))


def modal_stiffness(n_modes: int, tension: float, bending_stiffness: float, window_length: float) -> np.ndarray:
    """Diagonal of eq. 7: (EJ (i pi/LT)^4 + S (i pi/LT)^2) LT / 2."""
    k = np.arange(1, n_modes + 1, dtype=float) * np.pi / window_length
    return (bending_stiffness * k**4 + tension * k**2) * window_length / 2.0


def shift_matrix(n_modes: int, window_length: float, span: float) -> np.ndarray:
    """P (n_modes x n_modes): q_new = P q_old for a window moved forward by `span` whose entering
    span starts at zero (module docstring). Closed form of the L2 projection integral."""
    LT, L = window_length, span
    A = LT - L
    i = np.arange(1, n_modes + 1, dtype=float)[:, None]  # new-mode index (rows)
    j = np.arange(1, n_modes + 1, dtype=float)[None, :]  # old-mode index (columns)
    c = j * np.pi * L / LT  # phase of the old mode at the new window's origin

    def int_cos(kk, phase):
        # integral_0^A cos(kk s + phase) ds, kk may vanish
        out = np.empty(np.broadcast(kk, phase).shape)
        kk, phase = np.broadcast_arrays(kk, phase)
        small = np.abs(kk) < 1e-14
        out[small] = A * np.cos(phase[small])
        ks = kk[~small]
        out[~small] = (np.sin(ks * A + phase[~small]) - np.sin(phase[~small])) / ks
        return out

    diff = (j - i) * np.pi / LT
    summ = (j + i) * np.pi / LT
    integral = 0.5 * (int_cos(diff, c) - int_cos(summ, c))
    return np.ascontiguousarray(2.0 / LT * integral)


# absorbing end layers ('absorbing' scheme): length in spans (the contact-free margin) and depth
# (one-way amplitude attenuation exponent)
LAYER_SPANS = 0.5
LAYER_DEPTH = 1.0


@dataclass(frozen=True)
class Layers:
    """Point dashpots of the absorbing end layers: rows of shape values and coefficients (N s/m)."""

    rows_c: np.ndarray  # (nac, nc) contact-wire shapes at the dashpots
    coef_c: np.ndarray  # (nac,)
    rows_m: np.ndarray  # (nam, nm)
    coef_m: np.ndarray  # (nam,)
    s_c: np.ndarray  # (nac,) window coordinates (m)
    s_m: np.ndarray  # (nam,)

    def damping_rate_max(self, data: "StepData") -> float:
        """Upper bound (1/s) of the largest eigenvalue of M^-1 C_layers: that of D^-1 C_layers
        (M >= D, the wire modal masses), from the small dashpot-space matrix of each wire."""
        rate = 0.0
        for rows, coef, minv in ((self.rows_c, self.coef_c, data.minv_wire[: data.nc]),
                                 (self.rows_m, self.coef_m, data.minv_wire[data.nc:])):
            if coef.size:
                sc = np.sqrt(coef)
                g = (rows * minv[None, :]) @ rows.T
                rate = max(rate, float(np.linalg.eigvalsh(sc[:, None] * g * sc[None, :])[-1]))
        return rate


def absorbing_layers(data: "StepData", line, spans: float = LAYER_SPANS, depth: float = LAYER_DEPTH) -> Layers:
    """The absorbing end layers of the window (module docstring) for both wires of `line`."""
    LT = data.window_length
    ell = spans * data.span
    out = {}
    for key, wire, n in (("c", line.contact_wire, data.nc), ("m", line.messenger, data.nm)):
        z = float(np.sqrt(wire.tension * wire.mass_per_length))
        c0 = 2.0 * depth * z / (ell / 3.0)  # integral_0^l c0 (1 - x/l)^2 dx = c0 l / 3 = 2 depth Z
        cells = int(np.ceil(ell / (2.0 * LT / n) - 1e-9))
        x = ell * (np.arange(cells) + 0.5) / cells
        c = c0 * (1.0 - x / ell) ** 2 * (ell / cells)
        s = np.concatenate([x, LT - x])
        out["rows_" + key] = shapes(n, s, LT)
        out["coef_" + key] = np.ascontiguousarray(np.concatenate([c, c]))
        out["s_" + key] = s
    return Layers(**out)


def _woodbury_core(u: np.ndarray, minv: np.ndarray, mass: np.ndarray) -> np.ndarray:
    """W = (diag(1/m) + U D^-1 U^T)^-1 written as (I + diag(m) G)^-1 diag(m), G = U D^-1 U^T, so that
    a row of zero mass is harmless (the rows given here all carry mass)."""
    nr = u.shape[0]
    if nr == 0:
        return np.zeros((0, 0))
    g = (u * minv[None, :]) @ u.T
    w = np.linalg.solve(np.eye(nr) + mass[:, None] * g, np.diag(mass))
    return np.ascontiguousarray(0.5 * (w + w.T))


def _mass_rows(rows: list[np.ndarray], masses: list[np.ndarray], n: int) -> tuple[np.ndarray, np.ndarray]:
    """The rows of shape values that carry a lumped mass, and the masses (zero-mass rows left out)."""
    u = np.vstack(rows) if rows else np.zeros((0, n))
    m = np.concatenate(masses) if masses else np.zeros(0)
    keep = m > 0
    return np.ascontiguousarray(u[keep]), np.ascontiguousarray(m[keep])


def assemble(p: ModalParameters) -> StepData:
    """Step data of the modal catenary described by `p` (eq. 1-8)."""
    line = p.line
    nc, nm, LT, L = p.n_modes_contact, p.n_modes_messenger, p.window_length, p.span
    cw, mw = line.contact_wire, line.messenger

    m_wire = np.concatenate([np.full(nc, cw.mass_per_length * LT / 2.0), np.full(nm, mw.mass_per_length * LT / 2.0)])
    k_wire = np.concatenate([modal_stiffness(nc, cw.tension, cw.bending_stiffness, LT),
                             modal_stiffness(nm, mw.tension, mw.bending_stiffness, LT)])
    c_wire = line.damping_alpha * m_wire + line.damping_beta * k_wire
    minv_wire = 1.0 / m_wire

    support_s = np.arange(1, p.n_spans, dtype=float) * L
    u_c, u_m = shapes(nc, support_s, LT), shapes(nm, support_s, LT)

    dropper_s = line.dropper_x(p.n_spans)
    pd_c, pd_m = shapes(nc, dropper_s, LT), shapes(nm, dropper_s, LT)
    t0 = np.tile(static_loads(line).dropper, p.n_spans)
    k_dropper = np.tile(line.dropper_k(), p.n_spans)
    hanger_x, hanger_z = profile_hangers(line)
    clamp_c, clamp_m = (np.tile(m, p.n_spans) for m in line.clamp_masses())
    ns = support_s.size
    mr_c, ms_c = _mass_rows([u_c, pd_c], [np.full(ns, float(line.steady_arm_mass)), clamp_c], nc)
    mr_m, ms_m = _mass_rows([u_m, pd_m], [np.full(ns, float(line.messenger_support_mass)), clamp_m], nm)

    return StepData(
        nc=nc, nm=nm, n_spans=p.n_spans, span=L, window_length=LT, s_shift=p.shift_position,
        m_wire=m_wire, minv_wire=minv_wire, k_wire=k_wire, c_wire=c_wire,
        support_s=support_s, u_c=u_c, u_m=u_m,
        mass_arm=float(line.steady_arm_mass), k_arm=float(line.steady_arm_stiffness), c_arm=float(line.steady_arm_damping),
        mass_sup=float(line.messenger_support_mass), k_sup=float(line.messenger_support_stiffness),
        c_sup=float(line.messenger_support_damping),
        mass_rows_c=mr_c, mass_c=ms_c, mass_rows_m=mr_m, mass_m=ms_m,
        w_c=_woodbury_core(mr_c, minv_wire[:nc], ms_c),
        w_m=_woodbury_core(mr_m, minv_wire[nc:], ms_m),
        dropper_s=dropper_s, pd_c=pd_c, pd_m=pd_m, t0=np.ascontiguousarray(t0, dtype=float),
        k_dropper=np.ascontiguousarray(k_dropper, dtype=float),
        clamp_c=np.ascontiguousarray(clamp_c), clamp_m=np.ascontiguousarray(clamp_m),
        shift_c=shift_matrix(nc, LT, L), shift_m=shift_matrix(nm, LT, L),
        hanger_x=np.ascontiguousarray(hanger_x), hanger_z=np.ascontiguousarray(hanger_z),
        bay_curvature=line.bay_curvature,
    )


def strip(data: StepData, droppers: bool = False, supports: bool = False) -> StepData:
    """A copy without the droppers and/or the supports (registration arms, steady arms and
    messenger suspensions): two free tensioned beams, for checks against analytic solutions."""
    ch = {}
    if droppers:
        ch.update(dropper_s=np.zeros(0), pd_c=np.zeros((0, data.nc)), pd_m=np.zeros((0, data.nm)), t0=np.zeros(0),
                  k_dropper=np.zeros(0))
    if supports:
        ch.update(support_s=np.zeros(0), u_c=np.zeros((0, data.nc)), u_m=np.zeros((0, data.nm)))
    # the lumped masses that remain: those of the supports and of the clamps not stripped
    d = replace(data, **ch)
    for key, n, minv, sup, u, clamp, pd in (
            ("c", d.nc, d.minv_wire[: d.nc], d.mass_arm, d.u_c, d.clamp_c, d.pd_c),
            ("m", d.nm, d.minv_wire[d.nc:], d.mass_sup, d.u_m, d.clamp_m, d.pd_m)):
        clamp = clamp if pd.shape[0] else np.zeros(0)
        mr, mm = _mass_rows([u, pd], [np.full(u.shape[0], float(sup)), clamp], n)
        ch.update({f"mass_rows_{key}": mr, f"mass_{key}": mm, f"w_{key}": _woodbury_core(mr, minv, mm)})
    if droppers:
        ch.update(clamp_c=np.zeros(0), clamp_m=np.zeros(0))
    return replace(data, **ch)


def dense_matrices(data: StepData, taut: np.ndarray | bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Full (M, K, C) of eq. 2-8, N x N, with the droppers in `taut` (bool per dropper, or all)
    as linear springs: for the stability bound, static solutions and tests (O(N^2) memory)."""
    nc, n = data.nc, data.n
    M = np.diag(data.m_wire.copy())
    K = np.diag(data.k_wire.copy())
    C = np.diag(data.c_wire.copy())
    uc, um = data.u_c, data.u_m
    M[:nc, :nc] += data.mass_rows_c.T @ (data.mass_c[:, None] * data.mass_rows_c)
    M[nc:, nc:] += data.mass_rows_m.T @ (data.mass_m[:, None] * data.mass_rows_m)
    K[:nc, :nc] += data.k_arm * uc.T @ uc
    K[nc:, nc:] += data.k_sup * um.T @ um
    C[:nc, :nc] += data.c_arm * uc.T @ uc
    C[nc:, nc:] += data.c_sup * um.T @ um
    active = np.broadcast_to(np.asarray(taut, dtype=bool), (data.n_droppers,))
    if active.any():
        # dropper elongation zm - zc: row b = [-phi_c, +phi_m]
        B = np.hstack([-data.pd_c[active], data.pd_m[active]])
        K += B.T @ (data.k_dropper[active][:, None] * B)
    assert K.shape == (n, n)
    return M, K, C


def stability_bound(data: StepData, damping_alpha: float = 0.0, damping_beta: float = 0.0) -> tuple[float, float]:
    """(h_max, omega_max): the largest stable step of semi-implicit Euler for the stiffest state
    (all droppers taut) and its highest circular frequency. Undamped the bound is 2 / omega_max;
    with the Rayleigh damping ratio zeta of that mode it is 2 (sqrt(1 + zeta^2) - zeta) / omega_max
    (the step's amplification matrix keeps |trace| < 1 + det)."""
    from scipy import linalg

    n = data.n
    if n <= 1500:
        M, K, _ = dense_matrices(data, True)
        lam = float(linalg.eigh(K, M, eigvals_only=True, subset_by_index=[n - 1, n - 1])[0])
    else:
        lam = _largest_eig_operator(data)
    omega = float(np.sqrt(max(lam, 0.0)))
    zeta = 0.5 * (damping_alpha / omega + damping_beta * omega) if omega > 0 else 0.0
    h = 2.0 * (np.sqrt(1.0 + zeta**2) - zeta) / omega if omega > 0 else np.inf
    return float(h), omega


def _largest_eig_operator(data: StepData) -> float:
    """Largest eigenvalue of M^-1 K via Lanczos on the structured operators (large N)."""
    from scipy.sparse.linalg import LinearOperator, eigsh

    nc, n = data.nc, data.n
    B = np.hstack([-data.pd_c, data.pd_m])

    def kmul(x):
        x = np.asarray(x).ravel()
        y = data.k_wire * x
        y[:nc] += data.k_arm * data.u_c.T @ (data.u_c @ x[:nc])
        y[nc:] += data.k_sup * data.u_m.T @ (data.u_m @ x[nc:])
        y += B.T @ (data.k_dropper * (B @ x))
        return y

    def mmul(x):
        x = np.asarray(x).ravel()
        y = data.m_wire * x
        y[:nc] += data.mass_rows_c.T @ (data.mass_c * (data.mass_rows_c @ x[:nc]))
        y[nc:] += data.mass_rows_m.T @ (data.mass_m * (data.mass_rows_m @ x[nc:]))
        return y

    def minvmul(x):
        x = np.asarray(x).ravel()
        a = data.minv_wire * x
        for lo, hi, u, w in ((0, nc, data.mass_rows_c, data.w_c), (nc, n, data.mass_rows_m, data.w_m)):
            if u.shape[0]:
                a[lo:hi] -= data.minv_wire[lo:hi] * (u.T @ (w @ (u @ a[lo:hi])))
        return a

    K = LinearOperator((n, n), matvec=kmul, dtype=float)
    M = LinearOperator((n, n), matvec=mmul, dtype=float)
    Minv = LinearOperator((n, n), matvec=minvmul, dtype=float)
    lam = eigsh(K, k=1, M=M, Minv=Minv, which="LA", return_eigenvectors=False, tol=1e-8)
    return float(lam[0])
