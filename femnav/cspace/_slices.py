"""Exact θ slices of a :class:`~femnav.cspace.CSpace` (a mixin of it): convex
C-obstacle pieces as Minkowski sums, exact slice labels, slices as CrossSections."""

from __future__ import annotations

import manifold3d as m3d
import numpy as np

from ..errors import GeometryError
from ..geometry import contour_edges as _edges
from ..geometry import convex_hull as _hull
from ..geometry import cross2 as _cross
from ..geometry import in_convex as _in_convex
from ..geometry import segment_distance as _seg_dist
from ._robot import _rot

__all__ = []  # private helpers of CSpace only


def _poses(poses):
    x = np.asarray(poses, dtype=float)
    single = x.ndim == 1
    x = np.atleast_2d(x)
    if x.ndim != 2 or x.shape[1] != 3:
        raise GeometryError(f"poses: expected shape (N, 3) or (3,) of (x, y, θ), "
                            f"got {np.shape(poses)}")
    return x, single


class _Slices:
    """The θ-slice methods of :class:`~femnav.cspace.CSpace` (needs ``robot``,
    ``_obs``, ``_target``, ``goal_rule``, ``goal_name``, ``part_names``, ``bounds``)."""

    # -- exact θ slices ----------------------------------------------------------
    def _slice_pieces(self, theta):
        """Convex pieces of the C-obstacle (per obstacle) and C-goal candidates at θ."""
        R = _rot(theta)
        rob = [(-(A @ R.T)) for A in self.robot.pieces]
        co = {name: [_hull((O[:, None] + B[None]).reshape(-1, 2)) for O in reg.pieces for B in rob]
              for name, reg in self._obs.items()}
        goal = []
        if self._target is not None:
            G = self.robot.grasp_region
            if self.goal_rule == "overlap":
                goal = [_hull((T[:, None] - (Gp @ R.T)[None]).reshape(-1, 2))
                        for T in self._target.pieces for Gp in G.pieces]
            else:  # t with R^T(v − t) ∈ G for every target vertex v: halfplanes
                goal = ("contain", R, _hull(np.vstack(self._target.contours)), G.pieces[0])
        return co, goal

    def label_slice(self, xy, theta):
        """Exact part of the poses ``(x, y, θ)`` for ``xy : (n, 2)`` at one θ, robot parts only.

        Returns ``(n,) int``: index into :attr:`part_names` of the C-obstacle
        (first obstacle) or the C-goal, −1 otherwise (the wall and World parts
        are not labelled: they are mesh boundaries).
        """
        xy = np.asarray(xy, float)
        co, goal = self._slice_pieces(theta)
        out = np.full(len(xy), -1)
        for name, pieces in co.items():
            k = self.part_names.index(name)
            for C in pieces:
                out[(out < 0) & _in_convex(xy, C)] = k
        if self._target is not None:
            if self.goal_rule == "overlap":
                g = np.zeros(len(xy), bool)
                for C in goal:
                    g |= _in_convex(xy, C)
            else:
                _, R, V, G = goal
                u = (V[None] - xy[:, None]) @ R  # R^T(v − t), (n, nv, 2)
                e = np.roll(G, -1, axis=0) - G
                g = np.all(_cross(e[None, None], u[:, :, None] - G[None, None]) > 0, axis=(1, 2))
            out[(out < 0) & g] = self.part_names.index(self.goal_name)
        return out

    def slice(self, theta):
        """The exact slice at θ as CrossSections (Clipper precision 1e−8).

        Returns
        -------
        dict
            ``"obstacle"`` (all C-obstacles), ``"goal"`` (the C-goal, clipped to
            the domain box), ``"free"`` and ``"by_obstacle"`` (name → C-obstacle).
        """
        co, goal = self._slice_pieces(theta)
        cs = lambda polys: (m3d.CrossSection.batch_boolean(  # noqa: E731
            [m3d.CrossSection([P]) for P in polys if len(P) >= 3], m3d.OpType.Add)
            if polys else m3d.CrossSection())
        allco = cs([P for p in co.values() for P in p])
        b = self.bounds
        box = m3d.CrossSection.square((b[2] - b[0], b[3] - b[1])).translate((b[0], b[1]))
        if self._target is None:
            g = m3d.CrossSection()
        elif self.goal_rule == "overlap":
            g = cs(goal)
        else:
            _, R, V, G = goal
            base = m3d.CrossSection([-(G @ R.T)])
            g = m3d.CrossSection.batch_boolean([base.translate(tuple(v)) for v in V],
                                               m3d.OpType.Intersect)
        return {"obstacle": allco, "goal": (g - allco) ^ box, "free": box - allco - g,
                "by_obstacle": {name: cs(p) for name, p in co.items()}}

    def slice_distance(self, poses, which="obstacle"):
        """Distance from each pose's (x, y) to the boundary of the exact slice
        ``slice(θ)[which]`` at its own θ → ``(N,)`` (a workspace translation).

        For a free pose and ``which="obstacle"`` it equals :meth:`clearance`.
        """
        p, single = _poses(poses)
        out = np.full(len(p), np.inf)
        for th in np.unique(p[:, 2]):
            sel = np.flatnonzero(p[:, 2] == th)
            polys = self.slice(float(th))[which].to_polygons()
            if polys:
                a, b = _edges([np.asarray(q) for q in polys])
                out[sel] = _seg_dist(p[sel, None, :2], a[None], b[None]).min(axis=1)
        return out[0] if single else out

