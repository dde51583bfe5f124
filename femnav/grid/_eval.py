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

__all__ = ["HAVE_NUMBA", "grid_eval", "node_table"]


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
    cidx = np.empty(nc, np.int64)
    w = np.empty(nc)
    e = np.empty(nc)
    f = np.empty((nc, n))
    for p in range(K):
        anyfree = False
        iscut = False
        for c in range(nc):
            flat = 0
            for k in range(n):
                ik = i[p, k] + ((c >> (n - 1 - k)) & 1)
                if periodic[k]:
                    ik = ik % shape[k]
                flat = flat * shape[k] + ik
            cidx[c] = flat
            fl = int(nt[flat, 1])
            if fl & 1:
                anyfree = True
            if fl & 4:
                iscut = True
        cut[p] = iscut
        if not anyfree:
            val[p] = np.nan
            if want_grad:
                for k in range(n):
                    grad[p, k] = np.nan
            continue
        m = np.inf
        for c in range(nc):
            wc = 1.0
            for k in range(n):
                fk = t[p, k] if (c >> (n - 1 - k)) & 1 else 1.0 - t[p, k]
                f[c, k] = fk
                wc = fk if k == 0 else wc * fk
            w[c] = wc
            m = min(m, nt[cidx[c], 0])
        neg = False
        for c in range(nc):
            e[c] = math.exp(-(nt[cidx[c], 0] - m) / lam)
            if int(nt[cidx[c], 1]) & 2:
                neg = True
        if neg:
            se, sa = 0.0, 0.0
            for c in range(nc):
                sa += w[c] * e[c]
                se += w[c] * (-e[c] if int(nt[cidx[c], 1]) & 2 else e[c])
            bad = se <= 1e-9 * sa
            for c in range(nc):
                if int(nt[cidx[c], 1]) & 2:
                    e[c] = 0.0 if bad else -e[c]
        s = 0.0
        for c in range(nc):
            s += w[c] * e[c]
        s = max(s, 1e-300)
        val[p] = m - lam * math.log(s)
        if not want_grad:
            continue
        for k in range(n):
            acc = 0.0
            for c in range(nc):
                oth = 1.0
                first = True
                for j in range(n):
                    if j != k:
                        oth = f[c, j] if first else oth * f[c, j]
                        first = False
                sg = 1.0 if (c >> (n - 1 - k)) & 1 else -1.0
                acc += (sg * oth / h[k]) * e[c]
            grad[p, k] = -lam * acc / s
