"""Adaptive meshes for V: estimate → mark → re-mesh with a size field → solve.

Each step reads the recovery-based indicators η_T of the current P1 field
(:func:`femnav.fem.error_estimate`, on V, with its wall-layer weight) and
turns them into a target edge length per cell, from the rate at which η_T
falls with h_T on that cell:

    h_new = h_T · clip((tol_T / η_T)^{1/p_T}, 1/4, 2)

with ``p_T = 2`` where V is smooth on the cell and ``p_T = 1`` in the log
layer of a costly wall (cells over which V varies by more than λ, i.e. Ψ by
more than a factor e): there V's error is λ times the *relative* error of
Ψ_h, and Ψ → 0 at the wall, so it falls only like h (≈ λh/(2R) on a circle
of radius R: 0.019 at h = 0.16 on the annulus of the tests, measured 0.015).
Last session's draft lost to uniform meshes because the indicators of those
wall cells were ~20× the true error and did not fall at all (fixed in the
estimator), so every step poured unknowns into the wall.

``norm="max"`` equidistributes: every cell aims at ``tol_T = theta · tol``;
cells below a quarter of it are coarsened (to half of it, at most 2× per
step) — without that margin the cells near the target were coarsened and
refined in turn and the estimate stalled at 1.1–1.3 tol. ``norm="energy"``
marks by Dörfler — the fewest cells holding the fraction ``theta`` of Σ η_T²
— and halves their size (``tol_T = η_T / 2^{p_T}``); the others keep theirs.

``norm="mean"`` takes the mesh that minimises the mean error for its unknowns:
with the local error e_T = C_T h^p (C_T from η_T), minimising Σ|T| C h^p at a
given ∫ h^{-2} gives C h^{p+2} = μ (Lagrange), so h* = (μ/C_T)^{1/(p+2)} with μ
set (bisection) so the predicted mean is ``theta · tol``, then clipped as above.
Cells the estimator excludes (unresolved wall climbs, corners of costly walls,
cells within ``margin`` of a wall: :func:`~femnav.fem.error_estimate`) keep
their size: a zero indicator would coarsen them.

Measured in the minimum-time maze (``tests/benchmarks/adapt.py maze_same``): at
κh ≫ 1 a mesh graded in one step from h0 can be worse than the uniform one with
the same unknowns: V carried too fast along strips of small cells (the mean
norm's single jump 17k → 69k at λ = 0.01: mesh error 0.59 % mean against 0.15 %
uniform). The max norm, which refines in steps, was not (0.03 % against 0.15 %).

The sizes, taken cell by cell on the old mesh (a background mesh), drive a new
mesh of the whole world (:func:`~femnav.mesh.mesh_world` with ``size=``), so
every adapted mesh is made the way every femnav mesh is: part names kept,
vertices inserted on curved parts projected onto the curve, Delaunay in the
Σ⁻¹ metric (an M-matrix, checked by the solve). Re-meshing rather than nested
bisection: one mesh pipeline, and coarsening for free. Cells far smaller than
the chord gap h0²/(8R) of a curved part used to fold the mesh when the
vertices inserted on a chord were projected onto the curve (an obstacle of
radius 0.5 at h0 = 0.3: estimate 20 → 1e5), which last session's loop worked
around (goal chords of the cells' size, cells at obstacles kept above 4
gaps); :func:`~femnav.mesh.mesh_world` now splits curved chords to the size
field before meshing, so the sizes go to it as they are.

Curved walls: P1's straight chords leave a gap h_b²/(8R) between a boundary
edge of length h_b and a circle of radius R, which no estimator of the
discrete solution sees; on a costly wall V is wrong by ~λ·gap/d at distance d
from it. ``curvature_tol`` grades the boundary edges so that the gap is at most
``curvature_tol`` (``h_b ≤ √(8 R · curvature_tol)``).

Warm start (``warm=True``, the default): each mesh after the first is solved
from the previous field's V (:func:`solve`'s ``initial=``) instead of the
graph estimate; the solution is the same to the solve's tolerances (measured
in ``tests/benchmarks/adapt.py``, case ``warm``).

Measured (``tests/benchmarks/adapt.py``, annulus a = 0.05, b = 3, wall cost
20, λ = 0.7): max error of V at ≥ 0.01 from the wall 9.2e−4 with 43k
unknowns (step 2 of tol = 0.002; 5.6e−4 with 62k at its last step), against
1.2e−3 with 331k on a uniform h = 0.0125.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from .._simplex import longest_edges, volumes
from .._validate import count, finite
from ..errors import FemnavWarning, MeshError, ProblemError
from ._error import error_estimate
from ..geometry import World
from ..mesh import mesh_world
from ..linalg import SOLVER_OPTION_NAMES, SolverOptions
from ._solve import solve_mesh

if TYPE_CHECKING:
    from ..problem import NavigationProblem
    from ._field import NavigationField

__all__ = ["solve_adaptive"]

_EQ_AREA = np.sqrt(3) / 4  # area of the equilateral triangle of unit side
_SHRINK, _GROW = 0.25, 2.0  # per-step limits on the size change of a cell


def cell_rates(field) -> np.ndarray:
    """Rate ``p_T`` at which V's error on each cell falls with h ``(n_cells,)``: 1 in a
    wall's log layer (V varies by more than λ over the cell), else 2."""
    V = field.V[: field.mesh.nvertices][field.mesh.t.T]
    return np.where(np.ptp(V, axis=1) > field.lam, 1.0, 2.0)


def _mean_sizes(h, area, eta, rate, goal):
    """Sizes ``(n_cells,)`` of the mesh that minimises the mean error for its unknowns
    and has the predicted mean ``goal`` (see the module docstring)."""
    # local error e_T = C_T h^p; the mean error Σ|T| C h^p / |Ω| at the fewest cells
    # ∫ h^-2 has C h^{p+2} = μ (Lagrange): h* = (μ/C)^{1/(p+2)}, μ by bisection
    dens = eta / area  # e_T / |Ω|
    live = dens > 0
    C = np.where(live, dens / h ** rate, 0.0)

    def mean_at(log_mu):
        hs = np.exp((log_mu - np.log(C[live])) / (rate[live] + 2))
        return np.sum(area[live] * C[live] * hs ** rate[live])

    lo, hi = -200.0, 200.0
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if mean_at(mid) < goal else (lo, mid)
    out = np.full_like(h, np.inf)
    out[live] = np.exp((lo - np.log(C[live])) / (rate[live] + 2))
    return out


def target_sizes(field, eta, norm, tol, theta, keep=None) -> np.ndarray:
    """Target edge length per cell of ``field``'s mesh ``(n_cells,)`` from indicators
    ``eta : (n_cells,)`` (see the module docstring for the rule); the cells of the
    mask ``keep : (n_cells,) bool`` (unresolved wall climbs) keep their size."""
    p, t = field.mesh.p.T, field.mesh.t.T
    h = longest_edges(p, t)
    size = _sizes(h, volumes(p, t), eta, cell_rates(field), norm, tol, theta)
    return size if keep is None else np.where(keep, h, size)


def _sizes(h, area, eta, rate, norm, tol, theta):
    if norm == "mean":
        return h * np.clip(_mean_sizes(h, area, eta, rate, theta * tol) / h, _SHRINK, _GROW)
    if norm == "max":
        goal = np.full_like(eta, theta * tol)
        marked = np.ones(len(eta), bool)
    else:
        order = np.argsort(eta)[::-1]
        c = np.cumsum(eta[order] ** 2)
        k = int(np.searchsorted(c, theta * c[-1])) + 1
        marked = np.zeros(len(eta), bool)
        marked[order[:k]] = True
        goal = eta / 2.0 ** rate
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(eta > 0, (goal / eta) ** (1.0 / rate), _GROW)
        # coarsen only far below the goal, and to half of it: without this margin
        # the cells near the goal were coarsened and refined in turn and the
        # estimate stalled at 1.1–1.3 tol (annulus, norm="max")
        grow = np.where(eta > 0, (0.5 * goal / eta) ** (1.0 / rate), _GROW)
        f = np.where(eta < 0.25 * goal, np.maximum(grow, 1.0), np.minimum(f, 1.0))
    return np.where(marked, h * np.clip(f, _SHRINK, _GROW), h)


def _curvature_size(world, curvature_tol):
    """``size(x : (N, 2)) -> (N,)`` capping the edge length near each curved part at
    ``√(8 R · curvature_tol)``, R the part's smallest radius of curvature (``s²_min/s_max``
    of an ellipse); None when no part is curved."""
    shapes = [world.domain, *world.obstacles.values(), *world.goals.values()]
    conics = []
    for c in (c for s in shapes for c in s.curves()):
        s = np.linalg.svd(np.asarray(c.matrix, float), compute_uv=False)
        conics.append((c, np.sqrt(8.0 * s[1] ** 2 / s[0] * curvature_tol), s[1]))
    if not conics:
        return None

    def size(x):
        out = np.full(len(x), np.inf)
        for c, hb, smin in conics:
            near = c.residual(x) * smin <= 2.0 * hb  # within about 2 h_b of the curve
            out = np.where(near, np.minimum(out, hb), out)
        return out

    return size


def solve_adaptive(problem: NavigationProblem, h0: float, *, tol: float, norm: str = "max",
                   max_unknowns: int = 200_000, max_steps: int = 10, theta: float = 0.5,
                   curvature_tol: float | None = None, order: int = 1,
                   callback: Callable[[NavigationField, dict[str, Any]], Any] | None = None,
                   solve_tol: float | None = None, warm: bool = True, margin: float | None = None,
                   **solve_kwargs: Any) -> NavigationField:
    """Solve on a sequence of meshes adapted to the error estimate of V.

    Parameters
    ----------
    problem : NavigationProblem
        A 2D problem on a :class:`~femnav.World`.
    h0 : float
        The first (uniform) mesh size, and the largest size later meshes use.
    tol : float
        Target: ``error_estimate(field, norm, margin)["estimate"] ≤ tol``.
    norm : {"max", "energy", "mean"}
        See :func:`femnav.fem.error_estimate`; the marking rule of each is in
        the module docstring.
    max_unknowns : int
        Stop before a mesh would exceed this many vertices (predicted from the sizes).
    max_steps : int
        At most this many re-meshings.
    theta : float in (0, 1]
        ``max``: the fraction of ``tol`` every cell aims at; ``energy``: the
        Dörfler fraction.
    curvature_tol : float, optional
        Largest gap between a boundary chord and its curve (see the module
        docstring); default none (boundary edges are sized by η only).
    order : {1}
        P1 only (the estimator is for P1 fields).
    callback : callable, optional
        ``callback(field, estimate)`` after each solve (every mesh of the
        sequence, the first uniform one included), e.g. to keep the meshes;
        ``estimate`` is the dict of :func:`~femnav.fem.error_estimate`.
    solve_tol : float, optional
        :func:`solve`'s ``tol`` (relative residual of the iterative solve; the
        name ``tol`` is this function's target).
    warm : bool
        Solve each mesh after the first from the previous field's V
        (:func:`solve`'s ``initial``); False: from the graph estimate of V.
    margin : float, optional
        Default ``h0``: cells within one first-mesh cell of a wall are left out of
        the estimate (measured on the README world, ``tol=0.1``: with ``margin=0``
        the estimate bounced between 0.34 and 0.79 over 10 re-meshings, 26 s; with
        ``h0`` it converged in 2 re-meshings, 1.1 s). :func:`~femnav.fem.error_estimate`'s
        ``margin``: the target is V's
        error at least this far from the walls (the cells closer keep their size).
        Next to a corner of a costly wall V's error per cell does not fall with h
        (see there), so with ``margin=0`` a max-norm ``tol`` below ≈ 0.5 λ is
        reached only where the world has no such corners.
    **solve_kwargs
        ``options`` (a :class:`~femnav.SolverOptions` for every solve), ``mesher``
        and ``max_elements`` (for every mesh), and ``initial`` (a field that
        warm-starts the first mesh's solve).

    Returns
    -------
    field : NavigationField
        The last field; ``field.info["adapt"]`` holds ``history`` (per mesh: the
        unknowns, cells, the estimate, the seconds to mesh and to solve, the
        sweeps, the iterations of the last linear solve and whether it was warm),
        ``stopped`` ("tol", "max_unknowns", "max_steps" or "stalled": two re-meshings
        without a 10 % gain), ``tol``, ``norm``.

    Raises
    ------
    ProblemError
        A bad ``tol``, ``norm``, ``theta``, ``max_unknowns``, ``max_steps``,
        ``curvature_tol`` or ``order``; a 3D problem; ``mesh=``/``h=``/``goal_h=``
        in ``solve_kwargs``.

    Warns
    -----
    FemnavWarning
        When ``tol`` is not reached within ``max_steps`` or ``max_unknowns``.
    """
    if norm not in ("max", "energy", "mean"):
        raise ProblemError(f"norm={norm!r} must be 'max', 'energy' or 'mean'")
    if order != 1:
        raise ProblemError(f"order={order!r}: solve_adaptive is P1 only (the error estimate "
                           "is for P1 fields)")
    bad = {"mesh", "h", "goal_h"} & set(solve_kwargs)
    if callback is not None and not callable(callback):
        raise ProblemError(f"callback={callback!r} must be None or callable(field, estimate)")
    if bad:
        raise ProblemError(f"solve_adaptive makes its own meshes; do not pass {sorted(bad)}")
    if not isinstance(problem.world, World):
        raise ProblemError(f"solve_adaptive needs a 2D femnav World (meshed by Triangle), got "
                           f"a {type(problem.world).__name__}")
    if problem.dim != 2:
        raise ProblemError(f"solve_adaptive: 2D worlds only, got a {problem.dim}D problem "
                           "(TetGen re-meshing by a size field is not wired)")
    h0 = finite("h0", h0, 0, strict=True)
    tol = finite("tol", tol, 0, strict=True)
    theta = finite("theta", theta, 0, strict=True)
    if theta > 1:
        raise ProblemError(f"theta={theta:g} must be in (0, 1]")
    max_unknowns = count("max_unknowns", max_unknowns)
    max_steps = count("max_steps", max_steps, 0)
    margin = h0 if margin is None else finite("margin", margin, 0)
    curv = None
    if curvature_tol is not None:
        curv = _curvature_size(problem.world,
                               finite("curvature_tol", curvature_tol, 0, strict=True))
    S = problem.sigma
    sigma = None if np.allclose(S, S[0, 0] * np.eye(2)) else S
    options = solve_kwargs.pop("options", None) or SolverOptions()
    legacy = {k: solve_kwargs.pop(k) for k in SOLVER_OPTION_NAMES if k in solve_kwargs}
    options = options.replace(**legacy, **({} if solve_tol is None else {"tol": solve_tol}))
    # the mesher's own options go to every mesh_world of the sequence
    mesh_kw = {k: solve_kwargs.pop(k) for k in ("mesher", "max_elements") if k in solve_kwargs}
    initial = solve_kwargs.pop("initial", None)
    if solve_kwargs:
        raise ProblemError(f"solve_adaptive got an unknown keyword {sorted(solve_kwargs)[0]!r}; "
                           "accepted: tol, norm, max_unknowns, max_steps, theta, curvature_tol, "
                           "order, callback, solve_tol, warm, margin, options, mesher, "
                           "max_elements, initial")
    history, reason = [], "max_steps"
    t0 = time.perf_counter()
    first = None if curv is None else (lambda x: np.minimum(curv(x), h0))
    wm = mesh_world(problem.world, h0, sigma=sigma, size=first, **mesh_kw)
    for step in range(max_steps + 1):
        t_mesh = time.perf_counter() - t0
        t0 = time.perf_counter()
        field = solve_mesh(problem, mesh=wm, initial=initial, options=options)
        t_solve = time.perf_counter() - t0
        if warm:
            initial = field
        e = error_estimate(field, norm, margin)
        history.append({"unknowns": int(field.mesh.nvertices), "cells": int(field.mesh.nelements),
                        "estimate": e["estimate"], "mesh_seconds": t_mesh,
                        "solve_seconds": t_solve, "sweeps": field.info.get("sweeps"),
                        "iterations": field.info.get("iterations"),
                        "warm": bool(field.info.get("warm"))})
        if callback is not None:
            callback(field, e)
        if e["estimate"] <= tol:
            reason = "tol"
            break
        if step == max_steps:
            break
        best = [h["estimate"] for h in history]
        if len(best) >= 4 and min(best[-2:]) > 0.9 * min(best[:-2]):
            reason = "stalled"  # two re-meshings without a 10 % gain: more will not help
            break
        size = target_sizes(field, e["cells"], norm, tol, theta, e["excluded"])
        area = volumes(field.mesh.p.T, field.mesh.t.T)
        predicted = float(np.sum(area / (_EQ_AREA * np.minimum(size, h0) ** 2)) / 2)
        if predicted > max_unknowns:
            reason = "max_unknowns"
            break

        def size_at(x, loc=field.locator, size=size):
            c = loc.locate(x)[0]
            s = np.where(c >= 0, size[np.maximum(c, 0)], h0)
            return s if curv is None else np.minimum(s, curv(x))

        t0 = time.perf_counter()
        try:
            wm = mesh_world(problem.world, h0, size=size_at, sigma=sigma, **mesh_kw)
        except MeshError as exc:
            raise MeshError(f"solve_adaptive step {step + 1}: {exc}") from exc
    field.info["adapt"] = {"history": history, "stopped": reason, "tol": tol, "norm": norm,
                           "margin": margin}
    if reason == "stalled":
        warnings.warn(f"solve_adaptive: the estimate stopped falling ({', '.join(f'{b:.3g}' for b in best[-4:])} "
                      f"over the last re-meshings, tol={tol:g}); what is left is next to walls "
                      f"or corners (margin={margin:g}): raise margin, loosen tol, or refine "
                      "those walls with goal_h / a size field", FemnavWarning, stacklevel=2)
    elif reason != "tol":
        warnings.warn(f"solve_adaptive: estimate {history[-1]['estimate']:.3g} > tol={tol:g} "
                      f"after {len(history) - 1} re-meshings ({reason}); raise max_steps or "
                      "max_unknowns, or loosen tol", FemnavWarning, stacklevel=2)
    return field
