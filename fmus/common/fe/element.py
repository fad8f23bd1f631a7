"""The FE library's element (paper section 3.1): the Hermite cubic tensioned Euler-Bernoulli beam.

`hermite` is the one Python definition of the shape functions on [0, 1] of an element of length
l, for interpolation of a wire's deflection (N1 w1 + N2 t1 + N3 w2 + N4 t2) and for consistent
point loads; `shape_at` finds the element of a mesh holding x and evaluates them there. The
element matrices (tension + bending stiffness, consistent mass, consistent uniform load) are their
integrals. The numba kernels (kernels.py: `shape`, `shape_dx`) carry their own copy of the same
polynomials, because a kernels file is loaded outside its package and imports nothing of it;
tests/test_fe_beam.py checks the two against each other.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..line import GRAVITY


def hermite(xi, l):
    """Hermite cubic shape functions at xi in [0, 1] (a number or an array) of an element of length
    l: the array (N1, N2, N3, N4) of the dofs (w1, theta1, w2, theta2)."""
    return np.array([1 - 3 * xi**2 + 2 * xi**3, l * (xi - 2 * xi**2 + xi**3), 3 * xi**2 - 2 * xi**3, l * (-xi**2 + xi**3)])


def shape_at(xn: np.ndarray, x):
    """(e, N): the element e of the mesh nodes xn holding each x (clamped to the mesh; a number
    or an array) and the Hermite shape functions of that element at x."""
    e = np.clip(np.searchsorted(xn, x, side="right") - 1, 0, xn.size - 2)
    l = xn[e + 1] - xn[e]
    return e, hermite((x - xn[e]) / l, l)


def _stack(rows, l: np.ndarray) -> np.ndarray:
    """The 4x4 matrix of these entries (numbers, or arrays over the element lengths l): shape
    l.shape + (4, 4)."""
    return np.stack([np.stack([np.broadcast_to(v, l.shape) for v in r], axis=-1) for r in rows], axis=-2)


def beam_stiffness(l, tension: float, ej: float) -> np.ndarray:
    """4x4 stiffness of a tensioned beam element [w1, t1, w2, t2]: bending EJ w'''' plus the tension
    (geometric) part -T w'', both from the Hermite cubics (one per element for an array of lengths l)."""
    l = np.asarray(l, dtype=float)
    kb = (ej / l**3)[..., None, None] * _stack([[12, 6 * l, -12, 6 * l],
                                               [6 * l, 4 * l * l, -6 * l, 2 * l * l],
                                               [-12, -6 * l, 12, -6 * l],
                                               [6 * l, 2 * l * l, -6 * l, 4 * l * l]], l)
    kt = (tension / (30 * l))[..., None, None] * _stack([[36, 3 * l, -36, 3 * l],
                                                         [3 * l, 4 * l * l, -3 * l, -l * l],
                                                         [-36, -3 * l, 36, -3 * l],
                                                         [3 * l, -l * l, -3 * l, 4 * l * l]], l)
    return kb + kt


def beam_mass(l, rho_a: float) -> np.ndarray:
    """4x4 consistent mass of a Hermite beam element (one per element for an array of lengths l)."""
    l = np.asarray(l, dtype=float)
    return (rho_a * l / 420.0)[..., None, None] * _stack([[156, 22 * l, 54, -13 * l],
                                                          [22 * l, 4 * l * l, 13 * l, -3 * l * l],
                                                          [54, 13 * l, 156, -22 * l],
                                                          [-13 * l, -3 * l * l, -22 * l, 4 * l * l]], l)


def beam_uniform_load(l, q: float) -> np.ndarray:
    """Consistent nodal loads of a uniform load q (N/m) on one element (a row per element for an
    array of lengths l)."""
    l = np.asarray(l, dtype=float)
    half = np.broadcast_to(0.5, l.shape)
    return (q * l)[..., None] * np.stack([half, l / 12.0, half, -l / 12.0], axis=-1)


def wire_matrices(x: np.ndarray, tension: float, mass_per_length: float, bending_stiffness: float):
    """Stiffness, consistent mass (sparse, 2 dofs per node: deflection, rotation) and gravity load
    vector of one tensioned beam on the nodes x: the matrices of all elements at once, entered
    element after element (two elements' entries at a shared node summed in that order)."""
    nn = x.size
    lengths = np.diff(x)
    idx = 2 * np.arange(lengths.size)[:, None] + np.arange(4)  # the dofs of each element
    r = np.repeat(idx, 4, axis=1).ravel()
    c = np.tile(idx, (1, 4)).ravel()
    kv = beam_stiffness(lengths, tension, bending_stiffness).reshape(-1)
    mv = beam_mass(lengths, mass_per_length).reshape(-1)
    fg = np.zeros(2 * nn)
    np.add.at(fg, idx.ravel(), beam_uniform_load(lengths, -mass_per_length * GRAVITY).ravel())
    K = sp.coo_matrix((kv, (r, c)), shape=(2 * nn, 2 * nn)).tocsc()
    M = sp.coo_matrix((mv, (r, c)), shape=(2 * nn, 2 * nn)).tocsc()
    return K, M, fg


def string_matrices(x: np.ndarray, tension: float, mass_per_length: float):
    """Stiffness, consistent mass (sparse, 1 dof per node: deflection) and gravity load vector of a
    string of linear elements on the nodes x (a stitch wire: no bending stiffness, so its kinks at
    the droppers it carries are nodes; exact at the nodes under nodal and uniform loads)."""
    nn = x.size
    lengths = np.diff(x)
    e = np.arange(nn - 1)
    r = np.concatenate([e, e, e + 1, e + 1])
    c = np.concatenate([e, e + 1, e, e + 1])
    k = tension / lengths
    m = mass_per_length * lengths / 6.0
    K = sp.coo_matrix((np.concatenate([k, -k, -k, k]), (r, c)), shape=(nn, nn)).tocsc()
    M = sp.coo_matrix((np.concatenate([2 * m, m, m, 2 * m]), (r, c)), shape=(nn, nn)).tocsc()
    fg = np.zeros(nn)
    np.add.at(fg, e, -0.5 * mass_per_length * GRAVITY * lengths)
    np.add.at(fg, e + 1, -0.5 * mass_per_length * GRAVITY * lengths)
    return K, M, fg
