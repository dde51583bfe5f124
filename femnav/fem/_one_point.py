"""One P1 point in one compiled call: location (the locator's own arithmetic and
choices) and the smooth V/∇V pass of :func:`~femnav.fem._compiled_eval.value_grad_p1`,
so that ``field.control(x)`` and ``field.value(x)`` of one point cost a few
microseconds and give the batch path's doubles."""

from __future__ import annotations

import numpy as np

from ._compiled_eval import jit, value_grad_p1
from ._locate import locate_points

__all__ = ["p1_one"]


@jit
def p1_one(x, loc, tab, lay, lam, want_grad, gain):
    """Locate ``x : (d,)`` and evaluate P1 there.

    Parameters
    ----------
    x : (d,) float, C-contiguous
    loc : tuple
        :meth:`~femnav.fem.PointLocator.compiled_args`.
    tab : tuple
        ``t, V, θ, psi_gradient, nodal_gradient`` (a field's P1 tables).
    lay : tuple
        The layer rule's tables (:func:`~femnav.fem._p1_eval.layer_tables`).
    lam : float
    want_grad : bool
    gain : (m, d) float
        ``R⁻¹Gᵀ`` for the control, or ``(0, d)`` for none.

    Returns
    -------
    cell : int
        −1 outside the mesh (V NaN, ∇V and u unset).
    V : float
    grad : (d,) float
    u : (m,) float
        ``−gain ∇V`` (with ``want_grad``).
    """
    d = x.shape[0]
    nv = d + 1
    cells = np.full(1, -1, np.intp)
    bary = np.full((1, nv), np.nan)
    o, ih, sh, st, fi, geo, nbr, offs, own, tol, n_walk = loc
    locate_points(x.reshape(1, d), o, ih, sh, st, fi, geo, nbr, offs, own, tol, n_walk, cells, bary)
    g, u = np.empty(d), np.empty(gain.shape[0])
    c = cells[0]
    if c < 0:
        return c, np.nan, g, u
    t, V, theta, gpsi, gnod = tab
    s_v, s_w, s_g, s_l = np.empty(nv), np.empty(nv), np.empty(d), np.empty(2 * d + 2 * nv)
    val = value_grad_p1(t, V, theta, gpsi, gnod, lay, lam, c, bary[0], want_grad, g, s_v, s_w,
                        s_g, s_l)
    if want_grad:
        for b in range(gain.shape[0]):
            s = 0.0
            for a in range(d):
                s += gain[b, a] * g[a]
            u[b] = -s
    return c, val, g, u
