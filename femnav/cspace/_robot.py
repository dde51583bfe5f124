"""The rigid planar robot of a configuration space: its parts as contours and
convex pieces in its own frame (origin = reference point)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import GeometryError
from ..geometry import Shape, contour_edges, cross2, is_convex, points_in_polygons
from ..geometry import polygon as _polygon

__all__ = ["RigidRobot"]


def _contours(obj, seg, name):
    """Closed contours of a Shape or a vertex array (outer CCW, holes CW)."""
    if isinstance(obj, Shape):
        if obj.op == "polygon":  # exact vertices, no Clipper rounding
            return [np.asarray(obj.args[0], float)]
        if obj.op == "affine" and obj.args[0].op == "polygon":
            _, A, b = obj.args
            p = np.asarray(obj.args[0].args[0], float) @ A.T + b
            return [p if np.linalg.det(A) > 0 else p[::-1]]
        polys = [np.asarray(p, float) for p in obj.section(seg).to_polygons()]
    else:
        try:
            polys = [np.asarray(_polygon(obj).args[0], float)]
        except GeometryError as exc:
            raise GeometryError(f"{name}: {exc}") from None
    if not polys:
        raise GeometryError(f"{name} is empty")
    return polys


def _convex_pieces(contours):
    """Convex CCW polygons whose union is the region (triangles unless it is convex)."""
    if len(contours) == 1 and is_convex(contours[0]):
        return [contours[0]]
    import triangle as tr

    n = [len(c) for c in contours]
    start = np.cumsum(n) - n
    seg = np.concatenate([np.c_[np.arange(k) + s, (np.arange(k) + 1) % k + s]
                          for k, s in zip(n, start)])
    out = tr.triangulate({"vertices": np.vstack(contours), "segments": seg}, "pQ")
    tri = out["vertices"][out["triangles"]]
    a, b = contour_edges(contours)
    keep = points_in_polygons(tri.mean(axis=1)[None], a[None], b[None])[0]
    return [t if cross2(t[1] - t[0], t[2] - t[0]) > 0 else t[::-1] for t in tri[keep]]


def _rot(theta):
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def _posed(P, poses):
    """Robot-frame points ``P : (m, 2)`` at ``poses : (N, 3)`` → ``(N, m, 2)``."""
    c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
    return np.stack([c * P[:, 0] - s * P[:, 1] + poses[:, :1],
                     s * P[:, 0] + c * P[:, 1] + poses[:, 1:2]], axis=-1)


class _Region:
    """Contours of one part, its edges and its convex pieces."""

    def __init__(self, obj, seg, name):
        self.contours = _contours(obj, seg, name)
        self.a, self.b = contour_edges(self.contours)
        self.pieces = _convex_pieces(self.contours)
        self.center = 0.5 * (self.a.min(axis=0) + self.a.max(axis=0))  # bounding circle
        self.rad = float(np.linalg.norm(self.a - self.center, axis=1).max())


# -- robot --------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class RigidRobot:
    """A rigid planar robot: polygons in its own frame (origin = reference point).

    Parameters
    ----------
    parts : sequence of Shape or (n, 2) float
        The body, any number of parts (they may overlap).
    grasp : Shape or (n, 2) float, optional
        Grasp region in the robot frame (for a C-goal with a target).
    segment_length : float, optional
        Chord length for curved shapes (default: robot radius / 100).
    """

    parts: tuple
    grasp: object = None
    segment_length: float | None = None

    def __post_init__(self):
        one = isinstance(self.parts, (Shape, np.ndarray))
        if not one and (isinstance(self.parts, (str, bytes))
                        or not hasattr(self.parts, "__iter__")):
            raise GeometryError(f"RigidRobot parts={self.parts!r} must be a Shape, an (n, 2) "
                                "array or a sequence of them")
        parts = (self.parts,) if one else tuple(self.parts)
        if not parts:
            raise GeometryError("RigidRobot parts is empty: give at least one polygon")
        object.__setattr__(self, "parts", parts)
        coarse = [_Region(p, 1e-2, f"parts[{i}]") for i, p in enumerate(parts)]
        r0 = max(np.linalg.norm(np.vstack(c.contours), axis=1).max() for c in coarse)
        seg = self.segment_length or max(r0, 1e-9) / 100
        body = [_Region(p, seg, f"parts[{i}]") for i, p in enumerate(parts)]
        object.__setattr__(self, "body", tuple(body))
        object.__setattr__(self, "grasp_region",
                           None if self.grasp is None else _Region(self.grasp, seg, "grasp"))
        object.__setattr__(self, "radius", float(max(
            np.linalg.norm(np.vstack(c.contours), axis=1).max() for c in body)))
        ea, eb = contour_edges([c for r in body for c in r.contours])
        object.__setattr__(self, "edges", (ea, eb, np.cumsum([0] + [len(r.a) for r in body])))

    @property
    def pieces(self) -> list[NDArray[np.float64]]:
        """Convex pieces of the body (robot frame), a list of CCW ``(m, 2)`` arrays."""
        return [p for r in self.body for p in r.pieces]
