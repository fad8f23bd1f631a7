"""Numba kernels of the FE reference catenary: banded algebra, Hermite interpolation along the
contact wire and the Newmark step with nonlinear droppers (bilinear with slack, or a tabulated
piecewise-linear force-elongation law).

Arrays and scalars only; imports only numpy, numba and math (loaded through
fmus/common/numba_cache.py so the compiled cache survives fresh FMU unpacking). Plain double
arithmetic, no fastmath (no reassociation, no fused multiply-add): a fresh and a cached compile, and
a compile for any x86-64 CPU (NUMBA_CPU_NAME=generic or the host), step the same bits, and so does
the C port of the window's step (fmus/catenary_fe_window/native, -ffp-contract=off).

Step (Newmark, Bathe's constants a0..a5), for the dynamics linearised about the static design:
    K_eff u' = f' + M (a0 u + a2 v + a3 a) + C (a1 u + a4 v + a5 a) + B g(u')
with K_eff = K + a0 M + a1 C factorised once (all droppers taut), C = alpha M + beta K_wires + D
(KwB_band holds beta K_wires),
f' the moving contact forces distributed with the Hermite shape functions at t + dt, and
g_j = T0_j + k_j b_j^T u' - F_j(e0_j + b_j^T u') the correction from the linearised dropper to its
actual law (bilinear: g_j = min(0, T0_j + k_d b_j^T u'), which removes the force of a dropper that
would be in compression). With u_L = K_eff^-1 (rhs), u' = u_L + Z^T g and the small problem on the
droppers off their static segment (for the bilinear law the slack set S:
(I - k_d G_SS) g_S = T0_S + k_d (B^T u_L)_S) is solved by active-set iterations starting from the
previous step's set (no refactorisation).
"""

import numpy as np
from numba import njit

TINY = 1e-100  # below this a state value is flushed to zero (subnormal guard)



@njit(cache=True)
def band_cholesky(ab):
    """Lower banded Cholesky factor of the symmetric matrix in LAPACK lower band storage
    (ab[i, j] = A[j + i, j]), in place, as scipy.linalg.cholesky_banded(ab, lower=True) but in plain
    double arithmetic in a fixed order (LAPACK's result depends on the BLAS kernels of the CPU).
    Returns -1, or the first column whose pivot is not positive (the matrix is not positive definite)."""
    u1, n = ab.shape
    for j in range(n):
        d = ab[0, j]
        for k in range(max(0, j - u1 + 1), j):
            d -= ab[j - k, k] * ab[j - k, k]
        if not d > 0.0:
            return j
        ljj = np.sqrt(d)
        ab[0, j] = ljj
        for i in range(1, u1):
            if j + i >= n:
                break
            s = ab[i, j]
            for k in range(max(0, j + i - u1 + 1), j):
                s -= ab[j + i - k, k] * ab[j - k, k]
            ab[i, j] = s / ljj
    return -1


@njit(cache=True)
def band_cho_solve(L, b):
    """Solve (L L^T) x = b in place; L lower banded Cholesky factor (band_cholesky).
    Reference version for any bandwidth (used at assembly); the step uses band5_solve, band6_solve or band_solve."""
    u1, n = L.shape
    for j in range(n):
        s = b[j]
        for i in range(1, u1):
            if j - i >= 0:
                s -= L[i, j - i] * b[j - i]
        b[j] = s / L[0, j]
    for j in range(n - 1, -1, -1):
        s = b[j]
        for i in range(1, u1):
            if j + i < n:
                s -= L[i, j] * b[j + i]
        b[j] = s / L[0, j]


@njit(cache=True)
def newmark_rhs(M_band, KwB_band, c_diag, p, q, y):
    """y = M p + (beta K_wires) q + diag(c_diag) q for symmetric band matrices (lower storage), in one
    pass per diagonal; each inner loop writes y at a single offset, so it vectorises."""
    u1, n = M_band.shape
    for j in range(n):
        y[j] = c_diag[j] * q[j] + M_band[0, j] * p[j] + KwB_band[0, j] * q[j]
    for i in range(1, u1):
        m_ = M_band[i]
        k_ = KwB_band[i]
        for j in range(n - i):
            y[j + i] += m_[j] * p[j] + k_[j] * q[j]
        for j in range(n - i):
            y[j] += m_[j] * p[j + i] + k_[j] * q[j + i]


@njit(cache=True)
def band5_solve(R, C, invd, b):
    """Solve (L L^T) x = b in place for half-bandwidth 5, with the factor pre-scaled by the inverse
    diagonal (R[j, i] = L[j, j-i] / L[j, j], C[j, i] = L[j+i, j] / L[j, j]): no division and one
    multiply-add on the recurrence's critical path per unknown."""
    n = b.size
    for j in range(5):
        s = invd[j] * b[j]
        for i in range(1, j + 1):
            s -= R[j, i] * b[j - i]
        b[j] = s
    b1, b2, b3, b4, b5 = b[4], b[3], b[2], b[1], b[0]
    for j in range(5, n):
        s = invd[j] * b[j] - R[j, 5] * b5 - R[j, 4] * b4 - R[j, 3] * b3 - R[j, 2] * b2
        s = s - R[j, 1] * b1
        b[j] = s
        b5, b4, b3, b2, b1 = b4, b3, b2, b1, s
    for j in range(n - 1, n - 6, -1):
        s = invd[j] * b[j]
        for i in range(1, n - j):
            s -= C[j, i] * b[j + i]
        b[j] = s
    b1, b2, b3, b4, b5 = b[n - 5], b[n - 4], b[n - 3], b[n - 2], b[n - 1]
    for j in range(n - 6, -1, -1):
        s = invd[j] * b[j] - C[j, 5] * b5 - C[j, 4] * b4 - C[j, 3] * b3 - C[j, 2] * b2
        s = s - C[j, 1] * b1
        b[j] = s
        b5, b4, b3, b2, b1 = b4, b3, b2, b1, s


@njit(cache=True)
def band6_solve(R, C, invd, b):
    """band5_solve for half-bandwidth 6 (a section with stitch wires)."""
    n = b.size
    for j in range(6):
        s = invd[j] * b[j]
        for i in range(1, j + 1):
            s -= R[j, i] * b[j - i]
        b[j] = s
    b1, b2, b3, b4, b5, b6 = b[5], b[4], b[3], b[2], b[1], b[0]
    for j in range(6, n):
        s = invd[j] * b[j] - R[j, 6] * b6 - R[j, 5] * b5 - R[j, 4] * b4 - R[j, 3] * b3 - R[j, 2] * b2
        s = s - R[j, 1] * b1
        b[j] = s
        b6, b5, b4, b3, b2, b1 = b5, b4, b3, b2, b1, s
    for j in range(n - 1, n - 7, -1):
        s = invd[j] * b[j]
        for i in range(1, n - j):
            s -= C[j, i] * b[j + i]
        b[j] = s
    b1, b2, b3, b4, b5, b6 = b[n - 6], b[n - 5], b[n - 4], b[n - 3], b[n - 2], b[n - 1]
    for j in range(n - 7, -1, -1):
        s = invd[j] * b[j] - C[j, 6] * b6 - C[j, 5] * b5 - C[j, 4] * b4 - C[j, 3] * b3 - C[j, 2] * b2
        s = s - C[j, 1] * b1
        b[j] = s
        b6, b5, b4, b3, b2, b1 = b5, b4, b3, b2, b1, s


@njit(cache=True)
def band_solve(R, C, invd, b):
    """band5_solve for any half-bandwidth (R.shape[1] - 1): stitch wires that overlap give 7 or more."""
    n = b.size
    w = R.shape[1] - 1
    for j in range(n):
        s = invd[j] * b[j]
        for i in range(1, min(j, w) + 1):
            s -= R[j, i] * b[j - i]
        b[j] = s
    for j in range(n - 1, -1, -1):
        s = invd[j] * b[j]
        for i in range(1, min(n - 1 - j, w) + 1):
            s -= C[j, i] * b[j + i]
        b[j] = s


@njit(cache=True)
def locate(xn, x):
    """Element index e with xn[e] <= x <= xn[e + 1] (clamped to the mesh)."""
    lo = 0
    hi = xn.size - 1
    if x <= xn[0]:
        return 0
    if x >= xn[hi]:
        return hi - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if xn[mid] <= x:
            lo = mid
        else:
            hi = mid
    return lo


@njit(cache=True)
def shape(xn, e, x, N):
    """Hermite cubic shape functions of element e at x into N[0:4]."""
    l = xn[e + 1] - xn[e]
    s = (x - xn[e]) / l
    N[0] = 1.0 - 3.0 * s * s + 2.0 * s * s * s
    N[1] = l * (s - 2.0 * s * s + s * s * s)
    N[2] = 3.0 * s * s - 2.0 * s * s * s
    N[3] = l * (-s * s + s * s * s)



@njit(cache=True)
def _small_solve(A, r, s):
    """Solve A[:s,:s] g = r[:s] in place in r (Gaussian elimination without pivoting: A is I + diag(beta) G
    with G = B^T K_eff^-1 B positive definite and |beta| G_jj < 1, diagonally dominant in practice)."""
    for k in range(s):
        p = A[k, k]
        for i in range(k + 1, s):
            f = A[i, k] / p
            if f != 0.0:
                for j in range(k, s):
                    A[i, j] -= f * A[k, j]
                r[i] -= f * r[k]
    for k in range(s - 1, -1, -1):
        acc = r[k]
        for j in range(k + 1, s):
            acc -= A[k, j] * r[j]
        r[k] = acc / A[k, k]


@njit(cache=True)
def segment(eb, e):
    """Segment of the dropper law holding elongation e: -1 when slack (e <= 0), else the largest s
    with eb[s] <= e (the last segment extends beyond the table)."""
    if e <= 0.0:
        return -1
    s = 0
    for i in range(1, eb.size):
        if eb[i] <= e:
            s = i
    return s


@njit(cache=True)
def law_coefficients(s, T0j, e0j, kj, eb, Fb, ks):
    """(alpha, beta) of the correction g = -(alpha + beta delta) on segment s of the law
    F(e) = Fb[s] + ks[s] (e - eb[s]) (F = 0 when s = -1), for a dropper linearised as T0 + kj delta."""
    if s < 0:
        return -T0j, -kj
    return Fb[s] + ks[s] * (e0j - eb[s]) - T0j, ks[s] - kj


@njit(cache=True)
def _assemble_active(uL, drop_c, drop_m, T0, e0, kj, eb, Fb, ks, seg, seg0, G, work_idx, work_A, work_g):
    nd = T0.size
    s = 0
    for j in range(nd):
        if seg[j] != seg0[j]:
            work_idx[s] = j
            s += 1
    for p in range(s):
        jp = work_idx[p]
        al, be = law_coefficients(seg[jp], T0[jp], e0[jp], kj[jp], eb, Fb, ks)
        for q in range(s):
            work_A[p, q] = be * G[jp, work_idx[q]]
        work_A[p, p] += 1.0
        work_g[p] = -al - be * (uL[drop_m[jp]] - uL[drop_c[jp]])
    if s > 0:
        _small_solve(work_A, work_g, s)
    return s


@njit(cache=True)
def dropper_correction(uL, drop_c, drop_m, T0, e0, kj, eb, Fb, ks, seg0, Z, z_lo, z_hi, G, seg, max_it,
                       work_idx, work_A, work_g):
    """The droppers' nonlinear law on top of the linear solution uL, in place: uL += Z^T g.

    Dropper j is linearised as T0_j + kj_j delta_j (delta the elongation from the static design, on the
    law's segment seg0_j); the actual force is the piecewise-linear law F(e0_j + delta_j) (bilinear:
    one segment of slope k_d, and slack). The droppers off their static segment (active set, seg != seg0)
    carry g_j = T0_j + kj_j delta_j - F(e0_j + delta_j), solved as
    (I + diag(beta) G_AA) g_A = -alpha_A - beta_A (B^T uL)_A, and the segments are updated until they
    no longer change (starting from the previous step's). Z[j] is used only on [z_lo[j], z_hi[j]),
    where it is not negligible. Returns the iterations used (max_it + 1 if not converged)."""
    nd = T0.size
    it_used = max_it + 1
    s = 0
    for it in range(max_it):
        s = _assemble_active(uL, drop_c, drop_m, T0, e0, kj, eb, Fb, ks, seg, seg0, G, work_idx, work_A, work_g)
        changed = False
        for j in range(nd):
            d = uL[drop_m[j]] - uL[drop_c[j]]
            for p in range(s):
                d += G[j, work_idx[p]] * work_g[p]
            now = segment(eb, e0[j] + d)
            if now != seg[j]:
                seg[j] = now
                changed = True
        if not changed:
            it_used = it + 1
            break
    if it_used > max_it:  # the set may have changed in the last pass: g on the final set
        s = _assemble_active(uL, drop_c, drop_m, T0, e0, kj, eb, Fb, ks, seg, seg0, G, work_idx, work_A, work_g)
    for p in range(s):
        row = work_idx[p]
        g = work_g[p]
        for i in range(z_lo[row], z_hi[row]):
            uL[i] += g * Z[row, i]
    return it_used


@njit(cache=True)
def advance(n_steps, a, u, v, acc, M_band, KwB_band, c_diag, alpha, chol_R, chol_C, chol_invd,
            xn, dw, dt_, x_contact, dx_step, forces,
            drop_c, drop_m, T0, e0, kj, eb, Fb, ks, seg0, Z, z_lo, z_hi, G, seg, max_it,
            rhs, p, q, work_idx, work_A, work_g):
    """Advance the FE catenary n_steps Newmark steps. x_contact (positions at the start, updated in place)
    move by dx_step per step; forces are held over the call. Returns the number of steps whose dropper
    iterations did not converge."""
    n = u.size
    nk = forces.size
    a0, a1, a2, a3, a4, a5 = a[0], a[1], a[2], a[3], a[4], a[5]
    gamma_dt = a1 / a0  # gamma * dt
    dt = a2 / a0  # dt
    N = np.empty(4)
    bad = 0
    for step in range(n_steps):
        for i in range(n):
            q[i] = a1 * u[i] + a4 * v[i] + a5 * acc[i]
            p[i] = a0 * u[i] + a2 * v[i] + a3 * acc[i] + alpha * q[i]
        newmark_rhs(M_band, KwB_band, c_diag, p, q, rhs)
        for k in range(nk):
            x_contact[k] += dx_step
            if forces[k] != 0.0:
                e = locate(xn, x_contact[k])
                shape(xn, e, x_contact[k], N)
                idx = (dw[e], dt_[e], dw[e + 1], dt_[e + 1])
                for m in range(4):
                    if idx[m] >= 0:
                        rhs[idx[m]] += forces[k] * N[m]
        if chol_R.shape[1] == 6:
            band5_solve(chol_R, chol_C, chol_invd, rhs)
        elif chol_R.shape[1] == 7:
            band6_solve(chol_R, chol_C, chol_invd, rhs)
        else:
            band_solve(chol_R, chol_C, chol_invd, rhs)
        # rhs now holds the linear solution, then the corrected one
        it = dropper_correction(rhs, drop_c, drop_m, T0, e0, kj, eb, Fb, ks, seg0, Z, z_lo, z_hi, G, seg, max_it,
                                work_idx, work_A, work_g)
        if it > max_it:
            bad += 1
        for i in range(n):
            a_new = a0 * (rhs[i] - u[i]) - a2 * v[i] - a3 * acc[i]
            v_new = v[i] + (dt - gamma_dt) * acc[i] + gamma_dt * a_new
            u_new = rhs[i]
            # the far field decays geometrically: flush it to zero before it turns subnormal, whose
            # arithmetic is ~100x slower (1e-100 m is no physical displacement)
            if abs(u_new) < TINY:
                u_new = 0.0
            if abs(v_new) < TINY:
                v_new = 0.0
            if abs(a_new) < TINY:
                a_new = 0.0
            u[i] = u_new
            v[i] = v_new
            acc[i] = a_new
    return bad


@njit(cache=True)
def sum_squares(a):
    """sum of a_i^2 in one pass (the FMU's range pre-check: no BLAS call, whose threads contend on a
    loaded machine)."""
    s = 0.0
    for i in range(a.size):
        s += a[i] * a[i]
    return s


@njit(cache=True)
def shape_dx(xn, e, x, D):
    """x-derivatives of the Hermite shape functions of element e at x into D[0:4]."""
    l = xn[e + 1] - xn[e]
    s = (x - xn[e]) / l
    D[0] = (-6.0 * s + 6.0 * s * s) / l
    D[1] = 1.0 - 4.0 * s + 3.0 * s * s
    D[2] = (6.0 * s - 6.0 * s * s) / l
    D[3] = -2.0 * s + 3.0 * s * s


@njit(cache=True)
def contact_outputs(xn, dw, dt_, u, v, zs_w, zs_t, x_contact, speed, z_out, vz_out):
    """Height z (static + dynamic) of the contact wire at each contact point, and its rate of change
    as the point moves with the train: vz = dw/dt + speed * dz/dx (the vertical velocity of the
    contact point, which a pantograph riding the wire follows)."""
    N = np.empty(4)
    D = np.empty(4)
    for k in range(x_contact.size):
        x = x_contact[k]
        e = locate(xn, x)
        shape(xn, e, x, N)
        shape_dx(xn, e, x, D)
        stat = (zs_w[e], zs_t[e], zs_w[e + 1], zs_t[e + 1])
        z = 0.0
        slope = 0.0
        for m in range(4):
            z += N[m] * stat[m]
            slope += D[m] * stat[m]
        vz = 0.0
        idx = (dw[e], dt_[e], dw[e + 1], dt_[e + 1])
        for m in range(4):
            if idx[m] >= 0:
                z += N[m] * u[idx[m]]
                slope += D[m] * u[idx[m]]
                vz += N[m] * v[idx[m]]
        z_out[k] = z
        vz_out[k] = vz + speed * slope
