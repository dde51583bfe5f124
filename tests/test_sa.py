"""femnav's CSR smoothed aggregation against pyamg's SA with the same options."""

import numpy as np
import pyamg
import pytest
import scipy.sparse as sp

from femnav.linalg._sa import MAX_COARSE, SA_OMEGA, sa_hierarchy


def _fem_matrix(n=100, shift=0.01):
    # a P1-like 7-point stencil: the 2D 5-point matrix plus one diagonal coupling
    A = pyamg.gallery.poisson((n, n), format="csr")
    m = n * n
    off = -0.3 * sp.eye(m, k=n + 1) - 0.3 * sp.eye(m, k=-(n + 1))
    return (A + off + (0.6 + shift) * sp.eye(m)).tocsr()


@pytest.mark.parametrize("n, shift", [(100, 0.01), (140, 0.0), (80, 1.0)])
def test_pyamg_sa_in_csr(n, shift):
    """The first level is pyamg's exactly; the whole hierarchy preconditions CG as well
    (below the first level pyamg's BSR products keep cancelled zero blocks, which its
    θ = 0 strength counts as links, so the coarser aggregates may differ a little)."""
    A = _fem_matrix(n, shift)
    ref = pyamg.smoothed_aggregation_solver(
        A, symmetry="symmetric", max_coarse=MAX_COARSE,
        smooth=("jacobi", {"weighting": "local", "omega": SA_OMEGA}))
    ml = sa_hierarchy(A)
    assert abs(len(ml.levels) - len(ref.levels)) <= 1 and len(ml.levels) >= 3
    assert all(lev.A.format == "csr" for lev in ml.levels)
    assert abs(ml.levels[0].P - sp.csr_matrix(ref.levels[0].P)).max() <= 1e-14
    assert abs(ml.levels[1].A - sp.csr_matrix(ref.levels[1].A)).max() \
        <= 1e-13 * abs(ref.levels[1].A).max()
    assert ml.levels[-1].A.shape[0] <= MAX_COARSE
    assert abs(ml.operator_complexity() - ref.operator_complexity()) <= 0.02
    b = np.random.default_rng(1).random(A.shape[0])
    its = []
    for h in (ml, ref):
        res = []
        h.solve(b, tol=1e-10, accel="cg", residuals=res, maxiter=200)
        its.append(len(res))
    assert its[0] <= its[1] + 1, its


def test_p_multigrid_top_level():
    # a given first prolongation: the coarse level is its Galerkin operator
    A = _fem_matrix(40)
    m = A.shape[0]
    E = sp.eye(m, format="csr")
    P = sp.csr_matrix(E[:, ::2] + sp.eye(m, k=-1, format="csr")[:, ::2] * 0.5)
    ml = sa_hierarchy(A, P)
    assert (ml.levels[0].P != P).nnz == 0
    assert abs(ml.levels[1].A - (P.T @ A @ P)).max() <= 1e-13 * abs(A).max()
    x = np.random.default_rng(2).random(m)
    res = []
    ml.solve(A @ x, tol=1e-10, accel="cg", residuals=res, maxiter=100)
    assert len(res) < 40
