"""P2 systems on the multigrid path: the P1 functions as the first coarse level.

Checked against sparse LU on the same matrix (the discrete solution), and against
smoothed aggregation on the P2 matrix itself (the coarse level must not cost
iterations)."""

import numpy as np
import pytest

import femnav as fn
from femnav.fem import LazyBasis

WORLD = fn.World(fn.box((0, 0), (6, 4)), obstacles={"p": fn.disc((3, 2), 0.8)},
                 goals={"g": fn.disc((5.3, 3.3), 0.3)})


@pytest.fixture(scope="module")
def mesh():
    return fn.mesh_world(WORLD, 0.08)


@pytest.mark.parametrize("alpha", [0.0, 0.5])
def test_p2_amg_equals_lu(mesh, alpha, monkeypatch):
    problem = fn.NavigationProblem(WORLD, sigma=[[1.5, 0.3], [0.3, 1.0]], lam=0.7, alpha=alpha,
                                   costs={"g": 0.0, "p": 12.0, "wall": 15.0})
    lu = fn.solve(problem, mesh=mesh, order=2, solver="direct")
    mg = fn.solve(problem, mesh=mesh, order=2, solver="amg")
    assert "P1 coarse level" in mg.info["method"]
    assert np.abs(mg.V - lu.V).max() <= 1e-6 * np.ptp(lu.V)
    monkeypatch.setattr(LazyBasis, "coarse_prolongation", lambda self: None)
    sa = fn.solve(problem, mesh=mesh, order=2, solver="amg")
    assert "P1 coarse" not in sa.info["method"]
    assert mg.info["iterations"] < sa.info["iterations"]


def test_coarse_prolongation_reproduces_p1_functions(mesh):
    from femnav.fem import make_basis

    b2 = make_basis(mesh, 2)
    P = b2.coarse_prolongation()
    assert make_basis(mesh, 1).coarse_prolongation() is None
    v = mesh.mesh.p[0] * 2.0 - mesh.mesh.p[1] + 0.3  # a linear function at the vertices
    exact = 2.0 * b2.doflocs[0] - b2.doflocs[1] + 0.3
    # on straight edges the P2 node is the midpoint: P reproduces the linear function there
    # (curved boundary edges have their node on the curve, where the P1 function is not exact)
    nv, F = mesh.mesh.nvertices, mesh.mesh.facets
    mid = 0.5 * (mesh.mesh.p[:, F[0]] + mesh.mesh.p[:, F[1]])
    straight = np.r_[np.ones(nv, bool), np.linalg.norm(b2.doflocs[:, nv:] - mid, axis=0) < 1e-13]
    assert straight.mean() > 0.95
    np.testing.assert_allclose((P @ v)[straight], exact[straight], atol=1e-12)
