"""A DOF whose Ψ underflows against the first scale: a node fenced in by boundary nodes
of cost 100 at λ = 0.1 (Ψ = e⁻¹⁰⁰⁰ relative to a scale of 0). The floor moved its V up
by λ·log(1/noise) ≈ 2.8 a sweep, and after 20 sweeps the solve raised "lost positivity"
(the gripper C-space at collision cost 100, h = 0.1, n_theta = 18); now the next scale
goes up 700 λ there, below V and at most to the matrix's own upper bound."""

import numpy as np
import pytest
import scipy.sparse as sp

from femnav.linalg import sweep_solve


def pocket():
    """A chain 0–1–2–3–4 (0 the goal, φ = 0, a little screening at 4) and a node 5 whose
    only neighbours are the walls 6 and 7 (φ = 100)."""
    n = 8
    A = sp.lil_matrix((n, n))
    for i, j in [(0, 1), (1, 2), (2, 3), (3, 4), (5, 6), (5, 7)]:
        A[i, j] -= 1
        A[j, i] -= 1
        A[i, i] += 1
        A[j, j] += 1
    A[4, 4] += 0.01
    return A.tocsr(), np.array([1, 2, 3, 4, 5]), np.array([0, 6, 7]), np.array([0.0, 100.0, 100.0])


@pytest.mark.parametrize("solver", ["amg", "direct"])
def test_an_underflowing_dof_is_rescaled_not_lost(solver):
    A, interior, bd, phi = pocket()
    lam = 0.1
    V, info = sweep_solve(A, interior, bd, phi, np.zeros(A.shape[0]), lam, solver=solver)
    assert info["sweeps"] <= 4
    # the pocket: Ψ₅ is its neighbours' e^{−φ/λ}, so V₅ = 100 exactly (to the solve's tolerance)
    assert abs(V[5] - 100.0) < 1e-6
    # the chain has no underflow: its Ψ solves the linear system directly
    chain = np.array([1, 2, 3, 4])
    Aii = A[chain][:, chain].toarray()
    psi = np.linalg.solve(Aii, -A[chain][:, [0]].toarray()[:, 0] * 1.0)
    np.testing.assert_allclose(V[chain], -lam * np.log(psi), rtol=0, atol=1e-9)
