"""3D solids as values (the :class:`~femnav.World3D` they make up is in :mod:`._world3d`).

A :class:`Solid` is an immutable recipe (primitive, boolean, transform or
offset) realised as a :class:`manifold3d.Manifold` only when needed, at a
resolution ``h``: curved primitives get facets of edge length about ``h``.
Balls, cylinders and capsules are kept as affine images of canonical
surfaces (:class:`Surface`), so point tests are exact and a P2 mesh can put
its boundary nodes back on the true surface. Obstacles may also come from
STL/OBJ/PLY files (:func:`mesh_from_file`), checked to be closed and
consistently oriented.

Examples
--------
>>> import femnav as fn
>>> room = fn.box3((0, 0, 0), (6, 4, 3))
>>> table = fn.box3((1, 1, 0), (2.5, 2, 0.8)) | fn.cylinder((3, 3, 0), (3, 3, 1.2), 0.3)
>>> world = fn.World(room, obstacles={"table": table},
...                  goals={"door": fn.ball((5.5, 3.5, 1.0), 0.3)})
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import manifold3d as m3d
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import GeometryError
from ._parts import _finite_vector, _positive, _tup
from ._surfaces import Surface, winding_number

__all__ = ["Solid", "Surface", "box3", "ball", "cylinder", "capsule", "mesh_from_file",
           "winding_number"]

_PRIMS = ("ellipsoid", "cylinder", "capsule")


def _segments(radius, h):
    return max(12, int(math.ceil(2 * math.pi * radius / h)))


@dataclass(frozen=True, eq=False)
class Solid:
    """An immutable 3D region: a primitive, a boolean, a transform or an offset.

    Build solids with :func:`box3`, :func:`ball`, :func:`cylinder`,
    :func:`capsule` and :func:`mesh_from_file`; combine them with ``a | b``,
    ``a - b``, ``a & b`` and :meth:`translate`, :meth:`rotate`,
    :meth:`scale`, :meth:`offset`. :meth:`manifold` realises the solid.
    """

    op: str
    args: tuple = field(repr=False)
    params: Mapping = field(default_factory=dict, repr=False)

    def __post_init__(self):
        object.__setattr__(self, "_cache", {})

    # -- operators -------------------------------------------------------
    def __or__(self, other: Solid) -> Solid:
        return Solid("union", (self, _as_solid(other)))

    def __sub__(self, other: Solid) -> Solid:
        return Solid("difference", (self, _as_solid(other)))

    def __and__(self, other: Solid) -> Solid:
        return Solid("intersection", (self, _as_solid(other)))

    def affine(self, A: ArrayLike, b: ArrayLike) -> Solid:
        """Image under ``x -> A x + b`` (``A : (3, 3)`` invertible, ``b : (3,)``)."""
        A, b = np.asarray(A, float), _finite_vector("offset", b, 3)
        if not abs(np.linalg.det(A)) > 0:
            raise GeometryError(f"affine matrix {A.tolist()} is singular")
        if self.op in _PRIMS:
            s = self.args[0].transformed(A, b)
            return Solid(self.op, (s,), self.params)
        return Solid("affine", (self, A, b))

    def translate(self, offset: ArrayLike) -> Solid:
        """Shift by ``offset : (3,)``."""
        return self.affine(np.eye(3), offset)

    def rotate(self, degrees: float, axis: ArrayLike = (0.0, 0.0, 1.0),
               about: ArrayLike = (0.0, 0.0, 0.0)) -> Solid:
        """Rotate by ``degrees`` (right-hand rule) about ``axis : (3,)`` through ``about``."""
        k = _finite_vector("axis", axis, 3)
        if not np.linalg.norm(k) > 0:
            raise GeometryError(f"rotation axis={tuple(k)} must be non-zero")
        k = k / np.linalg.norm(k)
        t = math.radians(float(degrees))
        K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        R = np.eye(3) + math.sin(t) * K + (1 - math.cos(t)) * K @ K
        R[np.abs(R) < 1e-15] = 0.0  # exact quarter turns: faces stay on the planes they meet
        c = _finite_vector("about", about, 3)
        return self.affine(R, c - R @ c)

    def scale(self, factor: float | ArrayLike) -> Solid:
        """Scale about the origin by a scalar or per-axis ``(sx, sy, sz)`` factor."""
        f = np.broadcast_to(np.asarray(factor, dtype=float), (3,))
        for v in f:
            _positive("scale factor", v)
        return self.affine(np.diag(f), np.zeros(3))

    def offset(self, delta: float) -> Solid:
        """Grow (``delta > 0``) or shrink the solid by ``delta``.

        Exact for balls and capsules (and their rigid motions / uniform
        scalings). Otherwise a Minkowski sum with (difference of) a faceted
        ball of radius ``|delta|`` with facets of size about the realisation
        ``h`` (manifold3d; fast for convex solids, slow for non-convex ones
        with many faces). Such a solid has no exact curved surface.
        """
        d = float(delta)
        if not math.isfinite(d):
            raise GeometryError(f"offset delta={delta!r} must be finite")
        if d == 0:
            return self
        if self.op in ("ellipsoid", "capsule"):
            s = self.args[0]
            M = np.asarray(s.matrix)
            sv = np.linalg.svd(M, compute_uv=False)
            if sv[0] - sv[-1] <= 1e-12 * sv[0]:
                r = sv[0]
                if r + d <= 0:
                    raise GeometryError(f"offset delta={d} removes the whole {self.op} "
                                        f"of radius {r}")
                surf = Surface(s.kind, s.center, _tup(M * (r + d) / r), s.length * r / (r + d))
                return Solid(self.op, (surf,), self.params)
        return Solid("offset", (self, d))

    # -- realisation -----------------------------------------------------
    def manifold(self, h: float, _leaves: dict | None = None) -> m3d.Manifold:
        """Realise as a Manifold with curved facets of edge length about ``h``.

        ``_leaves`` (internal): when a dict is given, every primitive is
        marked with ``as_original()`` and ``_leaves[original_id]`` records
        its :class:`Surface` (or None for flat / file primitives).
        """
        if _leaves is None and h in self._cache:
            return self._cache[h]
        op, a = self.op, self.args
        if op in _PRIMS:
            s = a[0]
            M, c = np.asarray(s.matrix), np.asarray(s.center)
            r = np.linalg.svd(M[:, :2] if op == "cylinder" else M, compute_uv=False)[0]
            n = _segments(r, h)
            if op == "ellipsoid":
                out = m3d.Manifold.sphere(1.0, n)
            elif op == "cylinder":
                out = m3d.Manifold.cylinder(2.0, 1.0, 1.0, n, True)
            else:
                ball_ = m3d.Manifold.sphere(1.0, n)
                out = m3d.Manifold.batch_hull([ball_.translate([0, 0, -s.length]),
                                               ball_.translate([0, 0, s.length])])
            out = out.transform(np.hstack([M, c[:, None]]))
        elif op == "box":
            lo, hi = a
            out = m3d.Manifold.cube(list(hi - lo)).translate(list(lo))
        elif op == "mesh":
            out = m3d.Manifold(m3d.Mesh64(vert_properties=a[0], tri_verts=a[1]))
        elif op in ("union", "difference", "intersection"):
            x, y = (s.manifold(h, _leaves) for s in a)
            out = {"union": x + y, "difference": x - y, "intersection": x ^ y}[op]
        elif op == "affine":
            child, A, b = a
            smax = np.linalg.svd(A, compute_uv=False)[0]
            out = child.manifold(h / smax, _leaves).transform(np.hstack([A, b[:, None]]))
        elif op == "offset":
            child, d = a
            tool = m3d.Manifold.sphere(abs(d), _segments(abs(d), h))
            base = child.manifold(h)
            out = base.minkowski_sum(tool) if d > 0 else base.minkowski_difference(tool)
        else:  # pragma: no cover
            raise AssertionError(op)
        if _leaves is not None and op not in ("union", "difference", "intersection", "affine"):
            out = out.as_original()
            _leaves[out.original_id()] = self.args[0] if op in _PRIMS else None
        if _leaves is None:
            self._cache[h] = out
        return out

    def contains(self, x: ArrayLike, h: float | None = None) -> NDArray[np.bool_]:
        """``(N,) bool``: exact point-in-solid test for ``x : (N, 3)``.

        Exact for primitives and file meshes (winding number); a general
        offset is tested on its realisation at ``h`` (default size / 200).
        """
        x = np.atleast_2d(np.asarray(x, float))
        op, a = self.op, self.args
        if op in _PRIMS:
            return a[0].inside(x)
        if op == "box":
            return np.all((x >= a[0]) & (x <= a[1]), axis=1)
        if op == "union":
            return a[0].contains(x, h) | a[1].contains(x, h)
        if op == "difference":
            return a[0].contains(x, h) & ~a[1].contains(x, h)
        if op == "intersection":
            return a[0].contains(x, h) & a[1].contains(x, h)
        if op == "affine":
            return a[0].contains((x - a[2]) @ np.linalg.inv(a[1]).T, h)
        if op == "mesh":
            V, F = a
        else:
            g = self.manifold(h or self.size() / 200).to_mesh64()
            V, F = np.asarray(g.vert_properties)[:, :3], np.asarray(g.tri_verts, np.int64)
        lo, hi = V.min(axis=0), V.max(axis=0)
        out = np.zeros(len(x), bool)
        box = np.all((x >= lo) & (x <= hi), axis=1)
        out[box] = winding_number(x[box], V, F) > 0.5
        return out

    def bounds(self, h: float | None = None
               ) -> tuple[float, float, float, float, float, float]:
        """``(xmin, ymin, zmin, xmax, ymax, zmax)`` of the realised solid."""
        return tuple(self.manifold(h or 1e9).bounding_box())

    def size(self) -> float:
        """Largest side of the (coarsely realised) bounding box."""
        b = np.asarray(self.bounds())
        return float(max(np.max(b[3:] - b[:3]), 1e-300))

    def volume(self, h: float | None = None) -> float:
        """Volume of the realised solid (facets of size ``h``, default size / 100)."""
        return self.manifold(h or self.size() / 100).volume()


def _as_solid(other):
    if not isinstance(other, Solid):
        raise GeometryError(f"cannot combine a Solid with {type(other).__name__} {other!r}")
    return other


def box3(lower: ArrayLike, upper: ArrayLike) -> Solid:
    """Axis-aligned box with corners ``lower : (3,)`` and ``upper : (3,)``."""
    lo, hi = _finite_vector("lower", lower, 3), _finite_vector("upper", upper, 3)
    if np.any(hi <= lo):
        raise GeometryError(f"box3 upper={tuple(hi)} must exceed lower={tuple(lo)} "
                            "in all three coordinates")
    return Solid("box", (lo, hi), {"kind": "box"})


def ball(center: ArrayLike, radius: float) -> Solid:
    """Ball of ``radius > 0`` about ``center : (3,)``."""
    c, r = _finite_vector("center", center, 3), _positive("radius", radius)
    return Solid("ellipsoid", (Surface("sphere", _tup(c), _tup(r * np.eye(3))),), {"kind": "ball"})


def _frame(axis):
    """Rotation whose third column is the unit vector ``axis``."""
    k = axis / np.linalg.norm(axis)
    e = np.eye(3)[np.argmin(np.abs(k))]
    u = np.cross(k, e)
    u /= np.linalg.norm(u)
    return np.c_[u, np.cross(k, u), k]


def cylinder(p0: ArrayLike, p1: ArrayLike | None = None, radius: float | None = None,
             height: float | None = None, axis: ArrayLike | None = None) -> Solid:
    """Solid cylinder of ``radius`` whose axis runs from ``p0`` to ``p1`` (``(3,)``
    each: the centres of its caps), like :func:`capsule`.

    The older call ``cylinder(p0, radius, height, axis=(0, 0, 1))`` (axis from
    ``p0`` a distance ``height`` along ``axis``) still works.
    """
    p = _finite_vector("p0", p0, 3)
    if p1 is not None and np.size(p1) == 3:  # cylinder(p0, p1, radius)
        if height is not None or axis is not None:
            raise GeometryError("cylinder(p0, p1, radius) takes no height or axis")
        if radius is None:
            raise GeometryError("cylinder(p0, p1, radius): radius is missing")
        q = _finite_vector("p1", p1, 3)
        k, L = q - p, float(np.linalg.norm(q - p))
        if not L > 0:
            raise GeometryError(f"cylinder p1={tuple(q)} must differ from p0={tuple(p)}")
    else:  # cylinder(p0, radius, height, axis)
        if p1 is not None:  # old positional order (p0, radius, height, axis)
            if radius is not None and height is not None and np.size(height) == 3 \
                    and axis is None:
                axis, height = height, radius
            elif radius is not None and height is not None:
                raise GeometryError("cylinder: give (p0, p1, radius) or (p0, radius, height)")
            radius, height = p1, (radius if height is None else height)
        if radius is None or height is None:
            raise GeometryError("cylinder needs (p0, p1, radius) or (p0, radius, height)")
        L = _positive("height", height)
        k = _finite_vector("axis", (0.0, 0.0, 1.0) if axis is None else axis, 3)
        if not np.linalg.norm(k) > 0:
            raise GeometryError(f"cylinder axis={tuple(k)} must be non-zero")
    r = _positive("radius", radius)
    Q = _frame(k)
    M = Q @ np.diag([r, r, L / 2])
    c = p + Q[:, 2] * L / 2
    return Solid("cylinder", (Surface("cylinder", _tup(c), _tup(M)),), {"kind": "cylinder"})


def capsule(p0: ArrayLike, p1: ArrayLike, radius: float) -> Solid:
    """Capsule: the points within ``radius`` of the segment ``p0``–``p1`` (``(3,)``
    each), the convex hull of two balls."""
    a, b = _finite_vector("p0", p0, 3), _finite_vector("p1", p1, 3)
    r = _positive("radius", radius)
    L = np.linalg.norm(b - a)
    if L == 0:
        return ball(a, r)
    M = _frame(b - a) * r
    return Solid("capsule", (Surface("capsule", _tup((a + b) / 2), _tup(M), L / 2 / r),),
                 {"kind": "capsule"})


def _not_an_stl(p) -> str | None:
    """Why a ``.stl`` file can be no STL at all (None if it could be one)."""
    size = p.stat().st_size
    head = p.read_bytes()[:5] if size else b""
    if p.suffix.lower() == ".stl" and head.lower() != b"solid" and (size - 84) % 50:
        return (f"it is neither an ASCII STL (which starts with 'solid') nor a binary STL "
                f"(84 + 50·n bytes; this file has {size})")
    return None


def _unreadable(p, exc) -> str:
    """The message for a mesh file trimesh cannot parse (``exc`` its exception)."""
    why = _not_an_stl(p)
    if why:
        pass
    elif isinstance(exc, ImportError) or isinstance(exc, UnicodeError):
        why = "its contents are not text or binary data of a known mesh format"
    else:
        why = f"{type(exc).__name__}: {exc}"
    return (f"cannot read mesh file {str(p)!r} as an STL, OBJ or PLY surface: {why}; "
            "export the solid again as a closed triangle surface")


def _no_volume(p, vol, ext) -> str:
    return (f"mesh file {str(p)!r} encloses no volume (volume {vol:.3g}, extent "
            f"{np.round(ext, 6).tolist()}): a flat or degenerate surface, e.g. a box of zero "
            "thickness; a solid needs a closed surface around a 3D region")


#: largest surface file read (a furniture STL is kilobytes; 1 GiB is ~20M triangles)
MAX_MESH_FILE_BYTES = 1 << 30


def mesh_from_file(path: str | Path) -> Solid:
    """A solid bounded by the closed triangle surface in an STL, OBJ or PLY file.

    Raises
    ------
    GeometryError
        Naming the file when it cannot be read, is empty, is not watertight
        (open edges), has inconsistent winding or is not a valid 2-manifold.
        An inside-out (consistently inverted) surface is flipped.
    """
    import trimesh

    if isinstance(path, trimesh.Trimesh):
        raise GeometryError("mesh_from_file takes a file name; for a trimesh.Trimesh `tm` use "
                            "fn.Solid(manifold3d.Manifold(manifold3d.Mesh(tm.vertices, "
                            "tm.faces))), or tm.export('part.stl') and mesh_from_file('part.stl')")
    if not isinstance(path, (str, Path)) and not hasattr(path, "__fspath__"):
        raise GeometryError(f"mesh_from_file path={path!r} must be a file name (str or Path)")
    p = Path(path)
    if not p.is_file():
        raise GeometryError(f"mesh file {str(p)!r} does not exist")
    size = p.stat().st_size
    if size > MAX_MESH_FILE_BYTES:
        raise GeometryError(f"mesh file {str(p)!r} is {size / 2**30:.3g} GiB, more than "
                            f"{MAX_MESH_FILE_BYTES / 2**30:g} GiB (an obstacle's surface; "
                            "decimate it first); refused unread")
    try:
        with np.errstate(all="ignore"):  # degenerate files: the checks below report them
            tm = trimesh.load(p, force="mesh", process=True)
    except Exception as exc:
        raise GeometryError(_unreadable(p, exc)) from None
    if not isinstance(tm, trimesh.Trimesh) or len(tm.faces) == 0:
        if _not_an_stl(p):  # trimesh ≥ 5 returns an empty mesh for such bytes, not an error
            raise GeometryError(_unreadable(p, None))
        raise GeometryError(f"mesh file {str(p)!r} holds no triangles")
    tm.merge_vertices()
    tm.update_faces(tm.nondegenerate_faces())
    if not tm.is_watertight:
        edges = trimesh.grouping.group_rows(tm.edges_sorted, require_count=1)
        if len(edges):
            why = f"{len(edges)} open edges (holes in the surface); close the surface"
        else:  # every edge has a partner, but some have more: touching or overlapping parts
            over = len(tm.edges_sorted) - 2 * len(trimesh.grouping.group_rows(
                tm.edges_sorted, require_count=2))
            why = (f"no open edge, but {over} edge uses beyond two faces (bodies that "
                   "touch or overlap, e.g. two boxes exported as one STL); union them into "
                   "one closed surface, or give each body its own file")
        raise GeometryError(f"mesh file {str(p)!r} is not watertight: {why} before use")
    if not tm.is_winding_consistent:
        raise GeometryError(f"mesh file {str(p)!r} has inconsistent triangle winding "
                            "(some faces point inwards); fix the normals")
    ext = np.ptp(tm.vertices, axis=0)
    with np.errstate(all="ignore"):
        vol = float(tm.volume)
    if not abs(vol) > 1e-12 * float(ext.max()) ** 3:
        raise GeometryError(_no_volume(p, vol, ext))
    if vol < 0:
        tm.invert()
    V = np.ascontiguousarray(tm.vertices, dtype=np.float64)
    V32 = V.astype(np.float32)
    if np.array_equal(V32.astype(np.float64), V):  # float32 data (STL): restore the short
        V = np.array([float(str(v)) for v in V32.ravel()]).reshape(V.shape)  # decimals
    F = np.ascontiguousarray(tm.faces, dtype=np.uint64)
    man = m3d.Manifold(m3d.Mesh64(vert_properties=V, tri_verts=F))
    if man.status() == m3d.Error.NoError and man.is_empty():
        raise GeometryError(_no_volume(p, vol, ext))
    if man.status() != m3d.Error.NoError:
        raise GeometryError(f"mesh file {str(p)!r} is not a valid closed 2-manifold "
                            f"(manifold3d: {man.status().name}); check for self-intersections "
                            "and edges shared by more than two triangles")
    return Solid("mesh", (V, F), {"kind": "mesh", "path": str(p)})
