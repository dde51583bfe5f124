"""Nested dissection by coordinates: the fill-reducing order of the scaled system's sparse LU.

The unknowns of a finite-element (or grid) system sit at points. Cutting the
points by a plane normal to one axis, taking the nodes of the smaller side that
touch the other side as the separator, and numbering both halves (recursively)
before it, gives a nested-dissection order: the LU of a mesh's matrix then fills
in like ``n log n`` (2D), and its elimination tree is short and wide.

The plane is the one, on any axis and at any of 256 positions leaving at least
30 % of the block on each side, that crosses the fewest edges per balance
(``crossed · m² / (m_left · m_right)``, counted for all positions in one pass
over the block's edges); blocks under :data:`CUT_SEARCH` unknowns are cut at
the median of their widest axis. In a floor plan the searched cuts go through
the doors and along the walls instead of across the rooms. Measured on the
46k-unknown scaled system of the 600 × 400-cell floor plan (P1, h = 0.05,
``tests/benchmarks/floor_plan_peers.py``): SuperLU's own COLAMD order gave
3.20M factor entries, the median cuts 2.94M, the searched cuts 2.20M (the
factorization 0.166 → 0.120 s, a triangular solve 12.0 → 10.6 ms, the order
itself 0.025 → 0.04–0.06 s, which :func:`order_in_background` hides behind the
first refit).
"""

from __future__ import annotations

import numpy as np

from .._compat import jit
from ..errors import InputError

__all__ = ["nested_dissection", "order_in_background", "ordered_splu", "ND_LEAF"]

#: blocks of at most this many unknowns are not cut further (best of 8 / 16 / 32 / 64 on
#: the floor plan)
ND_LEAF = 8
_BINS = 256  # cuts are placed between bins of 1/_BINS of a block's width
#: blocks of at least this many unknowns are cut where the fewest edges cross (a ratio
#: cut on either axis); smaller ones at the median of their widest axis
CUT_SEARCH = 64
_BALANCE = 0.3  # each side of a searched cut holds at least this share of the block


@jit
def _dissect(x, indptr, indices, leaf):  # pragma: no cover - compiled
    n, d = x.shape
    perm = np.arange(n)
    buf = np.empty(n, np.int64)
    stamp = np.full(n, -1, np.int64)
    side = np.zeros(n, np.int8)
    touch = np.zeros(n, np.bool_)
    n_sep = np.zeros(3, np.int64)
    hist = np.zeros((d, _BINS), np.int64)
    cross = np.zeros((d, _BINS), np.int64)
    lo_a = np.zeros(d)
    scale = np.zeros(d)
    bins = np.empty((n, d), np.int32)
    stack = np.empty((2 * n + 2, 2), np.int64)
    stack[0, 0], stack[0, 1] = 0, n
    top, serial = 1, 0
    while top > 0:
        top -= 1
        lo, hi = stack[top, 0], stack[top, 1]
        m = hi - lo
        if m <= leaf:
            continue
        serial += 1
        for k in range(lo, hi):
            stamp[perm[k]] = serial
        # the block's extent on each axis
        for a in range(d):
            mn, mx = np.inf, -np.inf
            for k in range(lo, hi):
                v = x[perm[k], a]
                mn, mx = min(mn, v), max(mx, v)
            lo_a[a], scale[a] = mn, 0.0
            if mx > mn:
                scale[a] = min(_BINS, m) / (mx - mn)
        nb = min(_BINS, m)
        # per axis and bin: the points, and the edges whose ends lie in different bins
        # (+1 at the lower end's bin, −1 at the upper's: the prefix sum after bin b is the
        # number of edges a cut after bin b crosses)
        hist[:, :nb] = 0
        cross[:, :nb] = 0
        for k in range(lo, hi):
            v = perm[k]
            for a in range(d):
                b = min(int((x[v, a] - lo_a[a]) * scale[a]), nb - 1)
                bins[v, a] = b
                hist[a, b] += 1
        if m >= CUT_SEARCH:
            for k in range(lo, hi):
                v = perm[k]
                for p in range(indptr[v], indptr[v + 1]):
                    w = indices[p]
                    if w > v and stamp[w] == serial:
                        for a in range(d):
                            b, c = bins[v, a], bins[w, a]
                            if b != c:
                                cross[a, min(b, c)] += 1
                                cross[a, max(b, c)] -= 1
        axis, med, best = -1, 0.0, np.inf
        if m >= CUT_SEARCH:
            # the cut of fewest crossed edges per balance (a ratio cut, sides of at least
            # _BALANCE of the block): through the doors between rooms, not across a room
            for a in range(d):
                if scale[a] == 0.0:
                    continue
                acc, c = 0, 0
                for b in range(nb - 1):
                    acc += hist[a, b]
                    c += cross[a, b]
                    if acc < _BALANCE * m or acc > (1.0 - _BALANCE) * m:
                        continue
                    score = c * (m / acc) * (m / (m - acc))
                    if score < best:
                        best, axis, med = score, a, lo_a[a] + (b + 1) / scale[a]
        if axis < 0:  # small blocks: the median of the widest axis (to 1/nb of the width)
            wide = -1.0
            for a in range(d):
                if scale[a] > 0.0 and nb / scale[a] > wide:
                    wide, axis = nb / scale[a], a
            if axis < 0:
                axis = 0
            acc, b = 0, 0
            while b < nb - 1 and acc + hist[axis, b] < m // 2:
                acc += hist[axis, b]
                b += 1
            med = lo_a[axis] + (b + 1) / scale[axis] if scale[axis] > 0 else lo_a[axis]
        n_left = 0
        for k in range(lo, hi):
            v = perm[k]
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

    Raises
    ------
    InputError
        ``x`` is not ``(n, d)`` finite points for the ``n`` rows of a square ``A``.
    """
    import scipy.sparse as sp

    A = sp.csr_matrix(A)
    x = np.ascontiguousarray(x, dtype=float)
    if (x.ndim != 2 or A.shape[0] != A.shape[1] or len(x) != A.shape[0]
            or not np.isfinite(x).all()):
        raise InputError(f"nested_dissection needs x of shape (n, d) with finite points for the "
                         f"n = {A.shape[0]} rows of a square A; got x of shape {x.shape} and A "
                         f"of shape {A.shape}")
    return _dissect(x, A.indptr.astype(np.int64), A.indices.astype(np.int64), int(leaf))


def order_in_background(A, interior: np.ndarray, x: np.ndarray):
    """:func:`nested_dissection` of ``A[interior][:, interior]`` in a thread.

    The order depends only on the pattern and the points, so a solve can start it
    before its matrix's values are final (the refitted sweeps of
    :func:`~._sweeps.sweep_solve`) and do its other work meanwhile: the compiled
    dissection runs without the GIL, on the second core. Measured on the floor
    plan's 46k unknowns: the dissection took 0.050–0.055 s in the thread, and the
    first LU waited 0.002–0.007 s for it.

    Parameters
    ----------
    A : (n, n) sparse
    interior : (ni,) int
    x : (ni, d) float
        The points of the interior unknowns.

    Returns
    -------
    callable
        ``result() -> (ni,) int``: waits for the thread, returns the order (or raises
        what the thread raised).
    """
    import threading

    import scipy.sparse as sp

    box = {}

    def work():
        try:
            Aii = sp.csr_matrix(A)[interior][:, interior]
            box["perm"] = nested_dissection(x, Aii)
        except BaseException as exc:  # handed to the caller by result()
            box["error"] = exc

    thread = threading.Thread(target=work, name="femnav-dissection", daemon=True)
    thread.start()

    def result():
        thread.join()
        if "error" in box:
            raise box["error"]
        return box["perm"]

    return result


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

    # rows, then columns, then CSC: 2× faster than a COO relabelling with its sort
    Ap = sp.csr_matrix(A)[perm][:, perm].tocsc()
    return _OrderedLU(spla.splu(Ap, permc_spec="NATURAL", **kw), perm)
