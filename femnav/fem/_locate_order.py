"""Tables around the point locator: the tile order of query points and the cells'
neighbours from a mesh's facet tables (see :class:`~femnav.fem._locate.PointLocator`)."""

from __future__ import annotations

import numpy as np

from .._compat import jit

__all__ = ["tile_order", "facet_neighbours"]


@jit
def tile_order(x, origin, inv_h, shape, tile):  # pragma: no cover - compiled
    """A stable counting sort of the points ``x : (N, d)`` by the tile of ``tile``
    grid cells per axis they fall in (row-major over the tiles; points off the grid
    or NaN last): the permutation ``(N,)``."""
    n, d = x.shape
    tstr = np.empty(d, np.int64)
    nt = 1
    for k in range(d - 1, -1, -1):
        tstr[k] = nt
        nt *= (shape[k] + tile - 1) // tile
    key = np.empty(n, np.int64)
    start = np.zeros(nt + 2, np.int64)
    for j in range(n):
        g = 0
        for k in range(d):
            s = (x[j, k] - origin[k]) * inv_h
            if not (s >= 0 and s < shape[k]):
                g = nt
                break
            g += (int(s) // tile) * tstr[k]
        key[j] = g
        start[g + 1] += 1
    for g in range(nt + 1):
        start[g + 1] += start[g]
    order = np.empty(n, np.int64)
    for j in range(n):
        order[start[key[j]]] = j
        start[key[j]] += 1
    return order


def facet_neighbours(t2f: np.ndarray, f2t: np.ndarray, local: np.ndarray) -> np.ndarray:
    """The neighbours of :func:`femnav._simplex.neighbours` from a mesh's facet tables.

    Parameters
    ----------
    t2f : (d+1, n_cells) int
        Facets of each cell (scikit-fem's ``mesh.t2f``, or the WorldMesh's).
    f2t : (2, n_facets) int
        The cells of each facet, −1 for none.
    local : (d+1, d) int
        The local vertices of each local facet (``mesh.elem.refdom.facets``).

    Returns
    -------
    (n_cells, d+1) int
        The simplex across the face opposite each vertex, −1 on the boundary (the same
        array as ``neighbours(t)``, from gathers instead of a sort of every face:
        2.6 s at 1.4M tetrahedra).
    """
    t2f, f2t, local = np.asarray(t2f), np.asarray(f2t), np.asarray(local)
    k, nc = t2f.shape
    nbr = np.empty((nc, k), dtype=np.intp)
    cells = np.arange(nc)
    for j in range(k):
        opp = (set(range(k)) - set(local[j].tolist())).pop()
        a, b = f2t[0, t2f[j]], f2t[1, t2f[j]]
        nbr[:, opp] = np.where(a == cells, b, a)
    return nbr
