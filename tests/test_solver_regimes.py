"""The iterative solver across regimes: minimum time, strong anisotropy, breakdown.

Checks against independent facts: the sparse LU of the same system, the
discrete maximum principle (min φ ≤ V ≤ max φ for Laplace), exactness of a
triangular solve, and the algebra of a skew matrix (BiCGStab must break down).
"""

import time

import numpy as np
import pytest
import scipy.sparse as sp

import femnav as fn
import femnav.linalg._linear as lin
from femnav.errors import SolverError
from femnav.geometry import MAZE_COSTS, corridor_world, maze_world
from femnav.linalg._krylov import guarded_krylov
from femnav.linalg._ordered import ordered_gauss_seidel, upper_weight


def test_minimum_time_maze_iterative_matches_direct():
    """The paper's maze at α = 100, λ = 0.04 (κh ≈ 7.5): AMG path = LU path."""
    problem = fn.NavigationProblem(maze_world(), sigma=2.0, lam=0.04, alpha=100.0,
                                   costs=MAZE_COSTS)
    mesh = fn.mesh_world(maze_world(), 0.15)
    V_amg = fn.solve(problem, mesh=mesh, solver="amg").V
    V_lu = fn.solve(problem, mesh=mesh, solver="direct").V
    assert np.all(np.isfinite(V_amg))
    assert np.max(np.abs(V_amg - V_lu)) <= 1e-5 * np.ptp(V_lu)


def test_strong_anisotropy_keeps_maximum_principle():
    """Σ eigenvalue ratio 1e6, Laplace, costs 0 and 20, symmetric SA + CG path."""
    problem = fn.NavigationProblem(corridor_world(1.5), sigma=np.diag([2.0, 2e-6]), lam=1.0,
                                   alpha=0.0, costs={"goal": 0.0, "obstacle": 20.0, "wall": 20.0})
    f = fn.solve(problem, h=3.0, solver="amg")
    assert f.info["method"].startswith("sa-cg")
    assert f.V.min() >= 0.0 and f.V.max() <= 20.0


def _skew(n):
    S = sp.diags([np.ones(n - 1), -np.ones(n - 1)], [1, -1], format="csr")
    return S


def test_bicgstab_breakdown_is_detected_at_once():
    """A skew matrix has rᵀA r = 0: BiCGStab's first step divides by zero."""
    n = 2000
    b = np.random.default_rng(1).standard_normal(n)
    t0 = time.perf_counter()
    x, res, status = guarded_krylov(_skew(n), b, None, method="bicgstab", maxiter=2500)
    assert status in ("nan", "stagnated")
    assert len(res) <= 60 and time.perf_counter() - t0 < 5
    assert np.all(np.isfinite(x))


def test_failed_chain_raises_early_naming_the_remedies(monkeypatch):
    """No attempt converges and the LU fall-back is switched off: SolverError, fast."""
    n = 3000
    A = sp.lil_matrix((n + 1, n + 1))
    A[:n, :n] = _skew(n) + 1e-14 * sp.identity(n)  # nearly singular, indefinite
    A[n, n] = 1.0
    A[:n, n] = -1e-3
    monkeypatch.setattr(lin, "DIRECT_FALLBACK", 0)
    t0 = time.perf_counter()
    with pytest.raises(SolverError, match="did not converge.*try"):
        lin.scaled_solve(A.tocsr(), np.arange(n), np.array([n]), np.zeros(1), np.zeros(n + 1),
                         1.0, solver="amg", amg="rs", maxiter=300)
    assert time.perf_counter() - t0 < 120


def test_ordered_gauss_seidel_is_exact_on_a_triangular_system():
    rng = np.random.default_rng(2)
    n = 500
    W = rng.permutation(n).astype(float)
    order = np.argsort(W)
    L = sp.random(n, n, density=0.01, random_state=3, format="csr")
    L = sp.tril(L, -1) * -0.1 + sp.identity(n)  # lower triangular in the order of W
    inv = np.empty(n, int)
    inv[order] = np.arange(n)
    P = sp.csr_matrix((np.ones(n), (order, np.arange(n))), shape=(n, n))
    At = (P @ L @ P.T).tocsr()  # row/col order[k] ↔ k: triangular in increasing W
    assert upper_weight(At, W) == 0.0
    x = rng.standard_normal(n)
    M = ordered_gauss_seidel(At, W)
    assert np.allclose(M @ (At @ x), x, rtol=1e-12, atol=1e-12)


def test_direct_limit_follows_row_density():
    """P2 rows (≈ 2× the nonzeros of P1) halve the unknowns LU is chosen for."""
    assert lin.direct_is_cheaper(150_000, 7 * 150_000)
    assert not lin.direct_is_cheaper(150_000, 14 * 150_000)
    n3 = lin.DIRECT_LIMIT_3D
    assert lin.direct_is_cheaper(n3 * 3 // 4, 15 * n3 * 3 // 4, dim3=True)
    assert not lin.direct_is_cheaper(n3 * 3 // 2, 15 * n3 * 3 // 2, dim3=True)
