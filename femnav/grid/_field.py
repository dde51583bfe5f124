"""The field of a Cartesian-grid solve in n dimensions (:func:`femnav.grid.solve_implicit`).

V is stored at every node (solved at free nodes, φ at Dirichlet nodes).
Between nodes it is evaluated like the finite-element fields: the multilinear
interpolant of Ψ, in log space (``V = m − λ log Σₖ wₖ e^{−(Vₖ − m)/λ}`` over the
cell's 2ⁿ corners, ``m = minₖ Vₖ``), and ``∇V = −λ ∇Ψ_h / Ψ_h`` of the same
interpolant: no underflow, and exact where Ψ is linear (wall layers).
Nodes just beyond a surface hold ghost values (extrapolated Ψ, possibly
negative: :attr:`GridFieldND.sign`) so that the interpolant meets the
boundary value at the surface itself rather than at the node; V there is
−λ log of a tiny number past the surface (outside the free space).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from itertools import product
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validate import points
from ..errors import ProblemError
from ..field import FieldMethods, ProblemControls
from ..paths import descend as paths_descend
from ..paths import simulate as paths_simulate
from ._domain import GridDomain
from ._eval import HAVE_NUMBA, grid_eval, grid_query, node_table

__all__ = ["GridFieldND"]

#: a point within this fraction of a cell from a grid line is on it (central differences)
NODE_TOL = 1e-9
#: batches of at least this many points are evaluated in the order of their cells
SORT_MIN = 1 << 14


@dataclass(frozen=True, eq=False)
class GridFieldND(ProblemControls, FieldMethods):
    """V on a Cartesian grid with the query interface of a NavigationField.

    Attributes
    ----------
    problem : NavigationProblem
        On an :class:`~femnav.geometry.ImplicitWorld`.
    origin : (n,) float
    h : (n,) float
        Node spacing per axis; node ``i`` is ``origin + h·i``.
    V : (n_0, …, n_{n−1}) float
    free : same shape, bool
        The unknowns (False: Dirichlet nodes, inside a part or on the box).
    info : dict
    sign : same shape, int8, optional
        −1 at ghost nodes beyond a surface whose extrapolated Ψ is negative
        (V holds ``−λ log|Ψ|`` there); None: Ψ > 0 at every node.
    layer : ((N,) float32, (N,) int8, (N,) float), optional
        Per node (flat): the smallest signed distance of the parts given by
        distances, the part (index into ``part_names``) containing the node (−1:
        none) and φ at non-free nodes: the cut cells are evaluated as
        ``Ψ_b + d(x) S(x)`` (:mod:`._grid_layer`). None: multilinear Ψ everywhere.
    """

    problem: object
    origin: np.ndarray
    h: np.ndarray
    V: np.ndarray
    free: np.ndarray
    info: dict = field(default_factory=dict)
    sign: np.ndarray | None = None
    layer: tuple | None = None

    @property
    def dim(self) -> int:
        return self.V.ndim

    @property
    def periodic(self) -> tuple:
        return self.problem.world.periodic

    @cached_property
    def _corners(self):
        return np.array(list(product((0, 1), repeat=self.dim)))  # (2ⁿ, n)

    def _locate(self, x):
        x, single = points(x, self.dim, "points")
        shape = np.array(self.V.shape)
        s = (x - self.origin) / self.h
        ok = np.all(np.isfinite(s), axis=1)
        s = np.where(np.isfinite(s), s, 0.0)
        i = np.floor(s).astype(np.int64)
        for k, per in enumerate(self.periodic):
            if per:
                s[:, k] = np.mod(s[:, k], shape[k])
                i[:, k] = np.floor(s[:, k]).astype(np.int64)
            else:
                ok &= (s[:, k] >= 0) & (s[:, k] <= shape[k] - 1)
                i[:, k] = np.clip(i[:, k], 0, shape[k] - 2)
        t = s - i
        return single, ok, i, t

    def _corner_index(self, i):
        """Flat indices ``(N, 2ⁿ)`` of the cell corners (periodic axes wrap)."""
        shape = np.array(self.V.shape)
        idx = i[:, None, :] + self._corners[None]
        for k, per in enumerate(self.periodic):
            if per:
                idx[..., k] %= shape[k]
        return np.ravel_multi_index(tuple(np.moveaxis(idx, -1, 0)), self.V.shape)

    def _eval_cells(self, i, t, want_grad=True):
        """V ``(K,)`` and ∇V ``(K, n)`` in the cells with lower corners ``i : (K, n)``
        at fractional coordinates ``t : (K, n)``; NaN in cells without a free corner.

        On an axis where the point lies on a grid line (``t`` within ``NODE_TOL`` of
        0 or 1) that component of ∇V is the central difference: the average of the
        two adjacent cells' one-sided derivatives (where both cells have one; a
        grid node of a radially symmetric field otherwise reads the forward
        difference, ~14° off in 4D). Between grid lines the multilinear gradient."""
        val, grad = self._eval_cells_onesided(i, t, want_grad)
        if not want_grad or len(t) == 0:
            return val, grad
        if not ((t < NODE_TOL) | (t > 1.0 - NODE_TOL)).any():
            return val, grad  # no point on a grid line
        shape = np.array(self.V.shape)
        for k, per in enumerate(self.periodic):
            for side, step in ((t[:, k] < NODE_TOL, -1), (t[:, k] > 1.0 - NODE_TOL, 1)):
                j = np.flatnonzero(side & np.isfinite(grad[:, k]))
                if not per:
                    j = j[(i[j, k] + step >= 0) & (i[j, k] + step <= shape[k] - 2)]
                if j.size == 0:
                    continue
                i2, t2 = i[j].copy(), t[j].copy()
                i2[:, k] += step
                t2[:, k] = 1.0 if step < 0 else 0.0
                _, g2 = self._eval_cells_onesided(i2, t2, True)
                ok = np.isfinite(g2[:, k])
                grad[j[ok], k] = 0.5 * (grad[j[ok], k] + g2[ok, k])
        return val, grad

    def _eval_cells_onesided(self, i, t, want_grad=True):
        """:meth:`_eval_cells` with the derivatives of the given cells only (compiled,
        :func:`~femnav.grid._eval.grid_eval`; the cells a surface cuts by the numpy
        formulas and the layer rule)."""
        if not HAVE_NUMBA or len(t) == 0:
            return self._eval_cells_numpy(i, t, want_grad)
        n, d = len(t), self.dim
        val = np.empty(n)
        grad = np.empty((n, d)) if want_grad else np.empty((0, d))
        cut = np.empty(n, np.bool_)
        grid_eval(*self._eval_tables, float(self.lam), np.ascontiguousarray(i, dtype=np.int64),
                  np.ascontiguousarray(t, dtype=float), want_grad, val, grad, cut)
        rows = np.flatnonzero(cut)
        if rows.size:  # the layer rule (compiled up to the user's distances)
            from ._layer import layer_cells

            j, v, g = layer_cells(self, i[rows], t[rows], want_grad)
            val[rows[j]] = v
            if want_grad:
                grad[rows[j]] = g
        return val, (grad if want_grad else None)

    @cached_property
    def _eval_tables(self):
        """The arrays :func:`~femnav.grid._eval.grid_eval` reads."""
        nt = node_table(self.V, self.free, self.sign, None if self.layer is None else self.layer[1])
        return (nt, np.array(self.V.shape, np.int64), np.array(self.periodic, np.bool_),
                np.asarray(self.h, float))

    def _eval_cells_numpy(self, i, t, want_grad=True):
        """The numpy formulas of :meth:`_eval_cells_onesided` (and the layer rule)."""
        n = len(t)
        val = np.full(n, np.nan)
        grad = np.full((n, self.dim), np.nan) if want_grad else None
        if n == 0:
            return val, grad
        ci = self._corner_index(i)
        idx = np.flatnonzero(self.free.ravel()[ci].any(axis=1))  # a cell with a free corner
        if idx.size:
            ci, tt = ci[idx], t[idx]
            C = self._corners
            # multilinear weights and their derivatives per axis
            f = np.where(C[None] == 1, tt[:, None, :], 1.0 - tt[:, None, :])  # (K, 2ⁿ, n)
            w = f.prod(axis=2)
            Vc = self.V.ravel()[ci]
            m = Vc.min(axis=1)
            e = np.exp(-(Vc - m[:, None]) / self.lam)
            if self.sign is not None:
                neg = self.sign.ravel()[ci] < 0
                es = np.where(neg, -e, e)
                # Ψ_h ≤ 0 at a free point (ghosts of several links meeting): drop the
                # negative ghosts there (the staircase value 0 of Ψ beyond the surface)
                bad = np.einsum("kc,kc->k", w, es) <= 1e-9 * np.einsum("kc,kc->k", w, e)
                e = np.where(bad[:, None] & neg, 0.0, es)
            s = np.maximum(np.einsum("kc,kc->k", w, e), 1e-300)
            val[idx] = m - self.lam * np.log(s)
            dws = None
            if want_grad:
                sign = np.where(C == 1, 1.0, -1.0)  # d f / d t per axis
                dws = []
                for k in range(self.dim):
                    others = np.prod(np.delete(f, k, axis=2), axis=2) if self.dim > 1 else 1.0
                    dw = sign[None, :, k] * others / self.h[k]
                    dws.append(dw)
                    grad[idx, k] = -self.lam * np.einsum("kc,kc->k", dw, e) / s
            if self.layer is not None:  # cut cells: Ψ_b + d(x) S(x) (see ._grid_layer)
                from ._layer import layer_values

                es = e if self.sign is None else np.where(self.sign.ravel()[ci] < 0,
                                                          -np.abs(e), np.abs(e))
                j, v, g = layer_values(self, i[idx], tt, ci, w, dws, es, m)
                val[idx[j]] = v
                if want_grad:
                    grad[idx[j]] = g
        return val, grad

    def _eval(self, x, want_grad=True):
        if not HAVE_NUMBA:
            return self._eval_located(x, want_grad)
        X, single = points(x, self.dim, "points")
        X = np.ascontiguousarray(X)
        N = len(X)
        val = np.empty(N)
        grad = np.empty((N, self.dim)) if want_grad else np.empty((0, self.dim))
        flag = np.empty(N, np.int8)
        grid_query(*self._eval_tables, self.origin_array, float(self.lam), X, want_grad,
                   NODE_TOL, N >= SORT_MIN, val, grad, flag)
        rows = np.flatnonzero(flag)  # cut cells, grid lines: the full rule
        if rows.size:
            v, g = self._eval_located(X[rows], want_grad)
            val[rows] = v
            if want_grad:
                grad[rows] = g
        if single:
            return val[0], (grad[0] if want_grad else None)
        return val, (grad if want_grad else None)

    @cached_property
    def origin_array(self) -> np.ndarray:
        """``(n,)`` float: :attr:`origin` as the compiled query reads it."""
        return np.ascontiguousarray(self.origin, dtype=float)

    def _eval_located(self, x, want_grad=True):
        """:meth:`_eval` by :meth:`_locate` and :meth:`_eval_cells` (the rows the
        compiled query flags, and without numba)."""
        single, ok, i, t = self._locate(x)
        val = np.full(len(t), np.nan)
        grad = np.full((len(t), self.dim), np.nan) if want_grad else None
        idx = np.flatnonzero(ok)
        v, g = self._eval_cells(i[idx], t[idx], want_grad)
        val[idx] = v
        if want_grad:
            grad[idx] = g
        if single:
            return val[0], (grad[0] if want_grad else None)
        return val, grad

    # -- the hooks of the path layer (femnav.field.Field) ----------------------
    order = 1

    @property
    def bounds(self) -> np.ndarray:
        """``(n, 2)``: the box of the grid ``[(lo, hi), ...]``."""
        hi = self.origin + self.h * (np.array(self.V.shape) - 1)
        return np.column_stack([self.origin, hi])

    @cached_property
    def _gain(self) -> np.ndarray:
        """``R⁻¹Gᵀ : (m, n)``."""
        GT = np.eye(self.dim) if self.G is None else np.asarray(self.G, dtype=float).T
        return np.linalg.solve(self.control_cost, GT)

    def control_from_gradient(self, x: np.ndarray | None, g: np.ndarray) -> np.ndarray:
        """``u = −R⁻¹Gᵀ g`` for ``g : (K, n)`` → ``(K, m)`` (G constant: ``x`` unused)."""
        return -(g @ self._gain.T)

    def evaluate_located(self, cells: np.ndarray, bary: np.ndarray, want_grad: bool = True,
                         smooth: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """V and ∇V in grid cells ``cells : (K,)`` (flat lower-corner index) at fractional
        coordinates ``bary : (K, n)``, as :meth:`GridDomain.locate` gives them."""
        i = np.array(np.unravel_index(cells, self.V.shape)).T
        return self._eval_cells(i, bary, want_grad)

    def compiled_tables(self) -> dict | None:
        """None: grid rollouts take the kernel's numpy steps."""
        return None

    @cached_property
    def rollout_domain(self) -> GridDomain:
        """The :class:`~femnav.grid.GridDomain` of this field (user functions at each step)."""
        return GridDomain.from_field(self)

    def domain(self) -> GridDomain:
        """The grid's free space as the rollout kernel sees it (:attr:`rollout_domain`)."""
        return self.rollout_domain

    def descend(self, x0: ArrayLike, **kwargs: Any) -> Any:
        """Gradient-flow paths of V; see :func:`femnav.paths.descend`."""
        return paths_descend(self, x0, **kwargs)

    def simulate(self, x0: ArrayLike, **kwargs: Any) -> Any:
        """Closed-loop rollouts under u*; see :func:`femnav.paths.simulate`."""
        return paths_simulate(self, x0, **kwargs)

    # -- the user's calls ------------------------------------------------------
    def contains(self, x: ArrayLike) -> Any:
        """True where V is defined: the point's cell has a free corner, ``(N,)``."""
        v, _ = self._eval(x, want_grad=False)
        return np.isfinite(v)

    def value(self, x: ArrayLike) -> Any:
        """V at ``x : (N, n)`` → ``(N,)`` (NaN outside)."""
        return self._eval(x, want_grad=False)[0]

    def gradient(self, x: ArrayLike, *, smooth: bool = True, scaled: bool = False) -> Any:
        """∇V at ``x : (N, n)`` → ``(N, n)`` (``smooth`` and ``scaled`` have no effect:
        the multilinear Ψ's gradient, in the grid's coordinates)."""
        return self._eval(x)[1]

    def value_and_gradient(self, x: ArrayLike, *, scaled: bool = False) -> tuple[Any, Any]:
        """V ``(N,)`` and ∇V ``(N, n)`` at ``x : (N, n)``, locating the points once."""
        return self._eval(x)

    def control(self, x: ArrayLike, *, scaled: bool = False) -> Any:
        """``u* = −R⁻¹Gᵀ∇V`` (G the problem's constant control matrix, else I):
        ``(N, n)`` → ``(N, m)``."""
        if callable(self.G):
            raise ProblemError("grid fields support a constant control matrix G only")
        g = self.gradient(x)
        return self.control_from_gradient(None, np.atleast_2d(g)).reshape(
            np.shape(g)[:-1] + (len(self.control_cost),))
