"""Structured right-triangle meshes of rectilinear worlds (axis-aligned: an M-matrix for
a diagonal, possibly singular, Σ; see :mod:`femnav.fem` on degenerate noise)."""


from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from ..errors import MeshError, MeshOptionError
from ..geometry import World, inside_contours
from ._worldmesh import (
    WorldMesh,
    mesh_entities,
    outward_normals,
    simplex_mesh,
    with_named_boundaries,
)

__all__ = ["grid_mesh", "structured_grid"]


def structured_grid(gx, gy, cells=None, x_fastest: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and right triangles of the tensor grid ``gx × gy``.

    Parameters
    ----------
    gx : (nx,) float
    gy : (ny,) float
        Increasing grid lines.
    cells : (nx-1, ny-1) bool, optional
        The grid cells to triangulate (default all).
    x_fastest : bool
        Node ``i + j·nx`` and cells in order of i first (else node ``i·ny + j``,
        cells j first).

    Returns
    -------
    p : (nx·ny, 2) float
        All grid nodes (also those of no triangle).
    t : (2k, 3) int
        Each cell's two triangles, counter-clockwise, cut along its
        (0, 0)–(1, 1) diagonal: first all ``(00, 10, 11)``, then all ``(00, 11, 01)``.
    """
    nx, ny = len(gx), len(gy)
    mask = np.ones((nx - 1, ny - 1), bool) if cells is None else np.asarray(cells, bool)
    if x_fastest:
        j, i = np.divmod(np.flatnonzero(mask.T), nx - 1)
        node = lambda a, b: a + b * nx  # noqa: E731
        X, Y = np.meshgrid(gx, gy)
    else:
        i, j = np.divmod(np.flatnonzero(mask), ny - 1)
        node = lambda a, b: a * ny + b  # noqa: E731
        X, Y = np.meshgrid(gx, gy, indexing="ij")
    v00, v10, v11, v01 = node(i, j), node(i + 1, j), node(i + 1, j + 1), node(i, j + 1)
    return np.c_[X.ravel(), Y.ravel()], np.r_[np.c_[v00, v10, v11], np.c_[v00, v11, v01]]


def grid_mesh(world: World, h: float | ArrayLike) -> WorldMesh:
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
    hh = np.asarray(h, dtype=float) if np.size(h) in (1, 2) else np.array([np.nan])
    if not np.all(np.isfinite(hh) & (hh > 0)):
        raise MeshOptionError(f"h={h!r} must be a finite number > 0 or two of them (hx, hy)")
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
    inside = inside_contours(centres, polys).reshape(len(gx) - 1, ny - 1)
    p, t = structured_grid(gx, gy, inside)
    used, t = np.unique(t, return_inverse=True)
    mesh = simplex_mesh(p[used], t.reshape(-1, 3))
    wm = WorldMesh(mesh, {}, entities=mesh_entities(mesh))
    bnd = wm.boundary_facets()
    mid = mesh.p[:, wm.facets[:, bnd]].mean(axis=1).T
    probe = mid + 1e-3 * min(np.diff(gx).min(), np.diff(gy).min()) * outward_normals(wm, bnd)
    part = np.asarray(world.part_at(probe), int)  # the part just outside each facet
    if np.any(part < 0):
        raise MeshError(f"grid_mesh: {np.sum(part < 0)} boundary facets border no part")
    boundaries = {world.part_names[k]: bnd[part == k] for k in np.unique(part)}
    mesh = with_named_boundaries(mesh, boundaries)
    return WorldMesh(mesh, {n: world.part_class(n) for n in boundaries},
                     stats={"n_elements": mesh.nelements, "n_vertices": mesh.nvertices,
                            "grid": (len(gx), ny)}, entities=wm.entities)
