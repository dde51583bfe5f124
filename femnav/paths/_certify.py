"""Closed-loop certificates of a model (see :mod:`femnav.problem._dynamics`): rollouts
under its own dynamics and noise (:func:`rollouts`, a thin wrapper of
:func:`~femnav.paths.simulate`) and the optimality certificate :func:`certify`."""


from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import count, points, seed_sequence
from ..errors import FemnavWarning, GeometryError, ProblemError, warn_deprecated
from ._results import Certificate, Rollouts
from ._rollouts import WALL_NOISE, WALL_STEP, psi_estimate

if TYPE_CHECKING:
    from ..field import Field

__all__ = ["rollouts", "certify"]


def _closed_loop(field: Field, X0: NDArray[np.float64], n_paths: int, dt: float | None,
                 seed: Any, t_max: float | None,
                 policy: str | Callable[[NDArray[np.float64]], Any] | None = "optimal", *,
                 bridge: bool = True, drift_step: float | None = 0.5,
                 wall_step: float | None = WALL_STEP,
                 wall_noise: float | None = WALL_NOISE) -> Rollouts:
    """``field.simulate`` under u* (``policy="optimal"``), none (None) or a callable."""
    if not (policy is None or callable(policy) or policy == "optimal"):
        raise ProblemError(f"policy={policy!r} must be 'optimal', None or a callable")
    return field.simulate(X0, n_paths=n_paths, dt=dt, seed=seed, t_max=t_max,
                          controlled=policy is not None,
                          policy=policy if callable(policy) else None, bridge=bridge,
                          drift_step=drift_step, wall_step=wall_step, wall_noise=wall_noise)


def rollouts(field: Field, x0: ArrayLike, n_paths: int = 1000, dt: float | None = None,
             seed: int | np.random.SeedSequence | None = 0, t_max: float | None = None,
             policy: str | Callable[[NDArray[np.float64]], Any] | None = "optimal",
             bridge: bool = True, drift_step: float | None = 0.5,
             wall_step: float | None = WALL_STEP,
             wall_noise: float | None = WALL_NOISE) -> Rollouts:
    """Deprecated: ``field.simulate(x0, policy=...)`` (:func:`femnav.simulate`).

    Euler–Maruyama rollouts of the model ``dx = (f + G u) dt + F dW`` (``FFᵀ = Σ``).

    :func:`~femnav.paths.simulate` with the policy given by name.

    Parameters
    ----------
    field : NavigationField
        Its problem gives f, q, Σ and φ; the field gives u*, G and R.
    x0 : (K, d) or (d,) float
    n_paths : int
        Paths per start.
    dt : float, optional
        Default ``h²/(4 σ²_max)`` (h the mean mesh edge); a step is shortened so
        that ``|f + G u| dt ≤ drift_step · h`` and, near walls, that the drift per
        step is at most ``wall_step`` × the distance and the noise across the wall
        at most ``wall_noise`` × the distance (see :func:`simulate`).
    seed : int, SeedSequence or None
    t_max : float, optional
        Default ``10 · size² / tr Σ``.
    policy : "optimal", None or callable
        u* of the field, no control, or ``policy(x : (N, d)) -> (N, m)``.
    bridge : bool
        Brownian-bridge exit test between steps, where ``nᵀΣn > 0``.

    Returns
    -------
    Rollouts
        Statistics per start always (``per_start``), also for one ``(d,)`` start.
    """
    warn_deprecated("femnav.paths.rollouts(field, x0, policy=...)",
                    "femnav.simulate(field, x0, policy=...) (policy=None: controlled=False)")
    X0 = points(x0, field.dim, "x0", GeometryError)[0]
    return _closed_loop(field, X0, n_paths, dt, seed, t_max, policy, bridge=bridge,
                        drift_step=drift_step, wall_step=wall_step, wall_noise=wall_noise)


def certify(field: Field, x0: ArrayLike, n_paths: int = 2000,
            seed: int | np.random.SeedSequence | None = 0, dt: float | None = None, *,
            t_max: float | None = None, feynman_kac: bool = True,
            wall_step: float | None = WALL_STEP,
            wall_noise: float | None = WALL_NOISE) -> Certificate:
    """Optimality certificate of a field under its model's own dynamics and noise.

    Parameters
    ----------
    field : Field
        Any field (mesh, grid or C-space): its own ``simulate`` rolls out.
    x0 : (K, d) or (d,) float
    n_paths : int
        Paths per start (closed loop, and again uncontrolled for Feynman–Kac).
    seed : int, SeedSequence or None
        Spawns two independent streams: closed loop and uncontrolled.
    dt, t_max : float, optional
        See :func:`rollouts`.
    feynman_kac : bool
        Also estimate Ψ(x0) (NaN when False).
    wall_step : float or None
        The closed loop's step limit near walls (see :func:`rollouts`); smaller
        values follow u* closer to curved walls where noise acts across them.
    wall_noise : float or None
        The closed loop's noise limit near walls (see :func:`rollouts`).

    Returns
    -------
    Certificate
        With :meth:`Certificate.verdict` per start (``"holds"``, ``"fails"`` or
        ``"inconclusive: …"``, the last also a :class:`~femnav.FemnavWarning`).
    """
    X0 = points(x0, field.dim, "x0", GeometryError)[0]
    n_paths = count("n_paths", n_paths)
    closed, passive = seed_sequence(seed).spawn(2)
    r = _closed_loop(field, X0, n_paths, dt, closed, t_max, wall_step=wall_step,
                     wall_noise=wall_noise)
    done = r.outcome != "timeout"
    mean, se = r.per_start(r.cost, done)
    floor = min(0.0, float(np.min(r.boundary_cost[done]))) if done.any() else 0.0
    lower = np.where(done, r.cost, r.running_cost + floor)  # a timeout costs at least this
    low, low_se = r.per_start(lower, np.isfinite(lower))
    pm = ps = np.full(len(X0), np.nan)
    pg = pok = None
    if feynman_kac:
        u = _closed_loop(field, X0, n_paths, dt, passive, t_max, policy=None)
        pm, ps, pg, pok = psi_estimate(u, field.lam, "uncontrolled paths")
    cert = Certificate(X0, np.asarray(field.value(X0)), mean, se,
                       r.per_start((r.outcome == "goal").astype(float))[0],
                       r.per_start((~done).astype(float))[0],
                       np.asarray(field.desirability(X0)), pm, ps, n_paths, r.dt,
                       np.bincount(r.start[r.outcome == "goal"], minlength=len(X0)), pg, pok,
                       np.atleast_1d(low), np.atleast_1d(low_se))
    verdict = cert.verdict()
    layer = getattr(field, "info", {}).get("wall_layer") if isinstance(
        getattr(field, "info", None), dict) else None
    fails = [k for k, v in enumerate(verdict) if v == "fails"]
    if fails and layer is not None and not layer.get("resolved", True):
        warnings.warn(f"certify: fails at {len(fails)} of {len(X0)} starts, and the C-space "
                      f"mesh does not resolve the wall layer next to the C-obstacles (width "
                      f"{layer['width']:.3g} < ρ = {layer['resolution']:.3g}; see "
                      "field.info['wall_layer']): refine h and n_theta or lower the "
                      "collision cost", FemnavWarning, stacklevel=2)
    bad = [k for k, v in enumerate(verdict) if v.startswith("inconclusive")]
    if bad:
        warnings.warn(f"certify: no verdict at {len(bad)} of {len(X0)} starts (first x0="
                      f"{np.round(X0[bad[0]], 6).tolist()}: {verdict[bad[0]]})", FemnavWarning,
                      stacklevel=2)
    return cert
