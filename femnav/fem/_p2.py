"""Isoparametric P2 evaluation of a field at located points (Ψ_h in log space)."""

from __future__ import annotations

import numpy as np

from ..field._logspace import log_p1, log_p2

__all__ = ["eval_p2", "p2_shape", "p2_jacobian", "sub_p1", "P2_EDGES", "SUB_SIMPLICES"]


# P2 shape functions in barycentric coordinates, in skfem's DOF order:
# the vertices, then the edges in this order (triangle / tetrahedron)
P2_EDGES = {3: ((0, 1), (1, 2), (0, 2)),
             4: ((0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3))}


# The red refinement of a P2 cell into P1 pieces on its DOFs (corners first; the
# tetrahedron's inner octahedron split around the diagonal between the midpoints of
# the opposite edges (0, 2) and (1, 3))
SUB_SIMPLICES = {3: ((0, 3, 5), (1, 3, 4), (2, 4, 5), (3, 4, 5)),
                 4: ((0, 4, 6, 7), (1, 4, 5, 8), (2, 5, 6, 9), (3, 7, 8, 9),
                     (6, 8, 4, 5), (6, 8, 5, 9), (6, 8, 9, 7), (6, 8, 7, 4))}


def _sub_maps(nv):
    """``(S, nv, nv)``: the parent barycentrics → each piece's barycentrics."""
    node_b = np.vstack([np.eye(nv)] + [(np.eye(nv)[i] + np.eye(nv)[j]) / 2
                                       for i, j in P2_EDGES[nv]])
    return np.stack([np.linalg.inv(node_b[list(sub)].T) for sub in SUB_SIMPLICES[nv]])


_SUB_MAPS = {nv: _sub_maps(nv) for nv in SUB_SIMPLICES}


def sub_p1(Vd, b, lg, lam, want_grad=True):
    """Log-space P1 on the red refinement of P2 cells: always a positive Ψ.

    Parameters
    ----------
    Vd : (K, n_loc) float
        V at the cells' P2 DOFs.
    b : (K, d+1) float
        Barycentrics of the points (reference ones in curved cells).
    lg : (K, d+1, d) float
        Gradients of those barycentrics.
    lam : float
    want_grad : bool

    Returns
    -------
    V : (K,) float
    grad : (K, d) float or None
    """
    nv = b.shape[1]
    M = _SUB_MAPS[nv]
    beta = np.einsum("sij,nj->nsi", M, b)
    s = np.argmax(beta.min(axis=2), axis=1)  # the piece containing the point
    beta = beta[np.arange(len(b)), s]
    nodes = np.asarray(SUB_SIMPLICES[nv])[s]
    Vn = np.take_along_axis(Vd, nodes, axis=1)
    grad_b = np.einsum("nij,njd->nid", M[s], lg) if want_grad else None
    return log_p1(Vn, beta, lam, grad_b)


def p2_shape(b):
    """``b : (N, d+1)`` barycentrics → values ``(N, n_loc)`` and d/dλ ``(N, n_loc, d+1)``."""
    N, nv = b.shape
    edges = P2_EDGES[nv]
    val = np.empty((N, nv + len(edges)))
    dl = np.zeros((N, nv + len(edges), nv))
    for i in range(nv):
        val[:, i] = b[:, i] * (2 * b[:, i] - 1)
        dl[:, i, i] = 4 * b[:, i] - 1
    for k, (i, j) in enumerate(edges):
        val[:, nv + k] = 4 * b[:, i] * b[:, j]
        dl[:, nv + k, i] = 4 * b[:, j]
        dl[:, nv + k, j] = 4 * b[:, i]
    return val, dl


def p2_jacobian(nodes, dl):
    """Isoparametric ``dx/dξ : (N, d, d)`` from the element nodes ``(N, n_loc, d)``."""
    dxi = dl[:, :, 1:] - dl[:, :, :1]  # d/dξ_j = d/dλ_j − d/dλ_0
    return np.einsum("nkd,nkj->ndj", nodes, dxi)


def eval_p2(fld, cells, bary, want_grad):
    """V (and ∇V) of the P2 field ``fld`` at points given by ``cells : (N,)`` and
    barycentrics ``bary : (N, d+1)`` of the straight cells; curved cells are inverted
    by Newton from the affine guess."""
    dofs = np.take(fld._cell_dofs, cells, axis=0)
    lg = np.take(fld._lambda_grad, cells, axis=0)
    curved = np.flatnonzero(fld._curved[cells])
    if curved.size:  # isoparametric cells: invert x(ξ) by Newton from the affine guess
        nodes = fld.basis.doflocs.T[dofs[curved]]
        x = np.einsum("nk,nkd->nd", bary[curved], fld.mesh.p.T[fld._t[cells[curved]]])
        b = bary[curved]
        for _ in range(4):
            phi, dl = p2_shape(b)
            r = x - np.einsum("nk,nkd->nd", phi, nodes)
            b[:, 1:] += np.linalg.solve(p2_jacobian(nodes, dl), r[..., None])[..., 0]
            b[:, 0] = 1.0 - b[:, 1:].sum(axis=1)
        bary = bary.copy()
        bary[curved] = b
        Jinv = np.linalg.inv(p2_jacobian(nodes, p2_shape(b)[1]))  # rows: ∇ξ_j
        lg[curved] = np.concatenate([-Jinv.sum(axis=1, keepdims=True), Jinv], axis=1)
    N, dl = p2_shape(bary)
    dN = np.einsum("nki,nid->nkd", dl, lg) if want_grad else None
    Vd = np.take(fld.V, dofs)
    V, g, ok = log_p2(Vd, N, dN, fld.lam, want_grad)
    bad = np.flatnonzero(~ok)
    if bad.size:  # Ψ_h not resolved there: log-space P1 on the cell's red refinement
        V[bad], gb = sub_p1(Vd[bad], bary[bad], lg[bad], fld.lam, want_grad)
        if want_grad:
            g[bad] = gb
    return V, g
