"""From a map and a goal to a field, without ROS: what the node's solver thread runs."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from ..facade import solve
from ..geometry import MapFrame, World, disc
from ..io import value_costmap
from ..problem import NavigationProblem

__all__ = ["SolveSettings", "Solved", "solve_on_map", "goal_on_map"]


@dataclass(frozen=True)
class SolveSettings:
    """The problem the node poses on every map (ROS parameters of the same names).

    ``sigma``, ``lam``: noise and temperature of :class:`~femnav.NavigationProblem`;
    ``obstacle_cost``, ``goal_cost``: φ on obstacles (and the map's edge) and on the goal;
    ``goal_radius``: the goal disc (m); ``h``: mesh size (0: two map cells);
    ``occupied``, ``free``: map cells with value / 100 ≥ ``occupied`` are obstacles, ≤
    ``free`` free, unknown between (and −1), as in :meth:`~femnav.World.from_occupancy`;
    ``unknown_is_obstacle``: unknown cells an obstacle (else free space);
    ``inflate``: grow the obstacles by this radius (m); ``v_max``: V of the top costmap
    level (0: the largest V).
    """

    sigma: float = 0.5
    lam: float = 1.0
    obstacle_cost: float = 20.0
    goal_cost: float = 0.0
    goal_radius: float = 0.25
    h: float = 0.0
    occupied: float = 0.65
    free: float = 0.196
    unknown_is_obstacle: bool = True
    inflate: float = 0.0
    v_max: float = 0.0


@dataclass(frozen=True)
class Solved:
    """One solve: the field, where it came from, and its value costmap (uint8 codes + scale)."""

    field: Any
    frame: MapFrame
    goal: tuple[float, float]
    codes: NDArray[np.uint8]
    scale: dict
    seconds: float
    version: int


def goal_on_map(grid: NDArray[np.int8], frame: MapFrame, goal: tuple[float, float],
                settings: SolveSettings) -> None:
    """Raise :class:`InputError` unless ``goal`` lies on a free cell of the map."""
    (r, c), = frame.cell_of([goal])
    if not (0 <= r < frame.shape[0] and 0 <= c < frame.shape[1]):
        raise InputError(f"goal ({goal[0]:.3f}, {goal[1]:.3f}) is off the map "
                         f"(corners {np.round(frame.corners(), 3).tolist()})")
    v = int(grid[r, c])
    unknown = v < 0 or settings.free < v / 100 < settings.occupied
    if v / 100 >= settings.occupied or (unknown and settings.unknown_is_obstacle):
        raise InputError(f"goal ({goal[0]:.3f}, {goal[1]:.3f}) is in an obstacle: map cell "
                         f"({r}, {c}) is {v} ({'unknown' if unknown else 'occupied'}; free: 0.."
                         f"{math.floor(100 * settings.free + 1e-9)})")


def solve_on_map(grid: NDArray[np.int8], frame: MapFrame, goal: tuple[float, float],
                 settings: SolveSettings, version: int = 0) -> Solved:
    """Build the world of an occupancy grid with a goal disc, solve, grade V onto the map."""
    import time

    t0 = time.perf_counter()
    goal_on_map(grid, frame, goal, settings)
    world = World.from_occupancy(grid, frame.resolution, frame.origin,
                                 goals={"goal": disc(goal, settings.goal_radius)},
                                 occupied=settings.occupied, free=settings.free,
                                 unknown="obstacle" if settings.unknown_is_obstacle else "free",
                                 inflate=settings.inflate)
    problem = NavigationProblem(world, sigma=settings.sigma, lam=settings.lam,
                                costs={"goal": settings.goal_cost,
                                       "obstacle": settings.obstacle_cost,
                                       "wall": settings.obstacle_cost})
    field = solve(problem, settings.h if settings.h > 0 else 2 * frame.resolution)
    codes, scale = value_costmap(field, frame, settings.v_max or None)
    return Solved(field, frame, goal, codes, scale, time.perf_counter() - t0, version)
