"""Deterministic paths on a navigation field, all on the one integrator
(:func:`~femnav.paths.integrate`): :func:`descend` follows ``ẋ = −speed · ∇V/|∇V|``
(or the direction of ``G u*``) with adaptive Heun–Euler steps of at most about
h/2, stopping at a goal, a collision, the time limit or a stall (V flat to
rounding); :func:`trajectory` follows the noise-free closed loop ``ẋ = f + G u*``.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, NamedTuple, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import count, finite, points
from ..field import Field
from ..errors import GeometryError, ProblemError
from ._domain import apply_control_matrix as _apply_G
from ._integrate import Descent, integrate

if TYPE_CHECKING:
    from ._domain import PathDomain

__all__ = ["Descent", "descend", "Track", "trajectory"]

_FLAT = 1e-12  # |∇V| h / (1 + |V|) below this: V is flat to rounding, the flow stalls


def _velocity(field: Field, x: NDArray[np.float64], cells: NDArray[np.intp],
              bary: NDArray[np.float64], flow: str, h: float
              ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """V ``(K,)``, the flow's unnormalised velocity ``(K, d)`` and whether V is flat
    there ``(K,) bool``: |∇V| at the rounding level of V (no usable direction).

    P1: where the recovered ∇V is no descent direction of the P1 V itself (angle
    to the element gradient above ~84°, seen in layers the mesh does not resolve,
    e.g. a narrow gap between costly walls), the element gradient is used.
    """
    v, g = field.evaluate_located(cells, bary)
    g0 = field.evaluate_located(cells, bary, smooth=False)[1]  # P1: the element gradient
    assert g is not None and g0 is not None  # want_grad=True: a gradient
    cos = np.einsum("nd,nd->n", g, g0)
    bad = ~(cos > 0.1 * np.linalg.norm(g, axis=1) * np.linalg.norm(g0, axis=1))
    g[bad] = g0[bad]
    flat = ~(np.linalg.norm(g, axis=1) > _FLAT * (1.0 + np.abs(v)) / h)
    if flow == "gradient":
        return v, -g, flat
    return v, _apply_G(field.G, x, field.control_from_gradient(x, g)), flat


def _domain_of(field: object) -> PathDomain:
    if not isinstance(field, Field):
        raise ProblemError(f"field must be a femnav field (femnav.field.Field), got "
                           f"{type(field).__name__}")
    return field.domain()


def descend(field: Field, x0: ArrayLike, *, step: float | None = None,
            t_max: float | None = None, max_steps: int = 100_000, goal_tol: float = 0.0,
            speed: float = 1.0, flow: str = "gradient", tol: float | None = None
            ) -> Descent | list[Descent]:
    """Follow the normalised gradient flow of V from one or many starts.

    ``ẋ = speed · v/|v|`` with ``v = −∇V`` (``flow="gradient"``) or ``v = G u*``
    (``flow="control"``; the same path for G = I and R ∝ I), integrated with
    adaptive Heun–Euler steps (error ``s/2·|k₂ − k₁| ≤ tol``) no longer than
    ``step``. All starts advance together.

    Parameters
    ----------
    field : NavigationField
    x0 : (N, d) or (d,) float
        Start points.
    step : float, optional
        Largest step (arc length); default half the mean mesh edge.
    t_max : float, optional
        Time limit (arc length / speed); default 100 · domain size / speed.
    max_steps : int
        Limit on step attempts per path.
    goal_tol : float
        Also stop ("goal") within this distance of a goal's mesh boundary.
    speed : float
    flow : {"gradient", "control"}
    tol : float, optional
        Local error per step; default ``step / 10``.

    Returns
    -------
    Descent, or list of Descent (one per row of ``x0``); ``time`` is the time
    at each point (arc length / speed).
    """
    if flow not in ("gradient", "control"):
        raise ProblemError(f"flow={flow!r} must be 'gradient' or 'control'")
    dom = _domain_of(field)
    X, single = points(x0, field.dim, "x0", GeometryError)
    if not np.all(np.isfinite(X)):
        raise GeometryError(f"x0 must be finite, got {X.tolist()[:4]}")
    speed = finite("speed", speed, 0, strict=True)
    s_max = dom.h / 2 if step is None else finite("step", step, 0, strict=True)
    t_max = (100 * dom.scale / speed if t_max is None
             else finite("t_max", t_max, 0, strict=True))
    out = integrate(dom, lambda x, c, b, mode, s: _velocity(field, x, c, b, flow, dom.h), X,
                    step=s_max, t_max=t_max * speed, max_steps=count("max_steps", max_steps),
                    tol=None if tol is None else finite("tol", tol, 0, strict=True),
                    goal_tol=finite("goal_tol", goal_tol, 0))
    out = [replace(p, time=cast("NDArray[np.float64]", p.time) / speed)  # integrate sets time
           for p in out]
    return out[0] if single else out


class Track(NamedTuple):
    """A noise-free closed-loop trajectory: points ``(k, d)``, times ``(k,)``, exit part."""

    path: NDArray[np.float64]
    time: NDArray[np.float64]
    part: str | None


def trajectory(field: Field, x0: ArrayLike, dt: float | None = None,
               t_max: float | None = None, max_steps: int = 20_000) -> Track | list[Track]:
    """Noise-free closed loop ``ẋ = f(x) + G u*(x)`` (adaptive Heun steps) until the exit.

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
    dom, prob = _domain_of(field), field.problem
    X, single = points(x0, field.dim, "x0", GeometryError)
    dt = dom.h / 4 if dt is None else finite("dt", dt, 0, strict=True)
    t_max = 10 * dom.scale if t_max is None else finite("t_max", t_max, 0, strict=True)

    def flow(x: NDArray[np.float64], cells: NDArray[np.intp], bary: NDArray[np.float64],
             mode: NDArray[np.intp], s: NDArray[np.float64]
             ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
        v, g = field.evaluate_located(cells, bary)
        assert g is not None  # want_grad=True: a gradient
        vel = _apply_G(field.G, x, field.control_from_gradient(x, g))
        if prob.drift is not None:
            vel = vel + prob.drift_at(x)
        return v, vel, cast("NDArray[np.bool_]", ~np.isfinite(vel).all(axis=1))

    out = [Track(p.path, cast("NDArray[np.float64]", p.time), p.part) for p in integrate(
        dom, flow, X, step=dt, t_max=t_max, max_steps=count("max_steps", max_steps),
        normalise=False, stall_steps=None, arc_step=dom.h / 4)]
    return out[0] if single else out
