"""P2 diffusion and mass matrices without quadrature loops on straight (affine) cells.

On an affine simplex the P2 basis functions are polynomials in the barycentrics
λ: a vertex function ``λ_a(2λ_a − 1)`` and an edge function ``4λ_aλ_b``. Their
gradients are linear combinations ``∇φ_k = Σ_a c_ka(λ) ∇λ_a`` with ``c`` linear in
λ, so the cell matrices are fixed tensors contracted with per-cell data:

* diffusion ``½∫Σ∇φ_k·∇φ_l = |T| Σ_ab (½∇λ_a·Σ∇λ_b) Q[a, b, k, l]``, with
  ``Q[a, b, k, l]`` the cell average of ``c_ka c_lb`` (degree 2);
* mass ``∫φ_kφ_l = |T| P[k, l]``, ``P`` the cell average of ``φ_kφ_l`` (degree 4).

``Q`` and ``P`` are computed once per element type with scikit-fem's exact
quadrature on the reference simplex. Cells whose edge nodes were moved onto a
curve (isoparametric boundary cells of :func:`~femnav.mesh.p2_mesh`) are
assembled by scikit-fem's quadrature, on those cells only. Both matrices come
out of one compiled scatter (:func:`~._scatter.cells_to_csr`), which replaced the
COO → CSR conversion that dominated scikit-fem's assembly.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import scipy.sparse as sp
import skfem

from .._simplex import affine_maps
from ..linalg._scatter import cells_to_csr

__all__ = ["p2_diffusion_and_mass"]


@lru_cache(maxsize=2)
def _tensors(d: int):
    """``(pairs, Q, P)`` of the P2 element in dimension ``d`` (2 or 3).

    ``pairs[k]`` are the two vertices of local edge DOF ``d + 1 + k``, read from
    scikit-fem's own DOF locations on a reference cell (so the local order is the
    one :class:`skfem.CellBasis` uses)."""
    from skfem.quadrature import get_quadrature
    from skfem.refdom import RefTet, RefTri

    mesh = skfem.MeshTri() if d == 2 else skfem.MeshTet()
    elem = skfem.ElementTriP2() if d == 2 else skfem.ElementTetP2()
    ref = skfem.CellBasis(mesh, elem, intorder=2)
    loc = ref.doflocs[:, ref.element_dofs[:, 0]].T  # (n_local, d)
    verts = mesh.p[:, mesh.t[:, 0]].T
    nv = d + 1
    pairs = []
    for x in loc[nv:]:
        hit = [(a, b) for a in range(nv) for b in range(a + 1, nv)
               if np.allclose(0.5 * (verts[a] + verts[b]), x)]
        assert len(hit) == 1, "internal: P2 edge DOF not at an edge midpoint"
        pairs.append(hit[0])
    X, w = get_quadrature(RefTri if d == 2 else RefTet, 4)
    w = w / w.sum()  # cell averages
    lam = np.vstack([1.0 - X.sum(axis=0), X])  # (nv, nq) barycentrics
    nl = nv + len(pairs)
    phi = np.empty((nl, lam.shape[1]))
    c = np.zeros((nl, nv, lam.shape[1]))  # ∇φ_k = Σ_a c[k, a] ∇λ_a
    for a in range(nv):
        phi[a] = lam[a] * (2 * lam[a] - 1)
        c[a, a] = 4 * lam[a] - 1
    for k, (a, b) in enumerate(pairs):
        phi[nv + k] = 4 * lam[a] * lam[b]
        c[nv + k, a] = 4 * lam[b]
        c[nv + k, b] = 4 * lam[a]
    Q = np.einsum("kaq,lbq,q->abkl", c, c, w)
    P = np.einsum("kq,lq,q->kl", phi, phi, w)
    return tuple(pairs), Q, P


def _curved_cells(basis) -> np.ndarray:
    """Cells whose edge DOFs are not at their edge midpoints (moved onto a curve)."""
    mesh = basis.mesh
    d = mesh.p.shape[0]
    pairs, _, _ = _tensors(d)
    dofs = basis.element_dofs
    x = basis.doflocs
    curved = np.zeros(mesh.nelements, bool)
    scale = float(np.ptp(mesh.p, axis=1).max()) or 1.0
    for k, (a, b) in enumerate(pairs):
        mid = 0.5 * (x[:, dofs[a]] + x[:, dofs[b]])
        curved |= np.abs(x[:, dofs[d + 1 + k]] - mid).max(axis=0) > 1e-12 * scale
    return np.flatnonzero(curved)


def p2_diffusion_and_mass(basis, S: np.ndarray, mass: bool) -> tuple[sp.csr_matrix,
                                                                     sp.csr_matrix | None]:
    """``½∫Σ∇u·∇v`` and (when ``mass``) the consistent mass ``∫uv`` of a P2 basis.

    The same matrices as scikit-fem's quadrature (to rounding), several times faster.

    Parameters
    ----------
    basis : skfem.CellBasis
        ``ElementTriP2`` or ``ElementTetP2`` on a (possibly isoparametric) mesh.
    S : (d, d) float
    mass : bool

    Returns
    -------
    D : (N, N) csr_matrix
    M : (N, N) csr_matrix or None
    """
    mesh = basis.mesh
    d = mesh.p.shape[0]
    _, Q, P = _tensors(d)
    curved = _curved_cells(basis)
    is_straight = np.ones(mesh.nelements, bool)
    is_straight[curved] = False
    straight = np.flatnonzero(is_straight)
    t = np.ascontiguousarray(mesh.t[:, straight].T)
    _, tinv, det, flat = affine_maps(mesh.p.T, t)
    flat |= np.abs(det) <= 1e-13 * np.abs(det).max(initial=0.0)
    tinv[flat] = 0.0
    vol = np.where(flat, 0.0, np.abs(det)) / np.prod(np.arange(1, d + 1))
    G = np.concatenate([-tinv.sum(axis=1, keepdims=True), tinv], axis=1)  # (nc, d+1, d)
    Gab = np.einsum("cad,de,cbe->cab", G, 0.5 * S, G) * vol[:, None, None]
    nl = Q.shape[-1]
    li, lj = np.triu_indices(nl)  # both matrices are symmetric: the pairs k ≤ l once
    ns, nc = len(t), len(t) + len(curved)
    # (diffusion, mass) entries per cell, the straight cells first, then the curved ones
    values = np.empty((2 if mass else 1, nc, len(li)))
    np.matmul(Gab.reshape(ns, -1), Q[:, :, li, lj].reshape((d + 1) ** 2, len(li)),
              out=values[0, :ns])
    if mass:
        np.multiply(vol[:, None], P[li, lj][None], out=values[1, :ns])
    if curved.size:
        values[:, ns:] = _curved_matrices(basis, curved, S, mass)[:, :, li, lj]
    cells = np.concatenate([straight, curved])
    mats = cells_to_csr(basis.element_dofs[:, cells].T, values, basis.N, pairs=(li, lj),
                        symmetric=True)
    return mats[0], (mats[1] if mass else None)


def _curved_matrices(basis, cells: np.ndarray, S: np.ndarray, mass: bool) -> np.ndarray:
    """``(1 or 2, len(cells), n_local, n_local)``: diffusion (and mass) matrices of the
    isoparametric cells ``cells`` by scikit-fem's quadrature, in the local order of
    ``basis.element_dofs[:, cells]``.

    Assembled on a mesh of those cells alone: a ``CellBasis`` on the whole mesh
    (even restricted to some elements) builds the whole mesh's DOF maps (2 s at
    1e6 DOFs) for a few hundred cells."""
    from skfem import BilinearForm

    mesh, d = basis.mesh, basis.mesh.p.shape[0]
    nv = d + 1
    tg = mesh.t[:, cells]
    verts, tl = np.unique(tg, return_inverse=True)
    tl = tl.reshape(tg.shape)
    linear = (skfem.MeshTri if d == 2 else skfem.MeshTet)(mesh.p[:, verts], tl)
    sub_edges = linear.t2f if d == 2 else linear.t2e  # (n_local_edges, k): local order kept
    nodes = np.empty((d, len(verts) + int(sub_edges.max()) + 1))
    nodes[:, : len(verts)] = mesh.p[:, verts]
    nodes[:, len(verts) + sub_edges.ravel()] = basis.doflocs[:, basis.element_dofs[nv:, cells]
                                                            .ravel()]
    sub = (skfem.MeshTri2 if d == 2 else skfem.MeshTet2)(nodes, tl)
    cb = skfem.CellBasis(sub, basis.elem, intorder=4)

    @BilinearForm
    def diffusion(u, v, w):
        return 0.5 * sum(S[a, b] * u.grad[b] * v.grad[a] for a in range(d) for b in range(d))

    forms = [diffusion] + ([BilinearForm(lambda u, v, w: u * v)] if mass else [])
    # tolocal: (cells, trial j, test i); both forms are symmetric, so either order
    return np.stack([f.coo_data(cb).tolocal() for f in forms])
