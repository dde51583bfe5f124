"""2D shapes as values (the :class:`~femnav.World` they make up is in :mod:`._world2d`).

A :class:`Shape` is an immutable recipe (primitive, boolean or transform)
that is turned into a :class:`manifold3d.CrossSection` only when a mesh is
made, at a resolution chosen from the mesh size ``h``: curved primitives get
chords of length about ``h`` so their geometric error stays O(h²). Shapes
also remember their curved primitives (images of the unit circle under an
affine map) so that a P2 mesh can put its boundary nodes back on the true
curve.

Examples
--------
>>> import femnav as fn
>>> room = fn.box((0, 0), (10, 10))
>>> pillar = fn.disc((3, 4), 1.0) | fn.rectangle((3, 3.5), (6, 4.5))
>>> world = fn.World(room, obstacles={"pillar": pillar},
...                  goals={"dock": fn.disc((9, 9), 0.3)})
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

import manifold3d as m3d
import numpy as np
from numpy.typing import ArrayLike

from .._compat import nonzero_section
from .._validate import count, finite, real_array
from ..errors import GeometryError
from ._parts import _angle, _finite_vector, _positive, _scale_factors, _tup

__all__ = ["Shape", "Conic", "box", "rectangle", "disc", "ellipse", "polygon", "star"]


@dataclass(frozen=True)
class Conic:
    """The curve ``{c + M u : |u| = 1}``: an affine image of the unit circle.

    Parameters
    ----------
    center : (2,) float
    matrix : (2, 2) float
        Invertible.
    """

    center: tuple
    matrix: tuple

    def _arrays(self):
        return np.asarray(self.center), np.asarray(self.matrix)

    def transformed(self, A, b):
        """Image under ``x -> A x + b``."""
        c, M = self._arrays()
        return Conic(_tup(A @ c + b), _tup(A @ M))

    def residual(self, x):
        """``| |M⁻¹(x − c)| − 1 |`` for points ``x : (N, 2)`` → ``(N,)``."""
        c, M = self._arrays()
        u = np.linalg.solve(M, (np.atleast_2d(x) - c).T).T
        return np.abs(np.linalg.norm(u, axis=1) - 1.0)

    def project(self, x):
        """Radial projection of ``x : (N, 2)`` onto the curve → ``(N, 2)``."""
        c, M = self._arrays()
        u = np.linalg.solve(M, (np.atleast_2d(x) - c).T).T
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        return u @ M.T + c

    @property
    def is_circle(self):
        _, M = self._arrays()
        s = np.linalg.svd(M, compute_uv=False)
        return abs(s[0] - s[1]) <= 1e-12 * s[0]


@dataclass(frozen=True, eq=False)
class Shape:
    """An immutable 2D region: a primitive, a boolean or a transform of shapes.

    Build shapes with :func:`box`, :func:`rectangle`, :func:`disc`,
    :func:`ellipse`, :func:`polygon` and :func:`star`; combine them with
    ``a | b`` (union), ``a - b`` (difference), ``a & b`` (intersection) and the
    methods :meth:`translate`, :meth:`rotate`, :meth:`scale`, :meth:`offset`.
    The region is realised as a :class:`manifold3d.CrossSection` by
    :meth:`section`.
    """

    op: str
    args: tuple = field(repr=False)
    params: Mapping = field(default_factory=dict, repr=False)

    # -- operators -----------------------------------------------------
    def __or__(self, other: Shape) -> Shape:
        return Shape("union", (self, _as_shape(other)))

    def __sub__(self, other: Shape) -> Shape:
        return Shape("difference", (self, _as_shape(other)))

    def __and__(self, other: Shape) -> Shape:
        return Shape("intersection", (self, _as_shape(other)))

    def translate(self, offset: ArrayLike) -> Shape:
        """Shift by ``offset : (2,)``."""
        return Shape("affine", (self, np.eye(2), _finite_vector("offset", offset)))

    def rotate(self, degrees: float, about: ArrayLike = (0.0, 0.0)) -> Shape:
        """Rotate counter-clockwise by ``degrees`` about the point ``about``."""
        a = math.radians(_angle("rotate degrees", degrees))
        R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        c = _finite_vector("about", about)
        return Shape("affine", (self, R, c - R @ c))

    def scale(self, factor: float | ArrayLike) -> Shape:
        """Scale about the origin by a scalar or per-axis ``(sx, sy)`` factor."""
        f = _scale_factors(factor, 2)
        return Shape("affine", (self, np.diag(f), np.zeros(2)))

    def offset(self, delta: float) -> Shape:
        """Grow (``delta > 0``) or shrink the region by ``delta`` (round joins).

        Use it to grow an obstacle by the robot's radius.
        """
        d = finite("offset delta", delta, error=GeometryError)
        return Shape("offset", (self, d))

    # -- realisation ---------------------------------------------------
    def section(self, segment_length: float) -> m3d.CrossSection:
        """Realise as a CrossSection whose curved parts use chords of about
        ``segment_length``."""
        op, a = self.op, self.args
        if op == "polygon":
            return nonzero_section([np.asarray(a[0], dtype=float)])
        if op == "contours":  # a realised region: outer contours CCW, holes CW
            return nonzero_section([np.asarray(c, dtype=float) for c in a[0]])
        if op == "conic":
            c, M = np.asarray(a[0]), np.asarray(a[1])
            rmax = np.linalg.svd(M, compute_uv=False)[0]
            n = _chords(2 * math.pi * rmax, segment_length)
            circle = m3d.CrossSection.circle(1.0, n)
            return circle.transform(np.hstack([M, c[:, None]]))
        if op in ("union", "difference", "intersection"):
            x, y = (s.section(segment_length) for s in a)
            return {"union": x + y, "difference": x - y, "intersection": x ^ y}[op]
        if op == "affine":
            child, A, b = a
            smin = np.linalg.svd(A, compute_uv=False)[-1]
            return child.section(segment_length / smin).transform(np.hstack([A, b[:, None]]))
        if op == "offset":
            child, d = a
            n = _chords(2 * math.pi * abs(d), segment_length)
            return child.section(segment_length).offset(d, m3d.JoinType.Round, 2.0, n)
        raise AssertionError(op)  # pragma: no cover

    def curves(self) -> tuple:
        """The curved primitives whose arcs may appear on the boundary."""
        op, a = self.op, self.args
        if op == "conic":
            return (Conic(_tup(a[0]), _tup(a[1])),)
        if op in ("union", "difference", "intersection"):
            return a[0].curves() + a[1].curves()
        if op == "affine":
            return tuple(c.transformed(a[1], a[2]) for c in a[0].curves())
        if op == "offset":
            out = []
            for c in a[0].curves():
                if c.is_circle:
                    cc, M = c._arrays()
                    r = np.linalg.svd(M, compute_uv=False)[0]
                    if r + a[1] > 0:
                        out.append(Conic(_tup(cc), _tup(np.eye(2) * (r + a[1]))))
            return tuple(out)
        return ()

    def area(self, segment_length: float | None = None) -> float:
        """Area of the region (curves realised at ``segment_length``)."""
        return self.section(segment_length or self._default_segment()).area()

    def bounds(self, segment_length: float | None = None) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)`` of the realised region."""
        return tuple(self.section(segment_length or self._default_segment()).bounds())

    def _default_segment(self):
        b = self.section(1e9).bounds()  # coarse realisation for the size only
        return max(b[2] - b[0], b[3] - b[1], 1e-300) / 200.0


#: a curve realised with more chords than this raises (a scaled or tiny-h
#: realisation would otherwise build hundreds of millions of vertices)
MAX_CHORDS = 200_000


def _chords(length, segment_length):
    with np.errstate(over="ignore"):  # a subnormal segment length: n = inf, refused below
        n = float(np.float64(length) / np.float64(segment_length))
    if not n <= MAX_CHORDS:
        raise GeometryError(f"a curve of length {length:.6g} at segment length "
                            f"{segment_length:.3g} needs {n:.3g} chords, more than "
                            f"{MAX_CHORDS}; use a larger h (or a smaller scale factor)")
    return max(12, int(math.ceil(n)))


def _as_shape(other):
    if not isinstance(other, Shape):
        raise GeometryError(f"cannot combine a Shape with {type(other).__name__} {other!r}")
    return other


def rectangle(lower: ArrayLike, upper: ArrayLike) -> Shape:
    """Axis-aligned rectangle with corners ``lower : (2,)`` and ``upper : (2,)``."""
    lo, hi = _finite_vector("lower", lower), _finite_vector("upper", upper)
    if np.any(hi <= lo):
        raise GeometryError(
            f"rectangle upper={tuple(hi)} must exceed lower={tuple(lo)} in both coordinates"
        )
    pts = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    return Shape("polygon", (pts,), {"kind": "rectangle", "lower": lo, "upper": hi})


def box(lower: ArrayLike, upper: ArrayLike) -> Shape:
    """The domain box with corners ``lower`` and ``upper`` (same as :func:`rectangle`)."""
    return rectangle(lower, upper)


def disc(center: ArrayLike, radius: float) -> Shape:
    """Disc of ``radius > 0`` about ``center : (2,)``."""
    c, r = _finite_vector("center", center), _positive("radius", radius)
    return Shape("conic", (c, np.eye(2) * r), {"kind": "disc", "center": c, "radius": r})


def ellipse(center: ArrayLike, semi_axes: ArrayLike, angle: float = 0.0) -> Shape:
    """Ellipse with ``semi_axes = (a, b)`` rotated by ``angle`` degrees."""
    c = _finite_vector("center", center)
    ax = _finite_vector("semi_axes", semi_axes)
    for v in ax:
        _positive("semi_axes", v)
    t = math.radians(_angle("ellipse angle", angle))
    R = np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])
    return Shape("conic", (c, R @ np.diag(ax)),
                 {"kind": "ellipse", "center": c, "semi_axes": ax, "angle": float(angle)})


#: polygons (and stars) with more vertices are refused: manifold3d's booleans
#: and the self-intersection test grow faster than linearly in the count
MAX_POLYGON_VERTICES = 10_000


def _segments_cross(p):
    """True when the closed polygon ``p : (n, 2)`` has two non-adjacent edges that meet.

    Candidate pairs are edges whose midpoints are closer than the longest edge
    (a k-d tree), else all pairs in blocks of rows (memory O(n · 256)).
    """
    n = len(p)
    mid = (p + np.roll(p, -1, axis=0)) / 2
    L = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)
    if n > 512 and L.max() < 0.05 * np.ptp(p, axis=0).max():
        from scipy.spatial import cKDTree

        ij = cKDTree(mid).query_pairs(L.max() * 1.000001, output_type="ndarray")
        i, j = ij.min(axis=1), ij.max(axis=1)
        keep = (j >= i + 2) & ~((i == 0) & (j == n - 1))
        return _cross_pairs(p, i[keep], j[keep])
    for r0 in range(0, n, 256):
        i, j = np.meshgrid(np.arange(r0, min(r0 + 256, n)), np.arange(n), indexing="ij")
        keep = (j >= i + 2) & ~((i == 0) & (j == n - 1))
        if _cross_pairs(p, i[keep], j[keep]):
            return True
    return False


def _cross_pairs(p, i, j):
    a, b = p, np.roll(p, -1, axis=0)

    def orient(p0, p1, p2):
        return np.sign((p1[:, 0] - p0[:, 0]) * (p2[:, 1] - p0[:, 1])
                       - (p1[:, 1] - p0[:, 1]) * (p2[:, 0] - p0[:, 0]))

    o1, o2 = orient(a[i], b[i], a[j]), orient(a[i], b[i], b[j])
    o3, o4 = orient(a[j], b[j], a[i]), orient(a[j], b[j], b[i])
    return bool(np.any((o1 != o2) & (o3 != o4) & (o1 * o2 <= 0) & (o3 * o4 <= 0)))


def polygon(vertices: ArrayLike) -> Shape:
    """Simple polygon from ``vertices : (n, 2)`` (n ≥ 3, either orientation)."""
    p = real_array(vertices, f"polygon vertices={vertices!r} are not real numbers", GeometryError)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 3:
        raise GeometryError(
            f"polygon vertices must be an (n, 2) array with n >= 3, got shape {p.shape}")
    if len(p) > MAX_POLYGON_VERTICES:
        raise GeometryError(f"polygon has {len(p)} vertices, more than "
                            f"{MAX_POLYGON_VERTICES}; simplify it")
    if not np.all(np.isfinite(p)):
        raise GeometryError("polygon vertices must be finite")
    _, first, cnt = np.unique(p, axis=0, return_index=True, return_counts=True)
    if np.any(cnt > 1):
        i = int(np.sort(first[cnt > 1])[0])
        raise GeometryError(f"polygon vertex {i} {tuple(float(v) for v in p[i])} is repeated; give each "
                            "vertex once (the polygon closes itself)")
    if _segments_cross(p):
        raise GeometryError("polygon vertices describe a self-intersecting polygon; "
                            "give a simple polygon or combine shapes with | and -")
    area2 = np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])
    scale = np.ptp(p, axis=0).max()
    if abs(area2) <= 1e-12 * scale**2:
        raise GeometryError("polygon vertices enclose zero area (degenerate polygon)")
    if area2 < 0:
        p = p[::-1]
    return Shape("polygon", (p,), {"kind": "polygon", "vertices": p})


def star(center: ArrayLike, r_outer: float, r_inner: float, n_points: int,
         angle: float = 0.0) -> Shape:
    """Star polygon with ``n_points`` tips at ``r_outer`` and notches at ``r_inner``.

    The first tip points in direction ``angle`` (degrees).
    """
    c = _finite_vector("center", center)
    ro, ri = _positive("r_outer", r_outer), _positive("r_inner", r_inner)
    if ri >= ro:
        raise GeometryError(f"star r_inner={ri} must be smaller than r_outer={ro}")
    n = count("star n_points", n_points, 2, GeometryError)
    if 2 * n > MAX_POLYGON_VERTICES:
        raise GeometryError(f"star n_points={n} gives more than {MAX_POLYGON_VERTICES} "
                            "vertices; use fewer points")
    th = math.radians(_angle("star angle", angle)) + np.pi * np.arange(2 * n) / n
    r = np.where(np.arange(2 * n) % 2 == 0, ro, ri)
    pts = c + np.c_[r * np.cos(th), r * np.sin(th)]
    return Shape("polygon", (pts,), {"kind": "star", "center": c, "r_outer": ro,
                                     "r_inner": ri, "n_points": n, "angle": float(angle)})
