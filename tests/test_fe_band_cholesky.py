"""The FE kernels' banded Cholesky (kernels.band_cholesky, plain double arithmetic in a fixed order)
against LAPACK's (scipy.linalg.cholesky_banded) to round-off on the FE's own K_eff and on a wider
band, a matrix that is not positive definite refused at its first bad pivot, and the static
design solve (assembly.spd_solve) with a round-off residual, refusing a wire that is not held."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp

from fmus.catenary_fe.model import FECatenary
from fmus.common.fe.assembly import spd_solve
from fmus.common.fe.kernels_loader import kernels
from fmus.common.fe.newmark import newmark_constants, to_lower_band
from fmus.common.fe.parameters import FEParameters
from fmus.common.line import LineError, preset

EPS = np.finfo(float).eps


@pytest.fixture(scope="module")
def fe():
    return FECatenary(preset("c270").with_overrides(n_spans=3), FEParameters(element_length=0.5), x_start=60.0)


def test_factor_of_the_fe_step_matrix_agrees_with_lapack_to_round_off(fe):
    s = fe.system
    a = newmark_constants(5e-4, 0.25, 0.5)
    K_eff = s.K + a[0] * s.M + a[1] * s.C
    ab = to_lower_band(K_eff)
    want = sla.cholesky_banded(ab, lower=True)
    got = ab.copy()
    assert kernels().band_cholesky(got) == -1
    # Cholesky is backward stable: the factors of a well-conditioned matrix agree to a few ulps of the
    # largest entry of each column
    scale = np.abs(want).max(axis=0)
    assert np.all(np.abs(got - want) <= 64 * EPS * scale)


def test_wider_band_and_a_matrix_that_is_not_positive_definite():
    rng = np.random.default_rng(3)
    n, u = 60, 8
    B = np.triu(np.tril(rng.standard_normal((n, n)), 0), -u)  # lower band, bandwidth u
    A = B @ B.T + n * np.eye(n)  # symmetric positive definite, half-bandwidth 2u
    ab = to_lower_band(sp.csc_matrix(A), u=2 * u)
    got = ab.copy()
    assert kernels().band_cholesky(got) == -1
    x = rng.standard_normal(n)
    y = A @ x
    kernels().band_cho_solve(got, y)
    np.testing.assert_allclose(y, x, rtol=0, atol=1e3 * EPS * np.abs(x).max())
    A[20, 20] = -1.0  # an indefinite pivot: refused there, not a NaN factor
    assert kernels().band_cholesky(to_lower_band(sp.csc_matrix(A), u=2 * u)) == 20


def test_static_solve_has_a_round_off_residual_and_refuses_a_wire_that_is_not_held(fe):
    K = fe.system.K.tocsc()  # supports eliminated: symmetric positive definite
    f = np.random.default_rng(5).standard_normal(K.shape[0])
    x = spd_solve(K, f)
    # backward stability (bandwidth 5): the residual is a few ulps of |K| |x|
    bound = 64 * EPS * (abs(K) @ np.abs(x))
    assert np.all(np.abs(K @ x - f) <= bound + 64 * EPS * np.abs(f))
    with pytest.raises(LineError, match="not positive definite"):
        spd_solve(sp.csc_matrix(K.shape), np.ones(K.shape[0]))  # nothing holds the wire
