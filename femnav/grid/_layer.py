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

import math

import numpy as np

from .._compat import jit

__all__ = ["layer_values", "layer_cells"]


def layer_values(fld, i, t, ci, w, dws, e, m):
    """V and ∇V in the cut cells among the given ones (see the module notes), by the
    numpy formulas (:func:`layer_cells` is the compiled one).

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
    gS = None
    if dws is not None:
        gS = np.empty((len(sel), len(dws)))
        for k, dw in enumerate(dws):
            dw = dw[sel] if dw.ndim == 2 else dw
            dW = np.einsum("kc,kc->k", dw * known, np.ones_like(S))
            gS[:, k] = (np.einsum("kc,kc->k", dw * known, S) - Sx * dW) / np.where(ok, W, 1.0)
    keep, val, grad = _finish(fld, i[sel], t[sel], p0, psib, Sx, gS, ok, m)
    return sel[keep], val, grad


def layer_cells(fld, i, t, want_grad):
    """:func:`layer_values` of the cells ``i, t : (K, n)`` (those the compiled
    evaluation flags as cut), compiled up to the user's distances: the rows
    evaluated here ``(J,)``, V ``(J,)`` and ∇V ``(J, n)`` (None without
    ``want_grad``)."""
    dn, pn, phin = fld.layer
    nt, shape, periodic, h = fld._eval_tables
    K, n = t.shape
    flag = np.empty(K, np.bool_)
    p0 = np.empty(K, np.int64)
    sc = np.empty((K, 4))  # psib, Sx, W, m
    gS = np.empty((K, n)) if want_grad else np.empty((0, n))
    _layer_prep(nt, shape, periodic, h, float(fld.lam), np.ascontiguousarray(i, dtype=np.int64),
                np.ascontiguousarray(t, dtype=float), want_grad, pn, dn, phin,
                1e-6 * float(np.min(h)), flag, p0, sc, gS)
    sel = np.flatnonzero(flag)
    if sel.size == 0:
        return sel, np.zeros(0), None
    psib, Sx, W, m = sc[sel].T
    keep, val, grad = _finish(fld, i[sel], t[sel], p0[sel], psib, Sx,
                              gS[sel] if want_grad else None, W > 1e-12, m)
    return sel[keep], val, grad


def _finish(fld, i, t, p0, psib, Sx, gS, ok, m):
    """``Ψ_b + d(x) S`` and its gradient at the cut cells' points (the user's
    distances, one call per part on the stacked shifted points): the rows kept
    ``(J,)``, V and ∇V (None where ``gS`` is None)."""
    x = fld.origin + (i + t) * fld.h
    names = fld.problem.world.part_names
    world = fld.problem.world
    dx = np.empty(len(x))
    gdx = np.empty((len(x), x.shape[1])) if gS is not None else None
    eps = 1e-4 * np.asarray(fld.h)
    n = x.shape[1]
    lam = fld.lam
    for p in np.unique(p0):
        r = np.flatnonzero(p0 == p)
        if gdx is None:
            dx[r] = world.distance(names[p], world.wrap(x[r].copy()))
            continue
        # d and ∇d(x) (central differences) in one call of the user's function on the
        # stacked points (it is row-wise): x, then x ± eps per axis as before
        # x, then per axis k: x + eps_k wrapped, and that minus 2 eps_k wrapped
        ax = np.arange(n)
        xr = x[r]
        Y = np.empty((2 * n + 1, r.size, n))
        Y[0] = world.wrap(xr.copy())
        P = np.repeat(xr[None], n, axis=0)
        P[ax, :, ax] += eps[:, None]
        P = world.wrap(P.reshape(-1, n)).reshape(n, r.size, n)
        Y[1::2] = P
        P[ax, :, ax] -= 2 * eps[:, None]
        Y[2::2] = world.wrap(P.reshape(-1, n)).reshape(n, r.size, n)
        f = world.distance(names[p], Y.reshape(-1, n)).reshape(2 * n + 1, r.size)
        dx[r] = f[0]
        gdx[r] = ((f[1::2] - f[2::2]) / (2 * eps)[:, None]).T
    psi = psib + dx * Sx
    ok = ok & (dx > 0) & (psi > 0) & (Sx > 0)
    keep = np.flatnonzero(ok)
    val = m[keep] - lam * np.log(psi[keep])
    if gS is None:
        return keep, val, None
    grad = np.empty((keep.size, n))
    for k in range(n):
        grad[:, k] = -lam * (Sx[keep] * gdx[keep, k] + dx[keep] * gS[keep, k]) / psi[keep]
    return keep, val, grad


@jit
def _layer_prep(nt, shape, periodic, h, lam, i, t, want_grad, pn, dn, phin, tiny, flag, p0, sc,
                gS):  # pragma: no cover - compiled
    """The per-cell part of :func:`layer_values` for cells ``i, t : (K, n)``: ``flag``
    the layer applies (one part, every non-free corner inside it), ``p0`` that part,
    ``sc : (K, 4)`` Ψ_b, S, Σ wₖ over the known slopes and m (``min Vₖ``), ``gS :
    (K, n)`` ∇S (``want_grad``). ``nt`` as :func:`~femnav.grid._eval.grid_eval` reads
    it; ``pn, dn, phin`` the layer's part, distance and φ per node."""
    K, n = i.shape
    nc = 1 << n
    stride = np.empty(n, np.int64)
    sz = 1
    for k in range(n - 1, -1, -1):
        stride[k] = sz
        sz *= shape[k]
    cidx = np.empty(nc, np.int64)
    w = np.empty(nc)
    e = np.empty(nc)
    S = np.empty(nc)
    known = np.empty(nc, np.bool_)
    f = np.empty((nc, n))
    for p in range(K):
        for c in range(nc):
            flat = 0
            for k in range(n):
                ik = i[p, k] + ((c >> (n - 1 - k)) & 1)
                if periodic[k]:
                    ik = ik % shape[k]
                flat += ik * stride[k]
            cidx[c] = flat
        # one part per cell, every non-free corner inside it
        q0 = 1 << 30
        for c in range(nc):
            pc = pn[cidx[c]]
            if pc >= 0 and pc < q0:
                q0 = pc
        ok = q0 < (1 << 30)
        for c in range(nc):
            j = cidx[c]
            if not (int(nt[j, 1]) & 1) and pn[j] != q0:
                ok = False
        flag[p] = ok
        p0[p] = q0
        if not ok:
            continue
        m = np.inf
        for c in range(nc):
            m = min(m, nt[cidx[c], 0])
        neg = False
        for c in range(nc):
            wc = 1.0
            for k in range(n):
                fk = t[p, k] if (c >> (n - 1 - k)) & 1 else 1.0 - t[p, k]
                f[c, k] = fk
                wc = fk if k == 0 else wc * fk
            w[c] = wc
            e[c] = math.exp(-(nt[cidx[c], 0] - m) / lam)
            if int(nt[cidx[c], 1]) & 2:
                neg = True
        if neg:  # the ghost rule of grid_eval, then the layer's sign (−|e| at negative ghosts)
            se, sa = 0.0, 0.0
            for c in range(nc):
                sa += w[c] * e[c]
                se += w[c] * (-e[c] if int(nt[cidx[c], 1]) & 2 else e[c])
            bad = se <= 1e-9 * sa
            for c in range(nc):
                if int(nt[cidx[c], 1]) & 2:
                    e[c] = -0.0 if bad else -e[c]
        first = 0
        for c in range(nc):
            if pn[cidx[c]] >= 0:
                first = c
                break
        psib = math.exp(min(-(phin[cidx[first]] - m) / lam, 700.0))
        W, SW = 0.0, 0.0
        for c in range(nc):
            j = cidx[c]
            d = float(dn[j])
            inside = pn[j] >= 0
            ghost = inside and not (abs(nt[j, 0] - phin[j]) <= 1e-12)
            kn = ((int(nt[j, 1]) & 1) != 0 and d > tiny) or (ghost and d < -tiny)
            known[c] = kn
            S[c] = (e[c] - psib) / d if kn else 0.0
            if kn:
                W += w[c]
                SW += w[c] * S[c]
        Sx = SW / (W if W > 1e-12 else 1.0)
        sc[p, 0], sc[p, 1], sc[p, 2], sc[p, 3] = psib, Sx, W, m
        if not want_grad:
            continue
        for k in range(n):
            dW, dS = 0.0, 0.0
            for c in range(nc):
                if not known[c]:
                    continue
                oth = 1.0
                for jj in range(n):
                    if jj != k:
                        oth *= f[c, jj]
                dw = (oth if (c >> (n - 1 - k)) & 1 else -oth) / h[k]
                dW += dw
                dS += dw * S[c]
            gS[p, k] = (dS - Sx * dW) / (W if W > 1e-12 else 1.0)
