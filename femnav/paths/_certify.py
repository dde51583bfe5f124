"""Closed-loop certificates of a model: rollouts under its own dynamics and noise,
the optimality certificate and deterministic tracks (see :mod:`femnav.pde._dynamics`)."""


from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..errors import FemnavWarning, ProblemError
from ._domain import boundary_crossing

__all__ = ["noise_factor", "rollouts", "certify", "trajectory", "RolloutResult", "Certificate",
           "Track"]


def noise_factor(sigma):
    """``F : (d, r)`` with ``F Fᵀ = Σ`` for a positive semi-definite Σ of rank r."""
    w, Q = np.linalg.eigh(np.asarray(sigma, float))
    keep = w > 1e-12 * w[-1]
    return Q[:, keep] * np.sqrt(w[keep])


@dataclass(frozen=True, eq=False)
class RolloutResult:
    """Per-path results of :func:`rollouts`, arrays of length n = K · n_paths.

    Attributes
    ----------
    start : (n,) int
        Index of each path's start.
    outcome : (n,) str
        ``"goal"``, ``"collision"`` or ``"timeout"``.
    part : (n,) object
        Exit part name (None on timeout).
    exit_time, running_cost, boundary_cost : (n,) float
        τ, ``∫(q + ½uᵀRu) dt`` and φ(X_τ) (NaN on timeout).
    dt : float
    """

    start: np.ndarray
    outcome: np.ndarray
    part: np.ndarray
    exit_time: np.ndarray
    running_cost: np.ndarray
    boundary_cost: np.ndarray
    dt: float

    @property
    def cost(self):
        """Total cost ``(n,)``."""
        return self.running_cost + self.boundary_cost

    def per_start(self, values, mask=None):
        """Mean and standard error of ``values : (n,)`` (where ``mask``) per start: two ``(K,)``."""
        mask = np.ones(len(values), bool) if mask is None else mask
        K = int(self.start.max()) + 1
        s, v = self.start[mask], values[mask]
        cnt = np.bincount(s, minlength=K).astype(float)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = np.bincount(s, v, K) / cnt
            return mean, np.sqrt(np.bincount(s, (v - mean[s]) ** 2, K) / (cnt - 1) / cnt)


def _apply_G(G, x, u):
    if G is None:
        return u
    return np.einsum("ndm,nm->nd", np.asarray(G(x)), u) if callable(G) else u @ np.asarray(G).T


def rollouts(field, x0, n_paths=1000, dt=None, seed=0, t_max=None, policy="optimal",
             bridge=True, drift_step=0.5):
    """Euler–Maruyama rollouts of the model ``dx = (f + G u) dt + F dW`` (``FFᵀ = Σ``).

    Parameters
    ----------
    field : NavigationField
        Its problem gives f, q, Σ and φ; the field gives u*, G and R.
    x0 : (K, d) or (d,) float
    n_paths : int
        Paths per start.
    dt : float, optional
        Default ``h²/(4 σ²_max)`` (h the mean mesh edge); a step is shortened so
        that ``|f + G u| dt ≤ drift_step · h``.
    seed : int
    t_max : float, optional
        Default ``10 · size² / tr Σ``.
    policy : "optimal", None or callable
        u* of the field, no control, or ``policy(x : (N, d)) -> (N, m)``.
    bridge : bool
        Brownian-bridge exit test between steps, where ``nᵀΣn > 0``.

    Returns
    -------
    RolloutResult
    """
    prob, dom = field.problem, field.rollout_domain
    X0 = np.atleast_2d(np.asarray(x0, float))
    if X0.ndim != 2 or X0.shape[1] != prob.dim:
        raise ProblemError(f"x0: expected shape (K, {prob.dim}) or ({prob.dim},), "
                           f"got {np.shape(x0)}")
    if int(n_paths) != n_paths or n_paths < 1:
        raise ProblemError(f"n_paths={n_paths!r} must be an integer >= 1")
    if not (policy is None or callable(policy) or policy == "optimal"):
        raise ProblemError(f"policy={policy!r} must be 'optimal', None or a callable")
    S, F, R = prob.sigma, noise_factor(prob.sigma), field.control_cost
    dt = float(dt) if dt is not None else dom.h ** 2 / (4 * np.linalg.eigvalsh(S)[-1])
    t_max = float(t_max) if t_max is not None else 10 * dom.world.scale ** 2 / np.trace(S)
    if not (dt > 0 and t_max > 0):
        raise ProblemError(f"dt={dt!r} and t_max={t_max!r} must be > 0")
    has_q = prob.q is not None or prob.alpha > 0
    table = dom.noise_table(S)[:, [0, 3]]  # distance to the boundary, nᵀΣn
    rng = np.random.default_rng(seed)
    n, d = len(X0) * int(n_paths), prob.dim
    start = np.repeat(np.arange(len(X0)), int(n_paths))
    run, tau = np.zeros(n), np.full(n, np.nan)
    a_pt, b_pt = np.full((n, d), np.nan), np.full((n, d), np.nan)
    how = np.zeros(n, np.int8)  # 0 timeout, 1 crossed in a step, 2 bridge, 3 started outside
    X = X0[start]
    cells, bary = dom.locator.locate(X)
    out = cells < 0
    how[out], b_pt[out], tau[out] = 3, X[out], 0.0
    idx = np.flatnonzero(~out)
    X, cells, bary, t = X[idx], cells[idx], bary[idx], np.zeros(idx.size)
    dist = dom.interpolate(table, cells, bary)[:, 0]
    for _ in range(int(50 * math.ceil(t_max / dt))):
        if idx.size == 0:
            break
        vel = prob.drift_at(X) if prob.drift is not None else np.zeros_like(X)
        rate = prob.state_cost(X) if has_q else np.zeros(len(X))
        if policy is not None:
            u = (field._control_from_gradient(X, field._eval_located(cells, bary)[1])
                 if policy == "optimal" else np.asarray(policy(X), float).reshape(len(X), -1))
            vel = vel + _apply_G(field.G, X, u)
            rate = rate + 0.5 * np.einsum("nm,mk,nk->n", u, R, u)
        step = np.minimum(dt, t_max - t)
        if drift_step is not None:
            with np.errstate(divide="ignore"):
                step = np.minimum(step, drift_step * dom.h / np.linalg.norm(vel, axis=1))
        Xn = X + vel * step[:, None] + (rng.standard_normal((len(X), F.shape[1]))
                                        * np.sqrt(step)[:, None]) @ F.T
        run[idx] += rate * step
        t = t + step
        cells, bary = dom.relocate(Xn, cells)[:2]  # (newer versions add a third item)
        keep = cells >= 0
        g = idx[~keep]
        how[g], a_pt[g], b_pt[g], tau[g] = 1, X[~keep], Xn[~keep], t[~keep]
        info = np.zeros((len(Xn), 2))
        info[keep] = dom.interpolate(table, cells[keep], bary[keep])
        if bridge:  # P(crossed and came back) = exp(−2 d₀d₁/(nᵀΣn dt))
            with np.errstate(divide="ignore", invalid="ignore"):
                expo = 2 * dist * info[:, 0] / (info[:, 1] * step)
            kill = keep & (info[:, 1] > 0) & (rng.random(len(Xn)) < np.exp(-expo))
            how[idx[kill]], b_pt[idx[kill]], tau[idx[kill]] = 2, Xn[kill], t[kill]
            keep &= ~kill
        keep &= t < t_max * (1 - 1e-12)
        idx, X, cells, bary, t, dist = (v[keep] for v in (idx, Xn, cells, bary, t, info[:, 0]))
    part, ex = np.full(n, -1), np.full((n, d), np.nan)
    for code in (1, 2, 3):
        j = np.flatnonzero(how == code)
        if j.size and code == 2:
            ex[j], part[j] = dom.project(b_pt[j])  # crossed between steps: nearest point
        elif j.size:
            ex[j] = boundary_crossing(dom.locator, a_pt[j], b_pt[j], n=14) if code == 1 else b_pt[j]
            part[j] = dom.classify(b_pt[j])
    phi = np.full(n, np.nan)
    for pi in np.unique(part[part >= 0]):
        j = np.flatnonzero(part == pi)
        phi[j] = prob.boundary_cost(dom.part_names[pi], ex[j])
    cls = np.array(dom.part_classes + ("timeout",), dtype=object)[part]
    outcome = np.where(cls == "goal", "goal", np.where(cls == "timeout", "timeout", "collision"))
    run[part < 0] = np.nan
    names = np.array(dom.part_names + (None,), dtype=object)
    return RolloutResult(start, outcome, names[part], tau, run, phi, dt)


@dataclass(frozen=True, eq=False)
class Certificate:
    """Closed-loop cost against V, Feynman–Kac Ψ against Ψ_h; arrays of length K.

    Attributes
    ----------
    x0 : (K, d) float
    value, mean_cost, cost_stderr : (K,) float
        V(x0); mean and standard error of the closed-loop total cost under u*.
    success, timeout : (K,) float
        Fractions of closed-loop paths reaching a goal / still running at t_max.
    psi, psi_mc, psi_stderr : (K,) float
        ``field.desirability(x0)``; the Feynman–Kac estimate from uncontrolled
        rollouts (timeouts count 0) and its standard error.
    n_paths : int
    dt : float
    """

    x0: np.ndarray
    value: np.ndarray
    mean_cost: np.ndarray
    cost_stderr: np.ndarray
    success: np.ndarray
    timeout: np.ndarray
    psi: np.ndarray
    psi_mc: np.ndarray
    psi_stderr: np.ndarray
    n_paths: int
    dt: float

    @property
    def gap(self):
        """``mean_cost − V(x0)`` ``(K,)``."""
        return self.mean_cost - self.value

    def holds(self, tol=0.0):
        """``(K,) bool``: ``|mean_cost − V| ≤ 3 SE + tol`` (tol: the discretisation error)."""
        return np.abs(self.gap) <= 3 * self.cost_stderr + tol

    def __str__(self):
        head = f"{'x0':>16} {'V(x0)':>8} {'E[cost]':>8} {'±SE':>7} {'succ.':>6} " \
               f"{'Ψ_h':>9} {'Ψ_FK':>9} {'±SE':>8}"
        return "\n".join([head] + [
            f"{str(np.round(x, 3).tolist()):>16} {v:8.4f} {m:8.4f} {s:7.4f} {p:6.3f} "
            f"{a:9.4g} {b:9.4g} {c:8.2g}" for x, v, m, s, p, a, b, c in zip(
                self.x0, self.value, self.mean_cost, self.cost_stderr, self.success, self.psi,
                self.psi_mc, self.psi_stderr)])


def certify(field, x0, n_paths=2000, seed=0, dt=None, *, t_max=None, feynman_kac=True):
    """Optimality certificate of a field under its model's own dynamics and noise.

    Parameters
    ----------
    field : NavigationField
    x0 : (K, d) or (d,) float
    n_paths : int
        Paths per start (closed loop, and again uncontrolled for Feynman–Kac).
    seed : int
        The uncontrolled rollouts use ``seed + 1``.
    dt, t_max : float, optional
        See :func:`rollouts`.
    feynman_kac : bool
        Also estimate Ψ(x0) (NaN when False).

    Returns
    -------
    Certificate
    """
    X0 = np.atleast_2d(np.asarray(x0, float))
    r = rollouts(field, X0, n_paths, dt, seed, t_max)
    done = r.outcome != "timeout"
    mean, se = r.per_start(r.cost, done)
    pm = ps = np.full(len(X0), np.nan)
    if feynman_kac:
        u = rollouts(field, X0, n_paths, dt, seed + 1, t_max, policy=None)
        late = u.outcome == "timeout"
        if late.any():
            warnings.warn(f"{late.sum()} uncontrolled paths did not exit by t_max; they "
                          "count as 0 in Ψ_FK", FemnavWarning, stacklevel=2)
        pm, ps = u.per_start(np.where(late, 0.0, np.exp(-u.cost / field.lam)))
    return Certificate(X0, np.asarray(field.value(X0)), mean, se,
                       r.per_start((r.outcome == "goal").astype(float))[0],
                       r.per_start((~done).astype(float))[0],
                       np.asarray(field.desirability(X0)), pm, ps, int(n_paths), r.dt)


class Track(NamedTuple):
    """A noise-free closed-loop trajectory: points ``(k, d)``, times ``(k,)``, exit part."""

    path: np.ndarray
    time: np.ndarray
    part: str | None


def trajectory(field, x0, dt=None, t_max=None, max_steps=20_000):
    """Noise-free closed loop ``ẋ = f(x) + G u*(x)`` (Heun steps) until the exit.

    Parameters
    ----------
    field : NavigationField
    x0 : (K, d) or (d,) float
    dt : float, optional
        Largest step (default h/4); a step also moves at most h/4.
    t_max : float, optional
        Default 10 · size.
    max_steps : int

    Returns
    -------
    list of Track (one per start), or a Track for one ``(d,)`` start
    """
    prob, dom = field.problem, field.rollout_domain
    dt = float(dt) if dt is not None else dom.h / 4
    t_max = float(t_max) if t_max is not None else 10 * dom.world.scale

    def vel(x):
        f = prob.drift_at(x) if prob.drift is not None else 0.0
        return (f + _apply_G(field.G, x, field.control(x)))[0]

    tracks = []
    for x in np.atleast_2d(np.asarray(x0, float)):
        pts, ts, t, part = [x], [0.0], 0.0, None
        for _ in range(max_steps):
            k1 = vel(x[None])
            if not np.all(np.isfinite(k1)) or t >= t_max:
                break
            s = min(dt, 0.25 * dom.h / max(np.linalg.norm(k1), 1e-300), t_max - t)
            y = x + s * k1
            k2 = vel(y[None])
            y, t = (x + 0.5 * s * (k1 + k2) if np.all(np.isfinite(k2)) else y), t + s
            if not field.contains(y):
                part = dom.part_names[dom.classify(y[None])[0]]
                y = boundary_crossing(dom.locator, x[None], y[None], n=14)[0]
            x = y
            pts.append(x)
            ts.append(t)
            if part is not None:
                break
        tracks.append(Track(np.array(pts), np.array(ts), part))
    return tracks[0] if np.ndim(x0) == 1 else tracks
