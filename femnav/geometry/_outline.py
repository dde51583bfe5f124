"""Signed distances to polygonal outlines, and the grid-route twin of a map world.

:class:`OutlineDistance` is the exact signed distance (negative inside) to a
region given by closed contours: the nearest edge found through a k-d tree of
points sampled along the edges (spacing ``≤ sample``), then the exact
point–segment distance to each of the 8 candidate edges of the 8 nearest samples
within 8 samples of the outline (exact there: where the grid's Shortley–Weller rows
use it), farther away the distance to the nearest sample less half a spacing (a
lower bound within half a spacing); the sign from an even-odd point-in-polygon test. :func:`implicit_twin` turns a 2D World built from a map
(axis-aligned frame) into an :class:`~femnav.ImplicitWorld` on the map's own
cells whose parts are these distances to the very same outlines, so the grid
solver's Shortley–Weller rows see the sub-cell walls of the mesh route.
"""

from __future__ import annotations

import numpy as np

from ..errors import GeometryError
from ._implicit import ImplicitWorld

__all__ = ["OutlineDistance", "implicit_twin"]


class OutlineDistance:
    """``f(X : (N, 2)) -> (N,)``: signed distance to the region of ``contours``.

    Parameters
    ----------
    contours : list of (m, 2) float
        Closed contours (outer CCW, holes CW, as ``CrossSection.to_polygons``).
    sample : float
        Spacing of the points along the edges that locate the candidate edges.
    margin : float, optional
        Beyond this distance from the outline's bounding box the function answers
        the distance to the box (a lower bound; default 32 samples).
    """

    def __init__(self, contours, sample: float, margin: float | None = None):
        from scipy.spatial import cKDTree

        rings = [np.asarray(c, float) for c in contours if len(c) >= 3]
        if not rings:
            raise GeometryError("OutlineDistance: no contour with 3 or more vertices")
        self.a = np.concatenate(rings)
        self.b = np.concatenate([np.roll(c, -1, axis=0) for c in rings])
        L = np.linalg.norm(self.b - self.a, axis=1)
        n = np.maximum(1, np.ceil(L / sample).astype(int))
        owner = np.repeat(np.arange(len(L)), n)
        t = (np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n) + 0.5) / np.repeat(n, n)
        pts = self.a[owner] + t[:, None] * (self.b - self.a)[owner]
        self.tree, self.owner = cKDTree(pts), owner
        self.sample = float(sample)
        self.rings = rings
        self.lo, self.hi = self.a.min(axis=0), self.a.max(axis=0)
        self.margin = float(margin) if margin is not None else 32 * self.sample

    def unsigned(self, X: np.ndarray) -> np.ndarray:
        """``(N,)`` distance from ``X : (N, 2)`` to the nearest edge."""
        X = np.asarray(X, float).reshape(-1, 2)
        d0 = self.tree.query(X, k=1, workers=-1)[0]
        out = np.maximum(d0 - 0.5 * self.sample, 0.0)  # far away: within half a sample
        near = np.flatnonzero(d0 <= 8 * self.sample)
        if near.size:
            out[near] = self._exact(X[near])
        return out

    def _exact(self, X):
        k = min(8, len(self.owner))
        _, idx = self.tree.query(X, k=k, workers=-1)
        idx = np.asarray(idx).reshape(len(X), k)
        cand = self.owner[idx]
        a, b = self.a[cand], self.b[cand]
        ab = b - a
        t = np.clip(np.einsum("nkj,nkj->nk", X[:, None] - a, ab)
                    / np.maximum(np.einsum("nkj,nkj->nk", ab, ab), 1e-300), 0.0, 1.0)
        return np.linalg.norm(X[:, None] - (a + t[..., None] * ab), axis=-1).min(axis=1)

    def inside(self, X: np.ndarray) -> np.ndarray:
        """``(N,) bool``: even-odd membership of ``X : (N, 2)`` (one matplotlib ring test each)."""
        from matplotlib.path import Path

        X = np.asarray(X, float).reshape(-1, 2)
        out = np.zeros(len(X), bool)
        for c in self.rings:
            lo, hi = c.min(axis=0), c.max(axis=0)
            sel = np.flatnonzero(np.all((X >= lo) & (X <= hi), axis=1))
            if sel.size:
                out[sel] ^= Path(c).contains_points(X[sel])
        return out

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """Signed distance ``(N,)`` at ``X : (N, 2)``; farther than ``margin`` from the
        outline's bounding box, the (smaller, positive) distance to that box."""
        X = np.asarray(X, float).reshape(-1, 2)
        gap = np.maximum(np.maximum(self.lo - X, X - self.hi), 0.0)
        out = np.hypot(gap[:, 0], gap[:, 1])
        near = np.flatnonzero(out <= self.margin)
        if near.size:
            Xn = X[near]
            d = self.unsigned(Xn)
            out[near] = np.where(self.inside(Xn), -d, d)
        return out


def implicit_twin(world, h: float) -> ImplicitWorld:
    """The :class:`~femnav.ImplicitWorld` of a 2D map world: the map's box, each
    obstacle and goal the signed distance to its outline (realised at chord ``h``).

    Parameters
    ----------
    world : World
        With an axis-aligned :attr:`~femnav.World.frame` (yaw 0).
    h : float
        Chord length of curved goals, and the sample spacing of the distances.

    Returns
    -------
    ImplicitWorld
        With the same part names, :attr:`frame` and :attr:`costs`.
    """
    frame = world.frame
    if frame is None or frame.yaw != 0.0:
        raise GeometryError(f"route='grid' needs a map whose origin yaw is 0 (the grid's "
                            f"axes are the map's; this map's yaw is "
                            f"{getattr(frame, 'yaw', None)!r}): use route='mesh' (the same "
                            "outlines, body-fitted, any yaw), or save the map with yaw 0")
    c = frame.corners()
    bounds = ((float(c[0, 0]), float(c[2, 0])), (float(c[0, 1]), float(c[2, 1])))
    obstacles = {n: OutlineDistance(s.section(h).to_polygons(), h)
                 for n, s in world.obstacles.items()}
    goals = {n: OutlineDistance(s.section(h).to_polygons(), h) for n, s in world.goals.items()}
    return ImplicitWorld(bounds, obstacles=obstacles, goals=goals, frame=frame,
                         costs=dict(world.costs))
