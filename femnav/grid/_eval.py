"""Compiled multilinear log-space evaluation of a grid field (:class:`GridFieldND`), 1–6D.

One pass per point over its cell's 2ⁿ corners: the multilinear weights (``∏ₖ tₖ`` or
``1 − tₖ`` per axis, in the numpy formulas' order), ``m = min Vₖ``, ``eₖ = e^{−(Vₖ−m)/λ}``
(negated at ghost corners of negative Ψ, dropped where Ψ_h ≤ 1e-9 Σ wₖ|eₖ|),
``V = m − λ log Σ wₖ eₖ`` and ``∂V/∂xₖ = −λ Σ ∂wₖ eₖ / Σ wₖ eₖ`` — the arithmetic of
:meth:`GridFieldND._eval_cells_onesided`, summed in corner order (numpy's einsum
may pair the terms otherwise: the results agree to rounding). Cells a surface cuts
(a corner inside a part given by a distance, when the field has a layer) are
flagged: the caller evaluates them by the layer rule in numpy (it calls the user's
functions).
"""

from __future__ import annotations

import math

import numpy as np

from .._compat import HAVE_NUMBA, jit

__all__ = ["HAVE_NUMBA", "grid_eval", "grid_interpolate", "grid_locate", "grid_query",
           "node_table"]


def node_table(V, free, sign=None, part=None) -> np.ndarray:
    """``(n_nodes, 2)``: V and the flags of :func:`grid_eval` per node (flat, C order).

    Parameters
    ----------
    V, free : arrays of the grid's shape
    sign : same shape int, optional
        −1 at ghosts of negative Ψ.
    part : (n_nodes,) int, optional
        The distance part containing a node, −1 none (the layer's).
    """
    nt = np.empty((V.size, 2))
    nt[:, 0] = V.ravel()
    fl = free.ravel().astype(np.int64)
    if sign is not None:
        fl |= (sign.ravel() < 0).astype(np.int64) << 1
    if part is not None:
        fl |= (np.asarray(part).ravel() >= 0).astype(np.int64) << 2
    nt[:, 1] = fl
    return nt


@jit
def _corner_products(f0, f1, n, skip, w):  # pragma: no cover - compiled
    """Into ``w``: for each corner of the axes other than ``skip`` (−1: all ``n`` axes;
    axis order as the corner's bits, the first axis the high bit) the product of ``f0[k]``
    or ``f1[k]`` per axis; returns the number of corners."""
    w[0] = 1.0
    m2 = 1
    for j in range(n):
        if j == skip:
            continue
        a0, a1 = f0[j], f1[j]
        for q in range(m2 - 1, -1, -1):
            b = w[q]
            w[2 * q + 1] = b * a1
            w[2 * q] = b * a0
        m2 *= 2
    return m2


@jit
def _cell_corners(ii, shape, stride, periodic, lo, hi):  # pragma: no cover - compiled
    """Flat offsets of the low and high node of grid cell ``ii : (n,)`` along each axis
    into ``lo, hi : (n,)`` (periodic axes wrap)."""
    for k in range(ii.shape[0]):
        ik, ik1 = ii[k], ii[k] + 1
        if periodic[k]:
            ik, ik1 = ik % shape[k], ik1 % shape[k]
        lo[k] = ik * stride[k]
        hi[k] = ik1 * stride[k]


@jit
def _cell_value(nt, lo, hi, tp, h, lam, want_grad, g, cidx, fl, vc, w, e, f0, f1,
                oth):  # pragma: no cover - compiled
    """V of one cell (corner offsets ``lo``, ``hi`` per axis, fractions ``tp : (n,)``),
    ∇V into ``g : (n,)`` (``want_grad``); the rest are scratch arrays. Returns
    ``(V, cut)``: V NaN where no corner is free."""
    n = lo.size
    nc = 1 << n
    # corner c: bit (n-1-k) of c is the offset on axis k (axis 0 the high bit)
    cidx[0] = 0
    m2 = 1
    for k in range(n):
        for q in range(m2 - 1, -1, -1):
            b = cidx[q]
            cidx[2 * q + 1] = b + hi[k]
            cidx[2 * q] = b + lo[k]
        m2 *= 2
    anyfree = False
    iscut = False
    m = np.inf
    for c in range(nc):
        j = cidx[c]
        x = nt[j, 0]
        fc = int(nt[j, 1])
        vc[c] = x
        fl[c] = fc
        if fc & 1:
            anyfree = True
        if fc & 4:
            iscut = True
        m = min(m, x)
    if not anyfree:
        if want_grad:
            for k in range(n):
                g[k] = np.nan
        return np.nan, iscut
    for k in range(n):
        f1[k] = tp[k]
        f0[k] = 1.0 - tp[k]
    _corner_products(f0, f1, n, -1, w)
    neg = False
    for c in range(nc):
        e[c] = math.exp(-(vc[c] - m) / lam)
        if fl[c] & 2:
            neg = True
    if neg:
        se, sa = 0.0, 0.0
        for c in range(nc):
            sa += w[c] * e[c]
            se += w[c] * (-e[c] if fl[c] & 2 else e[c])
        bad = se <= 1e-9 * sa
        for c in range(nc):
            if fl[c] & 2:
                e[c] = 0.0 if bad else -e[c]
    s = 0.0
    for c in range(nc):
        s += w[c] * e[c]
    s = max(s, 1e-300)
    v = m - lam * math.log(s)
    if not want_grad:
        return v, iscut
    for k in range(n):
        # ∂w/∂t_k / h_k over the corners without axis k (index r: the corner's bits
        # with bit n-1-k removed): the other axes' factors, left to right
        m2 = _corner_products(f0, f1, n, k, oth)
        hk = h[k]
        for r in range(m2):
            oth[r] = oth[r] / hk
        # Σ over the corners in their order: c = (hi, bit k, lo), r = (hi, lo)
        nlo = 1 << (n - 1 - k)
        acc = 0.0
        c = 0
        for hi in range(nc // (2 * nlo)):
            r0 = hi * nlo
            for lo in range(nlo):
                acc += (-oth[r0 + lo]) * e[c]
                c += 1
            for lo in range(nlo):
                acc += oth[r0 + lo] * e[c]
                c += 1
        g[k] = -lam * acc / s
    return v, iscut


@jit
def grid_eval(nt, shape, periodic, h, lam, i, t, want_grad, val, grad,
              cut):  # pragma: no cover - compiled
    """V into ``val : (K,)``, ∇V into ``grad : (K, n)`` (``want_grad``) at cells ``i :
    (K, n)``, fractions ``t : (K, n)``; NaN where no corner is free; ``cut[p]`` True
    where a corner is inside a part given by a distance (when the field has a layer).

    ``nt : (n_nodes, 2)`` per node (flat index): V and its flags (bit 0 free, bit 1
    ghost of negative Ψ, bit 2 inside a distance part), one cache line per corner
    (:func:`node_table`)."""
    K, n = i.shape
    nc = 1 << n
    stride = _strides(shape)
    cidx, fl = np.empty(nc, np.int64), np.empty(nc, np.int64)
    vc, w, e, oth = np.empty(nc), np.empty(nc), np.empty(nc), np.empty(nc)
    lo, hi = np.empty(n, np.int64), np.empty(n, np.int64)
    f0, f1, g = np.empty(n), np.empty(n), np.empty(n)
    for p in range(K):
        _cell_corners(i[p], shape, stride, periodic, lo, hi)
        v, c = _cell_value(nt, lo, hi, t[p], h, lam, want_grad, g, cidx, fl, vc, w, e, f0, f1, oth)
        val[p] = v
        cut[p] = c
        if want_grad:
            for k in range(n):
                grad[p, k] = g[k]


@jit
def _strides(shape):  # pragma: no cover - compiled
    n = shape.size
    stride = np.empty(n, np.int64)
    sz = 1
    for k in range(n - 1, -1, -1):
        stride[k] = sz
        sz *= shape[k]
    return stride


@jit
def _locate(x, origin, h, shape, periodic, node_tol, ii, t):  # pragma: no cover - compiled
    """The cell ``ii : (n,)`` and fractions ``t : (n,)`` of point ``x : (n,)`` as
    ``GridFieldND._locate`` finds them. Returns ``(inside, near)``: inside the grid
    (finite, within the box on the non-periodic axes), ``near`` within ``node_tol``
    of a grid line on some axis."""
    n = x.size
    ok = True
    near = False
    for k in range(n):
        s = (x[k] - origin[k]) / h[k]
        if not math.isfinite(s):
            ok = False
            s = 0.0
        if periodic[k]:
            s = np.mod(s, float(shape[k]))  # numpy's float mod (npyfuncs)
            ik = int(math.floor(s))
        else:
            if not (s >= 0 and s <= shape[k] - 1):
                ok = False
            ik = min(max(int(math.floor(s)), 0), shape[k] - 2)
        ii[k] = ik
        tk = s - ik
        t[k] = tk
        if tk < node_tol or tk > 1.0 - node_tol:
            near = True
    return ok, near


@jit
def grid_query(nt, shape, periodic, h, origin, lam, X, want_grad, node_tol, sort, val, grad,
               flag):  # pragma: no cover - compiled
    """V (and ∇V) at points ``X : (N, n)``: the location of ``GridFieldND._locate`` and
    :func:`grid_eval` in one pass, NaN outside the grid. ``flag[p]``: 1 where the cell
    is cut, 2 where ``want_grad`` and the point is within ``node_tol`` of a grid line
    (the caller evaluates those rows again: the layer rule, the central differences).
    ``sort``: visit the points in the order of their cells (a counting sort; each
    point's arithmetic is the same, its cell's corners are then in cache)."""
    N, n = X.shape
    nc = 1 << n
    stride = _strides(shape)
    nn = nt.shape[0]
    ii = np.empty(n, np.int64)
    tp = np.empty(n)
    cidx, fl = np.empty(nc, np.int64), np.empty(nc, np.int64)
    vc, w, e, oth = np.empty(nc), np.empty(nc), np.empty(nc), np.empty(nc)
    lo, hi = np.empty(n, np.int64), np.empty(n, np.int64)
    f0, f1, g = np.empty(n), np.empty(n), np.empty(n)
    if sort:
        key = np.empty(N, np.int64)
        count = np.zeros(nn + 1, np.int64)
        for p in range(N):
            ok, near = _locate(X[p], origin, h, shape, periodic, node_tol, ii, tp)
            kk = nn
            if ok:
                kk = 0
                for k in range(n):
                    kk += ii[k] * stride[k]
                kk = min(kk, nn - 1)  # a periodic coordinate rounded onto the far node
            key[p] = kk
            count[kk] += 1
        pos = 0
        for j in range(nn + 1):
            cnt = count[j]
            count[j] = pos
            pos += cnt
        order = np.empty(N, np.int64)
        for p in range(N):
            kk = key[p]
            order[count[kk]] = p
            count[kk] += 1
    else:
        order = np.arange(N)
    for q in range(N):
        p = order[q]
        ok, near = _locate(X[p], origin, h, shape, periodic, node_tol, ii, tp)
        if not ok:
            val[p] = np.nan
            flag[p] = 0
            if want_grad:
                for k in range(n):
                    grad[p, k] = np.nan
            continue
        _cell_corners(ii, shape, stride, periodic, lo, hi)
        v, c = _cell_value(nt, lo, hi, tp, h, lam, want_grad, g, cidx, fl, vc, w, e, f0, f1, oth)
        val[p] = v
        fp = 1 if c else 0
        if want_grad:
            if near:
                fp |= 2
            for k in range(n):
                grad[p, k] = g[k]
        flag[p] = fp


@jit
def grid_interpolate(table, shape, periodic, cells, bary, out):  # pragma: no cover - compiled
    """The multilinear interpolant of the node table ``table : (n_nodes, J)`` in cells
    ``cells : (K,)`` (flat lower corner) at fractions ``bary : (K, n)`` into ``out :
    (K, J)``; inf where a corner's value is not finite (unknown distances)."""
    K, n = bary.shape
    J = table.shape[1]
    nc = 1 << n
    stride = _strides(shape)
    cidx = np.empty(nc, np.int64)
    w = np.empty(nc)
    lo, hi = np.empty(n, np.int64), np.empty(n, np.int64)
    for p in range(K):
        rem = cells[p]
        for k in range(n - 1, -1, -1):
            ik = rem % shape[k]
            rem //= shape[k]
            ik1 = ik + 1
            if periodic[k]:
                ik1 = ik1 % shape[k]
            lo[k] = ik * stride[k]
            hi[k] = ik1 * stride[k]
        cidx[0] = 0
        w[0] = 1.0
        m2 = 1
        for k in range(n):
            a1 = bary[p, k]
            a0 = 1.0 - a1
            for q in range(m2 - 1, -1, -1):
                b = cidx[q]
                cidx[2 * q + 1] = b + hi[k]
                cidx[2 * q] = b + lo[k]
                wb = w[q]
                w[2 * q + 1] = wb * a1
                w[2 * q] = wb * a0
            m2 *= 2
        for j in range(J):
            acc = 0.0
            fin = True
            for c in range(nc):
                x = table[cidx[c], j]
                if math.isfinite(x):
                    acc += w[c] * x
                else:
                    fin = False
            out[p, j] = acc if fin else np.inf


@jit
def grid_locate(X, origin, h, shape, periodic, cells, t):  # pragma: no cover - compiled
    """``GridFieldND._locate`` of points ``X : (N, n)`` as a rollout domain reads it:
    ``cells : (N,)`` the flat index of the lower corner (−1 outside the grid), ``t :
    (N, n)`` the fractions."""
    N, n = X.shape
    stride = _strides(shape)
    ii = np.empty(n, np.int64)
    for p in range(N):
        ok, near = _locate(X[p], origin, h, shape, periodic, 0.0, ii, t[p])
        flat = 0
        for k in range(n):
            flat += (ii[k] % shape[k]) * stride[k]
        cells[p] = flat if ok else -1
