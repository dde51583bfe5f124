"""The field of a finite-horizon problem: V(x, t), ∇V(x, t), u*(x, t) and closed loops in time.

Between the stored time levels V is linear in t; in space each level is a P1
:class:`~femnav.fem.NavigationField` on the shared mesh (the same evaluation,
locator and caches). Rollouts move the parts with time, pay φ where they exit
(static or moving part) and φ_T at T (:class:`femnav.paths.TimeFieldMethods`, shared
with the grid route's time field).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..field import FieldMethods
from ..paths import TimeFieldMethods, TimeRollouts, mark_moving
from ..problem import NavigationProblem, takes_time
from ._field import NavigationField

__all__ = ["TimeField", "TimeRollouts"]

def _stationary(problem: NavigationProblem) -> NavigationProblem:
    """The problem without its moving parts and time-dependent q, for the per-level
    spatial evaluation (the horizon kept: a goal-less world needs one)."""
    q = problem.q if problem.q is not None and not takes_time(problem.q) else None
    return replace(problem, costs={k: v for k, v in problem.costs.items() if k not in problem.moving},
                   q=q, moving={})


@dataclass(frozen=True, eq=False)
class TimeField(TimeFieldMethods, FieldMethods):
    """V(x, t) of a problem with a horizon (from :func:`femnav.solve` with ``dt=``).

    Attributes
    ----------
    problem : NavigationProblem
    wmesh : WorldMesh
    basis : skfem basis (P1)
    times : (L,) float
        0 = t₀ < … < t_{L−1} = T.
    levels : (L, n) float
        V at every node and level.
    info : dict
        ``scheme``, ``dt``, ``steps``, ``unknowns``, ``sweeps``, ``bytes`` (of the levels).
    base : NavigationField, optional
        The spatial field of level 0 (a loaded field's); default built from ``problem``.
    rings : (L, n) bool, optional
        :meth:`moving_ring` of every level (a loaded field's, whose moving parts
        are not stored); default computed from ``problem.moving``.
    """

    problem: NavigationProblem
    wmesh: Any
    basis: Any
    times: NDArray[np.float64]
    levels: NDArray[np.float64]
    info: dict = field(default_factory=dict)
    base: Any = field(default=None, repr=False)
    rings: Any = field(default=None, repr=False)
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def bounds(self) -> NDArray[np.float64]:
        """``(2, d)`` the bounding box of the mesh."""
        return self.level(0).bounds

    def contains(self, x: ArrayLike) -> Any:
        """Whether points ``x : (N, d)`` lie in the meshed (static) free space."""
        return self.level(0).contains(x)

    @property
    def dim(self) -> int:
        return int(self.basis.doflocs.shape[0])

    def __repr__(self) -> str:
        moving = sorted(getattr(self.problem, "moving", None) or {})
        return (f"TimeField(T={self.horizon:g}, {len(self.times) - 1} steps of "
                f"{self.info.get('dt', float('nan')):g} ({self.info.get('scheme', '?')}), "
                f"{self.levels.shape[1]} nodes, moving={moving})")

    @property
    def base_field(self) -> NavigationField:
        """The spatial field of level 0 without the moving parts' blend (what each level's
        field is made from, :meth:`level`)."""
        self.level(0)
        return self._cache["base"]

    def level(self, k: int) -> NavigationField:
        """The spatial field of time level ``k`` (``times[k]``)."""
        fields = self._cache
        if "base" not in fields and self.base is not None:
            fields["base"] = self.base  # a loaded field's level 0 (its problem is stored)
        if "base" not in fields:
            fields["base"] = NavigationField(problem=_stationary(self.problem), wmesh=self.wmesh,
                                             basis=self.basis, V=self.levels[0],
                                             G=self.problem.G)
        if k not in fields:
            base = fields["base"]
            f = base.with_values(self.levels[k])
            if getattr(self.problem, "moving", None) or self.rings is not None:
                # next to the nodes a moving part covers at this level V jumps to the part's
                # cost within a cell, where log-space interpolation (exact only for the
                # layer a wall carries) gives unbounded gradients: V-linear there
                theta = np.array(base.vertex_blend, dtype=float)
                near = self.moving_ring(k)
                if near.any():
                    theta[near[:len(theta)]] = 1.0
                    f = replace(f, blend=theta, rates=base.vertex_rates)  # the layer rule kept
            fields[k] = f
        return fields[k]

    def moving_ring(self, k: int) -> NDArray[np.bool_]:
        """``(n,)`` the nodes covered by a moving part at level ``k`` and their 1-ring
        (evaluated V-linear there: V jumps to the part's cost within a cell)."""
        from ..problem import covered_parts

        if self.rings is not None:
            return np.asarray(self.rings[k], bool)
        if not getattr(self.problem, "moving", None):
            return np.zeros(self.levels.shape[1], bool)
        x = self.basis.doflocs.T
        mask = covered_parts(self.problem, x, float(self.times[k]))[0]
        if not mask.any():
            return mask
        t = self.wmesh.mesh.t.T
        hit = mask[t].any(axis=1)
        ring = np.zeros(len(x), bool)
        ring[t[hit].ravel()] = True
        return ring

    # -- paths ------------------------------------------------------------
    def _space_h(self) -> float:
        return float(self.level(0).domain().h)

    def _locate(self, x: NDArray[np.float64]) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """``(cells (K,), bary (K, d+1))`` of ``x`` in the mesh (cells −1 outside): one
        location per rollout step for every level and the exit test."""
        return self.level(0).locator.locate(x)

    def _eval_located(self, k: int, loc: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        cells, bary = loc
        val = np.full(len(cells), np.nan)
        grad = np.full((len(cells), self.dim), np.nan)
        ok = cells >= 0
        if ok.any():
            v, g = self.level(k).evaluate_located(cells[ok], bary[ok])
            val[ok], grad[ok] = v, g
        return val, grad

    def _exits(self, x: NDArray[np.float64], t: float, loc: Any = None
               ) -> tuple[NDArray[np.bool_], list[str]]:
        """Which points ``x : (K, d)`` have left the free space at time t, and through which part."""
        out = (self._locate(x) if loc is None else loc)[0] < 0
        part = [""] * len(x)
        names = self.problem.world.part_names
        if out.any():
            idx = self.problem.world.part_at(x[out])
            for j, i in zip(np.flatnonzero(out), idx):
                part[j] = names[i] if i >= 0 else "wall"
        mark_moving(self.problem, x, t, out, part)
        return out, part

