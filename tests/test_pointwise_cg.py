"""pointwise_cg: CG that stops when every unknown has a relative accuracy, against LU."""

import numpy as np
import pyamg
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from femnav.linalg._krylov import POINTWISE_ERROR, pointwise_cg


def screened(m=120, kappa_h=0.25):
    """5-point −Δ + κ² on an m × m grid, Ψ = 1 on the left edge: Ψ falls ≈ e^{−κx}
    across the grid, to about 1e−13 at the right edge."""
    A = pyamg.gallery.poisson((m, m), format="csr") + kappa_h**2 * sp.eye(m * m)
    b = np.zeros(m * m)
    b[::m] = 1.0  # the left neighbours (x = 0) of the first column
    return A.tocsr(), b


def test_every_entry_to_its_relative_accuracy():
    A, b = screened()
    ref = spla.spsolve(A.tocsc(), b)
    assert ref.min() < 1e-10 < ref.max()  # a wide dynamic range
    M = pyamg.smoothed_aggregation_solver(A).aspreconditioner()
    x, res, est = pointwise_cg(A, b, M, tol=1e-10)
    err = np.max(np.abs(x - ref) / ref)
    assert err <= POINTWISE_ERROR and est <= POINTWISE_ERROR
    assert err <= est  # the estimate bounds the error here (on the 1e6 corridor 2.4–3.7×)
    # a residual stop alone (the same tol) leaves the small entries inaccurate
    y, res_only, _ = pointwise_cg(A, b, M, tol=1e-10, rel_error=np.inf)
    assert len(res_only) < len(res)
    assert np.max(np.abs(y - ref) / ref) > 10 * POINTWISE_ERROR


def test_zero_entries_need_only_the_floor():
    # a block with zero right-hand side: its solution is exactly 0
    A, b = screened(m=40)
    n = A.shape[0]
    A2 = sp.block_diag([A, A]).tocsr()
    b2 = np.r_[b, np.zeros(n)]
    M = pyamg.smoothed_aggregation_solver(A2).aspreconditioner()
    x, res, est = pointwise_cg(A2, b2, M, tol=1e-10, floor=1e-14, maxiter=200)
    assert len(res) - 1 < 200 and est <= POINTWISE_ERROR
    ref = spla.spsolve(A.tocsc(), b)
    assert np.max(np.abs(x[:n] - ref) / np.maximum(ref, 1e-14)) <= POINTWISE_ERROR


def test_exact_start_returns_at_once():
    A, b = screened(m=30)
    ref = spla.spsolve(A.tocsc(), b)
    M = pyamg.smoothed_aggregation_solver(A).aspreconditioner()
    x, res, est = pointwise_cg(A, b, M, x0=ref, tol=1e-10)
    assert len(res) == 1 and np.array_equal(x, ref)


@pytest.mark.parametrize("rel_error", [1e-3, 1e-7])
def test_the_bound_is_what_is_asked(rel_error):
    A, b = screened(m=80)
    ref = spla.spsolve(A.tocsc(), b)
    M = pyamg.smoothed_aggregation_solver(A).aspreconditioner()
    x, res, est = pointwise_cg(A, b, M, tol=1e-6, rel_error=rel_error)
    assert np.max(np.abs(x - ref) / ref) <= rel_error
