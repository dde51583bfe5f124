"""Polygon operations on closed contours: the one even-odd point-in-polygon test,
edge crossings, convex hulls, point-to-edge distances.

Contours are ``(n, 2)`` vertex arrays whose last vertex joins the first (as
``CrossSection.to_polygons()`` gives them); a region is a list of contours
(outer boundaries and holes; the even-odd rule needs no orientation).
"""

from __future__ import annotations

import numpy as np

from .._compat import HAVE_NUMBA, jit
from .._simplex import closest_on_segment

__all__ = ["ContourIndex", "contour_edges", "cross2", "is_convex", "convex_hull", "points_in_polygons",
           "inside_contours", "edges_cross", "segment_distance", "in_convex"]

_BLOCK = 1 << 21  # point × edge pairs per batch of inside_contours (bounds the memory)


def contour_edges(contours) -> tuple[np.ndarray, np.ndarray]:
    """Edge starts and ends ``(m, 2)`` of closed contours (``(0, 2)`` for none)."""
    contours = [np.asarray(c, float) for c in contours]
    if not contours:
        return np.zeros((0, 2)), np.zeros((0, 2))
    return np.vstack(contours), np.vstack([np.roll(c, -1, axis=0) for c in contours])


def cross2(a, b) -> np.ndarray:
    """z-component of the cross product of 2-vectors (last axis)."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def is_convex(p) -> bool:
    """Whether the counter-clockwise contour ``p : (n, 2)`` is convex."""
    e = np.roll(p, -1, axis=0) - p
    return bool(np.all(cross2(e, np.roll(e, -1, axis=0)) >= -1e-12 * np.ptp(p) ** 2))


def convex_hull(pts) -> np.ndarray:
    """Convex hull (CCW, Andrew's monotone chain) of ``pts : (m, 2)``."""
    pts = np.unique(np.asarray(pts, float), axis=0)
    if len(pts) < 3:
        return pts

    def half(P):
        h = []
        for p in P:
            while len(h) >= 2 and cross2(h[-1] - h[-2], p - h[-2]) <= 0:
                h.pop()
            h.append(p)
        return h[:-1]
    return np.array(half(pts) + half(pts[::-1]))


def points_in_polygons(pts, a, b) -> np.ndarray:
    """Even-odd membership of points in regions given by their edges (batched).

    A horizontal ray from each point counts the edges it crosses (half-open in
    y, so a vertex on the ray counts once).

    Parameters
    ----------
    pts : (N, k, 2) float
        ``k`` points for each of ``N`` regions.
    a, b : (N, m, 2) or (1, m, 2) float
        Edge starts and ends of each region (one region for all: leading 1).

    Returns
    -------
    (N, k) bool
    """
    py, px = pts[:, :, None, 1], pts[:, :, None, 0]
    ax, ay, bx, by = a[:, None, :, 0], a[:, None, :, 1], b[:, None, :, 0], b[:, None, :, 1]
    cond = (ay > py) != (by > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        xint = ax + (py - ay) * (bx - ax) / (by - ay)
    return ((cond & (px < xint)).sum(axis=2) % 2) == 1


def inside_contours(x, contours) -> np.ndarray:
    """Even-odd membership ``(N,) bool`` of ``x : (N, 2)`` in a region of closed
    ``contours`` (:func:`points_in_polygons`, by bounding box and in batches)."""
    x = np.asarray(x, float).reshape(-1, 2)
    count = np.zeros(len(x), np.int64)
    for c in contours:
        c = np.asarray(c, float)
        if len(c) < 2:
            continue
        lo, hi = c.min(axis=0), c.max(axis=0)
        cand = np.flatnonzero((x[:, 1] >= lo[1]) & (x[:, 1] <= hi[1]) & (x[:, 0] <= hi[0]))
        if cand.size == 0:
            continue
        a, b = c[None], np.roll(c, -1, axis=0)[None]
        step = max(1, _BLOCK // len(c))
        for s in range(0, cand.size, step):
            sel = cand[s:s + step]
            count[sel] += points_in_polygons(x[None, sel], a, b)[0]
    return count % 2 == 1


class ContourIndex:
    """:func:`inside_contours` for one region, built once: its edges bucketed in
    horizontal slabs, and a compiled ray count over the slab of each point.

    The same even-odd rule and the same arithmetic per edge as
    :func:`points_in_polygons` (so the same answers, bit for bit): a point's ray can
    only cross the edges whose y-range holds it, which are all in its slab.
    Without numba, :func:`inside_contours` itself.

    Parameters
    ----------
    contours : list of (n, 2) float
    """

    def __init__(self, contours):
        self.contours = [np.asarray(c, float) for c in contours]
        a, b = contour_edges([c for c in self.contours if len(c) >= 2])
        self.a, self.b = np.ascontiguousarray(a), np.ascontiguousarray(b)
        m = len(a)
        ylo = np.minimum(a[:, 1], b[:, 1])
        yhi = np.maximum(a[:, 1], b[:, 1])
        self.ylo = float(ylo.min()) if m else 0.0
        self.yhi = float(yhi.max()) if m else -1.0
        ns = int(np.clip(m // 2, 1, 1 << 16))
        span = self.yhi - self.ylo
        self.inv_dy = ns / span if span > 0 else 0.0
        k0 = np.clip(np.floor((ylo - self.ylo) * self.inv_dy), 0, ns - 1).astype(np.int64)
        k1 = np.clip(np.floor((yhi - self.ylo) * self.inv_dy), 0, ns - 1).astype(np.int64)
        reps = k1 - k0 + 1
        edge = np.repeat(np.arange(m, dtype=np.int64), reps)
        slab = np.repeat(k0, reps) + (np.arange(len(edge)) - np.repeat(np.cumsum(reps) - reps, reps))
        order = np.argsort(slab, kind="stable")
        self.edges = np.ascontiguousarray(edge[order])
        self.start = np.zeros(ns + 1, np.int64)
        np.cumsum(np.bincount(slab, minlength=ns), out=self.start[1:])

    def contains(self, x) -> np.ndarray:
        """Even-odd membership ``(N,) bool`` of ``x : (N, 2)`` (NaN points: False)."""
        x = np.ascontiguousarray(np.asarray(x, float).reshape(-1, 2))
        if not HAVE_NUMBA:
            return inside_contours(x, self.contours)
        out = np.zeros(len(x), np.bool_)
        if len(self.a):
            _ray_counts(x, self.a, self.b, self.start, self.edges, self.ylo, self.yhi,
                        self.inv_dy, out)
        return out


@jit
def _ray_counts(x, a, b, start, edges, ylo, yhi, inv_dy, out):
    """Odd crossings of the rightward ray from each point (see :class:`ContourIndex`)."""
    ns = start.shape[0] - 1
    for i in range(x.shape[0]):
        px, py = x[i, 0], x[i, 1]
        if not (py >= ylo and py <= yhi and px == px):
            continue
        k = int((py - ylo) * inv_dy)
        k = min(max(k, 0), ns - 1)
        c = 0
        for j in range(start[k], start[k + 1]):
            e = edges[j]
            ax, ay, bx, by = a[e, 0], a[e, 1], b[e, 0], b[e, 1]
            if (ay > py) != (by > py):
                xint = ax + (py - ay) * (bx - ax) / (by - ay)
                if px < xint:
                    c += 1
        out[i] = c % 2 == 1


def edges_cross(pa, pb, qa, qb) -> np.ndarray:
    """Whether any edge ``pa→pb : (N, m1, 2)`` properly crosses any
    ``qa→qb : (N|1, m2, 2)`` → ``(N,) bool``."""
    pa, pb, qa, qb = pa[:, :, None], pb[:, :, None], qa[:, None], qb[:, None]
    d1, d2 = cross2(qb - qa, pa - qa), cross2(qb - qa, pb - qa)
    d3, d4 = cross2(pb - pa, qa - pa), cross2(pb - pa, qb - pa)
    return ((d1 * d2 < 0) & (d3 * d4 < 0)).any(axis=(1, 2))


def segment_distance(p, a, b) -> np.ndarray:
    """Distance from points ``p`` to segments ``a→b`` (broadcasting, last axis 2)."""
    return np.linalg.norm(p - closest_on_segment(p, a, b)[0], axis=-1)


def in_convex(pts, C) -> np.ndarray:
    """Strict membership ``(n,) bool`` of ``pts : (n, 2)`` in the CCW convex polygon ``C``."""
    lo, hi = C.min(axis=0), C.max(axis=0)
    out = np.zeros(len(pts), bool)
    cand = np.flatnonzero(np.all((pts > lo) & (pts < hi), axis=1))
    if cand.size and len(C) >= 3:
        e = np.roll(C, -1, axis=0) - C
        out[cand] = np.all(cross2(e[None], pts[cand, None] - C[None]) > 0, axis=1)
    return out
