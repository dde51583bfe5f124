"""Curved input segments split to the size field before triangulating.

The outline of a world cuts each curved part into chords of length ``h``
(``goal_h`` at goals) whose end points lie on the curve. The mesher inserts
vertices on those chords wherever the size field asks for smaller cells, and
:func:`~._triangle.mesh_world` then projects them onto the curve, moving them
by up to the chord's gap ``L²/(8R)``. Where the cells are smaller than that
gap the projected vertices pass their neighbours and the mesh folds (measured:
a disc obstacle of radius 0.5, h = 0.3, size 0.01 within 0.1 of it: 360
folded edges, the cells' area 0.3 % more than the free space). Splitting each
curved chord first, into pieces no longer than the size field along it, with
the new vertices on the curve, leaves chords whose gap is ``size²/(8R)``, far
below the cells next to them.
"""

from __future__ import annotations

import numpy as np

__all__ = ["split_curved_segments"]

_SAMPLES = np.linspace(0.0, 1.0, 5)  # points along a segment where the size is read


def split_curved_segments(vtx: np.ndarray, segs: np.ndarray, marks: np.ndarray,
                          ecurve: np.ndarray, curves, sizing, T: np.ndarray):
    """Split the segments that are chords of a curve to the size field, on the curve.

    Parameters
    ----------
    vtx : (n, 2) float
        Outline vertices in the meshing coordinates ``y = T x``.
    segs : (ns, 2) int
        Segments (vertex indices).
    marks : (ns,) int
        Segment markers: ``marks − 1`` indexes ``ecurve``.
    ecurve : (n_edges,) int
        Per outline edge the index into ``curves`` of the curve it is a chord of, or −1.
    curves : sequence
        Curves with ``project(x : (N, 2)) -> (N, 2)`` in world coordinates.
    sizing : callable
        Target edge length in meshing coordinates at points ``(N, 2) -> (N,)``.
    T : (2, 2) float
        The map from world to meshing coordinates.

    Returns
    -------
    vtx : (n', 2) float
        The vertices, the new ones (on their curves) appended.
    segs : (ns', 2) int
    marks : (ns',) int
        Each piece keeps the marker of the segment it came from.
    """
    ci = ecurve[marks - 1]
    a, b = vtx[segs[:, 0]], vtx[segs[:, 1]]
    L = np.linalg.norm(b - a, axis=1)
    cand = np.flatnonzero(ci >= 0)
    if cand.size == 0:
        return vtx, segs, marks
    pts = a[cand, None] + _SAMPLES[None, :, None] * (b - a)[cand, None]
    s = np.asarray(sizing(pts.reshape(-1, 2)), float).reshape(len(cand), -1).min(axis=1)
    k = np.ceil(L[cand] / np.maximum(s, 1e-300)).astype(int)
    split = k > 1
    cand, k = cand[split], k[split]
    if cand.size == 0:
        return vtx, segs, marks
    # the new vertices: k − 1 per split segment, evenly along the chord, then on the curve
    rep = np.repeat(np.arange(len(cand)), k - 1)
    frac = (np.arange(rep.size) - np.repeat(np.cumsum(k - 1) - (k - 1), k - 1) + 1) / k[rep]
    y = a[cand][rep] + frac[:, None] * (b - a)[cand][rep]
    Tinv = np.linalg.inv(T)
    x = y @ Tinv.T
    cc = ci[cand][rep]
    for c in np.unique(cc):
        on = cc == c
        x[on] = curves[c].project(x[on])
    # each segment in place (the backends read each contour's segments in order): piece
    # j of a segment split in k runs from its (j−1)-th new vertex to its j-th
    kk = np.ones(len(segs), int)
    kk[cand] = k
    first = np.zeros(len(segs), int)
    first[cand] = len(vtx) + np.cumsum(k - 1) - (k - 1)  # index of its first new vertex
    seg_of = np.repeat(np.arange(len(segs)), kk)
    j = np.arange(seg_of.size) - np.repeat(np.cumsum(kk) - kk, kk)
    start = np.where(j == 0, segs[seg_of, 0], first[seg_of] + j - 1)
    end = np.where(j == kk[seg_of] - 1, segs[seg_of, 1], first[seg_of] + j)
    segs, marks = np.c_[start, end], marks[seg_of]
    return np.vstack([vtx, x @ T.T]), segs, marks
