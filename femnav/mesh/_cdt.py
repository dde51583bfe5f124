"""The PythonCDT backend (MPL-2.0) of :func:`~._triangle.mesh_world`.

CDT (Artem Amirkhanov's C++ library) builds the constrained Delaunay
triangulation of the outline and refines it with its own Steiner-point
insertion (``refine_triangles``: circumcentres, and midpoints of encroached
constraint edges), by one criterion at a time: the largest area, then the
smallest angle. The two passes alternate until neither finds a triangle to
refine (measured: 30° and the area bound reached in one or two rounds).
Graded sizes (``goal_h``, ``size``) are driven from here: centroids of the
triangles larger than their target are inserted and the angle pass repeated.
Split constraint edges map back to their input edge
(``piece_to_originals``), which carries the part marker. The input vertices
are rounded to a dyadic grid first (:func:`_dyadic`), which CDT's own edge
splits need to stay exact.
"""

from __future__ import annotations

import numpy as np

from .._simplex import orient, volumes
from ..errors import MeshError
from ._backends import EQ_AREA, PSLG

__all__ = ["cdt_backend"]

_ROUNDS = 12  # area/angle alternations (uniform) or size rounds (graded)


def _refine(cdt, t, erase, max_area, angle, left):
    """Alternate CDT's area and angle refinement; return the Steiner points still allowed."""
    n0 = t.vertices_count()
    for _ in range(_ROUNDS):
        for crit, thr in ((cdt.RefinementCriterion.LARGEST_AREA, max_area),
                          (cdt.RefinementCriterion.SMALLEST_ANGLE, angle)):
            if left - (t.vertices_count() - n0) <= 0:
                return 0
            t.refine_triangles(left - (t.vertices_count() - n0), crit, thr, erase)
        if not any(set(t.find_unrefined_triangles(c, thr)) - erase for c, thr in
                   ((cdt.RefinementCriterion.LARGEST_AREA, max_area),
                    (cdt.RefinementCriterion.SMALLEST_ANGLE, angle))):
            break
    return left - (t.vertices_count() - n0)


def _dyadic(v):
    """``v`` rounded to the grid of spacing ``2^(e−40)`` (``2^e`` ≥ its largest coordinate).

    CDT splits encroached constraint edges at (power-of-two fractions of) their
    midpoints; on this grid those are exact for 12 levels of splitting, so a split
    vertex lies exactly on its edge. Off the grid a split point of a slanted edge
    rounds to either side of it, and next to an ulp-thin triangle CDT can then not
    insert it (``split_vertex_invalid``; measured: 8.6° instead of 30° on the README
    world with an anisotropic Σ). Moves vertices by at most 1e−12 of the world size.
    """
    q = 2.0 ** (np.ceil(np.log2(max(np.abs(v).max(), 1e-300))) - 40)
    return np.round(v / q) * q


def _points(t):
    v = t.vertices_array()
    return np.c_[v["x"], v["y"]]


def cdt_backend(pslg: PSLG, *, max_area: float, min_angle: float, cap: int,
                sizing=None) -> dict:
    """Quality triangulation of ``pslg`` by PythonCDT (see the module docstring).

    Parameters
    ----------
    pslg : PSLG
    max_area : float
        Area bound of every triangle.
    min_angle : float
        Degrees.
    cap : int
        Steiner points allowed (refinement stops there; the caller checks).
    sizing : callable, optional
        ``sizing(c : (N, 2)) -> (N,)`` target edge length at centroids.

    Returns
    -------
    dict
        ``vertices``, ``triangles``, ``segments``, ``segment_markers``.
    """
    import pythoncdt as cdt

    vtx = np.ascontiguousarray(_dyadic(np.asarray(pslg.vertices, float)))
    seg = np.asarray(pslg.segments, np.int64)
    angle = cdt.deg_to_rad(float(min_angle))
    try:
        t = cdt.Triangulation(cdt.VertexInsertionOrder.AUTO,
                              cdt.IntersectingConstraintEdges.NOT_ALLOWED, 0.0)
        t.insert_vertices(vtx)
        t.insert_edges(np.ascontiguousarray(seg, dtype=np.uintc))
        erase = t.collect_outer_triangles_and_holes()
        left = _refine(cdt, t, erase, max_area, angle, cap)
        for _ in range(_ROUNDS if sizing is not None else 0):
            if left <= 0:
                break
            p = _points(t)
            tri = t.triangles_array()["vertices"].astype(np.int64)
            keep = np.setdiff1d(np.arange(len(tri)), np.fromiter(erase, np.int64))
            tri = tri[keep]
            c = p[tri].mean(axis=1)
            big = volumes(p, tri) > 1.01 * EQ_AREA * sizing(c) ** 2
            if not big.any():
                break
            n0 = t.vertices_count()
            t.insert_vertices(np.ascontiguousarray(c[big][:left]))
            erase = t.collect_outer_triangles_and_holes()
            left -= t.vertices_count() - n0
            left = _refine(cdt, t, erase, max_area, angle, left)
        t.finalize_triangulation(erase)
    except (RuntimeError, ValueError) as exc:
        raise MeshError(f"PythonCDT failed on the free-space outline ({exc}); parts that touch "
                        "in a sliver or at a point can cause this: move them apart or merge "
                        "them") from None
    p = _points(t)
    tri = t.triangles_array()["vertices"].astype(np.int64)
    if len(tri) == 0:
        raise MeshError("PythonCDT returned no triangles; check that the world has free space")
    orient(p, tri)
    n = np.int64(len(p))
    key = np.sort(seg, axis=1) @ np.array([n, 1])
    order = np.argsort(key)
    fixed, orig = [], []
    for e in t.fixed_edges_iter():
        fixed.append((e.v1, e.v2))
    p2o = dict(((k.v1, k.v2), o[0]) for k, o in t.piece_to_originals_iter())
    for a, b in fixed:
        o = p2o.get((a, b)) or p2o.get((b, a))
        orig.append((o.v1, o.v2) if o is not None else (a, b))
    fixed = np.asarray(fixed, np.int64).reshape(-1, 2)
    okey = np.sort(np.asarray(orig, np.int64).reshape(-1, 2), axis=1) @ np.array([n, 1])
    pos = np.minimum(np.searchsorted(key[order], okey), len(key) - 1)
    if not np.all(key[order][pos] == okey):
        raise MeshError("internal: a PythonCDT boundary edge maps to no input segment")
    return {"vertices": p, "triangles": tri, "segments": fixed,
            "segment_markers": np.asarray(pslg.markers)[order[pos]]}
