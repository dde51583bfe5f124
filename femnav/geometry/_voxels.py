"""Occupancy voxels as a 3D world: marching cubes per connected obstacle, manifold3d solids.

Each 26-connected region of occupied voxels is outlined by marching cubes
(PyMCubes: a small C++ extension, 0.06 s for a 60³ voxel ball where the
callback-driven ``manifold3d.Manifold.level_set`` took 21 s; scikit-image's
``marching_cubes`` is as fast but a far larger dependency with the opposite
winding) on its indicator at the voxel centres, level ½: faces between an
occupied and a free voxel lie on their shared face, edges and corners are
chamfered by half a voxel. Regions that reach the grid's edge run on past it and
are cut by the domain box, so the box is the wall. ``inflate`` outlines the
level ``½ + inflate/resolution`` of the Euclidean distance (in voxels) to the
region's voxel centres instead. Names are ``"obstacle_<i>_<j>_<k>"`` after a
region's first voxel in C order.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import manifold3d as m3d
import numpy as np

from ..errors import GeometryError, InputError
from ._solids import Solid, ball, box3

__all__ = ["voxel_world", "MAX_VOXELS"]

#: voxel grids with more cells are refused
MAX_VOXELS = 50_000_000


def _field_surface(z, level):
    """Marching cubes of ``z`` (values > ``level`` inside), as (V (n, 3), F (m, 3))."""
    try:
        import mcubes
    except ImportError:  # pragma: no cover - a dependency
        raise GeometryError("World3D.from_voxels needs PyMCubes (pip install PyMCubes)") from None
    V, F = mcubes.marching_cubes(np.ascontiguousarray(z, dtype=float), float(level))
    return np.asarray(V, float), np.asarray(F, np.uint64)


def _padded(sub, edges):
    """``sub`` continued by one layer past the grid's edges (``edges``: per axis
    (low, high) booleans), then one layer of zeros."""
    z = sub.astype(float)
    for axis in range(3):
        lo, hi = edges[axis]
        first, last = np.take(z, [0], axis=axis), np.take(z, [-1], axis=axis)
        z = np.concatenate([first if lo else 0 * first, z, last if hi else 0 * last], axis=axis)
    return np.pad(z, 1)


def _check(voxels, resolution, origin, inflate):
    try:
        a = np.asarray(voxels)
    except Exception:
        a = np.zeros(0)
    if a.ndim != 3 or min(a.shape) < 1:
        raise InputError(f"voxels must be a 3D (nx, ny, nz) array, got shape {a.shape}")
    if a.size > MAX_VOXELS:
        raise InputError(f"voxels has {a.size} cells, more than {MAX_VOXELS}; downsample it")
    if a.dtype.kind == "b":
        occ = a
    elif a.dtype.kind in "iuf":
        bad = ~np.isfinite(a.astype(float)) | (a < 0) | (a > 1)
        if bad.any():
            i = tuple(int(v) for v in np.argwhere(bad)[0])
            raise InputError(f"voxels{list(i)} = {float(a[i])!r}: occupancy must be a bool or a "
                             "probability in [0, 1]")
        occ = a >= 0.5
    else:
        raise InputError(f"voxels dtype {a.dtype} must be bool or a probability")
    try:
        r = float(resolution)
    except (TypeError, ValueError):
        r = math.nan
    if not (math.isfinite(r) and r > 0):
        raise InputError(f"resolution={resolution!r} must be a finite number > 0")
    o = np.asarray(origin, float).reshape(-1) if origin is not None else np.zeros(0)
    if o.size != 3 or not np.all(np.isfinite(o)):
        raise InputError(f"origin={origin!r} must be three finite numbers (x, y, z)")
    inflate = float(inflate) if isinstance(inflate, (int, float, np.number)) else math.nan
    if not (math.isfinite(inflate) and inflate >= 0):
        raise InputError(f"inflate={inflate!r} must be a finite distance >= 0")
    return occ, r, o, inflate


def _goal_solids(goals, occ, r, o):
    if not isinstance(goals, Mapping) or not goals:
        raise GeometryError("goals is missing: give goals={'dock': (x, y, z, radius)} (a "
                            "voxel world needs at least one goal region)")
    out = {}
    for name, g in goals.items():
        if isinstance(g, Solid):
            out[name] = g
            continue
        v = np.asarray(g, float).reshape(-1) if not isinstance(g, str) else np.zeros(0)
        if v.size != 4 or not np.all(np.isfinite(v)) or not v[3] > 0:
            raise GeometryError(f"goals[{name!r}]={g!r} must be (x, y, z, radius) with "
                                "radius > 0, or a femnav Solid")
        ijk = np.floor((v[:3] - o) / r).astype(int)
        if np.any(ijk < 0) or np.any(ijk >= occ.shape):
            raise GeometryError(f"goals[{name!r}] centre {tuple(v[:3])} lies outside the voxel "
                                f"grid (voxel {tuple(int(i) for i in ijk)}; shape {occ.shape})")
        if occ[tuple(ijk)]:
            raise GeometryError(f"goals[{name!r}] centre {tuple(v[:3])} lies in occupied voxel "
                                f"{tuple(int(i) for i in ijk)}; move it into free space")
        out[name] = ball(v[:3], v[3])
    return out


def voxel_world(world_cls, voxels, resolution, origin, *, inflate=0.0, goals=None):
    """The World3D of occupancy voxels (see :meth:`femnav.World3D.from_voxels`)."""
    from scipy import ndimage

    occ, r, o, inflate = _check(voxels, resolution, origin, inflate)
    goal_solids = _goal_solids(goals, occ, r, o)
    shape = np.array(occ.shape)
    domain = box3(o, o + shape * r)
    dom_m = m3d.Manifold.cube(list(shape * r)).translate(list(o))
    labels, _ = ndimage.label(occ, structure=np.ones((3, 3, 3), bool))
    grow = int(math.ceil(inflate / r)) + 1 if inflate > 0 else 0
    obstacles = {}
    for k, sl in enumerate(ndimage.find_objects(labels), start=1):
        lo = np.array([max(0, s.start - grow) for s in sl])
        hi = np.array([min(n, s.stop + grow) for s, n in zip(sl, shape)])
        sub = labels[tuple(slice(a, b) for a, b in zip(lo, hi))] == k
        first = np.argwhere(sub)[0] + lo
        edges = [(lo[a] == 0, hi[a] == shape[a]) for a in range(3)]
        if inflate > 0:
            z = _padded(sub, edges)
            g = ndimage.distance_transform_edt(z < 0.5)
            V, F = _field_surface(-g, -(0.5 + inflate / r))
        else:
            V, F = _field_surface(_padded(sub, edges), 0.5 - 1e-6)
        V = o + (V - 2 + lo + 0.5) * r  # padded index → world (2 layers of padding)
        man = m3d.Manifold(m3d.Mesh64(vert_properties=V, tri_verts=F))
        if man.status() != m3d.Error.NoError:  # pragma: no cover - marching cubes is closed
            raise GeometryError(f"marching cubes gave no closed surface for the obstacle at "
                                f"voxel {tuple(int(i) for i in first)} ({man.status().name})")
        man = man ^ dom_m
        if man.is_empty():
            continue
        g64 = man.to_mesh64()
        solid = Solid("mesh", (np.asarray(g64.vert_properties, float)[:, :3],
                               np.asarray(g64.tri_verts, np.uint64)),
                      {"kind": "mesh", "path": "<voxels>"})
        obstacles["obstacle_{}_{}_{}".format(*(int(i) for i in first))] = solid
    return world_cls(domain, obstacles=obstacles, goals=goal_solids)
