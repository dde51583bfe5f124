"""P1 values and gradients at located points in numpy (the reference of the compiled
pass :func:`~femnav.fem._compiled_eval.value_grad_p1`), and the layer rule's tables
for that pass."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..field import psi_weights
from ._layer_eval import LayerRule, layer_values

__all__ = ["bare_cells", "eval_p1_numpy", "layer_tables"]


def eval_p1_numpy(field: Any, cells: np.ndarray, bary: np.ndarray, want_grad: bool,
                  smooth: bool) -> tuple[np.ndarray, np.ndarray | None]:
    """:meth:`~femnav.fem.NavigationField.evaluate_located` of a P1 ``field`` in numpy.

    Parameters
    ----------
    field : NavigationField
    cells : (K,) int
        All ≥ 0.
    bary : (K, d+1) float
    want_grad, smooth : bool

    Returns
    -------
    V : (K,) float
    grad : (K, d) float or None
    """
    nodes = np.take(field._t, cells, axis=0)
    Vn = np.take(field.V, nodes)
    V, w = psi_weights(Vn, bary, field.lam)
    theta = np.take(field.vertex_blend, nodes).mean(axis=1)
    lin = np.flatnonzero(theta > 0)  # κh not small: blend in the interpolant of V
    rgrad = None
    if field._layer is not None or field._walls is not None:  # V by the layer rule
        rgrad = layer_values(field, cells, bary, Vn, V, theta, lin, want_grad, smooth)
    elif lin.size:
        V[lin] += theta[lin] * (np.einsum("nk,nk->n", bary[lin], Vn[lin]) - V[lin])
    if not want_grad:
        return V, None
    if smooth:  # (1 − θ) Ψ-weighted psi_gradient + θ plain nodal_gradient
        b = np.maximum(bary, 0.0)
        if not lin.size:
            g = np.einsum("nk,nkd->nd", w * b, np.take(field.psi_gradient, nodes, axis=0))
        else:
            g = np.einsum("nk,nkd->nd", b, np.take(field.nodal_gradient, nodes, axis=0))
            psi = np.flatnonzero(theta < 1)
            if psi.size:  # weighted separately: psi_gradient is huge at costly walls
                gp = np.einsum("nk,nkd->nd", (w * b)[psi],
                               np.take(field.psi_gradient, nodes[psi], axis=0))
                g[psi] = gp + theta[psi, None] * (g[psi] - gp)
        if rgrad is not None:  # wall cells: the layer rule's own gradient
            g[rgrad[0]] = rgrad[1]
        bare = np.flatnonzero(np.take(field._bare, cells))
        if bare.size:  # no free vertex: the V recovery (see bare_cells)
            g[bare] = np.einsum("nk,nkd->nd", b[bare], np.take(field.nodal_gradient, nodes[bare], axis=0))
        return V, g
    lg = np.take(field._lambda_grad, cells, axis=0)
    g = -field.lam * np.einsum("nk,nkd->nd", w, lg)
    if lin.size:
        g[lin] += theta[lin, None] * (np.einsum("nk,nkd->nd", Vn[lin], lg[lin]) - g[lin])
    if rgrad is not None:  # the layer rule's own gradient
        g[rgrad[0]] = rgrad[1]
    return V, g


def layer_tables(rule: LayerRule | None, p: np.ndarray, d: int,
                 bare: np.ndarray | None = None) -> tuple:
    """The layer rule for the compiled pass (:func:`~femnav.fem._compiled_eval.layer_p1`):
    ``flag (n_cells,) int8`` (0 none, 1 V, 2 V and ∇V: a wall cell; 3 a bare cell, 4 a
    bare cell with the rule's V: ∇V of the V recovery, see :func:`bare_cells`),
    ``p (n_vertices, d)``, ``origin``, ``frame``, ``mu``, ``coef``
    (:class:`~femnav.fem._layer_eval.LayerRule`), C-contiguous; zero-length arrays
    without a rule (one compiled signature for both), ``flag`` too without bare cells."""
    c = np.ascontiguousarray
    has_bare = bare is not None and bool(bare.any())
    if rule is None:
        flag = np.where(bare, 3, 0).astype(np.int8) if has_bare else np.zeros(0, np.int8)
        return (c(flag), np.zeros((0, d)), np.zeros((0, d)), np.zeros((0, d, d)),
                np.zeros((0, 2)), np.zeros((0, d + 1, d + 1)))
    flag = rule.use.astype(np.int8) + rule.wall.astype(np.int8)
    if has_bare:
        flag[bare] = np.where(rule.use[bare], 4, 3)
    return (c(flag), c(p, dtype=float), c(rule.origin, dtype=float), c(rule.frame, dtype=float),
            c(rule.mu, dtype=float), c(rule.coef, dtype=float))


def bare_cells(t: np.ndarray, wall: np.ndarray) -> np.ndarray:
    """``(n_cells,) bool``: cells whose every vertex is on a wall or obstacle.

    Their Ψ_h is the walls' ``e^{−φ/λ}`` at every vertex (a convex corner of the
    domain, a gap one cell wide), so the Ψ-weighted recovered gradient
    ``−λ ∇Ψ_rec / Ψ_h`` is the interior's ∇Ψ over the wall's Ψ: |u*| reached 10²⁰ in
    the corner cell of a box with walls at φ/λ = 50. Their smooth ∇V is the patch
    recovery of V (:attr:`~NavigationField.nodal_gradient`) instead, bounded and
    pointing up the walls' layer.

    Parameters
    ----------
    t : (n_cells, d+1) int
    wall : (n_vertices,) bool
    """
    return np.asarray(wall, bool)[t].all(axis=1)
