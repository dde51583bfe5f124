"""The scaled system of one sweep: ``Ã Φ = b`` in the unknowns ``Φ = e^{W/λ} Ψ``.

:func:`~._linear.scaled_solve` solves it by LU or multigrid; this module builds it
from the assembled matrix in one compiled pass (:func:`scaled_system`).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .._compat import jit
from ._scatter import csr_find

__all__ = ["scaled_system"]


@jit
def _scaled_system(indptr, indices, data, interior, pos, Wi, phi, lam,
                   values):  # pragma: no cover - compiled
    """:func:`scaled_system` in one pass over the interior rows (indices sorted); without
    ``values`` the asymmetry and nnz only (``ptr``, ``idx``, ``val``, ``b`` left empty)."""
    n = len(interior)
    ptr = np.zeros(n + 1, np.int64)
    cap = 0
    for r in range(n if values else 0):
        cap += indptr[interior[r] + 1] - indptr[interior[r]]
    idx = np.empty(cap, np.int64)
    val = np.empty(cap)
    b = np.zeros(n if values else 0)
    worst, big, nnz, lower, matched, k = 0.0, 0.0, 0, 0, 0, 0
    for r in range(n):
        g = interior[r]
        d = 0.0
        for p in range(indptr[g], indptr[g + 1]):
            if indices[p] == g:
                d += data[p]
        dinv = 1.0 / d
        acc = 0.0
        for p in range(indptr[g], indptr[g + 1]):
            c, a = indices[p], data[p]
            j = pos[c]
            if j < 0:  # a boundary DOF: the right-hand side
                if values:
                    acc += a * np.exp((Wi[r] - phi[-j - 1]) / lam)
                continue
            if j >= n:  # neither (not a DOF of the system)
                continue
            nnz += 1
            big = max(big, abs(a))
            if j < r:
                lower += 1
            elif j > r:  # the upper entry against its mirror (asymmetry's rule)
                q = csr_find(indptr, indices, c, g)
                if q >= 0:
                    matched += 1
                    worst = max(worst, abs(a - data[q]))
                else:
                    worst = max(worst, abs(a))
            if not values:
                continue
            v = (a * np.exp((Wi[r] - Wi[j]) / lam)) * dinv
            if v != 0.0:
                idx[k] = j
                val[k] = v
                k += 1
        if values:
            ptr[r + 1] = k
            b[r] = dinv * -acc
    if matched != lower:  # lower entries without an upper mirror
        for r in range(n):
            g = interior[r]
            for p in range(indptr[g], indptr[g + 1]):
                c = indices[p]
                j = pos[c]
                if 0 <= j < r and csr_find(indptr, indices, c, g) < 0:
                    worst = max(worst, abs(data[p]))
    return worst, big, nnz, ptr, idx[:k], val[:k], b


def scaled_system(A, interior: np.ndarray, bdofs: np.ndarray, W: np.ndarray,
                  phi: np.ndarray, lam: float, *, values: bool = True):
    """The interior system of ``A Ψ = 0`` (``Ψ = e^{−φ/λ}`` on ``bdofs``) in the unknowns
    ``Φ = e^{W/λ} Ψ``, rows scaled to unit diagonal, with the interior block's asymmetry.

    ``Ã = diag(e^{W/λ}) A_II diag(e^{−W/λ})`` on A's own pattern, each row divided by
    its diagonal (its entries then span at most ``e^{−2κh}..1``), entries that are 0
    (stored zeros, underflow) dropped; ``b = −diag(1/a_ii) Σ_B a_iB e^{(W_i−φ_B)/λ}``.
    One compiled pass over the interior rows instead of the block extractions, the
    asymmetry and the scaling: 22.5 → 13.2 ms at the floor plan's 46k unknowns, the same
    Ã and b (medians of 9 in one process); with ``values=False`` 7.3 ms.

    Parameters
    ----------
    A : (N, N) sparse
    interior, bdofs : (n,) int, (nb,) int
        The unknowns (increasing) and the Dirichlet DOFs.
    W : (N,) float
        The scale (an estimate of V).
    phi : (nb,) float
        Boundary values (V) at ``bdofs``.
    lam : float
    values : bool
        False: the asymmetry and ``nnz`` only (no exponentials), ``At`` and ``b`` None.

    Returns
    -------
    worst, big : float
        :func:`asymmetry` of ``A[interior][:, interior]``.
    nnz : int
        Its stored entries.
    At : (n, n) csr_matrix or None
    b : (n,) float or None
    """
    A = sp.csr_matrix(A)
    if not A.has_sorted_indices:
        A = A.sorted_indices()
    N, n = A.shape[0], len(interior)
    pos = np.full(N, n, np.int64)
    pos[interior] = np.arange(n)
    pos[bdofs] = -1 - np.arange(len(bdofs))
    W = np.asarray(W, dtype=float)
    worst, big, nnz, ptr, idx, val, b = _scaled_system(
        A.indptr, A.indices, np.asarray(A.data, dtype=np.float64), np.asarray(interior, np.int64),
        pos, W[interior], np.asarray(phi, dtype=float), float(lam), bool(values))
    if not values:
        return worst, big, nnz, None, None
    return worst, big, nnz, sp.csr_matrix((val, idx, ptr), shape=(n, n)), b
