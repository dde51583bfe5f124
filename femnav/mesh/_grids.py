"""Structured right-triangle meshes of rectilinear worlds (axis-aligned: an M-matrix for
a diagonal, possibly singular, Σ; see :mod:`femnav.pde` on degenerate noise)."""


from __future__ import annotations

import math

import numpy as np

from ..errors import MeshError

__all__ = ["grid_mesh"]


def grid_mesh(world, h):
    """Structured right-triangle mesh of a rectilinear 2D world, boundaries named.

    Grid lines pass through every vertex coordinate of the free-space outline,
    each interval split into pieces ≤ h; each grid cell in the free space is cut
    into two right triangles with axis-parallel legs.

    Parameters
    ----------
    world : World
        Its free space must have axis-parallel edges only.
    h : float or (2,) float
        Largest grid spacing (or one per axis).

    Returns
    -------
    WorldMesh

    Raises
    ------
    MeshError
        When ``h`` is not > 0 or the free space has an oblique edge.
    """
    from ._triangle import (
        WorldMesh,
        outward_normals,
        simplex_mesh,
        with_named_boundaries,
    )

    hh = np.asarray(h, dtype=float) if np.size(h) in (1, 2) else np.array([np.nan])
    if not np.all(np.isfinite(hh) & (hh > 0)):
        raise MeshError(f"h={h!r} must be a finite number > 0 or two of them (hx, hy)")
    polys = [np.asarray(p, float) for p in world.free_space(world.scale / 200).to_polygons()]
    tol = 1e-9 * world.scale
    for p in polys:
        e = np.roll(p, -1, axis=0) - p
        if not np.all((np.abs(e[:, 0]) <= tol) | (np.abs(e[:, 1]) <= tol)):
            raise MeshError("grid_mesh: the free space has edges that are not axis-parallel; "
                            "use mesh_world")

    def lines(c, step):
        c = np.unique(np.round(c / tol) * tol)
        c = c[np.r_[True, np.diff(c) > 10 * tol]]
        return np.r_[np.concatenate([np.linspace(a, b, max(1, math.ceil((b - a) / step - 1e-9))
                                                 + 1)[:-1] for a, b in zip(c[:-1], c[1:])]),
                     c[-1]]

    allp = np.vstack(polys)
    hx, hy = np.broadcast_to(hh, (2,))
    gx, gy = lines(allp[:, 0], hx), lines(allp[:, 1], hy)
    ny = len(gy)
    cx, cy = np.meshgrid(0.5 * (gx[1:] + gx[:-1]), 0.5 * (gy[1:] + gy[:-1]), indexing="ij")
    centres = np.c_[cx.ravel(), cy.ravel()]
    from matplotlib.path import Path  # heavy: imported where used

    count = sum(Path(p, closed=False).contains_points(centres).astype(int) for p in polys)
    i, j = np.divmod(np.flatnonzero(count % 2 == 1), ny - 1)
    a, b, c, e = i * ny + j, (i + 1) * ny + j, (i + 1) * ny + j + 1, i * ny + j + 1
    used, t = np.unique(np.r_[np.c_[a, b, c], np.c_[a, c, e]], return_inverse=True)
    X, Y = np.meshgrid(gx, gy, indexing="ij")
    mesh = simplex_mesh(np.c_[X.ravel(), Y.ravel()][used], t.reshape(-1, 3))
    bnd = np.flatnonzero(np.bincount(mesh.t2f.ravel(), minlength=mesh.facets.shape[1]) == 1)
    mid = mesh.p[:, mesh.facets[:, bnd]].mean(axis=1).T
    probe = mid + 1e-3 * min(np.diff(gx).min(), np.diff(gy).min()) * outward_normals(mesh, bnd)
    part = np.asarray(world.part_at(probe), int)  # the part just outside each facet
    if np.any(part < 0):
        raise MeshError(f"grid_mesh: {np.sum(part < 0)} boundary facets border no part")
    boundaries = {world.part_names[k]: bnd[part == k] for k in np.unique(part)}
    mesh = with_named_boundaries(mesh, boundaries)
    return WorldMesh(mesh, {n: world.part_class(n) for n in boundaries},
                     stats={"n_elements": mesh.nelements, "n_vertices": mesh.nvertices,
                            "grid": (len(gx), ny)})
