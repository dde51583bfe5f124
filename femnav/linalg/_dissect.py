"""Nested dissection by coordinates: the fill-reducing order of the scaled system's sparse LU.

The unknowns of a finite-element (or grid) system sit at points. Cutting the
points at the median of their widest coordinate, taking the nodes of the smaller
side that touch the other side as the separator, and numbering both halves
(recursively) before it, gives a nested-dissection order: the LU of a mesh's
matrix then fills in like ``n log n`` (2D), and its elimination tree is short
and wide. Measured on the 46k-unknown scaled system of the 600 × 400-cell floor
plan (P1, h = 0.05): SuperLU took 0.25 s CPU with its own COLAMD order (3.20M
factor entries, the ordering included) and 0.135 s with this one (2.96M), the
same triangular-solve cost.
"""

from __future__ import annotations

import numpy as np

from .._compat import jit

__all__ = ["nested_dissection", "ordered_splu", "ND_LEAF"]

#: blocks of at most this many unknowns are not cut further (best of 8 / 16 / 32 / 64 on
#: the floor plan)
ND_LEAF = 8
_BINS = 256  # the median of a block's points, to 1/_BINS of its width


@jit
def _dissect(x, indptr, indices, leaf):  # pragma: no cover - compiled
    n, d = x.shape
    perm = np.arange(n)
    buf = np.empty(n, np.int64)
    stamp = np.full(n, -1, np.int64)
    side = np.zeros(n, np.int8)
    touch = np.zeros(n, np.bool_)
    n_sep = np.zeros(3, np.int64)
    hist = np.zeros(_BINS, np.int64)
    stack = np.empty((2 * n + 2, 2), np.int64)
    stack[0, 0], stack[0, 1] = 0, n
    top, serial = 1, 0
    while top > 0:
        top -= 1
        lo, hi = stack[top, 0], stack[top, 1]
        m = hi - lo
        if m <= leaf:
            continue
        # the widest axis of the block, and its median to 1/256 of the width (a histogram)
        best, axis, lo_x = -1.0, 0, 0.0
        for a in range(d):
            mn, mx = np.inf, -np.inf
            for k in range(lo, hi):
                v = x[perm[k], a]
                mn, mx = min(mn, v), max(mx, v)
            if mx - mn > best:
                best, axis, lo_x = mx - mn, a, mn
        nb = min(_BINS, m)
        hist[:nb] = 0
        scale = nb / best if best > 0 else 0.0
        for k in range(lo, hi):
            hist[min(int((x[perm[k], axis] - lo_x) * scale), nb - 1)] += 1
        acc, b = 0, 0
        while b < nb - 1 and acc + hist[b] < m // 2:
            acc += hist[b]
            b += 1
        med = lo_x + (b + 1) / scale if scale > 0 else lo_x
        serial += 1
        n_left = 0
        for k in range(lo, hi):
            v = perm[k]
            stamp[v] = serial
            left = x[v, axis] <= med
            side[v] = 1 if left else 2
            n_left += left
        if n_left == 0 or n_left == m:  # all on the median: halve the block by position
            for k in range(lo, hi):
                side[perm[k]] = 1 if k - lo < m // 2 else 2
        # the nodes of each side that touch the other: the smaller set is the separator
        n_sep[:] = 0
        for k in range(lo, hi):
            v = perm[k]
            sv = side[v]
            touch[v] = False
            for p in range(indptr[v], indptr[v + 1]):
                w = indices[p]
                if stamp[w] == serial and side[w] != sv:
                    touch[v] = True
                    n_sep[sv] += 1
                    break
        cut = 1 if n_sep[1] <= n_sep[2] else 2
        for k in range(lo, hi):  # the separator: side 3
            v = perm[k]
            if side[v] == cut and touch[v]:
                side[v] = 3
        # left, right, separator (a stable partition of the block)
        q, mid = 0, lo
        for s in (1, 2):
            for k in range(lo, hi):
                if side[perm[k]] == s:
                    buf[q] = perm[k]
                    q += 1
            if s == 1:
                mid = lo + q
        end = lo + q
        for k in range(lo, hi):
            if side[perm[k]] > 2:
                buf[q] = perm[k]
                q += 1
        for k in range(m):
            perm[lo + k] = buf[k]
        stack[top, 0], stack[top, 1] = lo, mid
        stack[top + 1, 0], stack[top + 1, 1] = mid, end
        top += 2
    return perm


def nested_dissection(x: np.ndarray, A, leaf: int = ND_LEAF) -> np.ndarray:
    """A nested-dissection order of the unknowns at points ``x`` coupled by ``A``'s pattern.

    Parameters
    ----------
    x : (n, d) float
        The unknowns' points.
    A : (n, n) sparse
        Its pattern (rows: the neighbours of each unknown) says which unknowns
        touch; an asymmetric pattern gives a valid order, with more fill.
    leaf : int
        Blocks of at most this many unknowns are not cut.

    Returns
    -------
    perm : (n,) int
        ``perm[k]`` is the unknown numbered k: ``A[perm][:, perm]`` is ordered.
    """
    import scipy.sparse as sp

    A = sp.csr_matrix(A)
    return _dissect(np.ascontiguousarray(x, dtype=float), A.indptr.astype(np.int64),
                    A.indices.astype(np.int64), int(leaf))


class _OrderedLU:
    """A SuperLU factorization of ``A[perm][:, perm]`` that solves with ``A``."""

    def __init__(self, lu, perm):
        self.lu, self.perm = lu, perm

    def solve(self, b):
        x = np.empty_like(b)
        x[self.perm] = self.lu.solve(b[self.perm])
        return x


def ordered_splu(A, perm: np.ndarray, **kw):
    """``scipy.sparse.linalg.splu`` of ``A`` in the order ``perm`` (its own column order
    off): an object whose ``solve(b)`` solves ``A x = b``. ``kw`` go to ``splu``."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    inv = np.empty(len(perm), np.int64)
    inv[perm] = np.arange(len(perm))
    C = sp.coo_matrix(A)
    Ap = sp.csc_matrix((C.data, (inv[C.row], inv[C.col])), shape=A.shape)
    return _OrderedLU(spla.splu(Ap, permc_spec="NATURAL", **kw), perm)
