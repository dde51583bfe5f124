"""The finite-horizon solve on an ImplicitWorld's grid: backward in time from T, in log space.

The grid and its rows are those of the stationary solve (:func:`._stencil.grid_rows`
on the parts that do not move: Shortley–Weller next to signed distances, the
staircase next to predicates), without the state cost; ``dΨ/dτ + (K + Q(t)) Ψ = 0``
on the free nodes (unit mass) is stepped by :func:`femnav.linalg.march`, the same
backward Euler / BDF2 in log space as the mesh route, with the factorisation or
multigrid reused while the step matrix stays the same.

Parts that move are an ImplicitWorld's obstacles and goals given as callables of
``(X, t)`` (:func:`femnav.problem.timed_parts`; stationary callables of X are
static parts) or :func:`femnav.moving` parts (2D): at each time level the free
nodes they cover take their cost (a first-order treatment, the staircase: the
error in V is O(h) there).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from .._validate import count
from ..errors import ProblemError, SolverError
from ..linalg import MAX_LEVEL_BYTES, SCHEMES, SolverOptions, march, time_levels
from ..problem import (NavigationProblem, covered_parts, state_cost_at, takes_time,
                       terminal_values, timed_parts, timed_value)
from ._solve import _classify, _layer
from ._stencil import directions, grid_axes, grid_rows

__all__ = ["solve_horizon_grid", "static_problem", "grid_default_dt"]


def static_problem(problem: NavigationProblem) -> NavigationProblem:
    """The problem on the parts that do not move: the world without its parts that are
    callables of (X, t), no moving parts, no state cost (the horizon kept)."""
    world = problem.world
    timed = timed_parts(world)
    if timed:
        world = replace(world, obstacles={k: v for k, v in world.obstacles.items() if k not in timed},
                        goals={k: v for k, v in world.goals.items() if k not in timed},
                        lower_bounds=tuple(n for n in world.lower_bounds if n not in timed),
                        costs={k: v for k, v in world.costs.items() if k not in timed})
    drop = set(timed) | set(problem.moving)
    return replace(problem, world=world, costs={k: v for k, v in problem.costs.items()
                                                if k not in drop},
                   q=None, alpha=0.0, moving={})


def grid_default_dt(problem: NavigationProblem, hs: np.ndarray) -> float:
    """Δt when none is given: ``h_min² / σ_max`` (one cell's diffusive time), within
    ``[T/1000, T/20]`` (as the mesh route's :func:`~femnav.fem.default_dt`)."""
    smax = float(np.linalg.eigvalsh(problem.sigma)[-1])
    T = problem.horizon
    h = float(np.min(hs))
    return float(min(max(h * h / max(smax, 1e-300), T / 1000), T / 20))


def _check_goal_reachable(problem, static, xb, times):
    """Refuse moving obstacles that cover every goal point at every time level."""
    timed = timed_parts(problem.world)
    obstacles = [n for n, p in problem.moving.items() if p.kind == "obstacle"]
    obstacles += [n for n, (_, kind) in timed.items() if kind == "obstacle"]
    moving_goals = [n for n, p in problem.moving.items() if p.kind == "goal"]
    moving_goals += [n for n, (_, kind) in timed.items() if kind == "goal"]
    if not obstacles or moving_goals or not static.world.goals or len(xb) == 0:
        return
    idx = static.world.part_at(xb)
    names = static.world.part_names
    g = xb[[i >= 0 and static.world.part_class(names[i]) == "goal" for i in idx]]
    if len(g) == 0:
        return

    def blocked(name, t):
        if name in problem.moving:
            return problem.moving[name].contains(g, t)
        return timed_value(problem, name, g, t) <= 0.0

    for t in times:
        if not np.all(np.any([blocked(o, t) for o in obstacles], axis=0)):
            return
    raise ProblemError(f"the moving obstacle(s) {obstacles} cover every goal for the whole "
                       "horizon: no path can reach a goal; change their path or the goal")


def solve_horizon_grid(problem: NavigationProblem, h: Any, *, dt: float | None = None,
                       scheme: str = "euler", options: SolverOptions | None = None,
                       max_bytes: int = MAX_LEVEL_BYTES, max_nodes: int = 40_000_000,
                       shortley_weller: bool = True, ghost_nodes: bool = True) -> Any:
    """V(x, t) of a problem with a horizon on an ImplicitWorld (see the module notes).

    Parameters
    ----------
    problem : NavigationProblem
        With ``horizon=T`` and ``terminal_cost``; obstacles and goals may be callables
        of ``(X, t)``, ``moving=`` parts (2D) and ``q(x, t)`` are accepted.
    h : float or (n,) float
        Node spacing (per axis), as :func:`~femnav.grid.solve_implicit`.
    dt : float, optional
        0 < Δt < T (rounded down so that T is a whole number of steps); default
        :func:`grid_default_dt`.
    scheme : {"euler", "bdf2"}
    options : SolverOptions, optional
        Of each step's solve.
    max_bytes : int
        Budget of the stored levels (``8 · (steps + 1) · unknowns`` bytes), checked
        before solving.
    max_nodes : int
        Budget of grid nodes.
    shortley_weller, ghost_nodes : bool
        As :func:`~femnav.grid.solve_implicit`, for the parts that do not move.

    Returns
    -------
    GridTimeField

    Raises
    ------
    ProblemError
        No horizon, a bad Δt or scheme, a budget exceeded, a part function of (X, t)
        that returns a wrong shape or NaN, moving obstacles over every goal for the
        whole horizon.
    """
    from ._timefield import GridTimeField

    T = problem.horizon
    if T is None:
        raise ProblemError("solve_horizon_grid needs a problem with horizon=T")
    if scheme not in SCHEMES:
        raise ProblemError(f"time_scheme={scheme!r} must be one of {SCHEMES}")
    if dt is not None:
        time_levels(T, dt, 0.0, 0, max_bytes)  # a bad dt is refused before anything else
    opts = SolverOptions() if options is None else options
    static = static_problem(problem)
    world = static.world
    origin, hs, shape = grid_axes(world, h)
    directions(np.asarray(problem.sigma, float), hs)  # a monotone stencil on this grid
    total = int(np.prod(shape))
    if total > count("max_nodes", max_nodes, 1, ProblemError):
        raise ProblemError(f"h={h!r} gives a grid of {' x '.join(map(str, shape))} = {total} "
                           f"nodes, more than max_nodes={max_nodes}; use a larger h")
    free, phi_node = _classify(static, origin, hs, shape)
    nf = int(free.sum())
    if nf == 0:
        raise SolverError(f"h={h!r}: the grid has no free node; choose a smaller h")
    times, dt = time_levels(T, dt, grid_default_dt(problem, hs), nf, max_bytes)
    K, xall, phi, bnode, ghost = grid_rows(static, origin, hs, shape, free, phi_node,
                                           sw=shortley_weller)
    N = K.shape[0]
    Xf = xall[:nf]
    lam = problem.lam
    V = np.r_[terminal_values(problem, Xf), phi]
    moves = bool(problem.moving) or bool(timed_parts(problem.world))
    covered = None
    if moves:
        def covered(t):
            mask, cost, _ = covered_parts(problem, Xf, t)
            return mask, cost

        mask, cost = covered(T)
        V[:nf] = np.where(mask, cost, V[:nf])
    _check_goal_reachable(problem, static, xall[nf:], times)
    timed_q = problem.q is not None and takes_time(problem.q)
    levels, info = march(K, np.ones(nf), times, V, lam, scheme=scheme,
                         bd_static=np.arange(nf, N), phi_static=phi, covered=covered,
                         q_at=(lambda t: state_cost_at(problem, Xf, t) / lam) if timed_q else None,
                         q_const=None if timed_q else problem.state_cost(Xf) / lam,
                         options=opts, dim3=world.dim >= 3,
                         hint="take a smaller dt or time_scheme='euler'")
    used = np.zeros(total, bool)
    used[bnode[bnode >= 0]] = True
    layer = _layer(static, origin, hs, shape, free, phi_node) \
        if ghost_nodes and not problem.singular else None
    info.update(unknowns=nf, grid=tuple(int(s) for s in shape), h=hs.tolist(),
                bytes=8 * len(times) * nf, route="grid")
    return GridTimeField(problem=problem, static=static, origin=origin, h=hs,
                         free=free.reshape(tuple(shape)), phi_node=phi_node, times=times,
                         levels=levels, info=info, ghost=ghost if ghost_nodes else None,
                         used=used, layer=layer)
