"""Pantograph parameters -> matrices, modes and the stability bound of the integration scheme.

The lumped pantograph is a chain (README.md): with x the vertical displacements of the bodies
(head first) from the reference configuration,

    M x'' + C x' + K x = f(t),     M = diag(m_i),

where spring/damper i joins body i to body i+1 (the last one to the car roof), so K and C are
tridiagonal. The penalty contact of n_c strips touching their wires adds n_c * k_contact to K[0, 0].

The integrator (kernels.py) is semi-implicit Euler, v+ = v + h M^-1 (f - K x - C v), x+ = x + h v+.
For the linear system its one-step map is z+ = G z with z = (x, v),

    G = [[I + h^2 A, h (I + h B)], [h A, I + h B]],   A = -M^-1 K,  B = -M^-1 C,

and the scheme is stable when the spectral radius of G is <= 1; undamped, that is h < 2 / omega_max.
`stability_bound` finds the largest stable h with every strip in contact with two wires (an
overlap: each wire its own penalty spring, the stiffest case).
Kept apart from model.py (the style of every fmus/<model>/): small matrices, but the eigen
analysis is what the tests compare with the analytic 2-DOF frequencies.
"""

from __future__ import annotations

import numpy as np

from .parameters import PantographParameters


def matrices(p: PantographParameters) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(m, K, C): mass vector (kg), stiffness and damping matrices (N/m, N s/m) of the free pantograph."""
    n = p.n_bodies
    K = np.zeros((n, n))
    C = np.zeros((n, n))
    for j, (k, c) in enumerate(zip(p.stiffness, p.damping)):
        for A, val in ((K, k), (C, c)):
            A[j, j] += val
            if j + 1 < n:  # element between body j and body j+1; the last one goes to the roof
                A[j + 1, j + 1] += val
                A[j, j + 1] -= val
                A[j + 1, j] -= val
    return np.array(p.mass, dtype=float), K, C


def contact_stiffness_matrix(p: PantographParameters, n_contact: int) -> np.ndarray:
    """Stiffness added by `n_contact` strips pressed on rigid wires (all on the head)."""
    Kc = np.zeros((p.n_bodies, p.n_bodies))
    Kc[0, 0] = n_contact * p.contact_stiffness
    return Kc


def natural_frequencies(p: PantographParameters, n_contact: int = 0) -> np.ndarray:
    """Undamped natural frequencies (Hz, ascending) with `n_contact` strips on rigid wires."""
    m, K, _ = matrices(p)
    Kt = K + contact_stiffness_matrix(p, n_contact)
    s = 1.0 / np.sqrt(m)
    lam = np.linalg.eigvalsh(s[:, None] * Kt * s[None, :])  # symmetric form M^-1/2 K M^-1/2
    return np.sqrt(np.clip(lam, 0.0, None)) / (2.0 * np.pi)


def step_matrix(p: PantographParameters, h: float, n_contact: int) -> np.ndarray:
    """One-step map G of semi-implicit Euler for the linear system with `n_contact` strips in contact."""
    m, K, C = matrices(p)
    n = p.n_bodies
    A = -(K + contact_stiffness_matrix(p, n_contact)) / m[:, None]
    B = -C / m[:, None]
    eye = np.eye(n)
    return np.block([[eye + h * h * A, h * (eye + h * B)], [h * A, eye + h * B]])


def spectral_radius(p: PantographParameters, h: float, n_contact: int) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(step_matrix(p, h, n_contact)))))


def stability_bound(p: PantographParameters, n_contact: int | None = None) -> float:
    """Largest step (s) for which semi-implicit Euler is stable (spectral radius <= 1 + 1e-9),
    with `n_contact` contacts (default: every strip on two wires, the stiffest case)."""
    nc = 2 * p.n_strips if n_contact is None else n_contact
    f_max = float(natural_frequencies(p, nc)[-1])
    w_max = 2.0 * np.pi * f_max
    stable = lambda h: spectral_radius(p, h, nc) <= 1.0 + 1e-9  # noqa: E731
    lo = 1e-3 / w_max
    if not stable(lo):
        return 0.0  # damping too strong for an explicit damper term even at tiny steps
    hi = 2.0 / w_max
    while stable(hi):
        lo, hi = hi, 2.0 * hi
        if hi > 1e3:
            return float("inf")
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo
