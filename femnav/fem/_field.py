"""The :class:`NavigationField`: V, Ψ, ∇V and the optimal control anywhere.

Points cross this API as ``(N, d)`` arrays; a single ``(d,)`` point gives a
scalar / ``(d,)`` back. Points outside the meshed free space (and NaN or inf
points) give NaN and ``contains`` False; they never raise.

Everything a query needs is built once per field and cached: the point
locator, the recovered nodal gradient and the interpolation tables, and
``R⁻¹Gᵀ``. One P1 point is located and evaluated in one compiled call
(``_one_point``) so that ``control(x)`` costs about 10 µs; one P2 point about 100 µs.

The module is over 450 lines on purpose: it is the one query object of the
package (value, gradient, control, contains, goals, control matrices); its pieces
live beside it (``_field_tables``: the compiled tables and the compiled P1 pass;
``_vertex_tables``: per-vertex gradients, blend and rates; ``_p1_eval``: the numpy
P1 evaluation; ``_layer_eval``: P1 between nodes on screened / drifted problems, in
wall cells and at curved walls; ``_logspace``: Ψ_h in log space; ``_p2``:
isoparametric P2 evaluation; ``_locate``; ``_recover``).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from .._simplex import lambda_gradients
from .._validate import MATCHED_NOISE_TOL, matched_noise_residual
from .._validate import points as _points
from .._validate import spd as _spd
from ..errors import FemnavWarning, ProblemError
from ..field import FieldMethods, log_p1_one
from ..mesh import WorldMesh
from ..paths import descend as paths_descend
from ..paths import simulate as paths_simulate
from ._field_tables import CompiledTables
from ._domain import RolloutDomain
from ._locate import PointLocator, facet_neighbours
from ._one_point import p1_one
from ._p1_eval import bare_cells, eval_p1_numpy
from ._p2 import P2_EDGES, eval_p2
from ._vertex_tables import (psi_gradient, recovered_v_gradient, vertex_blend, vertex_rates,
                             wall_vertices)

if TYPE_CHECKING:
    from collections.abc import Callable

    import skfem

    from ..problem import NavigationProblem

__all__ = ["NavigationField"]

_F64 = np.dtype(np.float64)


def _plain_point(x: Any, d: int) -> bool:
    """Whether ``x`` is already one C-contiguous float64 ``(d,)`` point (the
    one-point calls then skip :func:`~femnav._validate.points`'s checks and copy)."""
    return (type(x) is np.ndarray and x.shape == (d,) and x.dtype == _F64
            and x.flags.c_contiguous)

#: batches of at least this many points are located and evaluated in the locator's
#: tile order (:meth:`PointLocator.spatial_order`; `tests/benchmarks/field_api_speed.py`)
_SORT_MIN = 1 << 15

# caches that do not depend on the control matrix: shared by with_control_matrix
_SHARED = ("locator", "nodal_gradient", "psi_gradient", "vertex_blend", "_t", "_cell_dofs", "_lambda_grad",
           "_curved", "rollout_domain", "_layer", "_bare", "_walls", "_layer_tables", "_one_args", "_p1_tables",
           "_p1_value_tables",
           "_p1_plain")

# caches that do not depend on V (nor on the boundary costs): shared by with_values
_V_FREE = ("bounds", "locator", "vertex_blend", "_t", "_cell_dofs", "_lambda_grad", "_curved", "rollout_domain",
           "_walls")


@dataclass(frozen=True, eq=False)
class NavigationField(CompiledTables, FieldMethods):
    """Solution of a navigation problem on a mesh.

    Attributes
    ----------
    problem : NavigationProblem
    wmesh : WorldMesh
    basis : skfem.CellBasis
    V : (n_dofs,) float
        The value (cost-to-go) at the DOFs; finite everywhere.
    info : dict
        Solver, iterations, residual, sweeps, timing (seconds per stage), mesh stats.
    G : None, (d, m) float or callable
        Control matrix of ``dx = (f + G u) dt + ...``: ``None`` is the identity,
        a callable maps ``x : (N, d)`` to ``(N, d, m)``. Set it with
        :meth:`with_control_matrix`.
    R : None or (m, m) float
        Control cost; ``None`` takes ``problem.control_cost``.
    blend : None or (n_vertices,) float
        The per-vertex blend of :attr:`vertex_blend` when it cannot be computed
        from the problem (a loaded field, whose drift and q are not stored).
    rates : None or (n_vertices, 1 + d) float
        The state cost q and the drift f at the vertices (:attr:`vertex_rates`)
        when they cannot be computed from the problem (a loaded field).
    wall_layer_eval : bool
        P1: evaluate V (and, in cells on a wall or obstacle, ∇V) between the nodes
        by the per-cell layer rule and the curved-wall shift (:mod:`._layer_eval`;
        see :meth:`with_wall_layer_eval`). On by default; a saved field stores
        what the rule needs (:attr:`vertex_rates`, the curves), so a loaded one
        answers the same.
    """

    problem: NavigationProblem
    wmesh: WorldMesh
    basis: object
    V: np.ndarray
    info: dict = field(default_factory=dict)
    G: object = None
    R: object = None
    blend: np.ndarray | None = field(default=None, repr=False)
    rates: np.ndarray | None = field(default=None, repr=False)
    wall_layer_eval: bool = field(default=True, repr=False)

    # -- basic properties -------------------------------------------------
    @property
    def mesh(self) -> skfem.Mesh:
        """The scikit-fem mesh (``wmesh.mesh``)."""
        return self.wmesh.mesh

    @property
    def order(self) -> int:
        return int(self.basis.elem.maxdeg)

    @property
    def dim(self) -> int:
        return self.mesh.dim()

    @property
    def lam(self) -> float:
        return self.problem.lam

    @property
    def psi(self) -> np.ndarray:
        """Ψ = exp(−V/λ) at the DOFs (may underflow to 0 where V/λ > 745)."""
        return np.exp(-self.V / self.lam)

    @property
    def control_cost(self) -> np.ndarray:
        """R ``(m, m)``: the field's own, else the problem's."""
        return self.problem.control_cost if self.R is None else self.R

    # -- derived, built once ----------------------------------------------
    @cached_property
    def locator(self) -> PointLocator:
        """The :class:`~femnav.fem.PointLocator` of the (straight-sided) mesh."""
        wm = self.wmesh
        nbr = facet_neighbours(wm.t2f, wm.f2t, self.mesh.elem.refdom.facets)
        return PointLocator(self.mesh.p.T, self.mesh.t.T, neighbours=nbr)

    @cached_property
    def rollout_domain(self) -> RolloutDomain:
        """Boundary distances and parts at the vertices (see :mod:`femnav.paths`)."""
        return RolloutDomain.from_mesh(self.wmesh, self.problem.world, self.locator)

    @cached_property
    def nodal_gradient(self) -> np.ndarray:
        """Recovered continuous ∇V at the mesh vertices, ``(n_vertices, d)``
        (:func:`~femnav.fem._vertex_tables.recovered_v_gradient`: patch recovery of V,
        without the layer rule's wall cells and the bare cells where a vertex has others)."""
        rule, nv = self._layer, self.mesh.nvertices
        live = np.isfinite(self._lambda_grad[:, 0, 0])  # zero-area simplices carry no data
        # bare cells (V = φ at every vertex: ∇V_h = 0) out of the patches too: they set the
        # recovery of a vertex whose other cells are the rule's wall cells to 0, and with
        # it u* in the bare cell itself
        skip = self._bare if rule is None else (rule.wall | self._bare)
        return recovered_v_gradient(self.mesh.p.T[:nv], self._t, self.V[:nv], live,
                                    skip if skip.any() else None)

    @cached_property
    def psi_gradient(self) -> np.ndarray:
        """``−λ ∇Ψ_rec / Ψ`` at the mesh vertices ``(n_vertices, d)``
        (:func:`~femnav.fem._vertex_tables.psi_gradient`)."""
        nv = self.mesh.nvertices
        live = np.isfinite(self._lambda_grad[:, 0, 0])
        return psi_gradient(self.mesh.p.T[:nv], self._t[live], self.V[:nv], self.lam)

    @cached_property
    def vertex_blend(self) -> np.ndarray:
        """``(n_vertices,)`` in [0, 1]: how far V, rather than Ψ, is linear near a vertex
        (:attr:`blend` when given, as by a loaded field; else
        :func:`~femnav.fem._vertex_tables.vertex_blend`)."""
        if self.blend is not None:
            return np.asarray(self.blend, dtype=float)
        nv = self.mesh.nvertices
        if type(self).nodal_gradient is not NavigationField.nodal_gradient:
            return np.ones(nv)  # own (e.g. periodic) recovery: the V interpolant
        return vertex_blend(self.problem, self.mesh.p.T[:nv], self._t)

    @cached_property
    def vertex_rates(self) -> np.ndarray | None:
        """``(n_vertices, 1 + d)``: q (α included) and the drift f at the vertices, the
        layer rule's exponents (:attr:`rates` when given, as by a loaded field; else
        :func:`~femnav.fem._vertex_tables.vertex_rates`); None for Laplace without drift."""
        if self.rates is not None:
            return np.asarray(self.rates, dtype=float)
        if self.blend is not None:  # loaded from a file without them (femnav 0.2)
            return None
        return vertex_rates(self.problem, self.mesh.p.T[:self.mesh.nvertices])

    @cached_property
    def wall_vertices(self) -> np.ndarray:
        """``(n_vertices,) bool``: the vertices on a wall or obstacle (not a goal)."""
        return wall_vertices(self.wmesh)

    @cached_property
    def _bare(self) -> np.ndarray:
        """``(n_cells,) bool``: cells with no free vertex (:func:`~femnav.fem._p1_eval.bare_cells`)."""
        return bare_cells(self._t, self.wall_vertices)

    @property
    def cell_vertices(self) -> np.ndarray:
        """``(n_cells, d+1) int``: the vertices of each (straight) cell, C-contiguous."""
        return self._t

    @cached_property
    def _t(self):
        return np.ascontiguousarray(self.mesh.t.T, dtype=np.intp)

    @cached_property
    def _cell_dofs(self):
        return np.ascontiguousarray(self.basis.element_dofs.T)

    @cached_property
    def _lambda_grad(self):
        """∇λ per (straight) cell, ``(n_cells, d+1, d)``; NaN on zero-volume cells."""
        return lambda_gradients(self.mesh.p.T, self._t)

    @cached_property
    def _curved(self):
        """P2: ``(n_cells,) bool`` cells whose edge nodes are off the straight midpoints."""
        nodes = self.basis.doflocs.T[self._cell_dofs]
        nv = self.dim + 1
        mids = np.stack([(nodes[:, i] + nodes[:, j]) / 2 for i, j in P2_EDGES[nv]], 1)
        size = np.ptp(nodes[:, :nv], axis=1).max(axis=1)
        return np.abs(nodes[:, nv:] - mids).max(axis=(1, 2)) > 1e-12 * size

    @cached_property
    def _layer(self):
        """P1: the per-cell layer rule of V between nodes (:mod:`._layer_eval`), or None."""
        from ._layer_eval import layer_rule

        return layer_rule(self) if self._own_rules and self.wall_layer_eval else None

    @cached_property
    def _walls(self):
        """P1: the cells on curved walls and the shift of points in them, or None."""
        from ._layer_eval import curved_walls

        return curved_walls(self) if self._own_rules and self.wall_layer_eval else None

    @property
    def _plain_eval(self):
        """This class's own :meth:`_eval` and :class:`PointLocator` (one point may take
        the compiled call of :mod:`._one_point`)."""
        return type(self)._eval is NavigationField._eval and isinstance(self.locator, PointLocator)

    @property
    def _own_rules(self):
        """P1 with this class's nodal gradient (a subclass's own, e.g. periodic, keeps
        the log-space linear Ψ blended into the V interpolant)."""
        return self.order == 1 and type(self).nodal_gradient is NavigationField.nodal_gradient

    @cached_property
    def _Rinv(self):
        return np.linalg.inv(self.control_cost)

    @cached_property
    def _gain(self):
        """``R⁻¹Gᵀ : (m, d)`` for a constant G, None for a callable one."""
        if callable(self.G):
            return None
        return self._Rinv if self.G is None else self._Rinv @ np.asarray(self.G).T

    # -- evaluation at located points ---------------------------------------
    def evaluate_located(self, cells: np.ndarray, bary: np.ndarray, want_grad: bool = True,
                         smooth: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """V ``(K,)`` and ∇V ``(K, d)`` (or None) at points located in ``cells`` (all ≥ 0).

        V is −λ log Ψ_h in log space (:mod:`._logspace`), blended by θ into the
        linear interpolant of V; with :attr:`wall_layer_eval` (P1, a screened or
        drifted problem, θ < 1) Ψ between the nodes by the cell's 1-D layer rule
        instead (exact for ``a e^{μ₁s} + b e^{μ₂s}`` along ∇Ψ_h;
        :mod:`._layer_eval`), and points in a cell on a curved wall moved to their
        distance from the curve first. P1 ∇V:
        ``smooth`` the Ψ-weighted interpolant
        ``Σₖ bₖ wₖ gₖ`` of :attr:`psi_gradient` (continuous; exact where Ψ is
        linear and gₖ is) blended by θ into the plain interpolant of
        :attr:`nodal_gradient` (the two weighted apart: gₖ at a costly wall is
        ~λ/w, and only the Ψ-weights make it finite), else ``−λ∇Ψ_h/Ψ_h`` (the
        layer rule's own gradient where it applies).
        """
        if self.order == 2:
            return self._eval_p2(cells, bary, want_grad)
        if self._compiled_p1(smooth):
            return self._eval_p1_compiled(cells, bary, want_grad)
        return self._eval_p1_numpy(cells, bary, want_grad, smooth)

    def _eval_p1_numpy(self, cells, bary, want_grad, smooth):
        """:meth:`evaluate_located` for P1 in numpy (:func:`~femnav.fem._p1_eval.eval_p1_numpy`):
        the reference the compiled pass is checked against."""
        return eval_p1_numpy(self, cells, bary, want_grad, smooth)

    def _eval_p2(self, cells, bary, want_grad):
        return eval_p2(self, cells, bary, want_grad)

    def _p2_one(self, c, b, want_grad):
        """:meth:`_eval_p2` for one point in a straight cell."""
        v, g = self._eval_p2(np.array([c]), np.array([b]), want_grad)
        return v[0], (g[0] if want_grad else None)

    def _p1_one(self, c, b, want_grad, smooth):
        """:meth:`evaluate_located` for one P1 point, in Python floats (b a list)."""
        nodes = self._t[c]
        if not (want_grad and smooth and (self._layer is None or not self._layer.use[c])
                and not self._bare[c]
                and (self._walls is None or self._walls.cell[c] < 0)
                and (self._p1_plain or not self.vertex_blend[nodes].any())):
            v, g = self.evaluate_located(np.array([c]), np.array([b]), want_grad, smooth)
            return v[0], (g[0] if want_grad else None)
        V, w = log_p1_one(self.V[nodes].tolist(), b, self.lam)
        wb = [max(bk, 0.0) * wk for bk, wk in zip(b, w)]
        return V, np.dot(wb, self.psi_gradient[nodes])

    @cached_property
    def _p1_plain(self):
        """θ = 0 at every vertex: one point takes :meth:`_p1_one`'s short path without
        looking at θ."""
        return not np.asarray(self.vertex_blend).any()

    def _goal_values(self, x):
        """For points ``x : (K, d)`` outside the mesh: the cost of the goal each is
        in ``(K,)`` and a boolean mask ``(K,)`` (NaN / False elsewhere)."""
        world = self.problem.world
        val = np.full(len(x), np.nan)
        fin = np.isfinite(x).all(axis=1)
        if not fin.any() or not getattr(world, "goals", None):
            return val, np.zeros(len(x), bool)
        names = world.part_names
        part = np.full(len(x), -1)
        part[fin] = world.part_at(x[fin])
        for name in world.goals:
            sel = part == names.index(name)
            if sel.any():
                phi = self.problem.cost_of(name)
                val[sel] = np.broadcast_to(phi(x[sel]) if callable(phi) else phi, (sel.sum(),))
        return val, np.isfinite(val)

    def _eval(self, x, want_grad, smooth=True, want_value=True):
        one = self._one_args
        if one is not None and smooth and _plain_point(x, one[3]):  # a float (d,) array
            x, single = x[None], True  # as _points gives it, without its checks and copy
        else:
            x, single = _points(x, self.dim)
        if single and smooth and one is not None:  # one compiled call
            loc, lay, lam, _ = one
            tab = self._p1_tables if want_grad else self._p1_value_tables
            c, v, g, _ = p1_one(x[0], loc, tab, lay, lam, want_grad, self._no_gain)
            if c < 0:
                v = self._goal_values(x)[0][0]
                g = np.full(self.dim, np.nan if np.isnan(v) else 0.0)
            elif want_value and self._walls is not None and self._walls.cell[c] >= 0:  # V moved
                v = self._eval_p1_compiled(np.array([c]), self.locator.locate(x)[1], False)[0][0]
            return v, (g if want_grad else None)
        order = self.locator.spatial_order(x) if len(x) >= _SORT_MIN else None
        if order is None:
            return self._eval_points(x, single, want_grad, smooth)
        # tile by tile, answered in x's order; rows moved by np.take (x[order] and
        # grad[order] = g copy (N, d) rows 4-7x slower at 1e6 points)
        v, g = self._eval_points(np.take(x, order, axis=0), False, want_grad, smooth)
        back = np.empty(len(order), np.intp)
        back[order] = np.arange(len(order))
        return np.take(v, back), (None if g is None else np.take(g, back, axis=0))

    def _eval_points(self, x, single, want_grad, smooth):
        """:meth:`_eval` at checked points ``x : (N, d)`` (``single``: one point)."""
        cells, bary = self.locator.locate(x)
        n, d = len(x), self.dim
        if single:  # fast path: no masks, no copies
            c = cells[0]
            if c < 0:
                v, _ = self._goal_values(x)
                return v[0], (np.full(d, np.nan if np.isnan(v[0]) else 0.0)
                              if want_grad else None)
            if self.order == 1:
                return self._p1_one(c, bary[0].tolist(), want_grad, smooth)
            if not self._curved[c]:
                return self._p2_one(c, bary[0], want_grad)
            v, g = self.evaluate_located(cells, bary, want_grad, smooth)
            return v[0], (g[0] if want_grad else None)
        ok = cells >= 0
        if ok.all():
            return self.evaluate_located(cells, bary, want_grad, smooth)
        if self._compiled_p1(smooth):  # NaN outside in the same pass: no gather / scatter
            out, grad = self._eval_p1_compiled(cells, bary, want_grad)
            miss = np.flatnonzero(~ok)
            val, in_goal = self._goal_values(x[miss])
            out[miss] = val
            if want_grad:
                grad[miss[in_goal]] = 0.0
            return out, grad
        val, in_goal = self._goal_values(x[~ok])
        out = np.full(n, np.nan)
        out[~ok] = val
        grad = None
        if want_grad:
            grad = np.full((n, d), np.nan)
            grad[np.flatnonzero(~ok)[in_goal]] = 0.0
        if ok.any():
            v, g = self.evaluate_located(cells[ok], bary[ok], want_grad, smooth)
            out[ok] = v
            if want_grad:
                grad[ok] = g
        return out, grad

    # -- queries ----------------------------------------------------------
    def contains(self, x: ArrayLike) -> Any:
        """Whether points lie in the meshed free space.

        Parameters
        ----------
        x : (N, d) or (d,) float

        Returns
        -------
        (N,) bool, or bool for one point
        """
        x, single = _points(x, self.dim)
        out = self.locator.locate(x)[0] >= 0
        return bool(out[0]) if single else out

    def value(self, x: ArrayLike) -> Any:
        """V at ``x : (N, d)`` → ``(N,)`` (a float for one ``(d,)`` point; NaN outside)."""
        return self._eval(x, False)[0]

    def gradient(self, x: ArrayLike, *, smooth: bool = True, scaled: bool = False) -> Any:
        """∇V at ``x : (N, d)`` → ``(N, d)`` (``(d,)`` for one point; NaN outside).

        P1: the recovered continuous gradient (``smooth=True``) or the raw
        piecewise-constant one; P2: the (isoparametric) element gradient.
        ``scaled`` has no effect (a mesh field has no scaled coordinates).
        """
        return self._eval(x, True, smooth, want_value=False)[1]

    def value_and_gradient(self, x: ArrayLike, *, scaled: bool = False) -> tuple[Any, Any]:
        """V ``(N,)`` and ∇V ``(N, d)`` at ``x : (N, d)``, locating the points once."""
        return self._eval(x, True)

    def control_from_gradient(self, x: np.ndarray, g: np.ndarray) -> np.ndarray:
        """``u = −R⁻¹ G(x)ᵀ g`` for ``x, g : (K, d)`` → ``(K, m)``."""
        gain = self._gain
        if gain is not None:
            return -g.dot(gain.T)
        try:
            Gx = np.asarray(self.G(x), dtype=float)
        except Exception as exc:  # a user callable: any exception is the user's
            raise ProblemError(f"G raised {type(exc).__name__}: {exc} (G maps x (N, {self.dim}) "
                               f"to (N, {self.dim}, m))") from exc
        if Gx.ndim != 3 or Gx.shape[:2] != g.shape or Gx.shape[2] != len(self._Rinv):
            raise ProblemError(f"G returned shape {Gx.shape}; expected ({len(x)}, {self.dim}, "
                               f"{len(self._Rinv)}) for {len(x)} points")
        if not np.all(np.isfinite(Gx)):
            raise ProblemError("G returned non-finite values (NaN or inf) at "
                               f"{int((~np.isfinite(Gx)).any(axis=(1, 2)).sum())} of {len(x)} points")
        return -(np.einsum("ndm,nd->nm", Gx, g) @ self._Rinv.T)

    def control(self, x: ArrayLike, *, scaled: bool = False) -> Any:
        """Optimal feedback ``u* = −R⁻¹ G(x)ᵀ ∇V(x)``.

        Parameters
        ----------
        x : (N, d) or (d,) float
        scaled : bool
            No effect (a mesh field has no scaled coordinates).

        Returns
        -------
        u : (N, m) float, or (m,) for one point
            NaN rows outside the free space. ``m = d`` for ``G = I``.
        """
        one = self._one_args
        if one is not None and self._gain is not None and np.ndim(x) == 1:
            # one P1 point: u in the same compiled call
            xa = x if _plain_point(x, one[3]) else _points(x, self.dim)[0][0]
            loc, lay, lam, _ = one
            c, _, _, u = p1_one(xa, loc, self._p1_tables, lay, lam, True, self._gain_c)
            if c >= 0:
                return u
        g = self._eval(x, True, want_value=False)[1]
        if np.ndim(g) == 1:
            gain = self._gain
            if gain is not None:
                return -(gain @ g)
            if np.isnan(g[0]):
                return np.full(len(self._Rinv), np.nan)
            return self.control_from_gradient(np.asarray(x, float)[None], g[None])[0]
        if self._gain is not None:
            return -g.dot(self._gain.T)
        ok = ~np.isnan(g[:, 0])
        u = np.full((len(g), len(self._Rinv)), np.nan)
        if ok.any():
            u[ok] = self.control_from_gradient(np.asarray(x, float)[ok], g[ok])
        return u

    def with_values(self, V: np.ndarray, problem: NavigationProblem | None = None,
                    info: dict[str, Any] | None = None) -> NavigationField:
        """The same mesh and basis with other DOF values (e.g. composed by superposition).

        Shares every cache that does not depend on V: the point locator, the rollout
        domain and the cell tables, and the blend θ when ``problem`` has the same
        noise, state cost and drift (it is meant for other boundary costs).

        Parameters
        ----------
        V : (n_dofs,) float
        problem : NavigationProblem, optional
            Default this field's.
        info : dict, optional
        """
        V = np.asarray(V, dtype=float)
        if V.shape != self.V.shape:
            raise ProblemError(f"V has shape {V.shape}; this field has {self.V.shape} DOFs")
        new = replace(self, V=V, problem=self.problem if problem is None else problem,
                      info={} if info is None else info)
        for key in _V_FREE:
            if key in self.__dict__:
                new.__dict__[key] = self.__dict__[key]
        return new

    def with_wall_layer_eval(self, on: bool = True) -> NavigationField:
        """The same field with :attr:`wall_layer_eval` set (sharing V and the caches).

        On (the default), P1: V between the nodes of a screened or drifted problem
        by the cell's 1-D layer rule instead of θ's blend into the V interpolant
        (where θ < 1, and in every cell on a wall or obstacle at any θ), and points
        in cells on curved walls moved to their distance from the curve
        (:mod:`._layer_eval`). The element gradient (``smooth=False``) is the
        rule's in those cells; the smooth gradient (u*, the rollouts) is the
        rule's in the wall cells, and the nodal ∇V is recovered without them. V
        at the nodes is unchanged. On the annulus with a costly wall (cost 30,
        h = 0.16) the error between nodes falls from 380× (Laplace) and 2300×
        (α = 2) the nodal error to 3–5×; on the floor plan (walls 30, κh = 0.7)
        the P1 closed loop from office_b costs 11.63 ± 0.13 against V = 11.46,
        and 15.7 ± 0.3 with the rule off. Off is the evaluation of femnav 0.2.

        Parameters
        ----------
        on : bool

        Returns
        -------
        NavigationField
        """
        new = replace(self, wall_layer_eval=bool(on))
        for key in _V_FREE:
            if key in self.__dict__ and key != "_walls":
                new.__dict__[key] = self.__dict__[key]
        return new

    def with_control_matrix(self, G: ArrayLike | Callable[..., Any] | None = None,
                            R: ArrayLike | None = None) -> NavigationField:
        """A new field with control matrix ``G`` and control cost ``R``.

        Parameters
        ----------
        G : None, (d, m) float or callable
            ``None`` is the identity; a callable maps ``x : (N, d)`` to ``(N, d, m)``.
        R : (m, m) float, optional
            SPD control cost; default ``problem.control_cost`` (needs ``m = d``).

        Returns
        -------
        NavigationField
            Sharing V, the mesh and the cached locator and gradients.

        Warns
        -----
        FemnavWarning
            When a constant G breaks the matched-noise condition ``λ G R⁻¹ Gᵀ = Σ``
            under which V is the value of this control problem.
        """
        d = self.dim
        if G is not None and not callable(G):
            G = np.asarray(G, dtype=float)
            if G.ndim != 2 or G.shape[0] != d or not np.isfinite(G).all():
                raise ProblemError(f"G must be a finite ({d}, m) matrix or a callable "
                                   f"(N, {d}) -> (N, {d}, m), got shape {G.shape}")
        m = d if G is None or callable(G) else G.shape[1]
        if R is None:
            if m != d:
                raise ProblemError(f"R: give an ({m}, {m}) control cost for G of shape {G.shape}")
        else:
            R = _spd("R", R, m)
        new = replace(self, G=G, R=R)
        for key in _SHARED:
            if key in self.__dict__:
                new.__dict__[key] = self.__dict__[key]
        if G is not None and not callable(G):
            S = self.lam * G @ np.linalg.solve(new.control_cost, G.T)
            if matched_noise_residual(G, new.control_cost, self.lam, self.problem.sigma) > MATCHED_NOISE_TOL:
                warnings.warn(f"λ G R⁻¹ Gᵀ = {S.tolist()} differs from sigma = "
                              f"{self.problem.sigma.tolist()}: V is not the value of this "
                              "control problem (matched noise broken)", FemnavWarning,
                              stacklevel=2)
        return new

    # -- paths ------------------------------------------------------------
    def domain(self) -> RolloutDomain:
        """The meshed free space as the rollout kernel sees it (:attr:`rollout_domain`)."""
        return self.rollout_domain

    @cached_property
    def bounds(self) -> np.ndarray:
        """``(d, 2)``: the mesh's bounding box ``[(lo, hi), ...]`` (once: the runtime
        protocol check of every ``fn.simulate`` reads it)."""
        return np.column_stack([self.mesh.p.min(axis=1), self.mesh.p.max(axis=1)])

    def descend(self, x0: ArrayLike, **kwargs: Any) -> Any:
        """Gradient-flow paths from ``x0``; see :func:`femnav.paths.descend`."""
        return paths_descend(self, x0, **kwargs)

    def simulate(self, x0: ArrayLike, **kwargs: Any) -> Any:
        """Closed-loop stochastic rollouts; see :func:`femnav.paths.simulate`."""
        return paths_simulate(self, x0, **kwargs)

    def check_resolution(self, layer: float = 1.0) -> dict:
        """Wall-layer width ``λ/|∇V|`` on the costly walls against h, and a verdict;
        see :func:`femnav.fem.check_resolution`."""
        from ._resolution import check_resolution

        return check_resolution(self, layer)

    def error_estimate(self, norm: str = "max", margin: float = 0.0) -> dict:
        """Per-cell a posteriori indicators of V's error and a global estimate
        (recovery-based; P1); see :func:`femnav.fem.error_estimate` (``norm``:
        "max", "energy" or "mean"; ``margin``: the estimate at least this far from
        the walls)."""
        from ._error import error_estimate

        return error_estimate(self, norm, margin)
