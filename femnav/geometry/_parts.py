"""Named boundary parts shared by 2D and 3D worlds, and the geometry validators.

:class:`WorldParts` holds the checks, the part names and the one
goals-beat-obstacles-beat-wall rule of :meth:`~WorldParts.part_at` and the
realisation :meth:`~WorldParts.regions`; each world supplies the hooks for one
shape: its point test (``_contains``), realisation (``_realise``) and union.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from .._validate import finite, points, positive_number, vector
from ..errors import GeometryError

__all__ = ["CLASS_NAMES", "WorldParts", "set_parts"]

CLASS_NAMES = ("wall", "obstacle", "goal")


def _finite_vector(name, value, size=2):
    """``value`` as a finite float ``(size,)`` array, else :class:`GeometryError`."""
    return vector(name, value, size, GeometryError)


def _positive(name, value):
    return positive_number(name, value, GeometryError)


def _angle(name, value):
    """An angle in degrees: a finite real number, else :class:`GeometryError`."""
    return finite(name, value, error=GeometryError)


#: scale factors outside [1/MAX_SCALE, MAX_SCALE] would overflow the integer
#: coordinates of manifold3d's booleans
MAX_SCALE = 1e9


def _scale_factors(factor, d):
    """A scalar or ``(d,)`` scale factor as a ``(d,)`` array of numbers in
    ``[1/MAX_SCALE, MAX_SCALE]``, else :class:`GeometryError`."""
    try:
        arr = np.asarray(factor) if not isinstance(factor, (str, bytes)) else None
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.dtype.kind not in "iuf" or arr.ndim > 1 or arr.size not in (1, d):
        raise GeometryError(f"scale factor={factor!r} must be a positive number or "
                            f"{d} positive numbers")
    f = np.broadcast_to(arr.astype(float).reshape(-1), (d,)).copy()
    for v in f:
        _positive("scale factor", v)
        if not 1 / MAX_SCALE <= v <= MAX_SCALE:
            raise GeometryError(f"scale factor={float(v)!r} must lie in [1e-9, 1e9]")
    return f


def _tup(a):
    a = np.asarray(a, dtype=float)
    return tuple(float(v) for v in a) if a.ndim == 1 else tuple(_tup(r) for r in a)


def _check_names(kind, parts, cls):
    if parts is None:
        return {}
    if not isinstance(parts, Mapping):
        raise GeometryError(f"{kind} must be a mapping name -> {cls.__name__}, "
                            f"got {type(parts).__name__}")
    out = {}
    for name, shape in parts.items():
        if not isinstance(name, str) or not name:
            raise GeometryError(f"{kind} name {name!r} must be a non-empty string")
        if name in CLASS_NAMES and name != kind.rstrip("s"):
            raise GeometryError(f"{kind} name {name!r} is reserved; choose another name")
        if not isinstance(shape, cls):
            raise GeometryError(f"{kind}[{name!r}] must be a femnav {cls.__name__}, "
                                f"got {type(shape).__name__}")
        out[name] = shape
    return out


def set_parts(world, obstacles: dict, goals: dict) -> None:
    """Check that ``world`` (a frozen dataclass) has no name that is both an obstacle and
    a goal, then store the checked parts on it. A world may have no goal: only a problem
    with a horizon accepts it (its terminal cost is the target; see
    :func:`femnav.problem.check_horizon`)."""
    both = set(obstacles) & set(goals)
    if both:
        raise GeometryError(f"names {sorted(both)} are used for both an obstacle and a goal")
    object.__setattr__(world, "obstacles", obstacles)
    object.__setattr__(world, "goals", goals)


class WorldParts:
    """Named boundary parts of a world: checks and names shared by 2D and 3D worlds.

    Subclasses are frozen dataclasses with ``domain``, ``obstacles``, ``goals``.
    """

    def _init_parts(self, cls):
        if not isinstance(self.domain, cls):
            raise GeometryError(f"domain must be a femnav {cls.__name__} for a "
                                f"{type(self).__name__}, got {type(self.domain).__name__} "
                                "(World takes a 2D Shape, or a 3D Solid and then builds a "
                                "World3D)")
        set_parts(self, _check_names("obstacles", self.obstacles, cls),
                  _check_names("goals", self.goals, cls))

    @property
    def part_names(self):
        """All boundary part names: ``"wall"``, the obstacles', the goals'."""
        return ("wall",) + tuple(self.obstacles) + tuple(self.goals)

    def part_class(self, name):
        """``"wall"``, ``"obstacle"`` or ``"goal"`` for a part name."""
        if name == "wall":
            return "wall"
        return "obstacle" if name in self.obstacles else "goal"

    def _realise(self, shape, h):
        """``shape`` as a CrossSection (2D) or Manifold (3D) at size ``h``."""
        raise NotImplementedError  # pragma: no cover

    def _union(self, regions):
        """Union of realised regions (empty for none)."""
        raise NotImplementedError  # pragma: no cover

    def regions(self, h: float, goal_h: float | None = None) -> tuple:
        """Realise domain, obstacle union, goal union and free space.

        Parameters
        ----------
        h : float
            Chord length (2D) or facet size (3D) of curved parts.
        goal_h : float, optional
            The same on the goals (default ``h``).

        Returns
        -------
        tuple of 4 manifold3d.CrossSection (2D) or manifold3d.Manifold (3D)
        """
        dom = self._realise(self.domain, h)
        obs = self._union([self._realise(s, h) for s in self.obstacles.values()])
        gl = self._union([self._realise(s, goal_h or h) for s in self.goals.values()])
        return dom, obs, gl, dom - obs - gl

    def _contains(self, shape, x, h):
        """``(N,) bool``: points ``x : (N, dim)`` inside ``shape`` realised at ``h``
        (None: the world's default). Each world defines it."""
        raise NotImplementedError  # pragma: no cover

    def part_at(self, x, h: float | None = None) -> np.ndarray:
        """Which part each point is in: index into :attr:`part_names`, or −1 if free.

        Goals take precedence over obstacles, obstacles over the wall (index 0,
        meaning outside the domain).

        Parameters
        ----------
        x : (N, dim) or (dim,) float
        h : float, optional
            Realisation size of curved shapes where the test is not exact (2D:
            chord length, default domain size / 2000).

        Returns
        -------
        (N,) int
        """
        x = points(x, self.dim, "x", GeometryError)[0]
        out = np.where(self._contains(self.domain, x, h), -1, 0)
        names = self.part_names
        for name, s in self.obstacles.items():
            sel = np.flatnonzero(out == -1)
            out[sel[self._contains(s, x[sel], h)]] = names.index(name)
        for name, s in self.goals.items():
            out[self._contains(s, x, h)] = names.index(name)
        return out
