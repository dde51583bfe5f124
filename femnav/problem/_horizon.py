"""Finite horizons: moving parts, a terminal cost and a state cost that may depend on time.

Over a horizon T the desirability ``Ψ(x, t) = exp(−V(x, t)/λ)`` solves the linear
backward equation

    −∂Ψ/∂t = −(q(x, t)/λ) Ψ + f·∇Ψ + ½ Tr(Σ ∇²Ψ)   in the free space at time t,
    Ψ(x, T) = exp(−φ_T(x)/λ),   Ψ = exp(−φ/λ) on the parts as they are at time t,

(matched noise, as for the first-exit problem). A :class:`NavigationProblem` with
``horizon=T`` states it; this module holds what it adds: :class:`Moving` parts
(a shape built at the origin, moved along ``path(t) → (x, y)`` or ``(x, y, θ)``),
the terminal cost and the time-dependent state cost.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ProblemError
from ..geometry import Shape, inside_contours

__all__ = [
    "Moving",
    "check_horizon",
    "covered_parts",
    "moving",
    "state_cost_at",
    "takes_time",
    "terminal_values",
]


@dataclass(frozen=True, eq=False)
class Moving:
    """A part that moves: ``shape`` (built about the origin) carried along ``path``.

    Parameters
    ----------
    shape : Shape
        The part at ``path = (0, 0, 0)``.
    path : callable
        ``path(t : float) -> (x, y)`` or ``(x, y, θ)`` (θ in radians, about the
        origin of the shape): where the shape is at time t.
    kind : {"obstacle", "goal"}
        The class of the part (its default cost, :data:`~femnav.problem.DEFAULT_COSTS`).
    """

    shape: Shape
    path: Callable[[float], Any]
    kind: str = "obstacle"
    _polys: list = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.shape, Shape):
            raise ProblemError(f"moving: shape must be a 2D femnav Shape, got {type(self.shape).__name__}")
        if not callable(self.path):
            raise ProblemError(f"moving: path must be a callable t -> (x, y) or (x, y, theta), "
                               f"got {self.path!r}")
        if self.kind not in ("obstacle", "goal"):
            raise ProblemError(f"moving: kind={self.kind!r} must be 'obstacle' or 'goal'")
        b = self.shape.bounds()
        size = max(b[2] - b[0], b[3] - b[1])
        object.__setattr__(self, "_polys", self.shape.section(size / 400).to_polygons())

    def pose(self, t: float) -> tuple[NDArray[np.float64], float]:
        """``(centre (2,), θ)`` of the part at time ``t``; checked finite, of length 2 or 3."""
        try:
            p = np.asarray(self.path(float(t)), dtype=float).ravel()
        except Exception as exc:
            raise ProblemError(f"moving: path({t:g}) raised {type(exc).__name__}: {exc}") from exc
        if p.shape not in ((2,), (3,)) or not np.all(np.isfinite(p)):
            raise ProblemError(f"moving: path({t:g}) returned {p.tolist()}; expected finite "
                               "(x, y) or (x, y, theta)")
        return p[:2], float(p[2]) if len(p) == 3 else 0.0

    def contains(self, x: ArrayLike, t: float) -> NDArray[np.bool_]:
        """``(N,)`` whether points ``x : (N, 2)`` lie inside the part at time ``t``."""
        x = np.asarray(x, dtype=float).reshape(-1, 2)
        c, th = self.pose(t)
        co, si = math.cos(th), math.sin(th)
        local = (x - c) @ np.array([[co, -si], [si, co]])  # R(θ)ᵀ (x − c)
        return inside_contours(local, self._polys)


def moving(shape: Shape, path: Callable[[float], Any], *, kind: str = "obstacle") -> Moving:
    """A moving obstacle (or goal) for a problem with a horizon.

    Parameters
    ----------
    shape : Shape
        Built about the origin.
    path : callable
        ``t -> (x, y)`` or ``(x, y, θ)``.
    kind : {"obstacle", "goal"}

    Returns
    -------
    Moving

    Examples
    --------
    >>> import femnav as fn
    >>> person = fn.moving(fn.disc((0, 0), 0.3), path=lambda t: (1.0 + 0.5 * t, 2.0))
    >>> bool(person.contains([[1.5, 2.0]], t=1.0)[0])
    True
    """
    return Moving(shape, path, kind)


def takes_time(fn: Callable[..., Any]) -> bool:
    """Whether a callable takes ``(x, t)`` (two positional parameters) rather than ``(x)``."""
    try:
        params = [p for p in inspect.signature(fn).parameters.values()
                  if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    except (TypeError, ValueError):
        return False
    return len(params) >= 2


def check_horizon(problem: Any) -> tuple[float | None, Any, dict]:
    """Validated ``(horizon, terminal_cost, moving)`` of a problem (raises ProblemError)."""
    T, phiT, mov = problem.horizon, problem.terminal_cost, dict(problem.moving or {})
    if T is None:
        if phiT is not None or mov:
            raise ProblemError("terminal_cost and moving parts need a horizon: pass horizon=T")
        if problem.q is not None and takes_time(problem.q):
            raise ProblemError("q takes (x, t): a time-dependent state cost needs horizon=T")
        return None, None, {}
    try:
        T = float(T)
    except (TypeError, ValueError):
        raise ProblemError(f"horizon={problem.horizon!r} must be a number > 0") from None
    if not (math.isfinite(T) and T > 0):
        raise ProblemError(f"horizon={problem.horizon!r} must be a finite number > 0")
    if phiT is None:
        raise ProblemError("a problem with a horizon needs terminal_cost=φ_T (a number or a "
                           "callable x -> (N,)): the cost of not having arrived at T")
    if not callable(phiT):
        try:
            phiT = float(phiT)
        except (TypeError, ValueError):
            raise ProblemError(f"terminal_cost={problem.terminal_cost!r} must be a number or "
                               "a callable x : (N, d) -> (N,)") from None
        if not math.isfinite(phiT):
            raise ProblemError(f"terminal_cost={problem.terminal_cost!r} must be finite")
    names = set(problem.world.part_names)
    for name, part in mov.items():
        if not isinstance(part, Moving):
            raise ProblemError(f"moving[{name!r}] must be made by femnav.moving(shape, path), "
                               f"got {type(part).__name__}")
        if name in names:
            raise ProblemError(f"moving[{name!r}]: the world already has a part of that name")
        if problem.dim != 2:
            raise ProblemError("moving parts are 2D shapes: the world must be 2D")
        part.pose(0.0), part.pose(T)  # the path answers at both ends
    return T, phiT, mov


def terminal_values(problem: Any, x: NDArray[np.float64]) -> NDArray[np.float64]:
    """φ_T at points ``x : (N, d)`` → ``(N,)``, checked finite."""
    phiT = problem.terminal_cost
    if not callable(phiT):
        return np.full(len(x), float(phiT))
    try:
        out = np.asarray(phiT(x), dtype=float)
    except Exception as exc:
        raise ProblemError(f"terminal_cost raised {type(exc).__name__}: {exc}") from exc
    if out.shape != (len(x),) or not np.all(np.isfinite(out)):
        raise ProblemError(f"terminal_cost returned shape {out.shape} (finite: "
                           f"{bool(np.all(np.isfinite(out)))}); expected finite ({len(x)},)")
    return out


def state_cost_at(problem: Any, x: NDArray[np.float64], t: float) -> NDArray[np.float64]:
    """q at points ``x : (N, d)`` and time ``t`` → ``(N,)``, finite and ≥ 0."""
    if problem.q is None or not takes_time(problem.q):
        return problem.state_cost(x)
    try:
        out = np.asarray(problem.q(x, float(t)), dtype=float)
    except Exception as exc:
        raise ProblemError(f"q(x, t={t:g}) raised {type(exc).__name__}: {exc}") from exc
    out = np.broadcast_to(out, (len(x),)) if out.ndim == 0 else out
    if out.shape != (len(x),) or not np.all(np.isfinite(out)) or np.any(out < 0):
        raise ProblemError(f"q(x, t={t:g}) must return finite values >= 0 of shape ({len(x)},)")
    return out


def covered_parts(problem: Any, x: NDArray[np.float64], t: float
                  ) -> tuple[NDArray[np.bool_], NDArray[np.float64], list[str]]:
    """Points ``x : (N, 2)`` inside a moving part at time t: ``(mask (N,), cost (N,), names)``.

    A goal wins over an obstacle where both cover a point (as for static parts);
    ``cost`` is the part's boundary cost (NaN where no part covers).
    """
    mask = np.zeros(len(x), bool)
    cost = np.full(len(x), np.nan)
    order = sorted(problem.moving.items(), key=lambda kv: kv[1].kind == "goal")
    for name, part in order:  # obstacles first, goals overwrite
        inside = part.contains(x, t)
        if inside.any():
            mask |= inside
            cost[inside] = problem.boundary_cost(name, x[inside])
    return mask, cost, [n for n, _ in order]
