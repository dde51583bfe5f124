"""The wall layer of a grid field in the cells a surface cuts (:class:`~femnav.grid.GridFieldND`).

Next to a costly wall Ψ is linear in the distance d, so ``u* = λ∇Ψ/Ψ ≈ λ n/d``:
the radial process is a Bessel process of dimension 3, which never reaches the
wall (the bound ``P(collision) ≤ e^{−(φ−V)/λ}``). A repulsion ``c λ/d`` with
c < 1/2 lets paths reach it. The multilinear Ψ_h of a cut cell, with ghost
values extrapolated along the axes, vanishes on a level set that is off the true
surface by O(h²κ); ex13 (5D balls of radius 0.3–0.35, h = 0.18): c was a median
0.08 at d = 0.003 and 0.34 at d = 0.01 (collisions 12 % against a bound of 1.9 %).

In a cut cell (a corner inside a part given by a signed distance, the other
corners free or ghosts of that part) the field uses the user's distance d(x):

    Ψ_h(x) = Ψ_b + d(x) S(x),   S = Σ w_k S_k / Σ w_k,   S_k = (Ψ_k − Ψ_b)/d_k,

over the corners whose slope is known (free corners, ghost corners; not those
deeper inside, which hold φ), ``∇Ψ_h = S ∇d + d ∇S`` with ∇d(x) by central
differences of the user's function (step 10⁻⁴ h; 2n + 1 calls per point in a
cut cell). Ψ_h meets Ψ_b on the true surface and c → 1 there;
at the nodes it is the nodal Ψ (where S_k is the only slope). Only ratios of d
enter, so a scaled distance (ex12) serves as well. A ghost corner's slope is its
free neighbours' (the solver extrapolates ghosts linearly in d,
:func:`femnav.grid._stencil._ghost_theta`): extrapolated along grid lines
instead, a ghost just inside a curved surface could read 10–100× their slope
(ex13 at 16⁵: a false valley of V along a ball and a closed-loop cost 0.6 above V).
"""

from __future__ import annotations

import numpy as np

__all__ = ["layer_values"]


def layer_values(fld, i, t, ci, w, dws, e, m):
    """V and ∇V in the cut cells among the given ones (see the module notes).

    Parameters
    ----------
    fld : GridFieldND
        With ``layer = (d, part, phi)`` per node.
    i, t : (K, n) int, float
        Lower corners and fractional coordinates.
    ci : (K, 2ⁿ) int
        Corner nodes.
    w : (K, 2ⁿ) float
        Multilinear weights; ``dws`` their derivatives per axis (list of n).
    e : (K, 2ⁿ) float
        Signed scaled Ψ at the corners (``±e^{−(V−m)/λ}``).
    m : (K,) float

    Returns
    -------
    sel : (J,) int
        The cut cells (rows of the inputs) evaluated here.
    val : (J,) float
    grad : (J, n) float or None
        None when ``dws`` is None.
    """
    dn, pn, phin = fld.layer
    pc = pn[ci]  # (K, 2ⁿ) the distance part a corner is inside, −1 free / none
    free = fld.free.ravel()[ci]
    inside = pc >= 0
    cut = inside.any(axis=1)
    # one part per cell, every non-free corner inside it
    p0 = np.where(inside, pc, np.iinfo(pc.dtype).max).min(axis=1)
    cut &= np.all(free | (pc == p0[:, None]), axis=1)
    sel = np.flatnonzero(cut)
    if sel.size == 0:
        return sel, np.zeros(0), None
    ci, w, e, m, p0 = ci[sel], w[sel], e[sel], m[sel], p0[sel]
    inside, free = inside[sel], free[sel]
    d = dn[ci].astype(float)
    phi_c = phin[ci]
    lam = fld.lam
    # Ψ_b of the cell's part: φ at an inside corner
    first = np.argmax(inside, axis=1)
    phib = phi_c[np.arange(len(sel)), first]
    psib = np.exp(np.minimum(-(phib - m) / lam, 700.0))
    Vc = fld.V.ravel()[ci]
    ghost = inside & ~np.isclose(Vc, phi_c, rtol=0.0, atol=1e-12)
    tiny = 1e-6 * float(np.min(fld.h))
    known = (free & (d > tiny)) | (ghost & (d < -tiny))
    S = np.where(known, (e - psib[:, None]) / np.where(known, d, 1.0), 0.0)
    wk = w * known
    W = wk.sum(axis=1)
    ok = W > 1e-12
    Sx = np.einsum("kc,kc->k", wk, S) / np.where(ok, W, 1.0)
    x = fld.origin + (i[sel] + t[sel]) * fld.h
    names = fld.problem.world.part_names
    world = fld.problem.world
    dx = np.empty(len(sel))
    gdx = np.empty((len(sel), x.shape[1])) if dws is not None else None
    eps = 1e-4 * np.asarray(fld.h)
    n = x.shape[1]
    for p in np.unique(p0):
        r = np.flatnonzero(p0 == p)
        if gdx is None:
            dx[r] = world.distance(names[p], world.wrap(x[r].copy()))
            continue
        # d and ∇d(x) (central differences) in one call of the user's function on the
        # stacked points (it is row-wise): x, then x ± eps per axis as before
        Y = np.empty((2 * n + 1, r.size, n))
        Y[0] = world.wrap(x[r].copy())
        for k in range(n):
            y = x[r].copy()
            y[:, k] += eps[k]
            Y[1 + 2 * k] = world.wrap(y)
            y[:, k] -= 2 * eps[k]
            Y[2 + 2 * k] = world.wrap(y)
        f = world.distance(names[p], Y.reshape(-1, n)).reshape(2 * n + 1, r.size)
        dx[r] = f[0]
        for k in range(n):
            gdx[r, k] = (f[1 + 2 * k] - f[2 + 2 * k]) / (2 * eps[k])
    psi = psib + dx * Sx
    ok &= (dx > 0) & (psi > 0) & (Sx > 0)
    keep = np.flatnonzero(ok)
    val = m[keep] - lam * np.log(psi[keep])
    if dws is None:
        return sel[keep], val, None
    n = len(dws)
    grad = np.empty((keep.size, n))
    for k, dw in enumerate(dws):
        dw = dw[sel][keep] if dw.ndim == 2 else dw
        gd = gdx[keep, k]
        dW = np.einsum("kc,kc->k", dw * known[keep], np.ones_like(S[keep]))
        gS = (np.einsum("kc,kc->k", dw * known[keep], S[keep]) - Sx[keep] * dW) / W[keep]
        grad[:, k] = -lam * (Sx[keep] * gd + dx[keep] * gS) / psi[keep]
    return sel[keep], val, grad
