"""The warm start of the symmetric multigrid path (``scaled_solve(..., warm=True)``).

From an earlier solution the CG iteration must start near the answer: started
from the discrete solution itself it needs (almost) no iterations, and from the
solution of a coarser mesh it needs fewer than from zero; the answer is the
same discrete solution either way (checked against sparse LU)."""

import numpy as np

import femnav as fn
from femnav.fem import assemble, dirichlet_data, make_basis
from femnav.linalg import scaled_solve

WORLD = fn.World(fn.box((0, 0), (6, 4)), obstacles={"p": fn.disc((3, 2), 0.8)},
                 goals={"g": fn.disc((5.3, 3.3), 0.3)})
PROBLEM = fn.NavigationProblem(WORLD, sigma=1.0, lam=2.0,
                               costs={"g": 0.0, "p": 6.0, "wall": 8.0})


def _system(h):
    mesh = fn.mesh_world(WORLD, h)
    basis = make_basis(mesh, 1)
    A = assemble(PROBLEM, basis, lumped=True, upwind=True)
    bdofs, phi = dirichlet_data(PROBLEM, mesh, basis)
    interior = np.setdiff1d(np.arange(basis.N), bdofs)
    return mesh, A, interior, bdofs, phi


def _solve(system, W, warm):
    _, A, interior, bdofs, phi = system
    Wf = np.full(A.shape[0], float(np.mean(phi)))
    Wf[bdofs] = phi
    if W is not None:
        Wf[interior] = W[interior]
    Phi, info = scaled_solve(A, interior, bdofs, phi, Wf, PROBLEM.lam, solver="amg",
                             warm=warm)
    V = Wf.copy()
    V[interior] = Wf[interior] - PROBLEM.lam * np.log(Phi)
    return V, info


def test_warm_start_from_the_solution_and_from_a_coarse_one():
    fine = _system(0.1)
    mesh = fine[0]
    lu = fn.solve(PROBLEM, mesh=mesh, solver="direct").V
    cold, info_cold = _solve(fine, None, warm=False)
    assert "symmetric" in info_cold["method"]
    assert np.abs(cold - lu).max() <= 1e-6 * np.ptp(lu)
    # from the discrete solution: at most one iteration
    same, info_same = _solve(fine, lu, warm=True)
    assert info_same["iterations"] <= 1
    assert np.abs(same - lu).max() <= 1e-6 * np.ptp(lu)
    # from the solution of the mesh twice as coarse, evaluated at the fine nodes
    coarse = fn.solve(PROBLEM, 0.2, solver="direct")
    guess = coarse.value(mesh.mesh.p.T)
    warm, info_warm = _solve(fine, guess, warm=True)
    assert np.abs(warm - lu).max() <= 1e-6 * np.ptp(lu)
    assert info_warm["iterations"] < info_cold["iterations"]
