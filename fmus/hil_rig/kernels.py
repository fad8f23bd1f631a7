"""numba kernel of the rig's actuators: n exact steps of the servos with the command held.

Self-contained (numpy, numba, math only): loaded through fmus/common/numba_cache.py. Equations in
README.md and model.py.
"""

import math

import numpy as np
from numba import njit


@njit(cache=True)
def servo_advance(x, v, line, pos, u, n_steps, p00, p01, p10, p11, g0, g1, h, v_max, nd):
    """n_steps of the servos x'' = w^2 (u(t - tau) - x) - 2 zeta w x' by their exact one-step map
    (p.., g.. from the matrix exponential), the commands u entering the delay line `line` (ring
    buffer of nd + 1 per actuator, `pos` its last-written slot); the rod speed saturates at v_max.
    Returns the new pos."""
    nd1 = nd + 1
    for _ in range(n_steps):
        pos = (pos + 1) % nd1
        for s in range(x.shape[0]):
            line[s, pos] = u[s]
            ua = line[s, (pos + 1) % nd1] if nd > 0 else u[s]
            xs, vs = x[s], v[s]
            xn = p00 * xs + p01 * vs + g0 * ua
            vn = p10 * xs + p11 * vs + g1 * ua
            if abs(vn) > v_max:
                vn = math.copysign(v_max, vn)
                xn = xs + 0.5 * h * (max(min(vs, v_max), -v_max) + vn)
            x[s], v[s] = xn, vn
    return pos


@njit(cache=True)
def servo_drive(x, v, line, pos, useq, n_steps, p00, p01, p10, p11, g0, g1, h, v_max, nd, out):
    """Actuator 0 driven by the command sequence useq, one command held per sample of n_steps servo
    steps; out[i] its stroke after sample i. Returns the new pos."""
    u = np.empty(1)
    for i in range(useq.shape[0]):
        u[0] = useq[i]
        pos = servo_advance(x, v, line, pos, u, n_steps, p00, p01, p10, p11, g0, g1, h, v_max, nd)
        out[i] = x[0]
    return pos
