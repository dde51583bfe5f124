"""The compiled tables of a :class:`~femnav.fem.NavigationField` and its compiled P1
pass: what the rollout kernel reads (:meth:`CompiledTables.compiled_tables`), the
batch pass (:func:`~femnav.fem._compiled_eval.eval_p1`) and one point's call
(:func:`~femnav.fem._one_point.p1_one`). A mixin of NavigationField: it reads the
field's own cached arrays (``V``, ``_t``, ``vertex_blend``, the recovered gradients,
the layer rule) and builds each table once.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from ..field import P2_FLOOR
from ._compiled_eval import AVAILABLE, eval_p1
from ._layer_eval import curved_values
from ._p1_eval import layer_tables
from ._p2 import _SUB_MAPS, P2_EDGES, SUB_SIMPLICES

__all__ = ["CompiledTables"]


class CompiledTables:
    """Compiled tables and the compiled P1 pass of a mesh field (a mixin)."""

    def compiled_tables(self) -> dict | None:
        """The arrays :meth:`evaluate_located` reads (∇V, smooth), C-contiguous, for the
        compiled rollout kernel (:mod:`femnav.fem._compiled_eval`), or None for a
        callable G (the kernel then calls :meth:`evaluate_located` and
        :meth:`control_from_gradient`).

        Keys: ``order``, ``lam``, ``t``, ``V``, ``gain`` (R⁻¹Gᵀ, ``(m, d)``), ``GT``
        (Gᵀ, ``(m, d)``; ``(0, d)`` for G = I); P1 ``theta``, ``psi_gradient``,
        ``nodal_gradient``; P2 ``dofs``, ``lambda_grad``, ``curved``, ``doflocs``,
        ``p``, ``sub_maps``, ``sub_simplices``, ``edges``, ``floor``. A subclass that
        changes :meth:`evaluate_located` returns None here.
        """
        if self._gain is None:
            return None
        return self._tables

    @cached_property
    def _tables(self) -> dict:
        c = np.ascontiguousarray
        d = self.dim
        GT = np.zeros((0, d)) if self.G is None else c(np.asarray(self.G, float).T)
        out = {"order": self.order, "lam": float(self.lam), "t": c(self._t, dtype=np.int64),
               "V": c(self.V, dtype=float), "gain": c(self._gain, dtype=float), "GT": GT}
        if self.order == 1:
            out.update(theta=c(self.vertex_blend, dtype=float), psi_gradient=c(self.psi_gradient),
                       nodal_gradient=c(self.nodal_gradient), layer=self._layer_tables)
            return out
        nv = self.dim + 1
        out.update(dofs=c(self._cell_dofs, dtype=np.int64), lambda_grad=c(self._lambda_grad),
                   curved=c(self._curved, dtype=np.bool_), doflocs=c(self.basis.doflocs.T, float),
                   p=c(self.mesh.p.T, dtype=float), sub_maps=c(_SUB_MAPS[nv]),
                   sub_simplices=np.array(SUB_SIMPLICES[nv], np.int64),
                   edges=np.array(P2_EDGES[nv], np.int64), floor=float(P2_FLOOR))
        return out

    def _compiled_p1(self, smooth):
        """Whether :meth:`evaluate_located` takes the compiled P1 pass."""
        return self.order == 1 and smooth and AVAILABLE

    def _eval_p1_compiled(self, cells, bary, want_grad):
        """The smooth P1 branch of :meth:`evaluate_located` in one compiled pass
        (:func:`~femnav.fem._compiled_eval.eval_p1`, the rollout kernel's arithmetic):
        the same doubles as the numpy formulas."""
        n, d = len(cells), self.dim
        val = np.empty(n)
        grad = np.empty((n, d)) if want_grad else np.empty((0, d))
        tab = self._p1_tables if want_grad else self._p1_value_tables
        eval_p1(tab[0], tab[1], tab[2], tab[3], tab[4], self._layer_tables, float(self.lam),
                np.ascontiguousarray(cells, dtype=np.int64), np.ascontiguousarray(bary, dtype=float),
                want_grad, val, grad)
        if self._walls is not None:  # points in cells on a curved wall: V moved (numpy)
            on = np.flatnonzero(cells >= 0)
            v = val[on]
            curved_values(self, cells[on], bary[on], v)
            val[on] = v
        return val, (grad if want_grad else None)

    @cached_property
    def _no_gain(self):
        return np.zeros((0, self.dim))

    @cached_property
    def _gain_c(self):
        """:attr:`_gain` C-contiguous (one compiled signature)."""
        return np.ascontiguousarray(self._gain, dtype=float)

    @cached_property
    def _one_args(self):
        """P1 with numba: the locator's and the layer rule's tables, λ and d for
        :func:`~femnav.fem._one_point.p1_one` (None: one point takes the batch path)."""
        if not self._compiled_p1(True) or not self._plain_eval:
            return None  # a subclass's own evaluation or locator (e.g. periodic)
        return self.locator.compiled_args(), self._layer_tables, float(self.lam), self.dim

    @cached_property
    def _p1_tables(self):
        """``t, V, θ, psi_gradient, nodal_gradient`` C-contiguous (the rollout kernel's
        types: one compiled signature serves both)."""
        c = np.ascontiguousarray
        return (c(self._t, dtype=np.int64), c(self.V, dtype=float), c(self.vertex_blend, dtype=float),
                self.psi_gradient, self.nodal_gradient)

    @cached_property
    def _layer_tables(self):
        """The layer rule for the compiled pass (:func:`~femnav.fem._p1_eval.layer_tables`)."""
        return layer_tables(self._layer, self.mesh.p.T, self.dim, self._bare)

    @cached_property
    def _p1_value_tables(self):
        """:attr:`_p1_tables` for values only (no gradients recovered)."""
        if "_p1_tables" in self.__dict__:
            return self._p1_tables
        c, z = np.ascontiguousarray, np.zeros((1, self.dim))
        return c(self._t, dtype=np.int64), c(self.V, dtype=float), c(self.vertex_blend, dtype=float), z, z
