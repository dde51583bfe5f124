"""The :class:`NavigationField`: V, Ψ, ∇V and the optimal control anywhere.

Points cross this API as ``(N, d)`` arrays; a single ``(d,)`` point gives a
scalar / ``(d,)`` back. Points outside the meshed free space (and NaN or inf
points) give NaN and ``contains`` False; they never raise.

Everything a query needs is built once per field and cached: the point
locator, the recovered nodal gradient and the interpolation tables, and
``R⁻¹Gᵀ``. A single point takes a short path (pure-python location, one
small gather) so that ``control(x)`` costs about 10–20 µs (P1 and P2).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from .._simplex import interpolate_p1, lambda_gradients
from .._validate import matched_noise_residual
from .._validate import points as _points
from .._validate import spd as _spd
from ..errors import FemnavWarning, ProblemError
from ..mesh import WorldMesh
from ._locate import PointLocator

if TYPE_CHECKING:  # the field is below the pde layer: problems are duck-typed here
    from ..pde import NavigationProblem

__all__ = ["NavigationField"]

# caches that do not depend on the control matrix: shared by with_control_matrix
_SHARED = ("locator", "nodal_gradient", "_t", "_p1_table", "_cell_dofs", "_lambda_grad",
           "_curved", "rollout_domain")

# P2 shape functions in barycentric coordinates, in skfem's DOF order:
# the vertices, then the edges in this order (triangle / tetrahedron)
_P2_EDGES = {3: ((0, 1), (1, 2), (0, 2)),
             4: ((0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3))}


def _p2_shape(b):
    """``b : (N, d+1)`` barycentrics → values ``(N, n_loc)`` and d/dλ ``(N, n_loc, d+1)``."""
    N, nv = b.shape
    edges = _P2_EDGES[nv]
    val = np.empty((N, nv + len(edges)))
    dl = np.zeros((N, nv + len(edges), nv))
    for i in range(nv):
        val[:, i] = b[:, i] * (2 * b[:, i] - 1)
        dl[:, i, i] = 4 * b[:, i] - 1
    for k, (i, j) in enumerate(edges):
        val[:, nv + k] = 4 * b[:, i] * b[:, j]
        dl[:, nv + k, i] = 4 * b[:, j]
        dl[:, nv + k, j] = 4 * b[:, i]
    return val, dl


def _p2_jacobian(nodes, dl):
    """Isoparametric ``dx/dξ : (N, d, d)`` from the element nodes ``(N, n_loc, d)``."""
    dxi = dl[:, :, 1:] - dl[:, :, :1]  # d/dξ_j = d/dλ_j − d/dλ_0
    return np.einsum("nkd,nkj->ndj", nodes, dxi)


@dataclass(frozen=True, eq=False)
class NavigationField:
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
    """

    problem: NavigationProblem
    wmesh: WorldMesh
    basis: object
    V: np.ndarray
    info: dict = field(default_factory=dict)
    G: object = None
    R: object = None

    # -- basic properties -------------------------------------------------
    @property
    def mesh(self):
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
        """The :class:`~femnav.field.PointLocator` of the (straight-sided) mesh."""
        return PointLocator(self.mesh.p.T, self.mesh.t.T)

    @cached_property
    def rollout_domain(self):
        """Boundary distances and parts at the vertices (see :mod:`femnav.paths`)."""
        from ..paths import RolloutDomain

        return RolloutDomain.from_mesh(self.wmesh, self.problem.world, self.locator)

    @cached_property
    def nodal_gradient(self) -> np.ndarray:
        """Recovered continuous ∇V at the mesh vertices, ``(n_vertices, d)``.

        Patch recovery of the P1 interpolant of V (not of Ψ: ``−λ∇Ψ/Ψ`` loses
        accuracy where Ψ is tiny).
        """
        from ._recover import recover_gradient

        nv = self.mesh.nvertices
        live = np.isfinite(self._lambda_grad[:, 0, 0])  # zero-area simplices carry no data
        return recover_gradient(self.mesh.p.T[:nv], self._t[live], self.V[:nv])

    @cached_property
    def _t(self):
        return np.ascontiguousarray(self.mesh.t.T, dtype=np.intp)

    @cached_property
    def _p1_table(self):
        """``(n_vertices, 1 + d)``: V and the recovered ∇V, interpolated together."""
        nv = self.mesh.nvertices
        return np.ascontiguousarray(np.column_stack([self.V[:nv], self.nodal_gradient]))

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
        mids = np.stack([(nodes[:, i] + nodes[:, j]) / 2 for i, j in _P2_EDGES[nv]], 1)
        size = np.ptp(nodes[:, :nv], axis=1).max(axis=1)
        return np.abs(nodes[:, nv:] - mids).max(axis=(1, 2)) > 1e-12 * size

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
    def _eval_located(self, cells, bary, want_grad=True, smooth=True):
        """V ``(K,)`` and ∇V ``(K, d)`` (or None) at points located in ``cells`` (all ≥ 0)."""
        if self.order == 1:
            if want_grad and smooth:
                acc = interpolate_p1(self._t, cells, bary, self._p1_table)
                return acc[:, 0], acc[:, 1:]
            val = interpolate_p1(self._t, cells, bary, self.V)
            if not want_grad:
                return val, None
            Vn = np.take(self.V, np.take(self._t, cells, axis=0))
            return val, np.einsum("nk,nkd->nd", Vn, np.take(self._lambda_grad, cells, axis=0))
        return self._eval_p2(cells, bary, want_grad)

    def _eval_p2(self, cells, bary, want_grad):
        nv = self.dim + 1
        dofs = np.take(self._cell_dofs, cells, axis=0)
        lg = np.take(self._lambda_grad, cells, axis=0)
        curved = np.flatnonzero(self._curved[cells])
        if curved.size:  # isoparametric cells: invert x(ξ) by Newton from the affine guess
            nodes = self.basis.doflocs.T[dofs[curved]]
            x = np.einsum("nk,nkd->nd", bary[curved], self.mesh.p.T[self._t[cells[curved]]])
            b = bary[curved]
            for _ in range(4):
                phi, dl = _p2_shape(b)
                r = x - np.einsum("nk,nkd->nd", phi, nodes)
                b[:, 1:] += np.linalg.solve(_p2_jacobian(nodes, dl), r[..., None])[..., 0]
                b[:, 0] = 1.0 - b[:, 1:].sum(axis=1)
            bary = bary.copy()
            bary[curved] = b
            Jinv = np.linalg.inv(_p2_jacobian(nodes, _p2_shape(b)[1]))  # rows: ∇ξ_j
            lg[curved] = np.concatenate([-Jinv.sum(axis=1, keepdims=True), Jinv], axis=1)
        Vd = np.take(self.V, dofs)
        bl = [bary[:, i] for i in range(nv)]
        val = sum(Vd[:, i] * bl[i] * (2 * bl[i] - 1) for i in range(nv))
        dV = [Vd[:, i] * (4 * bl[i] - 1) for i in range(nv)]  # ∂V/∂λ_i
        for k, (i, j) in enumerate(_P2_EDGES[nv]):
            ve = 4 * Vd[:, nv + k]
            val = val + ve * bl[i] * bl[j]
            dV[i] = dV[i] + ve * bl[j]
            dV[j] = dV[j] + ve * bl[i]
        if not want_grad:
            return val, None
        return val, np.einsum("ki,kid->kd", np.column_stack(dV), lg)

    def _p2_one(self, c, b, want_grad):
        """:meth:`_eval_p2` for one point in a straight cell, in Python floats."""
        nv = len(b)
        Vd = self.V[self._cell_dofs[c]].tolist()
        val = sum(Vd[i] * b[i] * (2 * b[i] - 1) for i in range(nv))
        dV = [Vd[i] * (4 * b[i] - 1) for i in range(nv)]
        for k, (i, j) in enumerate(_P2_EDGES[nv]):
            ve = 4 * Vd[nv + k]
            val += ve * b[i] * b[j]
            dV[i] += ve * b[j]
            dV[j] += ve * b[i]
        return val, (np.dot(dV, self._lambda_grad[c]) if want_grad else None)

    def _eval(self, x, want_grad, smooth=True):
        x, single = _points(x, self.dim)
        cells, bary = self.locator.locate(x)
        n, d = len(x), self.dim
        if single:  # fast path: no masks, no copies
            c = cells[0]
            if c < 0:
                return np.nan, (np.full(d, np.nan) if want_grad else None)
            if self.order == 1 and smooth and want_grad:
                row = bary[0] @ self._p1_table[self._t[c]]
                return row[0], row[1:]
            if self.order == 2 and not self._curved[c]:
                return self._p2_one(c, bary[0].tolist(), want_grad)
            v, g = self._eval_located(cells, bary, want_grad, smooth)
            return v[0], (g[0] if want_grad else None)
        ok = cells >= 0
        if ok.all():
            return self._eval_located(cells, bary, want_grad, smooth)
        val = np.full(n, np.nan)
        grad = np.full((n, d), np.nan) if want_grad else None
        if ok.any():
            v, g = self._eval_located(cells[ok], bary[ok], want_grad, smooth)
            val[ok] = v
            if want_grad:
                grad[ok] = g
        return val, grad

    # -- queries ----------------------------------------------------------
    def contains(self, x):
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

    def value(self, x):
        """V at ``x : (N, d)`` → ``(N,)`` (a float for one ``(d,)`` point; NaN outside)."""
        return self._eval(x, False)[0]

    def desirability(self, x):
        """Ψ = exp(−V/λ) at ``x : (N, d)`` → ``(N,)`` (NaN outside)."""
        return np.exp(-self.value(x) / self.lam)

    def gradient(self, x, smooth: bool = True):
        """∇V at ``x : (N, d)`` → ``(N, d)`` (``(d,)`` for one point; NaN outside).

        P1: the recovered continuous gradient (``smooth=True``) or the raw
        piecewise-constant one; P2: the (isoparametric) element gradient.
        """
        return self._eval(x, True, smooth)[1]

    def value_and_gradient(self, x):
        """V ``(N,)`` and ∇V ``(N, d)`` at ``x : (N, d)``, locating the points once."""
        return self._eval(x, True)

    def _control_from_gradient(self, x, g):
        """``u = −R⁻¹ G(x)ᵀ g`` for ``x, g : (K, d)`` → ``(K, m)``."""
        gain = self._gain
        if gain is not None:
            return -g.dot(gain.T)
        Gx = np.asarray(self.G(x), dtype=float)
        if Gx.ndim != 3 or Gx.shape[:2] != g.shape or Gx.shape[2] != len(self._Rinv):
            raise ProblemError(f"G returned shape {Gx.shape}; expected ({len(x)}, {self.dim}, "
                               f"{len(self._Rinv)}) for {len(x)} points")
        return -(np.einsum("ndm,nd->nm", Gx, g) @ self._Rinv.T)

    def control(self, x):
        """Optimal feedback ``u* = −R⁻¹ G(x)ᵀ ∇V(x)``.

        Parameters
        ----------
        x : (N, d) or (d,) float

        Returns
        -------
        u : (N, m) float, or (m,) for one point
            NaN rows outside the free space. ``m = d`` for ``G = I``.
        """
        g = self._eval(x, True)[1]
        if np.ndim(g) == 1:
            gain = self._gain
            if gain is not None:
                return -(gain @ g)
            if np.isnan(g[0]):
                return np.full(len(self._Rinv), np.nan)
            return self._control_from_gradient(np.asarray(x, float)[None], g[None])[0]
        if self._gain is not None:
            return -g.dot(self._gain.T)
        ok = ~np.isnan(g[:, 0])
        u = np.full((len(g), len(self._Rinv)), np.nan)
        if ok.any():
            u[ok] = self._control_from_gradient(np.asarray(x, float)[ok], g[ok])
        return u

    def with_control_matrix(self, G=None, R=None):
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
            if matched_noise_residual(G, new.control_cost, self.lam, self.problem.sigma) > 1e-6:
                warnings.warn(f"λ G R⁻¹ Gᵀ = {S.tolist()} differs from sigma = "
                              f"{self.problem.sigma.tolist()}: V is not the value of this "
                              "control problem (matched noise broken)", FemnavWarning,
                              stacklevel=2)
        return new

    # -- paths ------------------------------------------------------------
    def descend(self, x0, **kwargs):
        """Gradient-flow paths from ``x0``; see :func:`femnav.paths.descend`."""
        from ..paths import descend

        return descend(self, x0, **kwargs)

    def simulate(self, x0, **kwargs):
        """Closed-loop stochastic rollouts; see :func:`femnav.paths.simulate`."""
        from ..paths import simulate

        return simulate(self, x0, **kwargs)

    def save(self, path):
        """Write the mesh with Ψ, V and ∇V as point data to ``.vtu`` (atomically)."""
        from ..io import save_field

        save_field(self, path)
