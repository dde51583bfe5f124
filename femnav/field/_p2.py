"""Isoparametric P2 evaluation of a field at located points (Ψ_h in log space)."""

from __future__ import annotations

import numpy as np

from ._logspace import log_p2

__all__ = ["eval_p2", "p2_shape", "p2_jacobian", "P2_EDGES"]


# P2 shape functions in barycentric coordinates, in skfem's DOF order:
# the vertices, then the edges in this order (triangle / tetrahedron)
P2_EDGES = {3: ((0, 1), (1, 2), (0, 2)),
             4: ((0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3))}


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
    return log_p2(np.take(fld.V, dofs), N, dN, fld.lam, want_grad)
