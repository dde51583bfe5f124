"""A posteriori error indicators for V: recovery-based (Zienkiewicz–Zhu).

Per cell T the indicator compares the field's two gradients of V at the cell's
quadrature points: the finite-element one, ``−λ∇Ψ_h/Ψ_h`` taken in log space
(``gradient(smooth=False)``, piecewise smooth, discontinuous across cells), and
the recovered continuous one (``gradient()``, superconvergent patch recovery).
Their difference is an estimate of the gradient error, so

    η_T = h_T · max_T |∇V_rec − ∇V_h|          (norm="max": V's error on T)
    η_T = |T|^{1/2} · rms_T |∇V_rec − ∇V_h|    (norm="energy")

with ``h_T`` the longest edge. Why recovery and not a residual: V = −λ log Ψ is
not the solution of a linear problem, and the residual of the scaled linear
system measures Φ, whose scale changes by e^{±600} across the domain; the
gradient of V is what the robot reads, and its recovery is already built for
every field. In a wall layer, where Ψ is linear across a cell, both gradients
are the exact one and η_T is small, as is the true error of the log-space
evaluation; where V is curved on the mesh scale (goals, corners, κh ≳ 1) η_T
is large. Effectivity (estimate / true error) is measured in
``tests/test_error_estimate.py`` and the README. P1 only: the patch recovery of
a P2 field is not of higher order than its own gradient.
"""

from __future__ import annotations

import numpy as np

from ..errors import ProblemError

__all__ = ["error_estimate"]

# interior points of a triangle / tetrahedron (barycentrics): centroid and the
# midpoints between it and each vertex
_POINTS = {
    nv: np.vstack([np.full(nv, 1.0 / nv)] + [0.5 * (np.eye(nv)[i] + np.full(nv, 1.0 / nv))
                                             for i in range(nv)])
    for nv in (3, 4)
}


def _layer_weight(field, t, h, g):
    """``(n_live, n_points)`` factors ``min(1, λ ρ_T/(h_T |∇V_h|))`` of the gradient
    differences, ``ρ_T = max(1, κ_T h_T)`` the change of V over a cell (in units of
    λ) that the PDE itself makes, κ_T = √(2q/(λσ²_min)) + |f|/σ²_min at the centroid.

    Where V changes by ≤ λρ_T over the cell the factor is 1 and η_T is V's error.
    In a costly wall's log layer V changes by far more: Ψ_h → 0 at the wall and
    V's true error is λ|Ψ − Ψ_h|/Ψ ≈ λ h|∇²Ψ|/(2|∇Ψ|) ≈ λ|∇Ψ_rec − ∇Ψ_h|/|∇Ψ_h|,
    while ``|∇V_rec − ∇V_h| = λ|∇Ψ_rec − ∇Ψ_h|/Ψ_h`` (θ = 0): the factor turns
    the one into the other. Without it the indicators of the first wall cells
    stayed at ~20× the true error and did not fall with h (annulus, wall cost 20,
    λ = 0.7, see tests/test_error_estimate_wall.py), which drew every adaptive
    step into the wall. With κh ≫ 1 (minimum time) V is linear, ρ_T = κh, and only
    the cells where V climbs to a wall's cost far faster than the travel cost
    λκ are damped: there the field's V is that of an unresolved layer whatever
    the mesh away from it. ``g`` is the larger of |∇V_h| and |∇V_rec|: on a cell
    whose vertices all lie on one costly wall (a corner) ∇V_h = 0 while the
    recovered gradient grows like 1/h (seen: η = 20 → 1e5 on one refinement of a
    box corner), and such a cell's η stays ≤ λρ_T.
    """
    pr = field.problem
    lam = field.lam
    rho = np.ones(len(t))
    if pr.q is not None or pr.alpha != 0 or pr.drift is not None:
        ev = np.linalg.eigvalsh(pr.sigma)
        smin = ev[ev > 1e-12 * ev[-1]][0]
        xc = field.mesh.p.T[t].mean(axis=1)
        rate = np.sqrt(2 * pr.state_cost(xc) / (lam * smin))
        if pr.drift is not None:
            rate = rate + np.linalg.norm(pr.drift_at(xc), axis=1) / smin
        rho = np.maximum(1.0, rate * h)
    with np.errstate(divide="ignore"):
        return np.minimum(1.0, lam * rho[:, None] / (h[:, None] * g))


def error_estimate(field, norm: str = "max") -> dict:
    """Per-cell error indicators of V and a global estimate.

    Parameters
    ----------
    field : NavigationField
        A P1 field (2D or 3D).
    norm : {"max", "energy"}
        ``max``: η_T estimates max_T |V − V_h| and the estimate is max_T η_T;
        ``energy``: η_T estimates ‖∇(V − V_h)‖_{L²(T)} and the estimate is
        (Σ η_T²)^{1/2}.

    Returns
    -------
    dict
        ``cells`` ``(n_cells,)`` the indicators (0 on zero-volume cells and on
        cells whose vertices all lie on the boundary with one value),
        ``estimate`` float, ``norm``, ``fallback_cells`` (cells where the
        recovered gradient of the field was not finite and the patch recovery of
        V's interpolant stood in: :attr:`~NavigationField.psi_gradient` can
        overflow where V spans many bands of 600 λ, seen in the maze at λ = 0.01).

    Raises
    ------
    ProblemError
        For a P2 field or an unknown norm.
    """
    if norm not in ("max", "energy"):
        raise ProblemError(f"norm={norm!r} must be 'max' or 'energy'")
    if field.order != 1:
        raise ProblemError("error_estimate: P1 fields only (the patch recovery of a P2 field "
                           "is not of higher order than its own gradient); solve with order=1")
    t = field._t
    nc, nv = t.shape
    pts = _POINTS[nv]
    live = np.isfinite(field._lambda_grad[:, 0, 0])
    # a cell with every vertex on the boundary and one value there (a corner of a
    # wall) carries that value: its V_h says nothing about its error, which is
    # λ·O(1) next to a costly wall at every h (refining only shrinks the cell)
    on_b = np.zeros(field.mesh.nvertices, bool)
    on_b[field.mesh.boundary_nodes()] = True
    Vt = field.V[: field.mesh.nvertices][t]
    live &= ~(on_b[t].all(axis=1) & (np.ptp(Vt, axis=1) == 0))
    cells = np.repeat(np.flatnonzero(live), len(pts))
    bary = np.tile(pts, (int(live.sum()), 1))
    g_h = field._eval_located(cells, bary, smooth=False)[1]
    with np.errstate(over="ignore", invalid="ignore"):
        g_r = field._eval_located(cells, bary, smooth=True)[1]
    bad = ~np.all(np.isfinite(g_r), axis=1)
    if bad.any():  # psi_gradient overflowed (see the notes): the recovery of V instead
        nodes = t[cells[bad]]
        g_r[bad] = np.einsum("nk,nkd->nd", bary[bad], field.nodal_gradient[nodes])
    x = field.mesh.p.T[t[live]]
    h = np.max(np.linalg.norm(x[:, :, None] - x[:, None], axis=-1), axis=(1, 2))
    steep = np.maximum(np.linalg.norm(g_h, axis=1), np.linalg.norm(g_r, axis=1))
    diff = np.linalg.norm(g_r - g_h, axis=1).reshape(-1, len(pts)) * _layer_weight(
        field, t[live], h, steep.reshape(-1, len(pts)))
    eta = np.zeros(nc)
    if norm == "max":
        eta[live] = h * diff.max(axis=1)
        estimate = float(eta.max(initial=0.0))
    else:
        e = x[:, 1:] - x[:, :1]
        vol = np.abs(np.linalg.det(e)) / (2.0 if nv == 3 else 6.0)
        eta[live] = np.sqrt(vol * np.mean(diff ** 2, axis=1))
        estimate = float(np.sqrt(np.sum(eta ** 2)))
    return {"cells": eta, "estimate": estimate, "norm": norm,
            "fallback_cells": int(np.unique(cells[bad]).size)}
