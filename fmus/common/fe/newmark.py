"""The FE library's Newmark integrator (Bathe's constants a0..a5): the effective matrix
K + a0 M + a1 C in lower band storage and its banded Cholesky factor, factorised once, and the
dropper influence Z = K_eff^-1 B, G = B^T Z that the kernels' step (kernels.advance) corrects
the linear solution with."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import scipy.linalg as sla
import scipy.sparse as sp

from .assembly import System

BANDWIDTH = 5  # half-bandwidth of a line's FE matrices (dof layout of assembly.py; kernels.band5_solve)


def bandwidth(A: sp.spmatrix) -> int:
    """Half-bandwidth of a sparse matrix, at least BANDWIDTH (a stitched section's is 6)."""
    A = A.tocoo()
    return max(BANDWIDTH, int(np.max(np.abs(A.row - A.col), initial=0)))


def to_lower_band(A: sp.spmatrix, u: int = BANDWIDTH) -> np.ndarray:
    """Symmetric sparse matrix to LAPACK lower band storage ab[i, j] = A[j + i, j]."""
    A = A.tocoo()
    n = A.shape[0]
    if A.nnz and np.max(np.abs(A.row - A.col)) > u:
        raise ValueError(f"matrix bandwidth {np.max(np.abs(A.row - A.col))} exceeds {u}")
    ab = np.zeros((u + 1, n))
    low = A.row >= A.col
    np.add.at(ab, (A.row[low] - A.col[low], A.col[low]), A.data[low])
    return ab


@dataclass
class Integrator:
    """Newmark constants and the factorised effective matrix K + a0 M + a1 C (constant part: droppers taut)."""

    dt: float
    beta: float
    gamma: float
    a: np.ndarray  # a0..a5 (Bathe's notation)
    M_band: np.ndarray
    KwB_band: np.ndarray  # beta_r * K_wires (stiffness-proportional damping), lower band
    c_diag: np.ndarray  # discrete dampers (diagonal)
    chol: np.ndarray  # lower banded Cholesky factor of the effective matrix
    chol_R: np.ndarray  # (n, w + 1) row form of the factor scaled by its inverse diagonal (kernels.band5_solve, w = 5)
    chol_C: np.ndarray  # (n, 6) column form, same scaling
    chol_invd: np.ndarray  # inverse diagonal of the factor
    Z: np.ndarray  # (n_droppers, n): K_eff^-1 b_j, the response to a unit pair of dropper forces
    z_lo: np.ndarray  # first dof where Z[j] is not negligible (below 1e-16 of its peak)
    z_hi: np.ndarray  # one past the last
    G: np.ndarray  # (n_droppers, n_droppers): B^T K_eff^-1 B


def newmark_constants(dt: float, beta: float, gamma: float) -> np.ndarray:
    return np.array([1.0 / (beta * dt * dt), gamma / (beta * dt), 1.0 / (beta * dt), 1.0 / (2.0 * beta) - 1.0,
                     gamma / beta - 1.0, 0.5 * dt * (gamma / beta - 2.0)])


def build_integrator(system: System, dt: float) -> Integrator:
    p = system.params
    c_disc = system.C - system.line.damping_alpha * system.M - system.line.damping_beta * system.K_wires
    return make_integrator(system.M, system.K, system.K_wires, np.asarray(c_disc.diagonal()).copy(),
                           system.line.damping_alpha, system.line.damping_beta, system.drop_c, system.drop_m,
                           dt, p.newmark_beta, p.newmark_gamma)


def influence_windows(Z: np.ndarray, rel: float = 1e-16) -> tuple[np.ndarray, np.ndarray]:
    """Per row of Z, the dof range outside which |Z| < rel * max |Z| (round-off level)."""
    nd = Z.shape[0]
    lo, hi = np.zeros(nd, dtype=np.int64), np.zeros(nd, dtype=np.int64)
    for j in range(nd):
        big = np.flatnonzero(np.abs(Z[j]) >= rel * np.max(np.abs(Z[j])))
        lo[j], hi[j] = big[0], big[-1] + 1
    return lo, hi


def make_integrator(M, K, K_wires, c_diag, alpha, beta_r, drop_c, drop_m, dt, beta, gamma) -> Integrator:
    """Factorise K_eff = K + a0 M + a1 (alpha M + beta_r K_wires + diag(c_diag)) once and precompute the
    dropper influence Z = K_eff^-1 B, G = B^T Z (any symmetric band system; a line's half-bandwidth is 5)."""
    from .kernels_loader import kernels

    k = kernels()
    a = newmark_constants(dt, beta, gamma)
    C = alpha * M + beta_r * K_wires + sp.diags(c_diag)
    K_eff = (K + a[0] * M + a[1] * C).tocsc()
    w = bandwidth(K_eff)
    chol = sla.cholesky_banded(to_lower_band(K_eff, w), lower=True)
    n = K.shape[0]
    nd = len(drop_c)
    Z = np.zeros((nd, n))
    for j in range(nd):
        Z[j, drop_m[j]] = 1.0
        Z[j, drop_c[j]] = -1.0
        k.band_cho_solve(chol, Z[j])
    z_lo, z_hi = influence_windows(Z)
    G = Z[:, drop_m] - Z[:, drop_c] if nd else np.zeros((0, 0))
    G = np.ascontiguousarray(0.5 * (G + G.T))
    invd = 1.0 / chol[0]
    R, Cc = np.zeros((n, w + 1)), np.zeros((n, w + 1))
    for i in range(1, w + 1):
        R[i:, i] = chol[i, :n - i] * invd[i:]
        Cc[:n - i, i] = chol[i, :n - i] * invd[:n - i]
    return Integrator(dt=dt, beta=beta, gamma=gamma, a=a, M_band=to_lower_band(M, w), KwB_band=beta_r * to_lower_band(K_wires, w),
                      c_diag=np.ascontiguousarray(c_diag, dtype=float), chol=chol, chol_R=R, chol_C=Cc,
                      chol_invd=invd, Z=Z, z_lo=z_lo, z_hi=z_hi, G=G)
