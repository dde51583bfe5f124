"""Closed-loop stochastic rollouts on a navigation field: :func:`simulate` and
:func:`feynman_kac` (the kernel itself is :mod:`femnav.paths._kernel`).

:func:`simulate` runs Euler–Maruyama for ``dx = (f + G u) dt + Σ^{1/2} dW``
for many paths at once and stops each at its first exit from the meshed
free space; :func:`feynman_kac` turns uncontrolled rollouts into a Monte-Carlo
estimate of Ψ.

Exit detection. Each step locates the new points in the mesh, starting from
each path's previous simplex (cheaper than ``World.part_at``, and the same
location serves the control). A path that lands outside exits there; its
part is ``world.part_at`` of the landing point (the nearest boundary facet's
part when that point is free space, e.g. between a curve and its chords).
A path that stays inside may still have crossed the boundary during the
step: it is stopped with the Brownian-bridge probability
``exp(−2 d₀d₁ / (nᵀΣn · dt))`` (d₀, d₁ the distances to the boundary at both
ends, n its normal), which removes the O(√dt) late-exit bias of plain Euler.
Measured on a 2 × 2 box with a disc obstacle (σ² = 1, h = 0.032): with the
bridge the estimate of Ψ stayed within 0.005 of the FEM Ψ for dt from 4e-3
down to 5e-4; without it Ψ came out low by 0.04 (dt = 4e-3) to 0.015 (5e-4).
A strong drift shortens a path's step (``|f + G u| dt ≤ h/2``).

Steps near walls. Where noise acts across the nearest obstacle or wall
(``nᵀΣn > 0``) a closed-loop step is shortened twice: its drift to at most
``wall_step · d`` and its noise to ``√(nᵀΣn dt) ≤ wall_noise · d`` (d the
distance; both floored at 1e-10 dt). In the wall layer, where u* ≈ Σn/d, the drift
limit alone caps the noise at about 0.24 d; farther out (a cell or so, where u*
repels less than λ/d) a default step's noise of half a cell jumps into a curved
obstacle or is stopped by the bridge. Measured (collisions against the bound
e^{−(φ−V)/λ}, closed-loop cost − V; ± SE), wall_noise = None / 0.2 / 0.15 / 0.1:
a 2D box with a disc (φ = 6, P1 h = 0.07, 8000 paths, bound 0.35 %):
0.60 / – / 0.29 / – % and cost − V 0.086 / – / 0.016 ± 0.02; a 4D ball on a grid
(h = 1/6, 2000 paths, bound 0.33 %): 2.55 / 0.90 / 0.60 / 0.60 %; ex13 (5D,
12⁵, 1000 paths, bound 1.9 %): 4.4 / 2.5 / 2.9 / 1.8 %. The collision excess falls
about linearly in wall_noise and the steps near walls grow like its inverse
square; 0.15 is the largest value that brought all three within bound + 3 SE.
Cost: on meshes, where few paths are within h/(2 wall_noise) of a wall, almost
none (README world, P1 h = 0.1, 2000 paths: 9.6 s, 9.5 s without); on coarse grids,
where every path is, ×2 (the 4D ball) to ×3 (ex13 at 12⁵).

Speed. On a mesh with nothing user-defined in the loop (u* of a field or no
control; no policy, drift or q callable) the steps are compiled with numba
(:mod:`femnav.fem._compiled`): the cost is proportional to paths × steps
(README world, P1 h = 0.1: 10 paths in ≈ 0.07 s instead of 2–4 s; the first
rollout of a session loads the compiled code, ≈ 0.5 s, and the very first on a
machine compiles it once). Policies and drifts keep the numpy steps, which
call them once per step for all paths. The same seed gives the same paths.

Optimality certificate. Under u* the mean total cost equals V(x0) (measured
on a screened test world with V = 0.88: 0.013 and 0.006 (± 0.003) above V at
dt = 4e-3 and 1e-3, an O(dt) Euler bias). Where a wall costs much more
than V nearby (φ − V ≫ λ), u* ≈ Σ∇Ψ/Ψ has a logarithmic layer thinner than
the mesh; the discrete u* then under-repels and the closed-loop cost exceeds
V by O(h) (the corridor world: 3.4, 1.7, 0.7 over V = 11.5 at h = 0.2, 0.1,
0.05) — refine the mesh along costly walls when the certificate matters.
"""


from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import count, finite, points, seed_sequence
from ..errors import FemnavWarning, GeometryError, ProblemError
from ..field import Field
from ..problem import NavigationProblem
from ._kernel import run_rollouts
from ._results import MIN_GOAL_PATHS, FeynmanKac, Rollouts

if TYPE_CHECKING:
    from ._domain import PathDomain

__all__ = ["simulate", "feynman_kac", "WALL_STEP", "WALL_NOISE"]

WALL_STEP = 0.05  # |f + G u| dt / distance to the boundary
WALL_NOISE = 0.15  # √(nᵀΣn dt) / distance to the boundary


def _resolve(field: Field | NavigationProblem, controlled: bool,
             policy: Callable[[NDArray[np.float64]], Any] | None, domain: PathDomain | None
             ) -> tuple[Field | None, Any, PathDomain]:
    if isinstance(field, NavigationProblem):
        if controlled and policy is None:
            raise ProblemError("field: a NavigationProblem has no u*; pass policy= or "
                               "controlled=False, or pass a field")
        if domain is None:
            raise ProblemError("domain: a NavigationProblem needs the PathDomain to roll out "
                               "in; pass domain=, or call femnav.simulate, which meshes "
                               "the problem's world")
        return None, field, domain
    if isinstance(field, Field):
        return field, field.problem, domain or field.domain()
    raise ProblemError(f"field must be a field (femnav.field.Field) or a NavigationProblem, "
                       f"got {type(field).__name__}")


def _steps(dom: PathDomain, sigma: NDArray[np.float64], n_paths: int, dt: float | None,
           t_max: float | None, max_steps: int | None) -> tuple[int, float, float, int]:
    """Validated ``(n_paths, dt, t_max, max_steps)`` with the defaults of :func:`simulate`."""
    n_paths = count("n_paths", n_paths)
    dt = finite("dt", dom.h ** 2 / (4 * np.linalg.eigvalsh(sigma)[-1]) if dt is None else dt,
                0, strict=True)
    t_max = finite("t_max", 10 * dom.scale ** 2 / np.trace(sigma) if t_max is None else t_max,
                   0, strict=True)
    max_steps = (int(20 * math.ceil(t_max / dt)) if max_steps is None
                 else count("max_steps", max_steps))
    return n_paths, dt, t_max, max_steps


def simulate(field: Field | NavigationProblem, x0: ArrayLike, n_paths: int = 1000,
             dt: float | None = None, seed: int | np.random.SeedSequence | None = 0,
             t_max: float | None = None, controlled: bool = True,
             policy: Callable[[NDArray[np.float64]], Any] | None = None,
             record: bool | int = False, *, bridge: bool = True,
             drift_step: float | None = 0.5, wall_step: float | None = WALL_STEP,
             wall_noise: float | None = WALL_NOISE, max_steps: int | None = None,
             domain: PathDomain | None = None) -> Rollouts:
    """Euler–Maruyama rollouts of ``dx = (f + G u) dt + Σ^{1/2} dW`` until exit.

    All paths advance together (only the running ones); each stops at its
    first exit from the meshed free space (goal or collision) or at ``t_max``.

    Parameters
    ----------
    field : Field or NavigationProblem
        A field whose :meth:`~femnav.field.Field.evaluate_located` works in the
        coordinates of its :meth:`~femnav.field.Field.domain` (every field's own
        ``simulate`` calls this engine so). A problem needs ``policy`` (or
        ``controlled=False``) and ``domain`` (:func:`femnav.simulate` meshes its
        world when none is given).
    x0 : (K, d) or (d,) float
        Starts; ``n_paths`` paths leave from each.
    n_paths : int
    dt : float, optional
        Time step; default ``h²/(4σ²_max)`` (h the mean mesh edge): a noise step
        of about half an element. Steps are shortened near walls (``wall_step``).
    seed : int, SeedSequence or None
        Default 0 (reproducible); None: fresh entropy.
    t_max : float, optional
        Default ``10 · size² / tr Σ`` (passive paths in a box leave long before).
    controlled : bool
        ``u = u*(x)`` from the field (or ``policy``); False: ``u = 0``.
    policy : callable, optional
        ``policy(x : (N, d)) -> u : (N, m)``, used instead of u*.
    record : bool or int
        Keep the paths: all, or the first ``record`` of each start (``paths`` then
        lists them start by start).
    bridge : bool
        Brownian-bridge exit test between steps (see the module notes).
    drift_step : float or None
        A path's step is shortened so that ``|f + G u| dt ≤ drift_step · h``
        (strong drift); None: no such limit.
    wall_step : float or None
        A step is also shortened so that ``|f + G u| dt ≤ wall_step · d``, d the
        distance to the nearest obstacle or wall, where the noise acts across it
        (``nᵀΣn > 0``), down to ``1e−10 dt`` (the bridge test covers the rest).
        Next to a costly wall Ψ is linear, so u* grows like λ/d, a drift
        that Euler steps of a fixed dt cannot follow: without this limit, README
        world, P1 h = 0.2, 16 % of the paths hit walls (the bound from V is
        0.06 %) and the mean cost was 14.1 against V = 12.6; with 0.05, 0.1 % and
        12.72 ± 0.08 (12.52 ± 0.08 at dt/2). None: no such limit.
    wall_noise : float or None
        A step is also shortened so that its noise across the nearest obstacle or
        wall is at most ``wall_noise · d``: ``dt ≤ (wall_noise · d)² / nᵀΣn``, where
        ``nᵀΣn > 0``, down to ``1e−10 dt`` (as ``wall_step``). The drift limit alone
        lets a step of noise ≈ d jump into an obstacle (or get stopped by the
        bridge) from where u* does not yet repel like λ/d; see the module notes
        for the measurements that chose the default 0.15. Closed loop (and drift)
        only, as ``wall_step``; None: no such limit.
    max_steps : int, optional
        Limit on steps; default ``20 · t_max / dt``.
    domain : PathDomain, optional
        Default the field's :meth:`~femnav.field.Field.domain`.

    Returns
    -------
    Rollouts
    """
    fld, problem, dom = _resolve(field, controlled, policy, domain)
    X0, single = points(x0, problem.dim, "x0", GeometryError)
    if not np.all(np.isfinite(X0)):
        raise GeometryError(f"x0 must be finite, got {X0.tolist()[:4]}")
    if not (isinstance(record, (bool, np.bool_)) or isinstance(record, (int, np.integer))) \
            or record < 0:
        raise ProblemError(f"record={record!r} must be True, False or a whole number >= 0")
    if drift_step is not None:
        drift_step = finite("drift_step", drift_step, 0, strict=True)
    if wall_step is not None:
        wall_step = finite("wall_step", wall_step, 0, strict=True)
    if wall_noise is not None:
        wall_noise = finite("wall_noise", wall_noise, 0, strict=True)
    if policy is not None and not callable(policy):
        raise ProblemError(f"policy must be None or a callable (N, {problem.dim}) -> (N, m), "
                           f"got {policy!r}")
    n_paths, dt, t_max, max_steps = _steps(dom, problem.sigma, n_paths, dt, t_max, max_steps)
    return run_rollouts(dom, problem, fld, X0, single, n_paths=n_paths, dt=dt, t_max=t_max,
                        seed=seed_sequence(seed), controlled=controlled, policy=policy, record=record,
                        bridge=bridge, drift_step=drift_step, max_steps=max_steps,
                        wall_step=wall_step, wall_noise=wall_noise)


def psi_estimate(r: Rollouts, lam: float, warn: str = "paths"
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.intp],
                            NDArray[np.bool_]]:
    """Feynman–Kac ``(mean, stderr, n_goal, meaningful)`` per start ``(K,)`` of
    ``exp(−cost/λ)`` over passive rollouts ``r``; paths still running at ``t_max`` count
    as 0 (with a warning). A start whose estimate is not meaningful (fewer than
    :data:`MIN_GOAL_PATHS` goal paths, and a goal share that may exceed 3 SE; see
    :class:`FeynmanKac`) gets a warning."""
    w = np.exp(-r.cost / lam)
    late = r.outcome == "timeout"
    if late.any():
        warnings.warn(f"{late.sum()} of {len(late)} {warn} did not exit by "
                      f"t_max={r.t_max:g}; they count as 0 (raise t_max)", FemnavWarning,
                      stacklevel=3)
    w[late] = 0.0
    mean, se = r.per_start(w)
    K = len(r.x0)
    n = len(r.start) // K
    n_goal = np.bincount(r.start[r.outcome == "goal"], minlength=K)
    share = (n_goal + 3) / n * max(1.0, float(np.max(w, initial=0.0)))  # unseen goal paths
    ok = (n_goal >= MIN_GOAL_PATHS) | (share <= 3 * se)
    few = np.flatnonzero(~ok)
    if few.size:
        k = few[0]
        warnings.warn(
            f"Feynman–Kac estimate not meaningful at {few.size} of {K} starts (first x0="
            f"{np.round(r.x0[k], 6).tolist()}): only {n_goal[k]} of {n} {warn} reached a "
            f"goal (need >= {MIN_GOAL_PATHS}, or a goal share bounded by 3 SE: here up to "
            f"{share[k]:.2g}); Ψ = {mean[k]:.3g} ± {se[k]:.2g} is made of "
            "wall/obstacle exits, and its standard error does not cover the goal's share, "
            "which may make Ψ many times larger. Raise n_paths (or t_max), or compare "
            "V = -λ log Ψ with closed-loop rollouts (certify) instead", FemnavWarning,
            stacklevel=3)
    return mean, se, n_goal, ok


def feynman_kac(field_or_problem: Field | NavigationProblem, x0: ArrayLike,
                n_paths: int = 10_000, dt: float | None = None,
                seed: int | np.random.SeedSequence | None = 0, **kwargs: Any) -> FeynmanKac:
    """Estimate ``Ψ(x0) = E[exp(−∫₀^τ q/λ dt) exp(−φ(X_τ)/λ)]`` from passive rollouts.

    Parameters
    ----------
    field_or_problem : NavigationField or NavigationProblem
    x0 : (K, d) or (d,) float
    n_paths : int
        Paths per start.
    dt : float, optional
        See :func:`simulate` (as are ``t_max``, ``bridge``, ``domain``, ``h``).
    seed : int, SeedSequence or None

    Returns
    -------
    FeynmanKac
        ``(psi, stderr)``, with ``n_goal`` (paths that reached a goal) and
        ``meaningful``. Paths still running at ``t_max`` count as 0 (with a warning);
        fewer than :data:`~femnav.paths.MIN_GOAL_PATHS` goal paths at a start give a
        :class:`~femnav.FemnavWarning` (the estimate is not meaningful there).
    """
    r = simulate(field_or_problem, x0, n_paths, dt, seed, controlled=False, **kwargs)
    lam = getattr(field_or_problem, "problem", field_or_problem).lam
    mean, se, n_goal, ok = psi_estimate(r, lam)
    n = len(r.start) // len(r.x0)
    if r.single:
        return FeynmanKac(float(mean[0]), float(se[0]), int(n_goal[0]), n, bool(ok[0]))
    return FeynmanKac(mean, se, n_goal, n, ok)
