"""FE catenary, the math: one tensioned Euler-Bernoulli beam (Hermite elements of the FE library,
fmus/common/fe/element.py, Newmark kernel of its kernels.py) against analytic results.

- the shape functions: nodal values, rigid lift and rotation interpolated exactly, and the
  kernels' numba copy (shape, shape_dx) equal to element.hermite and its derivative;
- the assembly: a wire's matrices and load (all elements at once) are its elements' ones summed
  node by node, bit for bit, on a mesh of unequal elements;

- static point load: the modal series of the pinned tensioned beam, and the string formula
  F a (L - a) / (T L) less the bending boundary-layer term F / (2 T lambda), lambda = sqrt(T / EJ);
- free vibration: f_i = i c / (2 L) sqrt(1 + EJ (i pi / L)^2 / T), converging at order >= 4 in h;
- a constant force moving along the beam: the closed-form modal series (undamped);
- the wave speed of the response: sqrt(T / rho A).
"""

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse.linalg as spla

from fmus.common.fe.element import beam_mass, beam_stiffness, beam_uniform_load, hermite, wire_matrices
from fmus.common.fe.kernels_loader import kernels
from fmus.common.fe.newmark import make_integrator
from fmus.common.line import GRAVITY

T, RHO, EJ, L = 20000.0, 1.35, 195.0, 60.0  # EN 50318 contact wire over one 60 m span
C = np.sqrt(T / RHO)


def pinned_beam(n_el, length=L, ej=EJ):
    x = np.linspace(0.0, length, n_el + 1)
    K, M, _ = wire_matrices(x, T, RHO, ej)
    free = np.setdiff1d(np.arange(2 * x.size), [0, 2 * n_el])  # w = 0 at both ends
    return x, K[free][:, free].tocsc(), M[free][:, free].tocsc(), free


def load_vector(x, free, xf, F):
    h = x[1] - x[0]
    e = min(int(xf // h), x.size - 2)
    f = np.zeros(2 * x.size)
    f[2 * e:2 * e + 4] = F * hermite((xf - x[e]) / h, h)
    return f[free]


def field(x, free, u, xs):
    """Deflection at positions xs from the free-dof vector u (Hermite interpolation)."""
    full = np.zeros(2 * x.size)
    full[free] = u
    h = x[1] - x[0]
    out = np.empty(len(xs))
    for i, xi in enumerate(xs):
        e = min(int(xi // h), x.size - 2)
        out[i] = hermite((xi - x[e]) / h, h) @ full[2 * e:2 * e + 4]
    return out


def test_a_wires_matrices_are_its_elements_summed_node_by_node():
    x = np.cumsum(np.r_[0.0, np.random.default_rng(7).uniform(0.1, 2.0, 40)])
    K, M, fg = wire_matrices(x, T, RHO, EJ)
    k, m, f = np.zeros((2 * x.size,) * 2), np.zeros((2 * x.size,) * 2), np.zeros(2 * x.size)
    for e, l in enumerate(np.diff(x)):
        d = np.arange(2 * e, 2 * e + 4)
        k[np.ix_(d, d)] += beam_stiffness(l, T, EJ)
        m[np.ix_(d, d)] += beam_mass(l, RHO)
        f[d] += beam_uniform_load(l, -RHO * GRAVITY)
    assert beam_stiffness(x[1] - x[0], T, EJ).shape == beam_mass(1.0, RHO).shape == (4, 4)
    assert np.array_equal(K.toarray(), k) and np.array_equal(M.toarray(), m) and np.array_equal(fg, f)


def test_hermite_shape_functions_and_the_kernels_copy_agree():
    l = 0.37
    N0, N1 = hermite(0.0, l), hermite(1.0, l)
    assert np.array_equal(N0, [1.0, 0.0, 0.0, 0.0]) and np.array_equal(N1, [0.0, 0.0, 1.0, 0.0])
    s = np.linspace(0.0, 1.0, 101)
    N = hermite(s, l)
    assert np.allclose(N[0] + N[2], 1.0, rtol=0, atol=1e-15)  # a rigid lift is interpolated exactly
    assert np.allclose(N[1] + l * N[2] + N[3], l * s, rtol=0, atol=1e-15)  # so is a rigid rotation, w = x
    k = kernels()
    xn = np.array([0.0, 0.5, 0.5 + l])
    out, dx = np.empty(4), np.empty(4)
    h = 1e-6 * l  # central differences: truncation h^2 (12 / l^3) / 6 ~ 1e-11, round-off 1e-16 / h ~ 1e-9
    for si in s[1:-1]:
        x = 0.5 + si * l
        k.shape(xn, 1, x, out)
        # s**3 (pow, one rounding) against s * s * s (two): a few ulps of terms of order 1
        assert np.allclose(out, hermite(si, l), rtol=0, atol=1e-14)
        k.shape_dx(xn, 1, x, dx)
        fd = (hermite((x + h - 0.5) / l, l) - hermite((x - h - 0.5) / l, l)) / (2 * h)
        assert np.allclose(dx, fd, rtol=0, atol=1e-7)


def series_static(xs, a, F, n_terms=200000):
    k = np.arange(1, n_terms + 1) * np.pi / L
    return np.array([(2 * F / L) * np.sum(np.sin(k * a) * np.sin(k * xi) / (T * k**2 + EJ * k**4)) for xi in xs])


def test_static_point_load_matches_series_and_string_formula():
    F, a = 120.0, 21.3  # load inside an element, not on a node
    x, K, M, free = pinned_beam(240)  # 0.25 m elements
    u = spla.spsolve(K, load_vector(x, free, a, F))
    xs = np.array([5.0, a, 40.0, 55.0])
    exact = series_static(xs, a, F)
    np.testing.assert_allclose(field(x, free, u, xs), exact, rtol=1e-3)
    # far from the tensioned-beam boundary layer (width 1/lambda = 0.1 m) the string formula holds,
    # and under the load the bending stiffness takes off F / (2 T lambda)
    lam = np.sqrt(T / EJ)
    string = F * a * (L - a) / (T * L)
    w_load = field(x, free, u, [a])[0]
    assert w_load == pytest.approx(string - F / (2 * T * lam), rel=2e-3)
    assert abs(w_load - string) == pytest.approx(F / (2 * T * lam), rel=0.05)


def test_free_vibration_frequencies_converge_at_order_four():
    i = np.arange(1, 13)
    exact = i * C / (2 * L) * np.sqrt(1 + EJ * (i * np.pi / L) ** 2 / T)
    errors = []
    for n_el in (15, 30, 60):
        x, K, M, free = pinned_beam(n_el)
        w2 = sla.eigh(K.toarray(), M.toarray(), eigvals_only=True, subset_by_index=[0, i.size - 1])
        f = np.sqrt(w2) / (2 * np.pi)
        errors.append(np.abs(f - exact) / exact)
    errors = np.array(errors)
    assert errors[-1].max() < 2e-6
    # observed order of the highest mode: Hermite cubics give h^4 for bending and h^6 for the string part
    order = np.log2(errors[:-1, -1] / errors[1:, -1])
    assert np.all(order > 3.8), order


def advance_beam(integ, n_steps, u, v, acc, x_nodes, dw, dt_, xc, dx, forces):
    k = kernels()
    n = u.size
    e0 = np.zeros(0, dtype=np.int64)
    return k.advance(n_steps, integ.a, u, v, acc, integ.M_band, integ.KwB_band, integ.c_diag, 0.0,
                     integ.chol_R, integ.chol_C, integ.chol_invd, x_nodes, dw, dt_, xc, dx, forces,
                     e0, e0, np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(1), np.zeros(1), np.ones(1), e0,
                     integ.Z, integ.z_lo, integ.z_hi, integ.G, np.zeros(0, dtype=np.int64), 5,
                     np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(0, dtype=np.int64), np.zeros((0, 0)), np.zeros(0))


def dof_maps(x, free):
    full = -np.ones(2 * x.size, dtype=np.int64)
    full[free] = np.arange(free.size)
    return np.ascontiguousarray(full[0::2]), np.ascontiguousarray(full[1::2])


def test_moving_constant_force_matches_modal_series():
    F, V, dt = 100.0, 0.5 * C, 0.25e-3
    x, K, M, free = pinned_beam(240)
    integ = make_integrator(M, K, K, np.zeros(free.size), 0.0, 0.0, np.zeros(0, dtype=np.int64),
                            np.zeros(0, dtype=np.int64), dt, 0.25, 0.5)
    n = free.size
    u, v, acc = np.zeros(n), np.zeros(n), np.zeros(n)
    dw, dt_ = dof_maps(x, free)
    xc = np.array([0.0])
    n_steps = int(round(L / V / dt)) - 1
    times, w_fe = [], []
    for s in range(n_steps):
        advance_beam(integ, 1, u, v, acc, x, dw, dt_, xc, V * dt, np.array([F]))
        times.append((s + 1) * dt)
        w_fe.append(field(x, free, u, [xc[0]])[0])
    times, w_fe = np.array(times), np.array(w_fe)
    # closed form: q_i'' + w_i^2 q_i = (2 F / (rho L)) sin(W_i t), from rest
    i = np.arange(1, 301)
    k = i * np.pi / L
    wi = np.sqrt((T * k**2 + EJ * k**4) / RHO)
    Wi = k * V
    P = 2 * F / (RHO * L)
    q = P / (wi**2 - Wi**2)[None, :] * (np.sin(Wi[None, :] * times[:, None])
                                        - (Wi / wi)[None, :] * np.sin(wi[None, :] * times[:, None]))
    w_ex = np.sum(q * np.sin(k[None, :] * (V * times)[:, None]), axis=1)
    err = np.max(np.abs(w_fe - w_ex)) / np.max(np.abs(w_ex))
    assert err < 0.01, err
    # and the moving-load amplification over the static string shape is visible (V = c/2)
    static_peak = F * (L / 2) ** 2 / (T * L)
    assert np.max(w_ex) > 1.05 * static_peak


def test_wave_speed_of_the_response_is_sqrt_T_over_rho():
    # a short force pulse at x0 on a long beam: for a string the displacement is a ramp that reaches
    # half its plateau at |x - x0| / c after the pulse's centre
    length, x0, dt = 200.0, 50.0, 0.1e-3
    x, K, M, free = pinned_beam(800, length=length)
    integ = make_integrator(M, K, K, np.zeros(free.size), 0.0, 0.0, np.zeros(0, dtype=np.int64),
                            np.zeros(0, dtype=np.int64), dt, 0.25, 0.5)
    n = free.size
    u, v, acc = np.zeros(n), np.zeros(n), np.zeros(n)
    dw, dt_ = dof_maps(x, free)
    stations = np.array([x0 + 20.0, x0 + 40.0, x0 + 60.0])
    pulse = 2e-3  # s, Hann pulse
    n_steps = int(0.7 / dt)
    rec = np.zeros((n_steps, stations.size))
    for s in range(n_steps):
        t = (s + 1) * dt
        f = 1000.0 * np.sin(np.pi * t / pulse) ** 2 if t < pulse else 0.0
        advance_beam(integ, 1, u, v, acc, x, dw, dt_, np.array([x0]), 0.0, np.array([f]))
        rec[s] = field(x, free, u, stations)
    times = (np.arange(n_steps) + 1) * dt
    plateau = 1000.0 * pulse / 2 / (2 * RHO * C)  # impulse / (2 rho c)
    arrivals = []
    for j in range(stations.size):
        above = np.flatnonzero(rec[:, j] >= 0.5 * plateau)
        arrivals.append(np.interp(0.5 * plateau, rec[above[0] - 1:above[0] + 1, j], times[above[0] - 1:above[0] + 1]))
    speed = np.polyfit(arrivals, stations, 1)[0]
    assert speed == pytest.approx(C, rel=0.01)
    assert np.max(rec[:, 0]) == pytest.approx(plateau, rel=0.05)
