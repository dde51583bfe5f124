"""Configuration spaces with rotation: a rigid planar robot among obstacles.

A pose is ``(x, y, θ)``: a point ``p`` of the robot's own frame sits at
``R(θ) p + (x, y)`` (θ in radians, counter-clockwise, periodic with period
2π); the frame's origin is the robot's *reference point*.

The parts of the configuration space (touching is not overlapping; sets of
measure zero, such as exact contact, may fall either way):

* ``wall``: the reference point leaves the domain (a box, or the free space of
  a 2D :class:`~femnav.World` whose obstacles and goals then are θ-independent
  parts of the C-space, meshed body-fitted);
* one C-obstacle per obstacle: poses where the robot's interior meets the
  obstacle's interior;
* the C-goal (``goal_name``, default ``"grasp"``): collision-free poses whose
  grasp region (robot frame) *overlaps* the target (``goal_rule="overlap"``,
  the paper's definition) or *contains* it (``goal_rule="contain"``; convex
  grasp region). The target is an obstacle's name (the usual grasp: the nut is
  both) or a Shape of its own.

Two independent exact computations:

* per pose, any θ (:meth:`CSpace.collides`, :meth:`~CSpace.in_goal`,
  :meth:`~CSpace.classify`, :meth:`~CSpace.clearance`,
  :meth:`~CSpace.segment_free`): polygon tests in the workspace (a proper edge
  crossing, or a vertex strictly inside the other polygon), vectorised;
* per θ slice (:meth:`~CSpace.slice`, :meth:`~CSpace.label_slice`): the
  C-obstacle slice is ``∪ O_i ⊕ (−R(θ) A_j)`` over convex pieces (obstacles
  and robot parts are triangulated when not convex), each Minkowski sum the
  convex hull of the pairwise vertex differences; points are tested against
  the hulls exactly (CrossSection unions are used only for plots and
  distances, at Clipper's 1e−8 precision).

Units. θ and (x, y) have different units; the mesh, Σ, R and ∇V live in the
scaled coordinates ``z = (x, y, s)``, ``s = ℓ_θ θ``. The default ℓ_θ is the
robot radius r (largest distance of a robot point from the reference point):
then a C-space step ``Δz`` moves no robot point by more than
``|Δ(x, y)| + |Δs|``, so Euclidean distances in z bound workspace motion.

Paths: :func:`descend` (gradient flow, exact collision certificate along each
step by conservative advancement) and :func:`rollout` (closed-loop
Euler–Maruyama, exact exit tests). Meshes, the solve and the field are in
the C-space mesh and solve modules of :mod:`femnav.cspace`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import positive_number
from ..errors import GeometryError
from ..geometry import Shape, World
from ..geometry import contour_edges as _edges
from ..geometry import edges_cross as _crossing
from ..geometry import points_in_polygons as _inside
from ..geometry import segment_distance as _seg_dist
from ._robot import RigidRobot, _posed, _Region
from ._slices import _Slices, _poses

__all__ = ["RigidRobot", "CSpace", "TWO_PI"]

TWO_PI = 2.0 * math.pi
_CHUNK = 2048  # poses per vectorised batch


def _check_reach(grasp, target, bounds):
    """GeometryError when no pose with the reference point in ``bounds`` brings the
    grasp region near the target: the distance from the box to the target's bounding
    circle exceeds the farthest grasp point's distance from the reference point."""
    reach = float(np.linalg.norm(grasp.a, axis=1).max())
    lo, hi = np.array(bounds[:2]), np.array(bounds[2:])
    gap = float(np.linalg.norm(np.maximum(0.0, np.maximum(lo - target.center,
                                                          target.center - hi))))
    if gap - target.rad > reach:
        raise GeometryError(
            f"target is out of reach: its bounding circle (centre "
            f"{np.round(target.center, 6).tolist()}, radius {target.rad:.6g}) lies "
            f"{gap - target.rad:.6g} from the domain {[lo.tolist(), hi.tolist()]} of the reference "
            f"point, beyond the grasp region's reach {reach:.6g}; the C-goal is empty. Move the "
            "target or enlarge the domain")


# -- configuration space --------------------------------------------------------
@dataclass(frozen=True, eq=False)
class CSpace(_Slices):
    """The configuration space ``(x, y, θ)`` of a rigid robot; usable as the world
    of a :class:`~femnav.NavigationProblem` (``dim = 3``, parts by name).

    Parameters
    ----------
    robot : RigidRobot
    domain : ((xmin, ymin), (xmax, ymax)) or World
        Box for the reference point (its edge is ``"wall"``), or a 2D World for
        the reference point whose parts become θ-independent C-space parts.
    obstacles : dict of str to Shape
        Workspace obstacles the robot body must not overlap.
    target : str or Shape, optional
        The object to grasp: an obstacle's name, or a separate Shape.
    goal_rule : {"overlap", "contain"}
    goal_name : str
        Name of the C-goal part.
    ell : float, optional
        ℓ_θ of the scaled coordinate ``s = ℓ_θ θ``; default the robot radius.
    segment_length : float, optional
        Chords of curved obstacles (default: robot radius / 100).
    """

    robot: RigidRobot
    domain: object
    obstacles: Mapping = field(default_factory=dict)
    target: object = None
    goal_rule: str = "overlap"
    goal_name: str = "grasp"
    ell: float | None = None
    segment_length: float | None = None

    dim = 3

    def __post_init__(self):
        if not isinstance(self.robot, RigidRobot):
            raise GeometryError(f"robot must be a RigidRobot, got {type(self.robot).__name__}")
        if self.goal_rule not in ("overlap", "contain"):
            raise GeometryError(f"goal_rule={self.goal_rule!r} must be 'overlap' or 'contain'")
        seg = self.segment_length or self.robot.radius / 100
        world = self.domain if isinstance(self.domain, World) else None
        if world is None:
            try:
                lo, hi = (np.asarray(v, float).reshape(2) for v in self.domain)
            except (TypeError, ValueError):
                raise GeometryError(f"domain={self.domain!r} must be ((xmin, ymin), (xmax, ymax)) "
                                    "or a World") from None
            if not np.all(np.isfinite(np.r_[lo, hi])) or np.any(hi <= lo):
                raise GeometryError(f"domain={self.domain!r}: upper must exceed lower")
            bounds = (lo[0], lo[1], hi[0], hi[1])
        else:
            bounds = tuple(world.domain.bounds())
        obs = {}
        for name, s in dict(self.obstacles).items():
            if not isinstance(s, Shape):
                raise GeometryError(f"obstacles[{name!r}] must be a femnav Shape")
            obs[name] = _Region(s, seg, f"obstacles[{name!r}]")
        tgt = None
        if self.target is not None:
            if isinstance(self.target, str):
                if self.target not in obs:
                    raise GeometryError(f"target={self.target!r} names no obstacle; "
                                        f"obstacles are {sorted(obs)}")
                tgt = obs[self.target]
            else:
                tgt = _Region(self.target, seg, "target")
            if self.robot.grasp_region is None:
                raise GeometryError("a target needs a robot with a grasp region "
                                    "(RigidRobot grasp=...)")
            if self.goal_rule == "contain" and len(self.robot.grasp_region.pieces) != 1:
                raise GeometryError("goal_rule='contain' needs a convex grasp region")
            _check_reach(self.robot.grasp_region, tgt, bounds)
        if world is None and tgt is None:
            raise GeometryError("the C-space has no goal: give a target (with a grasp region) "
                                "or a World domain with goals")
        names = ["wall"] + (list(world.obstacles) + list(world.goals) if world else []) + list(obs)
        names += [self.goal_name] if tgt is not None else []
        bad = [n for n in obs if n in ("wall", "goal")] + (
            [self.goal_name] if tgt is not None and self.goal_name in ("wall", "obstacle") else [])
        if bad or len(set(names)) != len(names):
            raise GeometryError(f"part names {names} must be unique, and an obstacle may not be "
                                "called 'wall' or 'goal' nor the goal 'wall' or 'obstacle'")
        ell = self.robot.radius if self.ell is None else positive_number("ell", self.ell,
                                                                           GeometryError)
        for k, v in dict(world=world, bounds=bounds, _obs=obs, _target=tgt, ell=ell,
                         part_names=tuple(names)).items():
            object.__setattr__(self, k, v)

    # -- names, units ----------------------------------------------------------
    def part_class(self, name: str) -> str:
        """``"wall"``, ``"obstacle"`` or ``"goal"`` of a part name."""
        if name == "wall":
            return "wall"
        if name == self.goal_name and self._target is not None:
            return "goal"
        if self.world is not None and name in self.world.part_names:
            return self.world.part_class(name)
        return "obstacle"

    @property
    def scale(self) -> float:
        """Size: the largest side of :attr:`bounds`, or ``2π ℓ_θ`` if that is larger."""
        b = self.bounds
        return max(b[2] - b[0], b[3] - b[1], TWO_PI * self.ell)

    def to_scaled(self, poses: ArrayLike, wrap: bool = True) -> NDArray[np.float64]:
        """``z = (x, y, ℓ_θ θ)`` of ``poses : (N, 3)``, θ taken modulo 2π when ``wrap``."""
        p, _ = _poses(poses)
        th = np.mod(p[:, 2], TWO_PI) if wrap else p[:, 2]
        return np.column_stack([p[:, :2], self.ell * th])

    def from_scaled(self, z: ArrayLike) -> NDArray[np.float64]:
        """Poses ``(N, 3)`` of scaled points ``z : (N, 3)``."""
        z = np.atleast_2d(np.asarray(z, float))
        return np.column_stack([z[:, :2], z[:, 2] / self.ell])

    def motion_bound(self, a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
        """Bound ``|Δ(x, y)| + r |Δθ|`` (Δθ wrapped to [−π, π], r the robot radius)
        on how far any robot point moves between poses ``a, b : (N, 3)`` → ``(N,)``."""
        a, b = np.atleast_2d(a), np.atleast_2d(b)
        dth = np.abs(np.mod(b[:, 2] - a[:, 2] + math.pi, TWO_PI) - math.pi)
        return np.linalg.norm(b[:, :2] - a[:, :2], axis=1) + self.robot.radius * dth

    # -- exact tests at poses ----------------------------------------------------
    def _overlap(self, parts, obst, poses, contain=False):
        """Whether the robot-frame regions ``parts`` at ``poses`` overlap ``obst``
        (``contain``: whether the single region contains it)."""
        out = np.zeros(len(poses), bool)
        if parts is self.robot.body:
            ra, rb, cut = self.robot.edges
        else:
            ra, rb = _edges([c for r in parts for c in r.contours])
            cut = np.cumsum([0] + [len(r.a) for r in parts])
        for c in range(0, len(poses), _CHUNK):
            P = poses[c:c + _CHUNK]
            pa, pb = _posed(ra, P), _posed(rb, P)
            hit = _crossing(pa, pb, obst.a[None], obst.b[None])
            if contain:
                inside = _inside(np.broadcast_to(obst.a, (len(P),) + obst.a.shape), pa, pb)
                out[c:c + _CHUNK] = ~hit & inside.all(axis=1)
                continue
            hit |= _inside(pa, obst.a[None], obst.b[None]).any(axis=1)
            for i, j in zip(cut[:-1], cut[1:]):  # obstacle vertices in each part
                rest = np.flatnonzero(~hit)
                if rest.size == 0:
                    break
                hit[rest] = _inside(np.broadcast_to(obst.a, (rest.size,) + obst.a.shape),
                                    pa[rest, i:j], pb[rest, i:j]).any(axis=1)
            out[c:c + _CHUNK] = hit
        return out

    def collision_index(self, poses: ArrayLike) -> NDArray[np.intp]:
        """``(N,) int``: index into ``obstacles`` of the first obstacle the robot
        overlaps at each pose, −1 if none."""
        p, _ = _poses(poses)
        out = np.full(len(p), -1)
        for k, reg in enumerate(self._obs.values()):
            near = np.flatnonzero((out < 0) & (np.linalg.norm(p[:, :2] - reg.center, axis=1)
                                               < reg.rad + self.robot.radius))
            out[near[self._overlap(self.robot.body, reg, p[near])]] = k
        return out

    def collides(self, poses: ArrayLike) -> bool | NDArray[np.bool_]:
        """Whether the robot overlaps an obstacle at ``poses : (N, 3)`` → ``(N,) bool``."""
        p, single = _poses(poses)
        out = self.collision_index(p) >= 0
        return bool(out[0]) if single else out

    def _grasped(self, p):
        out = np.zeros(len(p), bool)
        if self._target is not None:
            G, T = self.robot.grasp_region, self._target
            near = np.flatnonzero(np.linalg.norm(p[:, :2] - T.center, axis=1)
                                  < T.rad + np.linalg.norm(G.a, axis=1).max())
            out[near] = self._overlap([G], T, p[near], contain=self.goal_rule == "contain")
        return out

    def in_goal(self, poses: ArrayLike) -> bool | NDArray[np.bool_]:
        """Whether ``poses : (N, 3)`` are in the C-goal (grasp rule and collision-free,
        reference point in free space) or a θ-independent goal → ``(N,) bool``."""
        p, single = _poses(poses)
        out = np.array([self.part_class(self.part_names[i]) == "goal" if i >= 0 else False
                        for i in self.classify(p)])
        return bool(out[0]) if single else out

    def classify(self, poses: ArrayLike, collision_free: bool = False) -> int | NDArray[np.intp]:
        """Part of each pose: index into :attr:`part_names`, −1 if free (exact).

        The reference point's part comes first (``wall`` outside the domain, a
        World's obstacle or goal); then a robot collision (not tested when the
        caller knows the poses are ``collision_free``); then the C-goal.
        """
        p, single = _poses(poses)
        if self.world is not None:
            out = np.asarray(self.world.part_at(p[:, :2]), int)
        else:
            b = self.bounds
            ins = (p[:, 0] > b[0]) & (p[:, 0] < b[2]) & (p[:, 1] > b[1]) & (p[:, 1] < b[3])
            out = np.where(ins, -1, 0)
        free = np.flatnonzero(out < 0)
        if free.size and self._obs and not collision_free:
            ci = self.collision_index(p[free])
            hit = ci >= 0
            names = list(self._obs)
            out[free[hit]] = [self.part_names.index(names[i]) for i in ci[hit]]
            free = free[~hit]
        if free.size and self._target is not None:
            out[free[self._grasped(p[free])]] = self.part_names.index(self.goal_name)
        return int(out[0]) if single else out

    def clearance(self, poses: ArrayLike, per_obstacle: bool = False,
                  collision_free: bool = False) -> Any:
        """Distance between the robot body and the obstacles, 0 where they overlap.

        Returns ``(N,)`` (smallest over obstacles) or ``(N, n_obstacles)``; inf
        without obstacles. ``collision_free``: the caller knows there is no
        overlap (skips that test).
        """
        p, single = _poses(poses)
        out = np.full((len(p), max(len(self._obs), 1)), np.inf)
        ra, rb, _ = self.robot.edges
        for k, reg in enumerate(self._obs.values()):
            for c in range(0, len(p), _CHUNK):
                P = p[c:c + _CHUNK]
                pa, pb = _posed(ra, P), _posed(rb, P)
                d1 = _seg_dist(pa[:, :, None], reg.a[None, None], reg.b[None, None])
                d1 = d1.min(axis=(1, 2))
                d2 = _seg_dist(reg.a[None, :, None], pa[:, None], pb[:, None]).min(axis=(1, 2))
                out[c:c + _CHUNK, k] = np.minimum(d1, d2)
            if not collision_free:
                out[self._overlap(self.robot.body, reg, p), k] = 0.0
        if not per_obstacle:
            out = out.min(axis=1)
        return out[0] if single else out

    def _clearance_bound(self, p):
        """Lower bound of :meth:`clearance` from bounding circles ``(N,)``."""
        d = [np.linalg.norm(p[:, :2] - r.center, axis=1) - r.rad - self.robot.radius
             for r in self._obs.values()]
        return np.maximum(np.min(d, axis=0), 0.0)

    def segment_free(self, start: ArrayLike, end: ArrayLike, max_iter: int = 200,
                     start_free: bool = False
                     ) -> tuple[NDArray[np.bool_], NDArray[np.float64], NDArray[np.float64]]:
        """Exact certificate that the straight motion ``start → end`` (both ``(N, 3)``,
        θ interpolated linearly, not wrapped) never overlaps an obstacle.

        Conservative advancement: between two poses no robot point moves more than
        ``M = |Δ(x, y)| + r |Δθ|`` (r the robot radius), so from a pose with
        clearance c the next ``c / M`` of the motion is free. Every pose checked
        after the start is certified free, so only the start is tested for overlap
        (not even that when the caller knows it is ``start_free``).

        Returns
        -------
        free : (N,) bool
            False on a contact, or when ``max_iter`` steps did not certify the motion.
        tau : (N,) float
            Fraction of the motion certified free (1 when free).
        min_clearance : (N,) float
            Smallest clearance at the poses checked (a lower bound; exact where it
            is below the remaining motion).
        """
        a, b = np.atleast_2d(start).astype(float), np.atleast_2d(end).astype(float)
        n = len(a)
        free, tau, cmin = np.ones(n, bool), np.zeros(n), np.full(n, np.inf)
        if not self._obs:
            return free, np.ones(n), cmin
        M = (np.linalg.norm(b[:, :2] - a[:, :2], axis=1)
             + self.robot.radius * np.abs(b[:, 2] - a[:, 2]))
        eps = 1e-10 * self.scale
        if not start_free:
            free = ~self.collides(a)
            cmin[~free] = 0.0
        act = np.flatnonzero(free)
        for _ in range(max_iter):
            if act.size == 0:
                break
            x = a[act] + tau[act, None] * (b[act] - a[act])
            c = self._clearance_bound(x)  # cheap lower bound; exact where it matters
            need = np.flatnonzero(c < M[act] * (1 - tau[act]))
            c[need] = self.clearance(x[need], collision_free=True)  # certified poses
            cmin[act] = np.minimum(cmin[act], c)
            hit = c <= eps
            free[act[hit]] = False
            tau[act] = np.where(hit, tau[act], tau[act] + c / np.maximum(M[act], 1e-300))
            act = act[~hit & (tau[act] < 1)]
        free[act] = False  # not certified within max_iter
        return free, np.where(free, 1.0, np.minimum(tau, 1.0)), cmin
