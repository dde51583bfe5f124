"""Compiled (numba) assembly pieces: P1 cell matrices, and cell matrices → CSR.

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

:func:`p1_cell_pairs` computes the P1 diffusion entries of every cell (the
pairs i < j of ``½∫Σ∇λ_i·∇λ_j``), the diagonal (minus their row sums) and the
lumped mass in one pass over the cells: the numpy version (inverse affine maps,
einsum per pair, two bincounts) made (n, d+1, d) temporaries and took 4–5 s at
1.6M tetrahedra.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .._compat import jit

__all__ = ["complement", "cells_to_csr", "p1_cell_pairs", "row_signs", "asymmetry", "csr_find"]

FLAT_EDGES = 1e-12  # a cell is flat when |det| ≤ this · ∏|edges from vertex 0| (as affine_maps)
FLAT_MAX = 1e-13  # ... or when |det| ≤ this · max |det| over the mesh


@jit
def _p1_pairs(p, t, S, n):  # pragma: no cover - compiled
    nc, d = t.shape[0], p.shape[1]
    nl = d + 1
    npair = nl * (nl - 1) // 2
    e = np.empty((d, d))
    adj = np.empty((d, d))
    det = np.empty(nc)
    flat = np.zeros(nc, np.bool_)
    dmax = 0.0
    for c in range(nc):
        scale = 1.0
        for i in range(d):
            sq = 0.0
            for a in range(d):
                e[i, a] = p[t[c, i + 1], a] - p[t[c, 0], a]
                sq += e[i, a] * e[i, a]
            scale *= np.sqrt(sq)
        if d == 2:
            dt = e[0, 0] * e[1, 1] - e[0, 1] * e[1, 0]
        else:
            dt = (e[0, 0] * (e[1, 1] * e[2, 2] - e[1, 2] * e[2, 1])
                  + e[0, 1] * (e[1, 2] * e[2, 0] - e[1, 0] * e[2, 2])
                  + e[0, 2] * (e[1, 0] * e[2, 1] - e[1, 1] * e[2, 0]))
        det[c] = dt
        flat[c] = not abs(dt) > FLAT_EDGES * scale
        dmax = max(dmax, abs(dt))
    K = np.zeros((nc, npair))
    diag = np.zeros(n)
    mass = np.zeros(n)
    G = np.empty((nl, d))
    SG = np.empty((nl, d))
    fact = 2.0 if d == 2 else 6.0
    for c in range(nc):
        dt = det[c]
        if flat[c] or abs(dt) <= FLAT_MAX * dmax:
            continue
        for i in range(d):
            for a in range(d):
                e[i, a] = p[t[c, i + 1], a] - p[t[c, 0], a]
        if d == 2:
            adj[0, 0], adj[0, 1] = e[1, 1], -e[1, 0]
            adj[1, 0], adj[1, 1] = -e[0, 1], e[0, 0]
        else:
            for i in range(3):
                u, w = (i + 1) % 3, (i + 2) % 3
                adj[i, 0] = e[u, 1] * e[w, 2] - e[u, 2] * e[w, 1]
                adj[i, 1] = e[u, 2] * e[w, 0] - e[u, 0] * e[w, 2]
                adj[i, 2] = e[u, 0] * e[w, 1] - e[u, 1] * e[w, 0]
        for a in range(d):
            G[0, a] = 0.0
        for i in range(d):
            for a in range(d):
                G[i + 1, a] = adj[i, a] / dt
                G[0, a] -= G[i + 1, a]
        for i in range(nl):
            for a in range(d):
                acc = 0.0
                for b in range(d):
                    acc += G[i, b] * S[b, a]
                SG[i, a] = 0.5 * acc
        vol = abs(dt) / fact
        k = 0
        for i in range(nl):
            mass[t[c, i]] += vol / nl
            for j in range(i + 1, nl):
                acc = 0.0
                for a in range(d):
                    acc += SG[i, a] * G[j, a]
                acc *= vol
                K[c, k] = acc
                diag[t[c, i]] -= acc
                diag[t[c, j]] -= acc
                k += 1
    return K, diag, mass


def p1_cell_pairs(p: np.ndarray, t: np.ndarray, S: np.ndarray, n: int):
    """P1 diffusion entries ``½∫Σ∇λ_i·∇λ_j`` per cell and pair i < j, and their diagonal.

    Parameters
    ----------
    p : (n_nodes, d) float
    t : (nc, d+1) int
    S : (d, d) float
    n : int
        Number of vertices.

    Returns
    -------
    K : (nc, (d+1)d/2) float
        In the order of ``np.triu_indices(d + 1, 1)``; 0 on flat cells
        (:data:`FLAT_EDGES`, :data:`FLAT_MAX`).
    diag : (n,) float
        Minus the row sums of the off-diagonal entries (the rows of a P1
        diffusion matrix sum to zero).
    mass : (n,) float
        Lumped mass: volume / (d + 1) summed over the cells at each vertex.
    """
    return _p1_pairs(np.ascontiguousarray(p, dtype=np.float64),
                     np.ascontiguousarray(t, dtype=np.int64),
                     np.ascontiguousarray(S, dtype=np.float64), int(n))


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


@jit
def _row_signs(indptr, indices, data, interior, tol):  # pragma: no cover - compiled
    n_pos, n_neg, worst = 0, 0, 0.0
    for i in range(len(indptr) - 1):
        if not interior[i]:
            continue
        dg, total = 0.0, 0.0
        for p in range(indptr[i], indptr[i + 1]):
            total += data[p]
            if indices[p] == i:
                dg += data[p]
        dg = max(abs(dg), 1e-300)
        for p in range(indptr[i], indptr[i + 1]):
            if indices[p] != i and data[p] / dg > tol:
                n_pos += 1
                worst = max(worst, data[p] / dg)
        if total < -tol * dg:
            n_neg += 1
    return n_pos, n_neg, worst


@jit
def csr_find(indptr, indices, r, c):  # pragma: no cover - compiled
    """Position of entry (r, c) in a CSR matrix with sorted rows, or −1 (binary search)."""
    lo, hi = indptr[r], indptr[r + 1]
    while lo < hi:
        mid = (lo + hi) // 2
        if indices[mid] < c:
            lo = mid + 1
        else:
            hi = mid
    return lo if lo < indptr[r + 1] and indices[lo] == c else -1


@jit
def _asymmetry(indptr, indices, data):  # pragma: no cover - compiled
    # each upper entry against its mirror; the lower entries only when some
    # lower entry has no upper mirror (a pattern that is not symmetric)
    worst, big = 0.0, 0.0
    n = len(indptr) - 1
    lower, matched = 0, 0
    for r in range(n):
        for p in range(indptr[r], indptr[r + 1]):
            c = indices[p]
            big = max(big, abs(data[p]))
            if c < r:
                lower += 1
            elif c > r:
                q = csr_find(indptr, indices, c, r)
                if q >= 0:
                    matched += 1
                    worst = max(worst, abs(data[p] - data[q]))
                else:
                    worst = max(worst, abs(data[p]))
    if matched != lower:
        for r in range(n):
            for p in range(indptr[r], indptr[r + 1]):
                if indices[p] < r and csr_find(indptr, indices, indices[p], r) < 0:
                    worst = max(worst, abs(data[p]))
    return worst, big


def complement(n: int, idx: np.ndarray) -> np.ndarray:
    """``(n − k,) int``: the sorted indices in ``range(n)`` not in ``idx`` (a mask;
    ``np.setdiff1d`` sorts both and took 0.6 s at 1e6 DOFs)."""
    keep = np.ones(n, dtype=bool)
    keep[np.asarray(idx, dtype=np.int64)] = False
    return np.flatnonzero(keep)


def asymmetry(A: sp.csr_matrix) -> tuple[float, float]:
    """``(max |a_ij − a_ji|, max |a_ij|)`` of a square sparse matrix, without forming Aᵀ."""
    A = sp.csr_matrix(A)
    if not A.has_sorted_indices:
        A = A.sorted_indices()
    return _asymmetry(A.indptr, A.indices, np.asarray(A.data, dtype=np.float64))


def row_signs(A: sp.csr_matrix, interior: np.ndarray, tol: float = 1e-10) -> tuple[int, int,
                                                                                   float]:
    """The M-matrix test of the rows ``interior`` (bool ``(n,)``) of ``A``.

    Returns
    -------
    n_pos : int
        Off-diagonal entries above ``tol`` times their row's |diagonal|.
    n_neg : int
        Rows whose sum is below ``−tol`` times their |diagonal|.
    worst : float
        The largest off-diagonal entry relative to its |diagonal| (0 if none is positive).
    """
    A = sp.csr_matrix(A)
    return _row_signs(A.indptr, A.indices, np.asarray(A.data, dtype=np.float64),
                      np.asarray(interior, np.bool_), float(tol))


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
