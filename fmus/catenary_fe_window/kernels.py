"""Numba kernels of the FE moving-window catenary: the shift of the window's state.

The Newmark step itself is the FE library's kernel (fmus/common/fe/kernels.py: advance,
contact_outputs), called on the window's arrays. Arrays and scalars only; imports only numpy
and numba (loaded through fmus/common/numba_cache.py).

Shift forward by m entries (one span: m = dofs per node (4, or 5 stitched) x nodes per span for
the nodal state, droppers per span for the dropper set): x[i] = x[i + m] for the part that stays,
the entering part at rest (0, or its static value taken from the whole section's arrays). A copy,
no projection.
"""

from numba import njit


@njit(cache=True)
def shift_state(m, u, v, acc):
    """Move the nodal state back by m entries in place; the entering entries are at rest (0)."""
    n = u.size
    for i in range(n - m):
        u[i] = u[i + m]
        v[i] = v[i + m]
        acc[i] = acc[i + m]
    for i in range(max(n - m, 0), n):
        u[i] = 0.0
        v[i] = 0.0
        acc[i] = 0.0


@njit(cache=True)
def shift_droppers(m, seg, seg0_window):
    """Move the droppers' law segments back by m; the entering droppers are on their static segment
    (seg0_window already holds the new window's static segments)."""
    n = seg.size
    for j in range(n - m):
        seg[j] = seg[j + m]
    for j in range(max(n - m, 0), n):
        seg[j] = seg0_window[j]


@njit(cache=True)
def copy_slice(src, start, dst):
    """dst[:] = src[start:start + dst.size] (the window's slice of a whole-section array)."""
    for i in range(dst.size):
        dst[i] = src[start + i]
