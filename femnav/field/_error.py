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
        ``cells`` ``(n_cells,)`` the indicators (0 on zero-volume cells),
        ``estimate`` float, ``norm``.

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
    cells = np.repeat(np.flatnonzero(live), len(pts))
    bary = np.tile(pts, (int(live.sum()), 1))
    g_h = field._eval_located(cells, bary, smooth=False)[1]
    g_r = field._eval_located(cells, bary, smooth=True)[1]
    diff = np.linalg.norm(g_r - g_h, axis=1).reshape(-1, len(pts))
    x = field.mesh.p.T[t[live]]
    eta = np.zeros(nc)
    if norm == "max":
        h = np.max(np.linalg.norm(x[:, :, None] - x[:, None], axis=-1), axis=(1, 2))
        eta[live] = h * diff.max(axis=1)
        estimate = float(eta.max(initial=0.0))
    else:
        e = x[:, 1:] - x[:, :1]
        vol = np.abs(np.linalg.det(e)) / (2.0 if nv == 3 else 6.0)
        eta[live] = np.sqrt(vol * np.mean(diff ** 2, axis=1))
        estimate = float(np.sqrt(np.sum(eta ** 2)))
    return {"cells": eta, "estimate": estimate, "norm": norm}
