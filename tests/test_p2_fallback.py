"""P2 evaluation where the quadratic Ψ_h is not positive: log-space P1 on the red refinement."""

import numpy as np

from femnav.field._logspace import log_p2
from femnav.fem._p2 import P2_EDGES, SUB_SIMPLICES, p2_shape, sub_p1

LAM = 0.5


def node_barycentrics(nv):
    return np.vstack([np.eye(nv)] + [(np.eye(nv)[i] + np.eye(nv)[j]) / 2 for i, j in P2_EDGES[nv]])


def test_sub_p1_is_exact_for_a_linear_desirability():
    """Ψ linear in the barycentrics is reproduced exactly by P1 on any refinement, so
    V = −λ log Ψ and ∇V = −λ ∇Ψ/Ψ must come out exact (triangles and tetrahedra)."""
    rng = np.random.default_rng(0)
    for nv in (3, 4):
        c = rng.uniform(0.1, 2.0, nv) * np.exp(-rng.uniform(0, 40, nv))  # Ψ at the vertices
        Vd = -LAM * np.log(node_barycentrics(nv) @ c)
        b = rng.dirichlet(np.ones(nv), 500)
        lg = np.broadcast_to(rng.normal(size=(nv, nv - 1)), (500, nv, nv - 1)).copy()
        lg[:, 0] = -lg[:, 1:].sum(axis=1)  # barycentric gradients sum to 0
        V, g = sub_p1(np.tile(Vd, (500, 1)), b, lg, LAM)
        psi = b @ c
        assert np.allclose(V, -LAM * np.log(psi), rtol=0, atol=1e-10)
        assert np.allclose(g, -LAM * np.einsum("k,nkd->nd", c, lg) / psi[:, None], rtol=1e-8)


def test_negative_quadratic_desirability_is_flagged_and_replaced():
    """One vertex holds all of Ψ (the others e^{−60}): the quadratic Ψ_h is negative near
    the far side, log_p2 flags it, and the P1 refinement gives −λ log of a positive Ψ."""
    nv = 3
    Vd = np.array([0.0, 30.0, 30.0, 30.0, 30.0, 30.0])  # vertices, then edges (0,1),(1,2),(0,2)
    b = np.array([[0.2, 0.4, 0.4], [0.9, 0.05, 0.05]])
    N, dl = p2_shape(b)
    lg = np.broadcast_to(np.array([[-1.0, -1.0], [1.0, 0.0], [0.0, 1.0]]), (2, 3, 2)).copy()
    dN = np.einsum("nki,nid->nkd", dl, lg)
    _, _, ok = log_p2(np.tile(Vd, (2, 1)), N, dN, LAM)
    assert not ok[0] and ok[1]  # Ψ_h = b0(2b0 − 1) + ... < 0 at b0 = 0.2
    V, _ = sub_p1(np.tile(Vd, (2, 1))[:1], b[:1], lg[:1], LAM)
    # b = (0.2, 0.4, 0.4) lies in the middle piece (all bᵢ < 1/2), on the midpoints only:
    # every DOF there has V = 30
    assert SUB_SIMPLICES[nv][3] == (3, 4, 5)
    assert np.isclose(V[0], 30.0)
