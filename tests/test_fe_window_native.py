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
from fmus.catenary_fe_window.parameters import WindowParameters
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


@pytest.mark.parametrize("fe, window", [
    (FEParameters(element_length=1.0), WindowParameters(window_spans=5, spans_ahead=2)),
    (FEParameters(element_length=1.0, dropper_curve=((0.0, 0.0), (0.002, 150.0), (0.01, 1100.0))),
     WindowParameters(window_spans=4, spans_ahead=1, window_ends="pinned")),
])
def test_c_core_steps_as_the_numba_kernel(lib, fe, window):
    line = preset("c270").with_overrides(n_spans=9)
    m = FEWindowCatenary(line, fe, window, n_contacts=2, offsets=[0.0, -0.8], x_start=1.0, speed=V)
    c = NativeWindow(m, lib)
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
    np.testing.assert_allclose(c.u, m.u, rtol=0, atol=1e-10 * np.abs(m.u).max())
    np.testing.assert_array_equal(c.seg, m.seg)
