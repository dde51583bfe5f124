"""Geometry of simplices shared by the mesh, field and path layers (no femnav imports).

One implementation each of: inverse affine maps (:func:`affine_maps`,
:func:`safe_inv`, :func:`lambda_gradients`), barycentric coordinates
(:func:`barycentric`), P1 interpolation at located points
(:func:`interpolate_p1`), cell gradients (:func:`cell_gradients`), signed
volumes (compiled in 3D) and orientation (:func:`signed_volumes`, :func:`volumes`,
:func:`orient`), facet normals (:func:`facet_normals`), the closest point on
a segment (:func:`closest_on_segment`), face neighbours (:func:`neighbours`)
and the 3-vector cross product of coordinate lists (:func:`cross3`).

Callers that disagree on when a simplex is degenerate keep their own
``threshold`` (relative to the product of the edge lengths).
"""

from __future__ import annotations

import math

import numpy as np

from ._compat import HAVE_NUMBA, jit

__all__ = ["DEGENERATE", "affine_maps", "safe_inv", "lambda_gradients", "barycentric",
           "barycentric_columns", "interpolate_p1", "cell_gradients", "signed_volumes",
           "volumes", "orient", "facet_normals", "longest_edge", "longest_edges",
           "closest_on_segment", "neighbours", "cross3", "locality_order", "renumber"]

DEGENERATE = 1e-12  # default: |det| / prod(|edge|) at or below this is a zero-volume simplex


def cross3(a, b):
    """Cross product of two 3-vectors given as sequences of 3 coordinate arrays."""
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def affine_maps(p, t, threshold: float = DEGENERATE, relative_to: str = "edges"):
    """Inverse affine maps of the simplices ``t`` of nodes ``p`` (adjugate formula).

    Parameters
    ----------
    p : (n_nodes, d) float
        ``d`` = 2 or 3.
    t : (n_cells, d+1) int
    threshold : float
        A simplex is degenerate when ``|det| <= threshold · ∏|edge_i|`` ...
    relative_to : {"edges", "max"}
        ... or, with ``"max"``, when ``|det| <= threshold · max |det|`` over all
        cells (a global criterion).

    Returns
    -------
    v0 : (n_cells, d) float
        First vertex.
    tinv : (n_cells, d, d) float
        Row i is the gradient of barycentric i+1 (``adj/det``; ``adj`` itself on
        degenerate cells, which callers mask).
    det : (n_cells,) float
        ``d!`` times the signed volume.
    degenerate : (n_cells,) bool
    """
    d = p.shape[1]
    x = [[np.take(p[:, a], t[:, j]) for a in range(d)] for j in range(d + 1)]
    e = [[x[i + 1][a] - x[0][a] for a in range(d)] for i in range(d)]  # edges from vertex 0
    if d == 2:
        adj = [[e[1][1], -e[1][0]], [-e[0][1], e[0][0]]]
    else:
        adj = [cross3(e[(i + 1) % 3], e[(i + 2) % 3]) for i in range(3)]
    det = sum(e[0][a] * adj[0][a] for a in range(d))
    if relative_to == "max":
        scale = np.abs(det).max() if det.size else 0.0
    elif relative_to == "edges":
        scale = np.prod([np.sqrt(sum(c * c for c in ei)) for ei in e], axis=0)
    else:
        raise ValueError(f"relative_to={relative_to!r} must be 'edges' or 'max'")
    degenerate = ~(np.abs(det) > threshold * scale)
    inv = 1.0 / np.where(degenerate, 1.0, det)
    tinv = np.empty((t.shape[0], d, d))
    for i in range(d):
        for a in range(d):
            np.multiply(adj[i][a], inv, out=tinv[:, i, a])
    return np.column_stack(x[0]), tinv, det, degenerate


def safe_inv(J, threshold: float = DEGENERATE):
    """Inverses of ``J : (n, d, d)`` (columns: simplex edges); NaN where the simplex
    has (relatively) zero volume, ``|det| <= threshold · ∏|edge_i|``."""
    det = np.linalg.det(J)
    scale = np.prod(np.linalg.norm(J, axis=1), axis=1)
    ok = np.abs(det) > threshold * scale
    out = np.full(J.shape, np.nan)
    out[ok] = np.linalg.inv(J[ok])
    return out


def lambda_gradients(p, t, threshold: float = DEGENERATE):
    """Gradients of all d+1 barycentrics per cell, ``(n_cells, d+1, d)``; NaN on
    degenerate cells (see :func:`affine_maps`)."""
    _, tinv, _, bad = affine_maps(p, t, threshold)
    tinv[bad] = np.nan
    return np.concatenate([-tinv.sum(axis=1, keepdims=True), tinv], axis=1)


def barycentric_columns(xc, g):
    """Barycentrics of points in simplices whose geometry is stored by columns.

    Parameters
    ----------
    xc : sequence of d (K,) float
        The point coordinates, one array per axis.
    g : (d + d², K) float
        Per simplex: ``v0`` (d rows), then ``tinv`` row-major (d² rows).

    Returns
    -------
    lam : list of d+1 (K,) float
    min : (K,) float
        The smallest barycentric of each point.
    """
    d = len(xc)
    dx = [xc[k] - g[k] for k in range(d)]
    lam = [None]
    for i in range(d):
        acc = g[d + i * d] * dx[0]
        for k in range(1, d):
            acc += g[d + i * d + k] * dx[k]
        lam.append(acc)
    acc = lam[1] + lam[2]
    for i in range(3, d + 1):
        acc += lam[i]
    lam[0] = np.subtract(1.0, acc, out=acc)
    mn = np.minimum(lam[0], lam[1])
    for i in range(2, d + 1):
        np.minimum(mn, lam[i], out=mn)
    return lam, mn


def barycentric(x, v0, tinv):
    """Barycentrics ``(N, d+1)`` of ``x : (N, d)`` in simplices ``v0 : (N, d)``,
    ``tinv : (N, d, d)`` (see :func:`affine_maps`)."""
    x, v0, tinv = np.asarray(x, float), np.asarray(v0, float), np.asarray(tinv, float)
    d = x.shape[1]
    g = np.vstack([v0.T, tinv.reshape(-1, d * d).T])
    return np.column_stack(barycentric_columns(list(x.T), g)[0])


def interpolate_p1(t, cells, bary, values):
    """Evaluate P1 nodal values at located points.

    Parameters
    ----------
    t : (n_cells, d+1) int
        Simplices.
    cells : (N,) int
        Containing simplex of every point, ``-1`` outside.
    bary : (N, d+1) float
        Barycentric coordinates in ``cells``.
    values : (n_nodes,) or (n_nodes, k) float
        Nodal values.

    Returns
    -------
    out : (N,) or (N, k) float
        Interpolated values, NaN for points outside.
    """
    values, cells, bary = np.asarray(values, dtype=float), np.asarray(cells), np.asarray(bary)
    outside = cells < 0
    nodes = np.take(t, np.where(outside, 0, cells), axis=0)
    b = bary if values.ndim == 1 else bary[:, :, None]
    acc = b[:, 0] * np.take(values, nodes[:, 0], axis=0)
    for j in range(1, nodes.shape[1]):
        acc += b[:, j] * np.take(values, nodes[:, j], axis=0)
    if outside.any():
        acc[outside] = np.nan
    return acc


def cell_gradients(t, tinv, u):
    """``(n_cells, d)`` constant gradients of the P1 field ``u : (n_nodes,)`` on the
    simplices ``t`` with inverse maps ``tinv`` (:func:`affine_maps`)."""
    ut = u[t]
    grad = (ut[:, 1] - ut[:, 0])[:, None] * tinv[:, 0]
    for i in range(1, t.shape[1] - 1):
        grad += (ut[:, i + 1] - ut[:, 0])[:, None] * tinv[:, i]
    return grad


@jit
def _signed_volumes2(p, t):  # pragma: no cover - compiled
    out = np.empty(t.shape[0])
    for c in range(t.shape[0]):
        a, b, e = t[c, 0], t[c, 1], t[c, 2]
        out[c] = ((p[b, 0] - p[a, 0]) * (p[e, 1] - p[a, 1])
                  - (p[b, 1] - p[a, 1]) * (p[e, 0] - p[a, 0]))
    return out


@jit
def _signed_volumes3(p, t):  # pragma: no cover - compiled
    out = np.empty(t.shape[0])
    for c in range(t.shape[0]):
        a, b, e, f = t[c, 0], t[c, 1], t[c, 2], t[c, 3]
        x0, x1, x2 = p[b, 0] - p[a, 0], p[b, 1] - p[a, 1], p[b, 2] - p[a, 2]
        y0, y1, y2 = p[e, 0] - p[a, 0], p[e, 1] - p[a, 1], p[e, 2] - p[a, 2]
        z0, z1, z2 = p[f, 0] - p[a, 0], p[f, 1] - p[a, 1], p[f, 2] - p[a, 2]
        out[c] = x0 * (y1 * z2 - y2 * z1) + x1 * (y2 * z0 - y0 * z2) + x2 * (y0 * z1 - y1 * z0)
    return out


def signed_volumes(p, t):
    """``d!`` times the signed volume of each simplex, ``(n_cells,)`` (positive for a
    counter-clockwise triangle / right-handed tetrahedron)."""
    if HAVE_NUMBA:  # one pass, no (n, d, d) temporaries: 4× faster at 1e6 tets
        f = _signed_volumes2 if p.shape[1] == 2 else _signed_volumes3
        return f(np.ascontiguousarray(p, dtype=float), np.ascontiguousarray(t))
    e = p[t[:, 1:]] - p[t[:, :1]]
    if p.shape[1] == 2:
        return e[:, 0, 0] * e[:, 1, 1] - e[:, 0, 1] * e[:, 1, 0]
    return np.einsum("ij,ij->i", e[:, 0], np.cross(e[:, 1], e[:, 2]))


@jit
def _longest_edges(p, t):  # pragma: no cover - compiled
    out = np.empty(t.shape[0])
    for c in range(t.shape[0]):
        best = 0.0
        for i in range(t.shape[1]):
            for j in range(i + 1, t.shape[1]):
                sq = 0.0
                for a in range(p.shape[1]):
                    dx = p[t[c, i], a] - p[t[c, j], a]
                    sq += dx * dx
                best = max(best, sq)
        out[c] = np.sqrt(best)
    return out


def longest_edges(p, t) -> np.ndarray:
    """``(n_cells,)``: the longest edge of each simplex of ``t : (n_cells, d+1)``, nodes
    ``p : (n, d)``."""
    if HAVE_NUMBA:
        return _longest_edges(np.ascontiguousarray(p, dtype=float), np.ascontiguousarray(t))
    xs = p[t]
    return np.max(np.linalg.norm(xs[:, :, None] - xs[:, None], axis=-1), axis=(1, 2))


def longest_edge(p, t) -> float:
    """The longest edge of the simplices ``t : (n_cells, d+1)`` of nodes ``p : (n, d)``."""
    return float(longest_edges(p, t).max(initial=0.0))


def volumes(p, t):
    """Unsigned volumes (areas in 2D) of the simplices, ``(n_cells,)``."""
    return np.abs(signed_volumes(p, t)) / math.factorial(p.shape[1])


def orient(p, t, swap=(0, 1)):
    """Make every simplex positively oriented, in place, by exchanging its local
    vertices ``swap`` (default the first two) where it is negative.

    Returns
    -------
    t : (n_cells, d+1) int
        The same array.
    det : (n_cells,) float
        ``|det|``: ``d!`` times the volumes.
    """
    det = signed_volumes(p, t)
    neg = det < 0
    i, j = swap
    t[neg, i], t[neg, j] = t[neg, j], t[neg, i].copy()
    return t, np.abs(det)


def facet_normals(p, faces, unit: bool = True):
    """Normals ``(k, d)`` of facets ``faces : (k, d)``: ``(e₁, −e₀)`` of the edge in
    2D (right of its direction), ``e₀ × e₁`` in 3D; unit length unless ``unit`` is False."""
    fp = p[faces]
    e = fp[:, 1] - fp[:, 0]
    n = np.c_[e[:, 1], -e[:, 0]] if p.shape[1] == 2 else np.cross(e, fp[:, 2] - fp[:, 0])
    return n / np.linalg.norm(n, axis=1, keepdims=True) if unit else n


def closest_on_segment(p, a, b):
    """Closest points of the segments ``a→b`` to ``p`` (broadcasting, last axis d),
    and the segment parameter ``s ∈ [0, 1]``; a zero-length segment gives ``a``."""
    e = b - a
    s = np.clip(np.sum((p - a) * e, axis=-1) / np.maximum(np.sum(e * e, axis=-1), 1e-300),
                0.0, 1.0)
    return a + s[..., None] * e, s


def neighbours(t):
    """``(n_cells, d+1) int``: simplex across the face opposite each vertex, −1 on
    the boundary."""
    k = t.shape[1]
    faces = np.sort(np.stack([np.delete(t, i, axis=1) for i in range(k)], 1), 2).reshape(-1, k - 1)
    order = np.lexsort(faces.T[::-1])
    f = faces[order]
    same = np.flatnonzero((f[1:] == f[:-1]).all(axis=1))
    nbr = np.full(faces.shape[0], -1, dtype=np.intp)
    nbr[order[same]], nbr[order[same + 1]] = order[same + 1] // k, order[same] // k
    return nbr.reshape(-1, k)


_MORTON_BITS = 16  # per axis: 65536 cells per axis, far finer than a mesh's spacing


@jit
def _morton_keys(q, d):  # pragma: no cover - compiled
    """Interleave the bits of the quantised coordinates ``q : (n, d) uint64``."""
    n = q.shape[0]
    bits = _MORTON_BITS
    key = np.zeros(n, np.uint64)
    for i in range(n):
        k = np.uint64(0)
        for b in range(bits):
            for a in range(d):
                k |= ((q[i, a] >> np.uint64(b)) & np.uint64(1)) << np.uint64(b * d + a)
        key[i] = k
    return key


def locality_order(p: np.ndarray) -> np.ndarray:
    """``(n,) int``: the vertices ``p : (n, d)`` in Morton (Z-curve) order.

    Meshers number the points they insert in insertion order, which scatters
    neighbours across the arrays (Triangle at 933k vertices: mean |i − j| over
    the matrix entries 55k). In this order neighbours are mostly near in memory,
    and every sparse pass — assembly, matrix–vector products, Gauss–Seidel,
    multigrid setup — reads fewer cache lines; Gauss–Seidel also smooths better
    in a coherent order.
    """
    p = np.asarray(p, dtype=float)
    n, d = p.shape
    if n == 0:
        return np.zeros(0, np.int64)
    bits = _MORTON_BITS
    lo, hi = p.min(axis=0), p.max(axis=0)
    scale = (2.0**bits - 1) / np.maximum(hi - lo, 1e-300)
    q = np.minimum(((p - lo) * scale).astype(np.uint64), np.uint64(2**bits - 1))
    return np.argsort(_morton_keys(np.ascontiguousarray(q), d))


def renumber(p: np.ndarray, t: np.ndarray, *indexed: np.ndarray):
    """Vertices in :func:`locality_order` and cells by their smallest new vertex.

    Parameters
    ----------
    p : (n, d) float
    t : (nc, d+1) int
    *indexed : int arrays
        Further arrays of vertex indices (e.g. boundary segments), mapped too.

    Returns
    -------
    p : (n, d) float
    t : (nc, d+1) int
    *indexed : the mapped arrays, in the order given
    """
    perm = locality_order(p)
    new = np.empty(len(perm), np.int64)
    new[perm] = np.arange(len(perm))
    t = _map_sort_cells(np.ascontiguousarray(t, dtype=np.int64), new)
    # np.take: p[perm] copies (n, d) rows 6x slower
    return (np.take(p, perm, axis=0), t) + tuple(new[np.asarray(a)] for a in indexed)


@jit
def _map_sort_cells(t, new):  # pragma: no cover - compiled
    """``new[t]`` with the cells counting-sorted by their smallest new vertex (stable)."""
    nc, k = t.shape
    n = len(new)
    first = np.empty(nc, np.int64)
    start = np.zeros(n + 1, np.int64)
    for c in range(nc):
        m = new[t[c, 0]]
        for a in range(1, k):
            m = min(m, new[t[c, a]])
        first[c] = m
        start[m + 1] += 1
    for v in range(n):
        start[v + 1] += start[v]
    out = np.empty((nc, k), np.int64)
    for c in range(nc):
        at = start[first[c]]
        start[first[c]] += 1
        for a in range(k):
            out[at, a] = new[t[c, a]]
    return out
