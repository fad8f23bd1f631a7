"""The C step core of the FE moving window (fmus/catenary_fe_window/native/src/fewin.c) against the
numba kernel it ports: the same step data, the same inputs, the outputs and state step by step,
through the section's start (pinned rear end), shifts with absorbing ends, slack droppers and the
far section end (pinned front end, the window stops)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmus.common.fe.parameters import FEParameters
from fmus.catenary_fe_window.model import FEWindowCatenary
from fmus.catenary_fe_window.native.binding import NativeBuildError, NativeWindow, compile_library, load_library
from fmus.catenary_fe_window.parameters import WindowParameters, default_fe
from fmus.common.line import preset

V = 300 / 3.6
L = 57.0


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    try:
        return load_library(compile_library(tmp_path_factory.mktemp("fewin")))
    except NativeBuildError as e:
        if "no C compiler" in str(e):
            pytest.skip(str(e))
        raise


@pytest.mark.parametrize("fe, window, room, spans", [
    (FEParameters(element_length=1.0), WindowParameters(window_spans=5, spans_ahead=2), 0, 9),
    (FEParameters(element_length=1.0, dropper_curve=((0.0, 0.0), (0.002, 150.0), (0.01, 1100.0))),
     WindowParameters(window_spans=4, spans_ahead=1, window_ends="pinned"), 0, 9),
    # the state slides by its pointers at a shift (room for every shift, or for one: copied back every other)
    (FEParameters(element_length=1.0), WindowParameters(window_spans=5, spans_ahead=2), 4, 9),
    (FEParameters(element_length=1.0), WindowParameters(window_spans=5, spans_ahead=2), 1, 9),
    # the default window and element length (7 spans, 3 ahead, 0.5 m)
    (default_fe(), WindowParameters(), 4, 11),
])
def test_c_core_steps_as_the_numba_kernel(lib, fe, window, room, spans):
    line = preset("c270").with_overrides(n_spans=spans)
    m = FEWindowCatenary(line, fe, window, n_contacts=2, offsets=[0.0, -0.8], x_start=1.0, speed=V)
    c = NativeWindow(m, lib, room=room)
    configs, slack = set(), 0
    zmax = vmax = 0.0
    n = int((8 * L - 2.0) / V / 5e-3)
    for i in range(n):
        f = [160.0 + 60.0 * math.sin(2 * math.pi * 3 * i * 5e-3), 120.0]
        m.advance(5e-3, V, f)
        c.advance(5e-3, V, f)
        _, z, vz = m.contact_state()
        zc, vzc = c.contact_state()
        zmax = max(zmax, np.abs(z).max())
        vmax = max(vmax, np.abs(vz).max())
        np.testing.assert_allclose(zc, z, rtol=0, atol=1e-10 * max(zmax, 1e-3))
        np.testing.assert_allclose(vzc, vz, rtol=0, atol=1e-9 * max(vmax, 1e-2))
        assert c.s0 == m.s0
        configs.add((m.config.left_pinned, m.config.right_pinned))
        slack = max(slack, m.n_slack)
    assert c.shifts == m.shifts == line.n_spans - window.window_spans
    assert slack > 0
    if window.window_ends == "absorbing":
        assert configs == {(True, False), (False, False), (False, True)}
    np.testing.assert_allclose(c.state()[0], m.u, rtol=0, atol=1e-10 * np.abs(m.u).max())
    if room:
        assert c.m.slide == (c.shifts if room >= c.shifts else 1)
    np.testing.assert_array_equal(c.seg, m.seg)


def _twisted_solve(tf, b):
    """The C step's solve (fewin.c: twisted_solve) written out in numpy, row by row."""
    L, m, n = tf.L, tf.m, b.size
    x = b.copy()
    for j in range(m):  # top chain downwards, bottom chain upwards
        x[j] -= sum(L[j, i] * x[j - i] for i in range(1, 6) if j - i >= 0)
    for j in range(n - 1, m + 4, -1):
        x[j] -= sum(L[j, i] * x[j + i] for i in range(1, 6) if j + i < n)
    PT, PB, QT, QB, Si = tf.iface
    x[m:m + 5] = Si @ (x[m:m + 5] - PT @ x[m - 5:m] - PB @ x[m + 5:m + 10])
    x[m - 5:m] -= QT @ x[m:m + 5]
    x[m + 5:m + 10] -= QB @ x[m:m + 5]
    for j in range(m - 1, -1, -1):
        x[j] = L[j, 0] * x[j] - sum(L[j + i, i] * x[j + i] for i in range(1, 6))
    for j in range(m + 5, n):
        x[j] = L[j, 0] * x[j] - sum(L[j - i, i] * x[j - i] for i in range(1, 6))
    return x


@pytest.mark.parametrize("ends", ["absorbing", "pinned"])
def test_the_c_steps_step_data_are_k_eff_and_the_bands_rearranged(ends):
    """The twisted factor solves K_eff x = b as the FE kernel's banded Cholesky does (to round-off, for every
    end configuration the window reaches), and the span blocks hold M, beta K_wires and c bit for bit (spans
    share a block only where they are equal bit for bit)."""
    from fmus.common.fe.kernels_loader import kernels

    line = preset("c270").with_overrides(n_spans=6)
    m = FEWindowCatenary(line, FEParameters(element_length=1.0), WindowParameters(window_spans=4, spans_ahead=1,
                                                                                   window_ends=ends))
    sysw = m.system
    P = 4 * sysw.nodes_per_span
    rng = np.random.default_rng(7)
    assert len(sysw.configs) == (3 if ends == "absorbing" else 1)
    for cfg in sysw.configs.values():
        ig, tf, rb = cfg.integ, cfg.twisted, cfg.blocks
        assert sysw.n - tf.m - 5 in (tf.m, tf.m + 1)
        b = rng.standard_normal(sysw.n)
        ref = b.copy()
        kernels().band_cho_solve(ig.chol, ref)
        assert np.max(np.abs(_twisted_solve(tf, b) - ref)) <= 1e-12 * np.max(np.abs(ref))
        cols = np.concatenate([rb.span_of[s] * P + np.arange(P) for s in range(rb.span_of.size)]
                              + [rb.c.size - 4 + np.arange(4)])
        assert np.array_equal(rb.M[:, cols], ig.M_band) and np.array_equal(rb.K[:, cols], ig.KwB_band)
        assert np.array_equal(rb.c[cols], ig.c_diag)
