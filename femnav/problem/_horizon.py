"""Finite horizons: moving parts, a terminal cost and a state cost that may depend on time.

Over a horizon T the desirability ``Ψ(x, t) = exp(−V(x, t)/λ)`` solves the linear
backward equation

    −∂Ψ/∂t = −(q(x, t)/λ) Ψ + f·∇Ψ + ½ Tr(Σ ∇²Ψ)   in the free space at time t,
    Ψ(x, T) = exp(−φ_T(x)/λ),   Ψ = exp(−φ/λ) on the parts as they are at time t,

(matched noise, as for the first-exit problem). A :class:`NavigationProblem` with
``horizon=T`` states it; this module holds what it adds: :class:`Moving` parts
(a shape built at the origin, moved along ``path(t) → (x, y)`` or ``(x, y, θ)``; a 3D
solid along ``(x, y, z)`` or ``(x, y, z, θ)``),
the terminal cost and the time-dependent state cost.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import GeometryError, ProblemError
from ..geometry import ImplicitWorld, Shape, Solid, inside_contours

__all__ = [
    "Moving",
    "check_horizon",
    "covered_parts",
    "moving",
    "state_cost_at",
    "takes_time",
    "terminal_values",
    "timed_parts",
    "timed_value",
]


@dataclass(frozen=True, eq=False)
class Moving:
    """A part that moves: ``shape`` (built about the origin) carried along ``path``.

    Parameters
    ----------
    shape : Shape or Solid
        The part at ``path = 0``: a 2D :class:`~femnav.geometry.Shape`, or a 3D
        :class:`~femnav.geometry.Solid` for a 3D world.
    path : callable
        ``path(t : float)`` → where the shape is at time t: ``(x, y)`` or
        ``(x, y, θ)`` in 2D, ``(x, y, z)`` or ``(x, y, z, θ)`` in 3D (θ in radians,
        about the shape's origin; in 3D about its z axis).
    kind : {"obstacle", "goal"}
        The class of the part (its default cost, :data:`~femnav.problem.DEFAULT_COSTS`).
    """

    shape: Shape | Solid
    path: Callable[[float], Any]
    kind: str = "obstacle"
    _polys: list = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.shape, (Shape, Solid)):
            raise ProblemError("moving: shape must be a femnav Shape (2D) or Solid (3D), got "
                               f"{type(self.shape).__name__}")
        if not callable(self.path):
            raise ProblemError(f"moving: path must be a callable t -> (x, y) or (x, y, theta) "
                               f"(3D: (x, y, z) or (x, y, z, theta)), got {self.path!r}")
        if self.kind not in ("obstacle", "goal"):
            raise ProblemError(f"moving: kind={self.kind!r} must be 'obstacle' or 'goal'")
        if isinstance(self.shape, Shape):
            b = self.shape.bounds()
            size = max(b[2] - b[0], b[3] - b[1])
            object.__setattr__(self, "_polys", self.shape.section(size / 400).to_polygons())

    @property
    def dim(self) -> int:
        """2 for a Shape, 3 for a Solid."""
        return 2 if isinstance(self.shape, Shape) else 3

    def pose(self, t: float) -> tuple[NDArray[np.float64], float]:
        """``(centre (d,), θ)`` of the part at time ``t``; checked finite, of length d or
        d + 1."""
        d = self.dim
        try:
            p = np.asarray(self.path(float(t)), dtype=float).ravel()
        except Exception as exc:
            raise ProblemError(f"moving: path({t:g}) raised {type(exc).__name__}: {exc}") from exc
        if p.shape not in ((d,), (d + 1,)) or not np.all(np.isfinite(p)):
            want = "(x, y) or (x, y, theta)" if d == 2 else "(x, y, z) or (x, y, z, theta)"
            raise ProblemError(f"moving: path({t:g}) returned {p.tolist()}; expected finite "
                               f"{want}")
        return p[:d], float(p[d]) if len(p) == d + 1 else 0.0

    def contains(self, x: ArrayLike, t: float) -> NDArray[np.bool_]:
        """``(N,)`` whether points ``x : (N, d)`` lie inside the part at time ``t``."""
        d = self.dim
        x = np.asarray(x, dtype=float).reshape(-1, d)
        c, th = self.pose(t)
        co, si = math.cos(th), math.sin(th)
        R = np.eye(d)
        R[:2, :2] = [[co, -si], [si, co]]
        local = (x - c) @ R  # R(θ)ᵀ (x − c)
        if d == 3:
            return np.asarray(self.shape.contains(local), bool)
        return inside_contours(local, self._polys)


def moving(shape: Shape | Solid, path: Callable[[float], Any], *, kind: str = "obstacle"
           ) -> Moving:
    """A moving obstacle (or goal) for a problem with a horizon.

    Parameters
    ----------
    shape : Shape or Solid
        Built about the origin (a Solid for a 3D world).
    path : callable
        ``t -> (x, y)`` or ``(x, y, θ)``; 3D ``(x, y, z)`` or ``(x, y, z, θ)`` (θ about z).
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


def timed_parts(world: Any) -> dict[str, tuple[Callable[..., Any], str]]:
    """The parts of an ImplicitWorld given as callables of ``(X, t)``: ``{name: (f, kind)}``
    (``kind`` "obstacle" or "goal"); empty for other worlds."""
    out: dict[str, tuple[Callable[..., Any], str]] = {}
    if not isinstance(world, ImplicitWorld):
        return out
    for kind, parts in (("obstacle", world.obstacles), ("goal", world.goals)):
        for name, f in parts.items():
            if takes_time(f):
                out[name] = (f, kind)
    return out


def check_horizon(problem: Any) -> tuple[float | None, Any, dict]:
    """Validated ``(horizon, terminal_cost, moving)`` of a problem (raises ProblemError)."""
    T, phiT, mov = problem.horizon, problem.terminal_cost, dict(problem.moving or {})
    timed = timed_parts(problem.world)
    if T is None:
        goals = getattr(problem.world, "goals", None)
        if isinstance(goals, Mapping) and not goals:
            raise GeometryError(
                f"goals is empty: a {type(problem.world).__name__} needs at least one goal "
                "region for a first-exit problem; add a goal, or give the problem a horizon "
                "(horizon=T, terminal_cost=φ_T: the terminal cost is then the target)")
        if timed:
            name = next(iter(timed))
            raise ProblemError(f"{timed[name][1]}s[{name!r}] takes (X, t): a part that moves "
                               "with time needs a problem with horizon=T and terminal_cost=...")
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
        if problem.dim != part.dim:
            raise ProblemError(f"moving[{name!r}] is a {part.dim}D part (a "
                               f"{type(part.shape).__name__}) in a {problem.dim}D world: use a "
                               f"{'Shape' if problem.dim == 2 else 'Solid'}")
        part.pose(0.0), part.pose(T)  # the path answers at both ends
    if timed:
        if mov:
            name, (_, kind) = next(iter(timed.items()))
            raise ProblemError(f"{kind}s[{name!r}] takes (X, t) and moving= is given: give "
                               "the time-dependent parts one way, as callables of (X, t) or "
                               "as femnav.moving parts")
        b = np.asarray(problem.world.bounds, float)
        corners = np.array(np.meshgrid(*b, indexing="ij")).reshape(len(b), -1).T
        probe = np.vstack([b.mean(axis=1)[None], corners])  # the box's centre and corners
        for name in timed:
            timed_value(problem, name, probe, 0.0), timed_value(problem, name, probe, T)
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


def timed_value(problem: Any, name: str, x: NDArray[np.float64], t: float) -> NDArray[np.float64]:
    """The function of a time-dependent part ``name`` at ``x : (N, n)`` and time ``t`` →
    ``(N,)`` float (a signed distance, or −1 / +1 inside / outside for a predicate), checked."""
    f, kind = timed_parts(problem.world)[name]
    try:
        out = np.asarray(f(x, float(t)))
    except Exception as exc:
        raise ProblemError(f"{kind}s[{name!r}](X, t={t:g}) raised {type(exc).__name__}: "
                           f"{exc}") from exc
    if out.shape != (len(x),):
        raise ProblemError(f"{kind}s[{name!r}](X, t={t:g}) returned shape {out.shape}, "
                           f"expected ({len(x)},)")
    if out.dtype == bool:
        return np.where(out, -1.0, 1.0)
    out = out.astype(float)
    if not np.all(np.isfinite(out)):
        raise ProblemError(f"{kind}s[{name!r}](X, t={t:g}) returned NaN or inf")
    return out


def covered_parts(problem: Any, x: NDArray[np.float64], t: float
                  ) -> tuple[NDArray[np.bool_], NDArray[np.float64], list[str]]:
    """Points ``x : (N, d)`` inside a moving part at time t: ``(mask (N,), cost (N,), names)``.

    The moving parts are ``problem.moving`` (:func:`moving`) and an ImplicitWorld's
    parts given as callables of ``(X, t)`` (:func:`timed_parts`). A goal wins over an
    obstacle where both cover a point (as for static parts); ``cost`` is the part's
    boundary cost (NaN where no part covers).
    """
    mask = np.zeros(len(x), bool)
    cost = np.full(len(x), np.nan)
    parts = [(name, part.kind, part) for name, part in problem.moving.items()]
    parts += [(name, kind, None) for name, (_, kind) in timed_parts(problem.world).items()]
    parts.sort(key=lambda p: p[1] == "goal")
    for name, _, part in parts:  # obstacles first, goals overwrite
        inside = (part.contains(x, t) if part is not None
                  else timed_value(problem, name, x, t) <= 0.0)
        if inside.any():
            mask |= inside
            cost[inside] = problem.boundary_cost(name, x[inside])
    return mask, cost, [p[0] for p in parts]
