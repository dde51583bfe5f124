"""Worlds given by the user's own functions, in any dimension up to 6.

An :class:`ImplicitWorld` is a box ``bounds`` (some axes periodic) with named
obstacles and goals, each a vectorised function ``f(X : (N, n)) -> (N,)``: a
signed distance (float, negative inside) or a predicate (bool, True inside) —
the way motion-planning libraries take a "state validity checker". The box's
faces (non-periodic axes) are the part ``"wall"``. Nothing is meshed: femnav
solves on a Cartesian grid (:func:`femnav.grid.solve_implicit`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from collections.abc import Mapping

import numpy as np

from ..errors import GeometryError
from ._frame import MapFrame
from ._parts import set_parts

__all__ = ["ImplicitWorld", "MAX_DIM"]

MAX_DIM = 6


def _check_parts(kind, parts):
    if not isinstance(parts, Mapping):
        raise GeometryError(f"{kind} must be a mapping name -> function, got {parts!r}")
    out = {}
    for name, f in parts.items():
        if not isinstance(name, str) or not name or name == "wall":
            raise GeometryError(f"{kind}: part name {name!r} must be a non-empty str other "
                                "than 'wall'")
        if not callable(f):
            raise GeometryError(f"{kind}[{name!r}] must be a callable X (N, n) -> (N,), "
                                f"got {f!r}")
        out[name] = f
    return out


@dataclass(frozen=True, eq=False)
class ImplicitWorld:
    """A box with obstacles and goals given by functions.

    Parameters
    ----------
    bounds : sequence of (lo, hi)
        One interval per axis, ``n = len(bounds)`` in 1…6.
    periodic : sequence of bool, optional
        Axes identified at lo and hi (angles); default none.
    obstacles, goals : dict of str to callable
        ``f(X : (N, n)) -> (N,)``: float (a signed distance, < 0 inside) or bool
        (True inside). At least one goal.
    lower_bounds : sequence of str, optional
        Obstacles whose function is guaranteed to be at most the (Euclidean, in
        these coordinates) distance to their surface from outside, e.g. a
        workspace clearance divided by a Lipschitz constant of the map to the
        workspace. Closed-loop steps near them are limited with the function as
        it is, a distance that no step of the limits can jump past; otherwise
        (default) with the first-order distance ``f/|∇f|``, which a strongly curved
        surface can make larger than the true one. Exits, the Brownian bridge
        and the field use ``f/|∇f|`` either way.
    frame : MapFrame, optional
        The raster map the world was built from (``fn.load_map(..., route="grid")``).
    costs : dict of str to float, optional
        Boundary costs the world suggests for some parts (a map's ``"unknown"``);
        a :class:`~femnav.NavigationProblem` uses them where its own do not name the part.

    Raises
    ------
    GeometryError
        Bad bounds, names or functions.
    """

    bounds: tuple
    periodic: tuple = None
    obstacles: Mapping = field(default_factory=dict)
    goals: Mapping = field(default_factory=dict)
    lower_bounds: tuple = ()
    frame: object = None
    costs: Mapping = field(default_factory=dict)

    def __post_init__(self):
        try:
            b = np.asarray(self.bounds, dtype=float)
        except (TypeError, ValueError):
            raise GeometryError(f"bounds={self.bounds!r} must be a sequence of (lo, hi)") from None
        if b.ndim != 2 or b.shape[1] != 2 or not 1 <= len(b) <= MAX_DIM:
            raise GeometryError(f"bounds must be 1 to {MAX_DIM} pairs (lo, hi), got shape "
                                f"{b.shape}")
        if not np.all(np.isfinite(b)) or np.any(b[:, 1] <= b[:, 0]):
            raise GeometryError(f"bounds={b.tolist()} must be finite with lo < hi on every axis")
        per = (False,) * len(b) if self.periodic is None else tuple(self.periodic)
        if len(per) != len(b) or not all(isinstance(p, (bool, np.bool_)) for p in per):
            raise GeometryError(f"periodic={self.periodic!r} must be {len(b)} booleans")
        object.__setattr__(self, "bounds", tuple(map(tuple, b.tolist())))
        object.__setattr__(self, "periodic", tuple(bool(p) for p in per))
        set_parts(self, _check_parts("obstacles", self.obstacles),
                  _check_parts("goals", self.goals))
        lb = (self.lower_bounds,) if isinstance(self.lower_bounds, str) else self.lower_bounds
        try:
            lb = tuple(lb)
        except TypeError:
            raise GeometryError(f"lower_bounds={self.lower_bounds!r} must be a sequence of "
                                "obstacle names") from None
        bad = [n for n in lb if n not in self.obstacles]
        if bad:
            raise GeometryError(f"lower_bounds: {bad[0]!r} is not an obstacle; accepted: "
                                f"{tuple(self.obstacles)}")
        object.__setattr__(self, "lower_bounds", lb)
        if self.frame is not None and not isinstance(self.frame, MapFrame):
            raise GeometryError(f"frame must be a femnav MapFrame or None, got "
                                f"{type(self.frame).__name__}")
        if not isinstance(self.costs, Mapping) or any(k not in self.part_names
                                                      for k in self.costs):
            raise GeometryError(f"costs={self.costs!r} must map part names of this world "
                                "to costs")
        object.__setattr__(self, "costs", dict(self.costs))

    @property
    def dim(self) -> int:
        return len(self.bounds)

    @property
    def scale(self) -> float:
        """Diagonal of the box."""
        b = np.asarray(self.bounds)
        return float(np.linalg.norm(b[:, 1] - b[:, 0]))

    def wrap(self, X: np.ndarray) -> np.ndarray:
        """``X : (N, n)`` with the periodic coordinates taken into their interval, in place."""
        b = np.asarray(self.bounds)
        for k, per in enumerate(self.periodic):
            if per:
                X[:, k] = b[k, 0] + np.mod(X[:, k] - b[k, 0], b[k, 1] - b[k, 0])
        return X

    @property
    def part_names(self) -> tuple:
        """``"wall"`` (when an axis is not periodic), the obstacles', the goals'."""
        wall = ("wall",) if not all(self.periodic) else ()
        return wall + tuple(self.obstacles) + tuple(self.goals)

    def part_class(self, name: str) -> str:
        if name == "wall":
            return "wall"
        return "obstacle" if name in self.obstacles else "goal"

    def _call(self, name, X):
        """The part's function at ``X : (N, n)``, checked: ``(N,)`` bool or finite float."""
        f = {**self.obstacles, **self.goals}[name]
        try:
            out = np.asarray(f(X))
        except Exception as exc:
            raise GeometryError(f"part {name!r}: its function raised {type(exc).__name__}: "
                                f"{exc}") from exc
        if out.shape != (len(X),):
            raise GeometryError(f"part {name!r}: its function returned shape {out.shape}, "
                                f"expected ({len(X)},)")
        if out.dtype != bool:
            out = out.astype(float)
            if not np.all(np.isfinite(out)):
                raise GeometryError(f"part {name!r}: its function returned NaN or inf")
        return out

    def evaluate(self, name: str, X: np.ndarray) -> np.ndarray:
        """The part's function at ``X : (N, n)`` → ``(N,)`` float: the signed
        distance, or −1 / +1 for a predicate's inside / outside."""
        out = self._call(name, X)
        return np.where(out, -1.0, 1.0) if out.dtype == bool else out

    def distance(self, name: str, X: np.ndarray) -> np.ndarray | None:
        """The part's signed distance at ``X : (N, n)`` → ``(N,)``, or None when the
        part is given by a predicate (no distance known)."""
        out = self._call(name, X)
        return None if out.dtype == bool else out

    def inside(self, X: np.ndarray, chunk: int = 1 << 18) -> dict:
        """``{part: (N,) bool}``: which points each obstacle / goal contains."""
        X = np.asarray(X, dtype=float)
        out = {n: np.zeros(len(X), bool) for n in (*self.obstacles, *self.goals)}
        for s in range(0, len(X), chunk):
            for n in out:
                out[n][s:s + chunk] = self.evaluate(n, X[s:s + chunk]) <= 0.0
        return out

    def part_at(self, X: np.ndarray) -> np.ndarray:
        """Index into :attr:`part_names` of the part containing each point ``(N,)``
        (an obstacle first, then a goal; the wall outside the box), −1 in free space."""
        X = np.asarray(X, dtype=float)
        out = np.full(len(X), -1)
        names = self.part_names
        b = np.asarray(self.bounds)
        outside = np.zeros(len(X), bool)
        for k, per in enumerate(self.periodic):
            if not per:
                outside |= (X[:, k] <= b[k, 0]) | (X[:, k] >= b[k, 1])
        ins = self.inside(X)
        for n in reversed((*self.obstacles, *self.goals)):
            out[ins[n]] = names.index(n)
        if "wall" in names:
            out[outside] = names.index("wall")
        return out
