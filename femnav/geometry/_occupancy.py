"""Occupancy grids as worlds: marching squares, simplification, named obstacles, the map frame.

The cells of a grid (``nav_msgs/OccupancyGrid`` data, probabilities or booleans)
are classified free / occupied / unknown (:func:`occupancy_classes`). Each
8-connected region of occupied cells becomes one obstacle, outlined by marching
squares (contourpy) on its indicator at the cell centres: the outline runs along
the shared edge between an occupied and a free cell and cuts 45° chamfers at the
corners, so every cell centre lies at least ``1/(2√2) ≈ 0.354`` cell from it.
Douglas–Peucker simplification within ``simplify`` (at most ``0.35`` cell, default
``0.25`` cell) therefore keeps every free cell's centre outside every obstacle
and every occupied cell's centre inside: outlines never cross free cells.

Names are stable: an obstacle is ``"obstacle_<row>_<col>"`` after its first cell
in the grid's row-major order (row 0 = the origin row, whatever ``rows`` the
array came in), so adding or dropping another region renames nothing. Unknown
cells (policy ``"obstacle"`` or a cost) make one part ``"unknown"``. The map's
outer frame is the wall.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping

import manifold3d as m3d
import numpy as np

from .._compat import jit, nonzero_section
from ..errors import FemnavWarning, GeometryError, InputError
from ._frame import MapFrame
from ._shapes2d import Shape, disc, polygon, rectangle

__all__ = ["occupancy_classes", "occupancy_world", "region_shape", "FREE", "OCCUPIED", "UNKNOWN",
           "MAX_SIMPLIFY_CELLS", "DEFAULT_SIMPLIFY_CELLS"]

FREE, OCCUPIED, UNKNOWN = 0, 1, 2
#: largest simplification tolerance in cells: below 1/(2√2) no cell centre changes side
MAX_SIMPLIFY_CELLS = 0.35
DEFAULT_SIMPLIFY_CELLS = 0.25
#: marching squares level: just below ½, so two occupied cells that touch at a
#: corner are one obstacle (8-connected obstacles, 4-connected free space)
_LEVEL = 0.5 - 1e-6


def _cell_text(rc):
    return f"cell (row {int(rc[0])}, col {int(rc[1])})"


def occupancy_classes(grid, occupied: float = 0.65, free: float = 0.196) -> np.ndarray:
    """Free / occupied / unknown (0 / 1 / 2) of every cell of an occupancy array.

    Parameters
    ----------
    grid : (rows, cols) array
        bool (True occupied); integers as ``OccupancyGrid.data`` (−1 unknown,
        0–100 the occupancy in percent); floats as probabilities in [0, 1]
        (NaN unknown).
    occupied, free : float
        A cell is occupied when its probability is ≥ ``occupied``, free when ≤
        ``free``, unknown in between (the rule of map_saver), ``0 ≤ free < occupied ≤ 1``.

    Returns
    -------
    (rows, cols) int8
    """
    occ_t = _threshold("occupied", occupied)
    free_t = _threshold("free", free)
    if not free_t < occ_t:
        raise InputError(f"free={free_t!r} must be smaller than occupied={occ_t!r}")
    try:
        a = np.asarray(grid)
    except Exception as exc:
        raise InputError(f"grid must be a (rows, cols) array, got {type(grid).__name__}") from exc
    if a.ndim != 2 or min(a.shape) < 1:
        raise InputError(f"grid must be a 2D (rows, cols) array with at least one cell, "
                         f"got shape {a.shape}")
    if a.dtype.kind == "b":
        return a.astype(np.int8)  # True = 1 = OCCUPIED
    if a.dtype.kind in "iu":
        bad = (a < -1) | (a > 100)
        if bad.any():
            rc = np.argwhere(bad)[0]
            raise InputError(f"grid {_cell_text(rc)} = {int(a[tuple(rc)])}: OccupancyGrid data "
                             "must be -1 (unknown) or 0..100 (occupancy in percent); read an "
                             "image with fn.load_map")
        p = np.where(a < 0, np.nan, a / 100.0)
    elif a.dtype.kind == "f":
        p = a.astype(float)
        bad = ~(np.isnan(p) | ((p >= 0) & (p <= 1)))
        if bad.any():
            rc = np.argwhere(bad)[0]
            raise InputError(f"grid {_cell_text(rc)} = {float(p[tuple(rc)])!r}: probabilities must lie "
                             "in [0, 1] (NaN for unknown)")
    else:
        raise InputError(f"grid dtype {a.dtype} is not bool, integer (OccupancyGrid data) or "
                         "float (probabilities)")
    out = np.full(a.shape, UNKNOWN, np.int8)
    with np.errstate(invalid="ignore"):
        out[p >= occ_t - 1e-12] = OCCUPIED
        out[p <= free_t + 1e-12] = FREE
    return out


def _threshold(name, v):
    try:
        t = float(v)
    except (TypeError, ValueError):
        raise InputError(f"{name}={v!r} must be a number in [0, 1]") from None
    if not 0.0 <= t <= 1.0:
        raise InputError(f"{name}={v!r} must be a number in [0, 1]")
    return t


@jit
def _dp_keep(p, eps):  # pragma: no cover - compiled
    """Douglas–Peucker on the open polyline ``p : (n, 2)``: kept-vertex mask ``(n,)``."""
    n = p.shape[0]
    keep = np.zeros(n, np.bool_)
    keep[0] = keep[n - 1] = True
    stack = np.empty((n + 1, 2), np.int64)  # each split pushes two spans of a vertex kept once
    stack[0, 0], stack[0, 1] = 0, n - 1
    top = 1
    while top > 0:
        top -= 1
        i, j = stack[top, 0], stack[top, 1]
        if j <= i + 1:
            continue
        ax, ay = p[i, 0], p[i, 1]
        dx, dy = p[j, 0] - ax, p[j, 1] - ay
        L = math.hypot(dx, dy)
        best, k = -1.0, i + 1
        for q in range(i + 1, j):  # the farthest vertex (the first of equals)
            if L > 0:
                dist = abs(dx * (p[q, 1] - ay) - dy * (p[q, 0] - ax)) / L
            else:
                dist = math.hypot(p[q, 0] - ax, p[q, 1] - ay)
            if dist > best:
                best, k = dist, q
        if best > eps:
            keep[k] = True
            stack[top, 0], stack[top, 1] = i, k
            stack[top + 1, 0], stack[top + 1, 1] = k, j
            top += 2
    return keep


def simplify_ring(ring, eps):
    """Douglas–Peucker on a closed ring ``(n, 2)`` (no repeated end point) within ``eps``."""
    if eps <= 0 or len(ring) <= 4:
        return ring
    far = int(np.argmax(np.hypot(*(ring - ring[0]).T)))
    closed = np.vstack([ring, ring[:1]])
    k1 = _dp_keep(np.ascontiguousarray(closed[:far + 1], dtype=float), float(eps))
    k2 = _dp_keep(np.ascontiguousarray(closed[far:], dtype=float), float(eps))
    keep = np.concatenate([k1, k2[1:]])[:-1]
    out = ring[keep]
    return out if len(out) >= 3 else ring


def _component_rings(mask, eps, edges=(True, True, True, True)):
    """Marching-squares outline (cell units: cell (r, c) covers [c, c+1] × [r, r+1])
    of the True cells of ``mask``, simplified: a CrossSection. ``edges`` (bottom, top,
    left, right) say which sides of ``mask`` are the map's edge: there regions run on
    past it (no chamfer at the map's corners), elsewhere the outside is free."""
    z = mask.astype(float)
    for axis, (lo, hi) in enumerate((edges[:2], edges[2:])):
        z = np.concatenate([_side(z, axis, 0, lo), z, _side(z, axis, -1, hi)], axis=axis)
    z = np.pad(z, 1)  # closed outlines (beyond the map's edge, clipped by the caller)
    rows, cols = mask.shape
    x = np.arange(-2, cols + 2) + 0.5
    y = np.arange(-2, rows + 2) + 0.5
    import contourpy

    gen = contourpy.contour_generator(x, y, z, name="serial", line_type="Separate")
    rings = []
    for line in gen.lines(_LEVEL):
        ring = np.asarray(line, float)
        if len(ring) > 1 and np.allclose(ring[0], ring[-1]):
            ring = ring[:-1]
        if len(ring) >= 3:
            rings.append(simplify_ring(ring, eps))
    return m3d.CrossSection.even_odd(rings) if hasattr(m3d.CrossSection, "even_odd") \
        else m3d.CrossSection(rings, m3d.FillRule.EvenOdd)


def _side(z, axis, index, edge):
    side = np.take(z, [index], axis=axis)
    return side if edge else np.zeros_like(side)


def region_shape(section: m3d.CrossSection) -> Shape:
    """A :class:`Shape` holding the contours of a realised region (holes included)."""
    rings = tuple(np.asarray(c, float) for c in section.to_polygons())
    return Shape("contours", (rings,), {"kind": "contours"})


def _frame_matrix(frame):
    r, (x0, y0, yaw) = frame.resolution, frame.origin
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[r * c, -r * s, x0], [r * s, r * c, y0]])


def _unknown_policy(unknown):
    if isinstance(unknown, str):
        if unknown in ("obstacle", "free"):
            return unknown, None
        try:
            unknown = float(unknown)
        except ValueError:
            raise InputError(f"unknown={unknown!r} must be 'obstacle', 'free' or a finite "
                             "cost (a number)") from None
    if isinstance(unknown, bool) or not isinstance(unknown, (int, float, np.number)) \
            or not math.isfinite(float(unknown)):
        raise InputError(f"unknown={unknown!r} must be 'obstacle', 'free' or a finite cost "
                         "(a number)")
    return "cost", float(unknown)


def _goal_shapes(goals, frame, classes, unknown_free):
    """``goals`` (name -> (x, y, r[, yaw]) or Shape) as Shapes, each centre in a free cell."""
    if goals is None:
        raise GeometryError("goals is missing: give goals={'dock': (x, y, radius)} (a map "
                            "world needs at least one goal region)")
    if not isinstance(goals, Mapping) or not goals:
        raise GeometryError(f"goals must be a non-empty mapping name -> (x, y, radius), "
                            f"got {goals!r}")
    out = {}
    for name, g in goals.items():
        if isinstance(g, Shape):
            b = g.bounds()
            centre = np.array([(b[0] + b[2]) / 2, (b[1] + b[3]) / 2])
            shape = g
        else:
            try:
                v = np.asarray(g, float).reshape(-1)
            except (TypeError, ValueError):
                v = np.zeros(0)
            if v.size not in (3, 4) or not np.all(np.isfinite(v)) or not v[2] > 0:
                raise GeometryError(f"goals[{name!r}]={g!r} must be (x, y, radius[, yaw]) with "
                                    "radius > 0, or a femnav Shape")
            centre, shape = v[:2], disc(v[:2], v[2])
        rc = frame.cell_of(centre[None])[0]
        if not frame.contains(centre[None])[0]:
            raise GeometryError(f"goals[{name!r}] centre {tuple(float(v) for v in centre.round(6))} lies outside "
                                f"the map ({_cell_text(rc)}; the map has {frame.shape[0]} rows, "
                                f"{frame.shape[1]} cols)")
        k = classes[tuple(rc)]
        if k == OCCUPIED or (k == UNKNOWN and not unknown_free):
            raise GeometryError(f"goals[{name!r}] centre {tuple(float(v) for v in centre.round(6))} lies in "
                                f"{'an occupied' if k == OCCUPIED else 'an unknown'} "
                                f"{_cell_text(rc)}; move it into a free cell")
        out[name] = shape
    return out


def occupancy_world(world_cls, classes, frame: MapFrame, *, unknown="obstacle", inflate=0.0,
                    simplify=None, min_area=None, goals=None):
    """The World of classified cells (see :meth:`femnav.World.from_occupancy`).

    Parameters
    ----------
    world_cls : type
        The World class to build.
    classes : (rows, cols) int8
        :data:`FREE` / :data:`OCCUPIED` / :data:`UNKNOWN`, row 0 the origin row.
    frame : MapFrame

    Returns
    -------
    World
    """
    policy, unknown_cost = _unknown_policy(unknown)
    r = frame.resolution
    inflate = float(inflate) if isinstance(inflate, (int, float, np.number)) else math.nan
    if not (math.isfinite(inflate) and inflate >= 0):
        raise InputError(f"inflate={inflate!r} must be a finite distance >= 0 (metres)")
    eps = DEFAULT_SIMPLIFY_CELLS if simplify is None else _cells("simplify", simplify, r)
    if eps > MAX_SIMPLIFY_CELLS:
        raise InputError(f"simplify={simplify!r} is {eps:.3g} cells; it must be at most "
                         f"{MAX_SIMPLIFY_CELLS} cells ({MAX_SIMPLIFY_CELLS * r:.6g} in map "
                         "units), so that no outline reaches a cell centre")
    min_cells = 1.0 if min_area is None else _cells("min_area", min_area, r * r)
    if not np.any((classes == FREE) | ((classes == UNKNOWN) & (policy == "free"))):
        raise GeometryError(f"the map has no free cell ({frame.shape[0]} x {frame.shape[1]} "
                            "cells, all occupied or unknown)")
    goal_shapes = _goal_shapes(goals, frame, classes, policy == "free")
    from scipy import ndimage

    occ = classes == OCCUPIED
    labels, n = ndimage.label(occ, structure=np.ones((3, 3), bool))
    M = _frame_matrix(frame)
    rows, cols = frame.shape
    domain_local = m3d.CrossSection.square((cols, rows))
    obstacles, dropped = {}, []
    for k, sl in enumerate(ndimage.find_objects(labels), start=1):
        (r0, r1), (c0, c1) = (sl[0].start, sl[0].stop), (sl[1].start, sl[1].stop)
        sub = labels[r0:r1, c0:c1] == k
        first = np.argwhere(sub)[0] + (r0, c0)
        edges = (r0 == 0, r1 == rows, c0 == 0, c1 == cols)
        cs = _component_rings(sub, eps, edges).translate((c0, r0)) ^ domain_local
        if cs.area() < min_cells:
            dropped.append((tuple(int(v) for v in first), cs.area() * r * r))
            continue
        cs = _fill_small_holes(cs, min_cells)
        obstacles[f"obstacle_{first[0]}_{first[1]}"] = cs
    parts = dict(obstacles)
    if policy != "free" and (classes == UNKNOWN).any():
        kept = np.isin(labels, [labels[int(nm.split("_")[1]), int(nm.split("_")[2])]
                                for nm in obstacles])
        allcs = _component_rings((classes == UNKNOWN) | kept, eps) ^ domain_local
        occ_cs = m3d.CrossSection.batch_boolean(list(obstacles.values()), m3d.OpType.Add) \
            if obstacles else m3d.CrossSection()
        pieces = []
        for p in (allcs - occ_cs).decompose():
            if p.area() >= min_cells:
                pieces.append(p)
            elif p.area() > 0.1:  # not a sliver between two simplified outlines
                b = p.bounds()
                dropped.append(((int((b[1] + b[3]) // 2), int((b[0] + b[2]) // 2)),
                                p.area() * r * r))
        if pieces:
            parts["unknown"] = m3d.CrossSection.batch_boolean(pieces, m3d.OpType.Add)
    if dropped:
        listed = ", ".join(f"{_cell_text(rc)} ({a:.3g} m²)" for rc, a in dropped[:8])
        warnings.warn(f"from_occupancy: {len(dropped)} speck(s) smaller than min_area="
                      f"{min_cells * r * r:.3g} dropped (treated as free): {listed}"
                      + (" …" if len(dropped) > 8 else ""), FemnavWarning, stacklevel=3)
    shapes = {}
    for name, cs in parts.items():
        cs = cs.transform(M)
        if inflate > 0:
            n_arc = max(12, int(math.ceil(2 * math.pi * inflate / (0.25 * r))))
            cs = cs.offset(inflate, m3d.JoinType.Round, 2.0, n_arc)
        shapes[name] = region_shape(cs)
    _check_connected(shapes, goal_shapes, domain_local.transform(M), frame, min_cells * r * r)
    if frame.yaw == 0.0:
        x0, y0 = frame.origin[:2]
        domain = rectangle((x0, y0), (x0 + cols * r, y0 + rows * r))
    else:
        domain = polygon(frame.corners())
    costs = {"unknown": unknown_cost} if policy == "cost" and "unknown" in shapes else {}
    return world_cls(domain, obstacles=shapes, goals=goal_shapes, frame=frame, costs=costs)


def _check_connected(shapes, goals, domain, frame, min_area):
    """Free space cut off from every goal: pockets below ``min_area`` join the obstacle
    around them; larger pieces are a :class:`GeometryError` naming them."""
    h = frame.resolution / 4
    obs = m3d.CrossSection.batch_boolean([s.section(h) for s in shapes.values()],
                                         m3d.OpType.Add) if shapes else m3d.CrossSection()
    goal_cs = [g.section(h) for g in goals.values()]
    cut = []
    for piece in (domain - obs).decompose():
        if any((piece ^ g).area() > 0 for g in goal_cs):
            continue
        if piece.area() < min_area and shapes:
            grown = piece.offset(frame.resolution / 2, m3d.JoinType.Miter)
            best = max(shapes, key=lambda n: (shapes[n].section(h) ^ grown).area())
            shapes[best] = region_shape(shapes[best].section(h) + piece)
            continue
        b = piece.bounds()
        centre = np.array([[(b[0] + b[2]) / 2, (b[1] + b[3]) / 2]])
        cut.append(f"{piece.area():.4g} m² around {_cell_text(frame.cell_of(centre)[0])} "
                   f"(x, y) = {tuple(float(v) for v in centre[0].round(3))}")
    if cut:
        raise GeometryError(f"the map's free space is not connected to the goals "
                            f"{list(goals)}: {len(cut)} component(s) cut off: "
                            + "; ".join(cut[:6]) + (" …" if len(cut) > 6 else "")
                            + ". Mark them occupied, give them a goal, or reduce inflate")


def _fill_small_holes(cs, min_cells):
    polys = cs.to_polygons()
    keep = []
    for p in polys:
        p = np.asarray(p)
        a = 0.5 * np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])
        if a > 0 or -a >= min_cells:  # outer contour (CCW) or a hole large enough
            keep.append(p)
    return nonzero_section(keep) if len(keep) < len(polys) else cs


def _cells(name, value, unit):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}={value!r} must be a finite number >= 0") from None
    if not (math.isfinite(v) and v >= 0):
        raise InputError(f"{name}={value!r} must be a finite number >= 0")
    return v / unit
