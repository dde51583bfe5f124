"""The finite-horizon solve: backward in time from T, in log space, on a fixed P1 mesh.

With ``τ = T − t`` the lumped P1 system is ``M dΨ/dτ + (K + Q(t)) Ψ = 0`` on the
free DOFs (K: diffusion and upwinded drift of :func:`~._assemble.assemble`, Q the
lumped state cost q(x, t)/λ, M the lumped mass), Ψ = e^{−φ/λ} on the parts as
they are at time t, Ψ(·, T) = e^{−φ_T/λ}.

* ``scheme="euler"`` (backward Euler): ``(M/Δt + K + Q) Ψᵏ⁺¹ = M/Δt Ψᵏ``, an
  M-matrix whenever K is one, so Ψ stays positive (first order in Δt).
* ``scheme="bdf2"``: ``(3M/2Δt + K + Q) Ψᵏ⁺¹ = M/Δt (2Ψᵏ − ½Ψᵏ⁻¹)`` (second
  order), row by row: a row whose right-hand side could lose positivity — where
  V rose by more than λ ln 2 in the last step, as at a moving part's front —
  takes the backward-Euler row (its right-hand side is then still ≥ Ψᵏ).

Each step is a stationary solve of femnav's log-space driver
(:func:`~femnav.linalg.sweep_solve`), from V of the step before: the old levels
enter as extra Dirichlet DOFs ("ghosts", one per node and level) with the values
Vᵏ, coupled by −M/Δt, so the right-hand side lives in log space too and Ψ may span
any number of decades. Moving parts: the nodes a part covers at time t take its
cost (a first-order treatment of the cut cells; the error in V is O(h)).
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Any

import numpy as np
import scipy.sparse as sp

from .._progress import advance, stage
from ..errors import ProblemError
from ..linalg import SolverOptions, sweep_solve
from ..mesh import WorldMesh
from ..problem import NavigationProblem, covered_parts, state_cost_at, terminal_values
from ._assemble import assemble, dirichlet_data, p1_diffusion_and_mass
from ._basis import make_basis
from ._solve import mesh_for

__all__ = ["MAX_LEVEL_BYTES", "SCHEMES", "default_dt", "solve_horizon"]

SCHEMES = ("euler", "bdf2")
MAX_LEVEL_BYTES = 4 * 2**30  # V at every level and node, float64: refused above this


def default_dt(problem: NavigationProblem, h: float) -> float:
    """Δt of a horizon solve when none is given: the diffusive time of one element,
    ``h² / σ_max`` (so one step moves information by about one element), but at
    least ``T / 1000`` and at most ``T / 20``."""
    smax = float(np.linalg.eigvalsh(problem.sigma)[-1])
    T = problem.horizon
    return float(min(max(h * h / max(smax, 1e-300), T / 1000), T / 20))


def _step_matrix(K, m, q_over_lam, dt, weights, rows_bdf2):
    """``[[K + Q + c₀M/Δt, −c₁M/Δt, …], [0, I]]`` of one step (ghost DOFs after the nodes).

    ``weights`` are ``(c₀, c₁[, c₂])`` of the BDF2 rows; the other rows are
    backward Euler ``(1, 1)``. Returns the (n·(1+levels))² matrix."""
    n = len(m)
    c = np.where(rows_bdf2, weights[0], 1.0)
    top = K + sp.diags(m * q_over_lam + c * m / dt)
    blocks = [top, sp.diags(-np.where(rows_bdf2, weights[1], 1.0) * m / dt)]
    if len(weights) == 3:
        blocks.append(sp.diags(np.where(rows_bdf2, weights[2], 0.0) * m / dt))
    levels = len(blocks) - 1
    upper = sp.hstack(blocks)
    lower = sp.hstack([sp.csr_matrix((n * levels, n)), sp.identity(n * levels)])
    return sp.vstack([upper, lower]).tocsr()


def _check_goal_reachable(problem, wm, x, times):
    """Refuse a moving obstacle that covers every goal node at every time level."""
    obstacles = [name for name, part in problem.moving.items() if part.kind == "obstacle"]
    if not obstacles:
        return
    goal = np.zeros(len(x), bool)
    for name, facets in wm.mesh.boundaries.items():
        if name in problem.world.part_names and problem.world.part_class(name) == "goal":
            goal[np.unique(wm.facets[:, facets])] = True
    g = x[goal]
    if len(g) == 0:
        return
    for t in times:
        if not np.all(np.any([problem.moving[o].contains(g, t) for o in obstacles], axis=0)):
            return
    raise ProblemError(f"the moving obstacle(s) {obstacles} cover every goal for the whole "
                       "horizon: no path can reach a goal; change their path or the goal")


def solve_horizon(problem: NavigationProblem, h: float | None = None, *, dt: float | None = None,
                  scheme: str = "euler", mesh: WorldMesh | None = None,
                  options: SolverOptions | None = None, goal_h: float | None = None,
                  max_bytes: int = MAX_LEVEL_BYTES) -> Any:
    """V(x, t) of a problem with a horizon, backward in time from T (see the module notes).

    Parameters
    ----------
    problem : NavigationProblem
        With ``horizon=T`` and ``terminal_cost``; a 2D or 3D mesh world.
    h : float, optional
        Element size of the mesh of the static free space (default: world size / 40).
    dt : float, optional
        Time step, 0 < Δt < T (rounded down so that T is a whole number of steps);
        default :func:`default_dt`.
    scheme : {"euler", "bdf2"}
    mesh : WorldMesh, optional
        A mesh of the problem's world instead of ``h``.
    options : SolverOptions, optional
        Of each step's solve (``solver``, ``tol``, ``amg``, ``max_sweeps``).
    goal_h : float, optional
        Element size on the goals.
    max_bytes : int
        Memory budget of the stored levels (``8 · (steps + 1) · nodes`` bytes), checked
        before solving.

    Returns
    -------
    TimeField

    Raises
    ------
    ProblemError
        A problem without a horizon, Δt ≤ 0 or ≥ T, an unknown scheme, a budget
        exceeded, or a moving obstacle over a goal for the whole horizon.
    """
    from ._timefield import TimeField

    T = problem.horizon
    if T is None:
        raise ProblemError("solve_horizon needs a problem with horizon=T")
    if scheme not in SCHEMES:
        raise ProblemError(f"scheme={scheme!r} must be one of {SCHEMES}")
    opts = SolverOptions() if options is None else options
    if dt is not None:
        try:
            dt = float(dt)
        except (TypeError, ValueError):
            raise ProblemError(f"dt={dt!r} must be a number with 0 < dt < horizon={T:g}") from None
        if not (math.isfinite(dt) and 0 < dt < T):
            raise ProblemError(f"dt={dt!r} must be a number with 0 < dt < horizon={T:g}")
    with stage("solve: mesh"):
        wm = mesh if mesh is not None else mesh_for(problem, h, goal_h=goal_h)
    basis = make_basis(wm, 1)
    x = basis.doflocs.T
    n = len(x)
    h_mesh = float(np.median(np.linalg.norm(x[wm.mesh.t[0]] - x[wm.mesh.t[1]], axis=1)))
    if dt is None:
        dt = default_dt(problem, h_mesh)
    steps = int(math.ceil(T / dt - 1e-9))
    dt = T / steps
    need = 8 * (steps + 1) * n
    if need > max_bytes:
        raise ProblemError(f"{steps} steps × {n} nodes need {need / 2**30:.2f} GiB for the "
                           f"levels of V, over the budget max_bytes={max_bytes / 2**30:.2f} GiB: "
                           "take a larger dt or h, or raise max_bytes")
    static = replace(problem, costs={k: v for k, v in problem.costs.items() if k not in problem.moving},
                     q=None, alpha=0.0, horizon=None, terminal_cost=None, moving={})
    K = assemble(static, basis, lumped=True, upwind=True)
    m = p1_diffusion_and_mass(wm.mesh, problem.sigma)[1]
    bd_static, phi_static = dirichlet_data(problem, wm, basis)
    lam = problem.lam
    times = np.linspace(0.0, T, steps + 1)
    levels = np.empty((steps + 1, n))
    V = terminal_values(problem, x)
    V[bd_static] = phi_static
    mov_mask, mov_cost, _ = covered_parts(problem, x, T) if problem.moving else (None, None, None)
    if mov_mask is not None:
        V = np.where(mov_mask, mov_cost, V)
    levels[-1] = V
    q_const = problem.q is None
    qv = np.full(n, problem.alpha) / lam if q_const else None
    info: dict[str, Any] = {"scheme": scheme, "dt": dt, "steps": steps, "unknowns": n,
                            "sweeps": 0, "bdf2_rows_as_euler": 0, "bytes": need}
    _check_goal_reachable(problem, wm, x, times)
    per_step: list[float] = []
    fixed = np.zeros(n, bool)  # the static Dirichlet nodes
    fixed[bd_static] = True
    store: dict = {}  # factorization / multigrid kept across steps while the matrix is the same
    key = None
    t0 = time.perf_counter()
    with stage("solve: time steps", total=steps, unit="step"):
        prev = None  # V two levels up (BDF2)
        for k in range(steps, 0, -1):
            t_step = time.perf_counter()
            t = times[k - 1]
            if not q_const:
                qv = state_cost_at(problem, x, t) / lam
            bd, phi = bd_static, phi_static
            if problem.moving:
                mask, cost, _ = covered_parts(problem, x, t)
                if mask.any():
                    extra = np.flatnonzero(mask & ~fixed)
                    bd = np.concatenate([bd_static, extra])
                    phi = np.concatenate([phi_static, cost[extra]])
            bdf2 = scheme == "bdf2" and prev is not None
            rows = np.zeros(n, bool)
            if bdf2:
                rows = V - prev <= lam * math.log(2.0)  # Ψᵏ⁻¹ ≤ 2Ψᵏ: the rhs stays ≥ Ψᵏ
                info["bdf2_rows_as_euler"] += int(n - rows.sum())
                ghosts = np.concatenate([V, prev])
            else:
                ghosts = V
            free = ~fixed
            free[bd] = False
            interior = np.flatnonzero(free)
            # the same matrix as the last step: the same key (then its LU / multigrid is reused)
            now = (bdf2, rows.tobytes() if bdf2 and not rows.all() else rows.all(),
                   hash(free.tobytes()), None if q_const else k)
            if now != key:
                store.clear()
                key = now
                A = (_step_matrix(K, m, qv, dt, (1.5, 2.0, 0.5), rows) if bdf2 else
                     _step_matrix(K, m, qv, dt, (1.0, 1.0), rows))
            N = A.shape[0]
            bdofs = np.concatenate([bd, np.arange(n, N)])
            phis = np.concatenate([phi, ghosts])
            W = np.concatenate([V, ghosts])
            W[bd] = phi
            Vn, sinfo = sweep_solve(A, interior, bdofs, phis, W, lam,
                                    max_sweeps=opts.max_sweeps, what="the time step",
                                    hint="take a smaller dt or time_scheme='euler'",
                                    solver=opts.solver, tol=opts.tol, maxiter=opts.maxiter,
                                    amg=opts.amg, dim3=problem.dim == 3, reuse=store)
            info["reused"] = info.get("reused", 0) + int(bool(sinfo.get("reused")))
            info["sweeps"] += int(sinfo.get("sweeps", 1))
            prev, V = V, Vn[:n]
            levels[k - 1] = V
            per_step.append(time.perf_counter() - t_step)
            advance()
    info["seconds"] = {"steps": time.perf_counter() - t0, "per_step": per_step}
    return TimeField(problem=problem, wmesh=wm, basis=basis, times=times, levels=levels, info=info)
