"""Continuous gradients of P1 nodal fields on triangle and tetrahedron meshes.

:func:`recover_gradient` is superconvergent patch recovery (Zienkiewicz-Zhu):
at every interior node a linear polynomial is least-squares fitted to the
constant element gradients sampled at the centroids of the node's patch and
evaluated at the node.  Boundary nodes, and nodes whose patch centroids do not
span the space, take the mean of the polynomials of their well-fitted
neighbours evaluated at the node; failing that, their own fit or the
volume-weighted average of :func:`average_gradient`.  All work is vectorised,
with scatters by ``np.bincount``.  The mesh-array validators here are shared
with :mod:`._locate`; the simplex geometry is :mod:`femnav._simplex`.
"""

from __future__ import annotations

import math
from itertools import chain

import numpy as np

from .._simplex import affine_maps as _affine_maps
from .._simplex import cell_gradients as _grads
from .._simplex import cross3 as _cross
from ..errors import GeometryError

__all__ = ["average_gradient", "gradient_averager", "p1_cell_gradients", "recover_gradient"]

_DEGENERATE = 1e-12  # |det| / prod(|edge|) below this: zero-volume simplex
_MIN_ISOTROPY = 1e-3  # det(C) / (tr(C)/d)^d of the centroid covariance C below this: ill-posed fit
_FLUX_TOL = 1e-8  # |int grad(phi_i)| relative to the patch size above this: boundary node


def _check_mesh(p, t):
    """Validate ``p : (n_nodes, d) float`` and ``t : (n_cells, d+1) int``."""
    p = np.asarray(p, dtype=float)
    if p.ndim != 2 or p.shape[1] not in (2, 3) or p.shape[0] == 0:
        raise GeometryError(f"p: expected shape (n_nodes, 2) or (n_nodes, 3), got {p.shape}")
    if not np.isfinite(p).all():
        raise GeometryError("p: node coordinates must be finite, got NaN or inf")
    t, d = np.asarray(t), p.shape[1]
    if t.ndim != 2 or t.shape[1] != d + 1 or t.shape[0] == 0:
        raise GeometryError(f"t: expected shape (n_cells, {d + 1}) with n_cells >= 1 "
                            f"for {d}-D nodes, got {t.shape}")
    if not np.issubdtype(t.dtype, np.integer):
        raise GeometryError(f"t: expected an integer array, got dtype {t.dtype}")
    t = np.ascontiguousarray(t, dtype=np.intp)
    if t.min() < 0 or t.max() >= p.shape[0]:
        raise GeometryError(f"t: node indices must lie in [0, {p.shape[0] - 1}], "
                            f"got [{t.min()}, {t.max()}]")
    return p, t


def _check_nodal(values, n_nodes, name, vector=True):
    values = np.asarray(values, dtype=float)
    if values.ndim not in ((1, 2) if vector else (1,)) or values.shape[0] != n_nodes:
        raise GeometryError(f"{name}: expected shape ({n_nodes},)"
                            f"{f' or ({n_nodes}, k)' if vector else ''}, got {values.shape}")
    return values


def p1_cell_gradients(p, t, u) -> np.ndarray:
    """Constant gradient of a P1 nodal field on every simplex.

    Parameters
    ----------
    p : (n_nodes, d) float
        Node coordinates, ``d`` = 2 or 3.
    t : (n_cells, d+1) int
        Simplices.
    u : (n_nodes,) float
        Nodal values.

    Returns
    -------
    grad : (n_cells, d) float

    Raises
    ------
    GeometryError
        Malformed arrays or zero-volume simplices.
    """
    return _prepare(p, t, u, finite=False)[3]


def _prepare(p, t, u, finite=True):
    p, t = _check_mesh(p, t)
    u = _check_nodal(u, p.shape[0], "u", vector=False)
    if finite and not np.isfinite(u).all():
        raise GeometryError("u: nodal values must be finite, got NaN or inf")
    _, tinv, det, degenerate = _affine_maps(p, t, _DEGENERATE)
    if degenerate.any():
        bad = np.flatnonzero(degenerate)
        raise GeometryError(f"t: {bad.size} simplices have zero volume (first: cell {bad[0]})")
    return p, t, tinv, _grads(t, tinv, u), np.abs(det) / math.factorial(p.shape[1])


def _average(t, n, grad, vol):
    nodes, w = t.ravel(), np.repeat(vol, t.shape[1])
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.column_stack([np.bincount(nodes, w * np.repeat(grad[:, k], t.shape[1]), n)
                                for k in range(grad.shape[1])]) / np.bincount(nodes, w, n)[:, None]


def average_gradient(p, t, u) -> np.ndarray:
    """Nodal gradient by L2 projection with lumped mass (volume-weighted average).

    Parameters
    ----------
    p : (n_nodes, d) float
        Node coordinates, ``d`` = 2 or 3.
    t : (n_cells, d+1) int
        Simplices.
    u : (n_nodes,) float
        P1 nodal values.

    Returns
    -------
    grad : (n_nodes, d) float
        ``sum_K |K| grad_K / sum_K |K|`` over the simplices ``K`` around each
        node; NaN for nodes in no simplex.

    Raises
    ------
    GeometryError
        Malformed arrays, non-finite ``u`` or zero-volume simplices.
    """
    return gradient_averager(p, t)(u)


def gradient_averager(p, t):
    """:func:`average_gradient` on one mesh for many ``u``: its maps computed once.

    Parameters
    ----------
    p : (n_nodes, d) float
    t : (n_cells, d+1) int

    Returns
    -------
    callable
        ``average(u : (n_nodes,) float) -> (n_nodes, d) float``, the same as
        ``average_gradient(p, t, u)`` (the refitted sweeps of a solve call it once per sweep).

    Raises
    ------
    GeometryError
        Malformed arrays or zero-volume simplices (here); non-finite ``u`` (from the callable).
    """
    p, t = _check_mesh(p, t)
    _, tinv, det, degenerate = _affine_maps(p, t, _DEGENERATE)
    if degenerate.any():
        bad = np.flatnonzero(degenerate)
        raise GeometryError(f"t: {bad.size} simplices have zero volume (first: cell {bad[0]})")
    vol = np.abs(det) / math.factorial(p.shape[1])
    n = p.shape[0]

    def average(u):
        u = _check_nodal(u, n, "u", vector=False)
        if not np.isfinite(u).all():
            raise GeometryError("u: nodal values must be finite, got NaN or inf")
        return _average(t, n, _grads(t, tinv, u), vol)

    return average


def recover_gradient(p, t, u) -> np.ndarray:
    """Superconvergent patch recovery (Zienkiewicz-Zhu) of the gradient of ``u``.

    Parameters
    ----------
    p : (n_nodes, d) float
        Node coordinates, ``d`` = 2 or 3.
    t : (n_cells, d+1) int
        Simplices.
    u : (n_nodes,) float
        P1 nodal values.

    Returns
    -------
    grad : (n_nodes, d) float
        Recovered nodal gradient: exact for linear ``u``, ``O(h^2)`` at interior
        nodes of smooth fields on locally regular meshes; NaN for nodes in no
        simplex.

    Raises
    ------
    GeometryError
        Malformed arrays, non-finite ``u`` or zero-volume simplices.
    """
    p, t, tinv, grad, vol = _prepare(p, t, u)
    n, k1, d = p.shape[0], t.shape[1], p.shape[1]
    tj = [np.ascontiguousarray(t[:, j]) for j in range(k1)]
    pc = [np.ascontiguousarray(p[:, a]) for a in range(d)]
    gc = [np.ascontiguousarray(grad[:, a]) for a in range(d)]
    cent = [sum(np.take(pc[a], tj[j]) for j in range(k1)) / k1 for a in range(d)]
    lam0 = [-tinv[:, :, a].sum(axis=1) for a in range(d)]  # gradient of barycentric 0
    # patch moments per node, q = centroid - node: sum q, sum g, sum q_a q_b
    # (a <= b), sum q_a g_b, and the flux sum |K| grad(lambda) (zero inside)
    ab = [(a, b) for a in range(d) for b in range(a, d)]
    mom = np.zeros((2 * d + len(ab) + d * d + d, n))
    for j in range(k1):  # weights are built one at a time to bound the memory
        q = [cent[a] - np.take(pc[a], tj[j]) for a in range(d)]
        cols = chain(q, gc, (q[a] * q[b] for a, b in ab), (q[a] * g for a in range(d) for g in gc),
                     (vol * (lam0[a] if j == 0 else tinv[:, j - 1, a]) for a in range(d)))
        for i, w in enumerate(cols):
            mom[i] += np.bincount(tj[j], w, n)
    cnt = np.bincount(t.ravel(), minlength=n).astype(float)
    used = cnt > 0
    mom[:-d] *= 1.0 / np.maximum(cnt, 1.0)
    qbar, gbar, second = mom[:d], mom[d:2 * d], mom[2 * d:2 * d + len(ab)]  # (., n)
    cov = np.empty((d, d, n))  # covariance of the patch centroids
    for j, (a, b) in enumerate(ab):
        cov[a, b] = cov[b, a] = second[j] - qbar[a] * qbar[b]
    xcov = mom[2 * d + len(ab):-d].reshape(d, d, n) - qbar[:, None] * gbar[None, :]
    if d == 2:
        adj = [[cov[1, 1], -cov[0, 1]], [-cov[1, 0], cov[0, 0]]]
    else:
        adj = [_cross(cov[(i + 1) % 3], cov[(i + 2) % 3]) for i in range(3)]
    det = sum(cov[0, a] * adj[0][a] for a in range(d))
    with np.errstate(invalid="ignore", divide="ignore"):
        good = used & (det / (sum(cov[a, a] for a in range(d)) / d) ** d > _MIN_ISOTROPY)
        inv = np.where(good, 1.0 / det, 0.0)
        size = sum(second[ab.index((a, a))] for a in range(d)) ** ((d - 1) / 2) * cnt
        interior = np.sqrt(sum(f * f for f in mom[-d:])) <= _FLUX_TOL * size
    # fit g ~ fit + q @ slope per node; the value at the node (q = 0) is fit
    slope = np.array([[sum(adj[a][b] * xcov[b, c] for b in range(d)) * inv for c in range(d)]
                      for a in range(d)])
    fit = np.column_stack([gbar[c] - sum(qbar[a] * slope[a, c] for a in range(d))
                           for c in range(d)])
    ok = good & interior
    # boundary / ill-fitted nodes: mean of the neighbours' polynomials at the
    # node; a second pass reaches nodes whose neighbours are all such nodes too
    for _ in range(2):
        bad = used & ~ok
        tb = t[bad[t].any(axis=1)]
        jj, ii = np.repeat(tb, k1, axis=1).ravel(), np.tile(tb, (1, k1)).ravel()
        sel = bad[jj] & ok[ii]
        key = np.unique(jj[sel] * n + ii[sel])
        jj, ii = key // n, key % n
        num = np.bincount(jj, minlength=n)
        has = np.flatnonzero(bad & (num > 0))
        if has.size == 0:
            break
        val = fit[ii] + np.einsum("na,abn->nb", p[jj] - p[ii], slope[:, :, ii])
        fit[has] = np.column_stack([np.bincount(jj, v, n)[has] for v in val.T]) / num[has, None]
        slope[:, :, has] = np.array([[np.bincount(jj, slope[a, b, ii], n)[has] for b in range(d)]
                                     for a in range(d)]) / num[has]
        ok[has] = True
    out = np.where((ok | good)[:, None], fit, np.nan)  # else: own fit if well posed
    rest = used & ~ok & ~good
    if rest.any():
        out[rest] = _average(t, n, grad, vol)[rest]
    return out
