"""The field of a finite-horizon grid solve: V(x, t), ∇V(x, t), u*(x, t) and closed loops in time.

Between the stored time levels V is linear in t; in space each level is a
:class:`~femnav.grid.GridFieldND` on the one grid (the same multilinear log-space
evaluation, ghost nodes and wall layer of the parts that do not move). The free
nodes a moving part covers at a level hold its cost there. Rollouts
(:class:`femnav.paths.TimeFieldMethods`) locate the paths once per step, move the
parts with time, pay φ where they exit and φ_T at T.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import FemnavError
from ..field import FieldMethods
from ..paths import TimeFieldMethods, mark_hits, mark_moving
from ..problem import covered_parts, timed_parts, timed_value
from ._field import GridFieldND
from ._stencil import ghost_values

__all__ = ["GridTimeField"]


@dataclass(frozen=True, eq=False)
class GridTimeField(TimeFieldMethods, FieldMethods):
    """V(x, t) of a problem with a horizon on an ImplicitWorld (from :func:`femnav.solve` with ``dt=``).

    Attributes
    ----------
    problem : NavigationProblem
        The problem solved (with its moving parts).
    static : NavigationProblem
        The problem on the parts that do not move (each level's field's).
    origin, h : (n,) float
    free : (n_0, …) bool
        The unknowns of the grid of the static parts.
    phi_node : (total,) float
        φ at the other nodes (NaN: none).
    times : (L,) float
    levels : (L, nf) float
        V at the free nodes and every level.
    info : dict
        ``scheme``, ``dt``, ``steps``, ``unknowns``, ``sweeps``, ``bytes``, ``grid``.
    ghost, used, layer
        The ghost links and used nodes of :func:`~._stencil.grid_rows`, the wall layer
        (see :class:`GridFieldND`); None for a loaded field.
    full : (L, total) float, optional
        V at every node and level (ghost values included): a loaded field's.
    signs : (L, total) int8, optional
        The ghost signs of :attr:`full`.
    base : GridFieldND, optional
        A loaded field's level 0 (its stored world).
    rings : (L, total) bool, optional
        :meth:`covered` of every level (a loaded field's, whose moving parts are not stored).
    """

    problem: Any
    static: Any
    origin: NDArray[np.float64]
    h: NDArray[np.float64]
    free: NDArray[np.bool_]
    phi_node: NDArray[np.float64]
    times: NDArray[np.float64]
    levels: NDArray[np.float64]
    info: dict = field(default_factory=dict)
    ghost: Any = field(default=None, repr=False)
    used: Any = field(default=None, repr=False)
    layer: Any = field(default=None, repr=False)
    full: Any = field(default=None, repr=False)
    signs: Any = field(default=None, repr=False)
    base: Any = field(default=None, repr=False)
    rings: Any = field(default=None, repr=False)
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __repr__(self) -> str:
        moving = sorted(set(getattr(self.problem, "moving", None) or {})
                        | set(timed_parts(self.problem.world)))
        return (f"GridTimeField(T={self.horizon:g}, {len(self.times) - 1} steps of "
                f"{self.info.get('dt', float('nan')):g} ({self.info.get('scheme', '?')}), "
                f"grid {'x'.join(map(str, self.free.shape))}, moving={moving})")

    @property
    def dim(self) -> int:
        return self.free.ndim

    @property
    def bounds(self) -> NDArray[np.float64]:
        """``(n, 2)``: the box of the grid."""
        return self.level(0).bounds

    def contains(self, x: ArrayLike) -> Any:
        """Whether points ``x : (N, n)`` lie in the grid's static free space (a cell with a free corner)."""
        return self.level(0).contains(x)

    def full_values(self, k: int) -> tuple[NDArray[np.float64], NDArray[np.int8] | None]:
        """V at every node of level ``k`` ``(total,)`` (φ at the Dirichlet nodes, ghost
        values beyond the surfaces) and the ghost signs (None: Ψ > 0 everywhere)."""
        if self.full is not None:
            s = None if self.signs is None else np.asarray(self.signs[k], np.int8)
            return np.asarray(self.full[k], float), (s if s is not None and (s < 0).any() else None)
        free = self.free.ravel()
        V = np.where(np.isnan(self.phi_node), np.inf, self.phi_node)
        V[free] = self.levels[k]
        sign = ghost_values(V, free, self.used, self.ghost, self.lam) \
            if self.ghost is not None else None
        return V, sign

    def level(self, k: int) -> GridFieldND:
        """The spatial field of time level ``k`` (``times[k]``)."""
        fields = self._cache
        if k not in fields:
            V, sign = self.full_values(k)
            shape = self.free.shape
            if self.base is not None:
                fields[k] = replace(self.base, V=V.reshape(shape),
                                    sign=None if sign is None else sign.reshape(shape))
            else:
                fields[k] = GridFieldND(problem=self.static, origin=self.origin, h=self.h,
                                        V=V.reshape(shape), free=self.free,
                                        info={"level": k, "time": float(self.times[k])},
                                        sign=None if sign is None else sign.reshape(shape),
                                        layer=self.layer)
        return fields[k]

    # -- paths ------------------------------------------------------------
    def simulate(self, x0: ArrayLike, t0: float = 0.0, n_paths: int = 100, **kwargs: Any) -> Any:
        """Closed loops in time; see :meth:`femnav.paths.TimeFieldMethods.simulate`.

        Raises
        ------
        FemnavError
            A loaded field whose moving parts (Python callables) were not stored.
        """
        lost = self.info.get("not_stored")
        if lost:
            raise FemnavError(f"the moving parts {', '.join(lost)} were not stored in the field "
                              "file (they are Python callables): a loaded grid horizon field "
                              "answers value, gradient and control, but rollouts need them; "
                              "solve again")
        return super().simulate(x0, t0, n_paths, **kwargs)

    def _space_h(self) -> float:
        return float(np.min(self.h))

    def _locate(self, x: NDArray[np.float64]) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """``(cells (K,), fractions (K, n))`` of ``x`` in the static free space (cells −1 outside)."""
        return self.level(0).domain().locate(x)

    def _eval_located(self, k: int, loc: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        cells, frac = loc
        val = np.full(len(cells), np.nan)
        grad = np.full((len(cells), self.dim), np.nan)
        ok = np.flatnonzero(cells >= 0)
        if ok.size:
            v, g = self.level(k).evaluate_located(cells[ok], frac[ok])
            val[ok], grad[ok] = v, g
            self._v_linear(k, cells[ok], frac[ok], val, grad, ok)
        return val, grad

    def _moves(self) -> bool:
        return (self.rings is not None or bool(getattr(self.problem, "moving", None))
                or bool(timed_parts(self.problem.world)))

    def _eval_points(self, k: int, x: NDArray[np.float64]
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """V ``(N,)`` and ∇V ``(N, n)`` of level ``k`` at ``x : (N, n)``, V-linear in the
        cells a moving part covers a corner of (as the rollouts see them)."""
        lev = self.level(k)
        v, g = lev.value_and_gradient(x)
        v, g = np.array(v, float), np.array(g, float)
        _, ok, i, tt = lev._locate(x)
        rows = np.flatnonzero(ok)
        if rows.size:
            cells = np.ravel_multi_index(tuple(i[rows].T), self.free.shape)
            self._v_linear(k, cells, tt[rows], v, g, rows)
        return v, g

    def _mix(self, what: str, x: ArrayLike, t: float) -> Any:
        if what not in ("value", "gradient", "control") or not self._moves():
            return super()._mix(what, x, t)
        k, s = self._bracket(t) if what == "value" else self._grad_bracket(t)
        xa = np.asarray(x, dtype=float)
        single = xa.ndim == 1
        xa = np.atleast_2d(xa)
        v, g = self._eval_points(k, xa)
        if s > 0.0:
            v2, g2 = self._eval_points(k + 1, xa)
            v, g = (1 - s) * v + s * v2, (1 - s) * g + s * g2
        out = (v if what == "value" else g if what == "gradient"
               else self.level(k).control_from_gradient(None, g))
        return out[0] if single else out

    def covered(self, k: int) -> NDArray[np.bool_]:
        """``(total,)`` the free nodes a moving part covers at level ``k`` (they hold its cost)."""
        if self.rings is not None:
            return np.asarray(self.rings[k], bool)
        key = ("covered", k)
        if key not in self._cache:
            mask = np.zeros(self.free.size, bool)
            if getattr(self.problem, "moving", None) or timed_parts(self.problem.world):
                fi = np.flatnonzero(self.free.ravel())
                X = self.origin + np.array(np.unravel_index(fi, self.free.shape)).T * self.h
                mask[fi] = covered_parts(self.problem, X, float(self.times[k]))[0]
            self._cache[key] = mask
        return self._cache[key]

    def _v_linear(self, k, cells, frac, val, grad, rows) -> None:
        """In the cells with a corner a moving part covers at level ``k``, V and ∇V of the
        multilinear interpolant of V (not of Ψ): V jumps to the part's cost within the
        cell, where the log-space interpolant's gradient (the layer of a wall at the
        covered node, not at the part's surface) reaches λ/(distance to that node)."""
        cov = self.covered(k)
        if not cov.any():
            return
        lev = self.level(k)
        i = np.array(np.unravel_index(cells, self.free.shape)).T
        ci = lev._corner_index(i)
        hit = np.flatnonzero(cov[ci].any(axis=1))
        if hit.size == 0:
            return
        C = lev._corners
        tt = frac[hit]
        f = np.where(C[None] == 1, tt[:, None, :], 1.0 - tt[:, None, :])  # (K, 2ⁿ, n)
        Vc = lev.V.ravel()[ci[hit]]
        good = np.all(np.isfinite(Vc), axis=1)
        hit, f, Vc = hit[good], f[good], Vc[good]
        val[rows[hit]] = np.einsum("kc,kc->k", f.prod(axis=2), Vc)
        sign = np.where(C == 1, 1.0, -1.0)
        for a in range(self.dim):
            others = np.prod(np.delete(f, a, axis=2), axis=2) if self.dim > 1 else 1.0
            grad[rows[hit], a] = np.einsum("kc,kc->k", sign[None, :, a] * others, Vc) / self.h[a]

    def _exits(self, x: NDArray[np.float64], t: float, loc: Any = None
               ) -> tuple[NDArray[np.bool_], list[str]]:
        """Which points ``x : (K, n)`` have left the free space at time t, and through which part."""
        if loc is None:
            loc = self._locate(x)
        out = loc[0] < 0
        part = [""] * len(x)
        if out.any():
            dom = self.level(0).domain()
            idx = dom.classify(x[out])
            names = dom.part_names
            for j, i in zip(np.flatnonzero(out), idx):
                part[j] = names[i] if i >= 0 else "wall"
        mark_moving(self.problem, x, t, out, part)
        for name in timed_parts(self.problem.world):
            mark_hits(timed_value(self.problem, name, x, t) <= 0.0, name, out, part)
        return out, part

