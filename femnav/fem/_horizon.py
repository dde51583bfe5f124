"""The finite-horizon solve on a fixed P1 mesh: backward in time from T, in log space.

With ``τ = T − t`` the lumped P1 system is ``M dΨ/dτ + (K + Q(t)) Ψ = 0`` on the
free DOFs (K: diffusion and upwinded drift of :func:`~._assemble.assemble`, Q the
lumped state cost q(x, t)/λ, M the lumped mass), Ψ = e^{−φ/λ} on the parts as
they are at time t, Ψ(·, T) = e^{−φ_T/λ}. The stepping (backward Euler or BDF2,
the ghost DOFs that keep the right-hand side in log space, the reuse of the
factorisation) is :func:`femnav.linalg.march`, shared with the grid route.
Moving parts: the nodes a part covers at time t take its cost (a first-order
treatment of the cut cells; the error in V is O(h)).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from .._progress import stage
from ..errors import ProblemError
from ..linalg import MAX_LEVEL_BYTES, SCHEMES, SolverOptions, march, time_levels
from ..mesh import WorldMesh
from ..problem import NavigationProblem, covered_parts, state_cost_at, takes_time, terminal_values
from ._assemble import assemble, dirichlet_data, p1_diffusion_and_mass
from ._basis import make_basis
from ._solve import mesh_for

__all__ = ["MAX_LEVEL_BYTES", "SCHEMES", "default_dt", "solve_horizon"]


def default_dt(problem: NavigationProblem, h: float) -> float:
    """Δt of a horizon solve when none is given: the diffusive time of one element,
    ``h² / σ_max`` (so one step moves information by about one element), but at
    least ``T / 1000`` and at most ``T / 20``."""
    smax = float(np.linalg.eigvalsh(problem.sigma)[-1])
    T = problem.horizon
    return float(min(max(h * h / max(smax, 1e-300), T / 1000), T / 20))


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
        time_levels(T, dt, 0.0, 0, max_bytes)  # a bad dt is refused before meshing
    with stage("solve: mesh"):
        wm = mesh if mesh is not None else mesh_for(problem, h, goal_h=goal_h)
    basis = make_basis(wm, 1)
    x = basis.doflocs.T
    n = len(x)
    h_mesh = float(np.median(np.linalg.norm(x[wm.mesh.t[0]] - x[wm.mesh.t[1]], axis=1)))
    times, dt = time_levels(T, dt, default_dt(problem, h_mesh) if dt is None else 0.0, n,
                            max_bytes)
    static = replace(problem, costs={k: v for k, v in problem.costs.items() if k not in problem.moving},
                     q=None, alpha=0.0, moving={})
    K = assemble(static, basis, lumped=True, upwind=True)
    m = p1_diffusion_and_mass(wm.mesh, problem.sigma)[1]
    bd_static, phi_static = dirichlet_data(problem, wm, basis)
    lam = problem.lam
    V = terminal_values(problem, x)
    V[bd_static] = phi_static
    covered = None
    if problem.moving:
        def covered(t):
            mask, cost, _ = covered_parts(problem, x, t)
            return mask, cost

        mask, cost = covered(T)
        V = np.where(mask, cost, V)
    _check_goal_reachable(problem, wm, x, times)
    timed = problem.q is not None and takes_time(problem.q)
    levels, info = march(K, m, times, V, lam, scheme=scheme, bd_static=bd_static,
                         phi_static=phi_static, covered=covered,
                         q_at=(lambda t: state_cost_at(problem, x, t) / lam) if timed else None,
                         q_const=None if timed else problem.state_cost(x) / lam, options=opts,
                         dim3=problem.dim == 3,
                         hint="take a smaller dt or time_scheme='euler'")
    info.update(unknowns=n, bytes=8 * len(times) * n)
    return TimeField(problem=problem, wmesh=wm, basis=basis, times=times, levels=levels, info=info)
