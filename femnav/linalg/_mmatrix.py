"""The least symmetric zero-row-sum diffusion that makes a matrix an M-matrix (sign pattern)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["enforce_m_matrix"]


def enforce_m_matrix(A, cap=None, where: np.ndarray | None = None) -> sp.csr_matrix:
    """Add the least symmetric zero-row-sum diffusion making off-diagonals ≤ 0.

    ``d_ij = max(0, a_ij, a_ji)`` for ``i ≠ j`` (at most ``cap_ij`` when a cap is
    given); ``A ← A − D + diag(D 1)``.

    Parameters
    ----------
    A : (n, n) sparse
    cap : (n, n) sparse, optional
        Upper bound of the added diffusion per pair. :func:`assemble` passes the
        size of the convection entries, so only what the drift causes is
        upwinded: a positive entry of the diffusion matrix itself (3D meshes, or a
        mesh not Delaunay in the Σ⁻¹ metric) is left alone — removing it would add
        O(1) artificial diffusion, an inconsistent scheme.
    where : (n,) bool, optional
        Only pairs with an end in ``where`` are corrected (a local repair).

    Returns
    -------
    (n, n) scipy.sparse.csr_matrix
    """
    A = sp.csr_matrix(A)
    C = A.tocoo()
    off = C.row != C.col
    if where is not None:
        off &= where[C.row] | where[C.col]
    Apos = sp.csr_matrix((np.maximum(C.data[off], 0.0), (C.row[off], C.col[off])), shape=A.shape)
    if Apos.nnz == 0 or Apos.max() <= 0:
        return A
    D = Apos.maximum(Apos.T)
    if cap is not None:
        D = D.minimum(cap)
    D.eliminate_zeros()
    return (A - D + sp.diags(np.asarray(D.sum(axis=1)).ravel())).tocsr()
