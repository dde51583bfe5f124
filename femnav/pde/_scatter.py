"""Cell matrices → one CSR matrix, duplicates summed, in one compiled pass (numba).

Every assembly (P1 and P2, 2D and 3D) ends in the same step: the entries of
all cell matrices, indexed by their global DOFs, become one CSR matrix with
the duplicates summed. scipy's ``coo_matrix(...).tocsr()`` needs the row and
column index arrays spelled out per entry (``repeat``/``tile`` of the element
DOFs), a bucket sort, a column sort of every row and a merge; measured at
933k P2 DOFs that was 2.9 s of the 8.4 s P2 assembly. :func:`cells_to_csr`
reads the element DOFs directly, buckets the entries by row, and merges each
row's duplicates with a marker array (``O(entries)``; only each row's distinct
columns are sorted). Several value arrays with the same pattern (diffusion and
mass) share the pass. The pattern keeps explicit zeros: the shortest-path
estimate reads a stored entry as an edge.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .._compat import jit

__all__ = ["cells_to_csr"]


@jit
def _scatter(dofs, vals, li, lj, sym, diag, n):  # pragma: no cover - compiled
    nc, m, k = dofs.shape[0], li.shape[0], vals.shape[0]
    has_diag = diag.shape[1] == n
    start = np.zeros(n + 1, np.int64)
    for c in range(nc):
        for e in range(m):
            start[dofs[c, li[e]] + 1] += 1
            if sym and li[e] != lj[e]:
                start[dofs[c, lj[e]] + 1] += 1
    if has_diag:
        start[1:] += 1
    for i in range(n):
        start[i + 1] += start[i]
    total = start[n]
    cols = np.empty(total, np.int32)
    data = np.empty((k, total))
    nxt = start[:n].copy()
    if has_diag:
        for i in range(n):
            cols[nxt[i]] = i
            for q in range(k):
                data[q, nxt[i]] = diag[q, i]
            nxt[i] += 1
    for c in range(nc):
        for e in range(m):
            r, s = dofs[c, li[e]], dofs[c, lj[e]]
            p = nxt[r]
            nxt[r] += 1
            cols[p] = s
            for q in range(k):
                data[q, p] = vals[q, c, e]
            if sym and li[e] != lj[e]:
                p = nxt[s]
                nxt[s] += 1
                cols[p] = r
                for q in range(k):
                    data[q, p] = vals[q, c, e]
    # merge each row's duplicates in place (the write position never passes the read one)
    marker = np.full(n, -1, np.int64)
    indptr = np.zeros(n + 1, np.int64)
    out = 0
    for i in range(n):
        first = out
        for p in range(start[i], start[i + 1]):
            j = cols[p]
            at = marker[j]
            if at < first:
                marker[j] = out
                cols[out] = j
                for q in range(k):
                    data[q, out] = data[q, p]
                out += 1
            else:
                for q in range(k):
                    data[q, at] += data[q, p]
        for a in range(first + 1, out):  # insertion sort of the row's distinct columns
            j = cols[a]
            b = a - 1
            while b >= first and cols[b] > j:
                b -= 1
            b += 1
            if b < a:
                for q in range(k):
                    v = data[q, a]
                    for t in range(a, b, -1):
                        data[q, t] = data[q, t - 1]
                    data[q, b] = v
                for t in range(a, b, -1):
                    cols[t] = cols[t - 1]
                cols[b] = j
        indptr[i + 1] = out
    return indptr, cols[:out].copy(), data[:, :out].copy()


def cells_to_csr(dofs: np.ndarray, values, n: int, pairs=None, symmetric: bool = False,
                 diagonal=None) -> list[sp.csr_matrix]:
    """Sum cell matrices into CSR matrices of one shared pattern.

    Parameters
    ----------
    dofs : (nc, nl) int
        Global DOFs of each cell.
    values : (nc, m) float, (k, nc, m) float, or a sequence of (nc, m) arrays
        Entry ``e`` of cell ``c`` goes to ``(dofs[c, li[e]], dofs[c, lj[e]])``;
        several arrays give several matrices on the same pattern (a
        C-contiguous ``(k, nc, m)`` array is used without a copy).
    n : int
        Matrix size.
    pairs : ((m,) int, (m,) int), optional
        Local rows and columns ``(li, lj)`` of the ``m`` entries; default all
        ``nl × nl`` in row-major order (a full cell matrix, ``m = nl²``).
    symmetric : bool
        Each entry with ``li ≠ lj`` also goes to the transposed position (give
        the pairs ``li < lj`` once).
    diagonal : (n,) float, or a sequence of them, optional
        Added on the diagonal (which is then in the pattern of every row).

    Returns
    -------
    list of (n, n) csr_matrix
        One per value array, with sorted indices and no duplicates.
    """
    if isinstance(values, np.ndarray):
        V = values[None] if values.ndim == 2 else values
    else:
        V = np.stack(list(values))
    V = np.ascontiguousarray(V, dtype=np.float64)
    k = V.shape[0]
    if n >= 2**31 - 1:
        raise ValueError(f"internal: {n} DOFs exceed 32-bit column indices")
    dofs = np.ascontiguousarray(dofs, dtype=np.int32)
    nl = dofs.shape[1]
    if pairs is None:
        li, lj = np.divmod(np.arange(nl * nl), nl)
    else:
        li, lj = pairs
    li, lj = np.asarray(li, np.int64), np.asarray(lj, np.int64)
    if V.shape[1:] != (dofs.shape[0], len(li)):
        raise ValueError(f"internal: values of shape {V.shape[1:]} for {dofs.shape[0]} cells "
                         f"and {len(li)} entries")
    if diagonal is None:
        D = np.zeros((k, 0))
    else:
        D = np.ascontiguousarray(np.stack([diagonal] if isinstance(diagonal, np.ndarray)
                                          else list(diagonal)), dtype=np.float64)
    indptr, indices, data = _scatter(dofs, V, li, lj, bool(symmetric), D, int(n))
    out = []
    for q in range(k):
        A = sp.csr_matrix((data[q], indices if q == 0 else indices.copy(), indptr),
                          shape=(n, n))
        A.has_sorted_indices = True
        out.append(A)
    return out
