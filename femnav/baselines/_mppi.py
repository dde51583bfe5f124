"""MPPI: a sampling model-predictive controller, with femnav's V as its terminal cost.

Model-predictive path integral control (Williams et al., 2017) keeps a control
sequence ``U`` of ``horizon`` steps. At each control step it samples ``n_samples``
perturbed sequences ``v = U + ε`` (``ε ~ N(0, ν λ R⁻¹/Δ)``, so that ``G ε Δ`` has
the covariance ``ν Σ Δ`` of the system's own noise over a step: the path-integral
choice, ν = ``exploration``), rolls each out through ``x ← x + (f + G v) Δ``,
scores it by

    S = Σₜ (q(xₜ) + ½ uₜᵀ R uₜ + uₜᵀ R εₜ) Δ + (φ of the part it hits, and stops) + T(x_H)

(u = U the mean sequence; the last term is the likelihood ratio of a perturbed
path), 
averages the perturbations with the weights ``exp(−(S − min S)/temperature)``,
applies the first control and shifts the sequence. With ν = 1, temperature λ
and T = V this is a Monte Carlo estimate of u* itself (Ψ = E[e^{−S/λ}] over the
horizon, by Feynman–Kac), at any horizon. ``T`` is the terminal cost:
femnav's V (``terminal="value"``), a callable, or none. A short horizon with a
straight-line terminal cost is the usual setup, and fails where the goal is
behind an obstacle (the sampled sequences see no way round); with V as the
terminal cost every horizon sees the true cost-to-go.

The real system is ``dx = (f + G u) dt + Σ^{1/2} dW`` with u held over a
control step and integrated in ``substeps`` Euler–Maruyama steps; a path
stops when a step leaves the meshed free space (goal, obstacle or wall, the
part found as in :func:`femnav.paths.simulate`, without its bridge test).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .._validate import count, finite, points, seed_sequence
from ..errors import GeometryError, ProblemError
from ..fem import NavigationField
from ..paths import Rollouts, apply_control_matrix, noise_factor

__all__ = ["MPPIRun", "mppi_rollouts", "straight_line_cost"]


@dataclass(frozen=True, eq=False)
class MPPIRun:
    """Rollouts of MPPI on the real (noisy) system.

    Attributes
    ----------
    rollouts : Rollouts
        Outcomes, costs and exit times per episode (``success``, ``mean_cost``, …).
    seconds_per_step : float
        Wall time of one control step of one episode (planning and the step).
    horizon, n_samples : int
    control_dt : float
    """

    rollouts: Rollouts
    seconds_per_step: float
    horizon: int
    n_samples: int
    control_dt: float


def straight_line_cost(goal, weight: float):
    """Terminal cost ``weight · |x − goal|`` (the usual MPPI cost-to-go guess).

    Parameters
    ----------
    goal : (d,) float
    weight : float
        Cost per unit distance.

    Returns
    -------
    callable
        ``x : (N, d) -> (N,)``.
    """
    g = np.asarray(goal, dtype=float)
    w = finite("weight", weight, 0)
    return lambda x: w * np.linalg.norm(np.asarray(x) - g, axis=1)


def _constant_cost(problem, part):
    c = problem.cost_of(part)
    if not isinstance(c, (int, float, np.floating, np.integer)):
        raise ProblemError(f"mppi needs constant obstacle and wall costs, got {c!r} for {part!r}")
    return float(c)


def mppi_rollouts(field: NavigationField, x0, *, terminal="value", policy: str = "mppi",
                  horizon: int = 20,
                  n_samples: int = 128, n_episodes: int = 20, control_dt: float = 0.02,
                  substeps: int = 4, temperature: float | None = None,
                  exploration: float = 1.0, t_max: float = 30.0, seed=0,
                  max_steps: int = 100_000) -> MPPIRun:
    """Run MPPI from ``x0`` on the field's world and problem, ``n_episodes`` times.

    Parameters
    ----------
    field : NavigationField
        Gives the world (free space, parts), the problem (f, q, φ, Σ, λ, R, G)
        and, with ``terminal="value"``, the terminal cost V.
    x0 : (d,) float
        The start of every episode.
    terminal : "value", callable or None
        Terminal cost of the sampled sequences: V, ``T(x : (N, d)) -> (N,)``, or 0.
    policy : "mppi" or "optimal"
        "optimal": no planning, the field's u* held over each control step (the
        same real system, noise and control rate, for comparison).
    horizon : int
        Control steps per sampled sequence.
    n_samples : int
        Sampled sequences per control step.
    n_episodes : int
        Independent runs of the real system (planned together).
    control_dt : float
        Control step Δ (also the model's step).
    substeps : int
        Euler–Maruyama steps of the real system per control step.
    temperature : float, optional
        Default λ (the path-integral temperature).
    exploration : float
        ν: sampling covariance ``ν λ R⁻¹ / control_dt``.
    max_steps : int
        Budget of control steps per episode (``t_max / control_dt``), checked before
        any work: a run that would take more is refused.
    t_max : float
        Episodes still running then are timeouts.
    seed : int, SeedSequence or None

    Returns
    -------
    MPPIRun
    """
    if not isinstance(field, NavigationField):
        raise ProblemError(f"field must be a NavigationField, got {type(field).__name__}")
    pr = field.problem
    X0 = points(x0, pr.dim, "x0", GeometryError)[0]
    if len(X0) != 1 or not np.all(np.isfinite(X0)):
        raise GeometryError(f"x0 must be one finite point of dimension {pr.dim}, got {X0.tolist()}")
    if policy not in ("mppi", "optimal"):
        raise ProblemError(f"policy={policy!r} must be 'mppi' or 'optimal'")
    if not (terminal is None or callable(terminal) or terminal == "value"):
        raise ProblemError(f"terminal={terminal!r} must be 'value', a callable or None")
    H, K, E = count("horizon", horizon), count("n_samples", n_samples), count("n_episodes", n_episodes)
    n_sub = count("substeps", substeps)
    dt = finite("control_dt", control_dt, 0, strict=True)
    t_max = finite("t_max", t_max, 0, strict=True)
    nu = finite("exploration", exploration, 0, strict=True)
    max_steps = count("max_steps", max_steps)
    if t_max / dt > max_steps:
        raise ProblemError(f"control_dt={dt:g} and t_max={t_max:g} make {t_max / dt:.3g} control "
                           f"steps per episode, more than max_steps={max_steps}; use a larger "
                           "control_dt, a shorter t_max or raise max_steps")
    temp = finite("temperature", pr.lam if temperature is None else temperature, 0, strict=True)
    if not field.contains(X0)[0]:
        raise GeometryError(f"x0={X0[0].tolist()} is not in the free space")
    if terminal == "value":
        term = field.value
    elif terminal is None:
        term = None
    else:
        def term(x):
            """The user's terminal cost, checked: finite reals ``(N,)``."""
            try:
                out = np.asarray(terminal(x), dtype=float).reshape(-1)
            except Exception as exc:  # a user callable: any exception is the user's
                raise ProblemError(f"terminal raised {type(exc).__name__}: {exc}") from exc
            if out.shape != (len(x),) or not np.all(np.isfinite(out)):
                raise ProblemError(f"terminal must return {len(x)} finite costs for x of shape "
                                   f"{x.shape}, got shape {out.shape}"
                                   f"{'' if out.shape != (len(x),) else ' with NaN or inf'}")
            return out
    hit = max(_constant_cost(pr, "obstacle"), _constant_cost(pr, "wall"))
    dom = field.rollout_domain
    R = field.control_cost
    m, d = len(R), pr.dim
    Lu = np.linalg.cholesky(nu * pr.lam * np.linalg.inv(R) / dt).T  # ε = z Lu: G ε Δ ~ ν Σ Δ
    L = noise_factor(pr.sigma).T
    rng = np.random.default_rng(seed_sequence(seed))
    G = field.G

    def plan(X, U):
        """One MPPI update of ``U : (e, H, m)`` for the states ``X : (e, d)``."""
        e = len(X)
        eps = rng.standard_normal((e, K, H, m)) @ Lu
        Vs = U[:, None] + eps
        x = np.repeat(X, K, axis=0)
        S, alive = np.zeros(e * K), np.ones(e * K, bool)
        for t in range(H):
            a = np.flatnonzero(alive)
            if a.size == 0:
                break
            v = Vs[:, :, t].reshape(e * K, m)[a]
            ut = np.repeat(U[:, t], K, axis=0)[a]
            xa = x[a]
            # q + ½uᵀRu + uᵀRε: the cost of the mean control, and the likelihood ratio
            # of the perturbed path (ε is the system's own noise in the control channel)
            S[a] += (pr.state_cost(xa) + np.einsum("nb,bc,nc->n", ut, R, 0.5 * ut + (v - ut))) * dt
            xa = xa + (pr.drift_at(xa) + apply_control_matrix(G, xa, v)) * dt
            x[a] = xa
            out = ~field.contains(xa)
            if out.any():
                j = a[out]
                g = field.value(xa[out])  # the goal's cost inside a goal, NaN elsewhere
                S[j] += np.where(np.isfinite(g), g, hit)
                alive[j] = False
        if term is not None and alive.any():
            S[alive] += term(x[alive])
        S = S.reshape(e, K)
        w = np.exp(-(S - S.min(axis=1, keepdims=True)) / temp)
        w /= w.sum(axis=1, keepdims=True)
        return U + np.einsum("ek,ekhm->ehm", w, eps)

    X = np.repeat(X0, E, axis=0)
    U = np.zeros((E, H, m))
    run, tp = np.zeros(E), np.zeros(E)
    length = np.zeros(E)
    a_pt, b_pt, t_exit = np.full((E, d), np.nan), np.full((E, d), np.nan), np.full(E, np.nan)
    live = np.ones(E, bool)
    n_steps, t0 = 0, time.perf_counter()
    h = dt / n_sub
    while live.any() and tp[live].min() < t_max * (1 - 1e-12):
        idx = np.flatnonzero(live)
        n_steps += idx.size
        if policy == "optimal":
            u = field.control(X[idx])
        else:
            U[idx] = plan(X[idx], U[idx])
            u = U[idx, 0].copy()
            U[idx, :-1], U[idx, -1] = U[idx, 1:], 0.0
        for _ in range(n_sub):
            if idx.size == 0:
                break
            x = X[idx]
            run[idx] += (pr.state_cost(x) + 0.5 * np.einsum("nb,bc,nc->n", u, R, u)) * h
            dX = (pr.drift_at(x) + apply_control_matrix(G, x, u)) * h + \
                (rng.standard_normal((idx.size, L.shape[0])) * np.sqrt(h)).dot(L)
            xn = x + dX
            length[idx] += np.linalg.norm(dX, axis=1)
            tp[idx] += h
            out = dom.locate(xn)[0] < 0
            if out.any():
                j = idx[out]
                a_pt[j], b_pt[j], t_exit[j] = x[out], xn[out], tp[j]
                live[j] = False
            X[idx] = xn
            keep = ~out
            idx, u = idx[keep], u[keep]
        live &= tp < t_max * (1 - 1e-12)
    seconds = (time.perf_counter() - t0) / max(n_steps, 1)
    done = np.flatnonzero(np.isfinite(t_exit))
    part, ex = np.full(E, -1), np.full((E, d), np.nan)
    if done.size:
        ex[done], part[done] = dom.exits(a_pt[done], b_pt[done])
    phi = np.full(E, np.nan)
    for pi in np.unique(part[part >= 0]):
        j = np.flatnonzero(part == pi)
        phi[j] = pr.boundary_cost(dom.part_names[pi], ex[j])
    outcome = np.array(tuple(dom.outcomes) + ("timeout",))[part]
    r = Rollouts(X0, np.zeros(E, int), outcome, part, tuple(dom.part_names), t_exit, run, phi,
                 length, np.full(E, np.nan), ex, None, float(h), float(t_max), True, True)
    return MPPIRun(r, seconds, H, K, dt)
