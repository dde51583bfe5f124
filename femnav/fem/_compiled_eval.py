"""Compiled (numba) per-point pieces of the rollout kernel: the location walk and u*.

* :func:`walk` — the simplex containing a point, walking from a previous one
  across the face of the most negative barycentric (the arithmetic of
  :meth:`RolloutDomain.relocate`); −1 when the walk meets the mesh boundary, a
  degenerate cell or its step limit: the caller then asks the
  :class:`~femnav.fem.PointLocator` (so concave boundaries and exits are
  decided by the one locator).
* :func:`grad_p1`, :func:`grad_p2` — ∇V at a located point, the formulas of
  :meth:`NavigationField.evaluate_located` (P1 smooth: Ψ-weighted ``psi_gradient``
  blended by θ into ``nodal_gradient``; P2: isoparametric, Newton-inverted curved
  cells, log-space Ψ_h, the red-refinement P1 fallback) on the arrays of
  :meth:`NavigationField.compiled_tables`, one point at a time with preallocated
  scratch. ``tests/test_rollout_speed.py`` checks them against ``evaluate_located``
  to rounding at random located points: the numpy evaluation stays the reference
  (and the one used by every batch query); these are its per-point transcription.

Without numba the module imports and :data:`AVAILABLE` is False (the numpy
kernel then runs everywhere).
"""

from __future__ import annotations

import math

import numpy as np

from .._compat import HAVE_NUMBA as AVAILABLE
from .._compat import jit
from ..field import PSI_FLOOR

__all__ = ["AVAILABLE", "jit", "walk", "layer_p1", "value_grad_p1", "grad_p1", "eval_p1", "grad_p2",
           "WALK_STEPS"]

WALK_STEPS = 24  # neighbour steps of a walk before asking the locator
_EXP_MAX = 700.0  # as femnav.field._logspace


@jit
def _bary(geo, c, x, out):
    """Barycentrics of ``x : (d,)`` in simplex ``c`` into ``out : (d+1,)``; their minimum."""
    d = x.shape[0]
    tot = 0.0
    for i in range(d):
        s = 0.0
        for k in range(d):
            s += geo[c, d + i * d + k] * (x[k] - geo[c, k])
        out[i + 1] = s
        tot += s
    out[0] = 1.0 - tot
    mn = out[0]
    for i in range(1, d + 1):
        if out[i] < mn or out[i] != out[i]:
            mn = out[i]
    return mn


@jit
def walk(geo, nbr, c, x, out):
    """Cell containing ``x`` found by walking from cell ``c`` (barycentrics into
    ``out``), or −1 (boundary face, NaN, or :data:`WALK_STEPS` exhausted)."""
    nv = out.shape[0]
    for _ in range(WALK_STEPS):
        mn = _bary(geo, c, x, out)
        if mn >= 0:
            return c
        if mn != mn:
            return -1
        face = 0
        for i in range(1, nv):
            if out[i] < out[face]:
                face = i
        c = nbr[c, face]
        if c < 0:
            return -1
    return -1


@jit
def _einsum_sum(p, n):
    """``Σₖ p[k]`` in the order numpy's ``einsum("nk,nk->n")`` adds n ≤ 4 products
    (two lanes: ``(p₀ + p₂) + (p₁ + p₃)``, measured on numpy 2.x), so the compiled
    values are the numpy evaluation's doubles; in order beyond 4."""
    if n > 4:
        s = 0.0
        for k in range(n):
            s += p[k]
        return s
    even = p[0] + p[2] if n > 2 else p[0]
    odd = (p[1] + p[3] if n > 3 else p[1]) if n > 1 else 0.0
    return even + odd


@jit
def _einsum_dot(a, b, n):
    """``Σₖ a[k] b[k]`` in :func:`_einsum_sum`'s order."""
    if n > 4:
        s = 0.0
        for k in range(n):
            s += a[k] * b[k]
        return s
    even = a[0] * b[0] + a[2] * b[2] if n > 2 else a[0] * b[0]
    odd = (a[1] * b[1] + a[3] * b[3] if n > 3 else a[1] * b[1]) if n > 1 else 0.0
    return even + odd


@jit
def _log_weights(Vn, b, lam, w):
    """:func:`femnav.field._logspace.psi_weights` for one point: V, weights into ``w``."""
    n = Vn.shape[0]
    m = Vn[0]
    for k in range(1, n):
        m = min(m, Vn[k])
    for k in range(n):
        ek = 1.0 if Vn[k] == m else math.exp(-(Vn[k] - m) / lam)  # exp(−0) = 1: saved
        w[k] = max(b[k], 0.0) * ek
    s = _einsum_sum(w, n)
    V = m - lam * math.log(max(s, PSI_FLOOR))
    if not s > 1e-250:  # on the face opposite the smallest V: log-sum-exp
        zmax = -np.inf
        for k in range(n):
            bk = max(b[k], 0.0)
            w[k] = (math.log(bk) if bk > 0 else -np.inf) - Vn[k] / lam
            zmax = max(zmax, w[k])
        tot = 0.0
        for k in range(n):
            tot += math.exp(w[k] - zmax)
        V = -lam * (zmax + math.log(tot))
    for k in range(n):
        w[k] = math.exp(min((V - Vn[k]) / lam, _EXP_MAX))
    return V


@jit
def _phi(s, m1, m2):
    """φ₀(s), φ₁(s) of :mod:`femnav.fem._layer_eval` for one point (stable for μ₁ → μ₂)."""
    dz = (m1 - m2) * s
    if abs(dz) < 1e-9:
        ratio = 1.0 + 0.5 * dz
    else:
        ratio = math.expm1(min(dz, _EXP_MAX)) / dz
    e2 = math.exp(min(max(m2 * s, -_EXP_MAX), _EXP_MAX))
    p1 = e2 * s * ratio
    return e2 - m2 * p1, p1


@jit
def layer_p1(lay, t, c, b, Vn, lam, want_grad, g, s_l):
    """V by the layer rule (:meth:`femnav.fem._layer_eval.LayerRule.values`) at
    barycentrics ``b`` of cell ``c`` with vertex values ``Vn``, NaN where its Ψ is
    not safely positive; with ``want_grad`` the rule's ∇V into ``g : (d,)``.
    ``lay`` = ``(flag, p, origin, frame, mu, coef)`` (:attr:`NavigationField._layer_tables`),
    ``s_l : (2d + 2(d+1),)`` scratch."""
    _, p, org, frm, mu, coef = lay
    nv, d = t.shape[1], p.shape[1]
    s_x, s_b, s_e = s_l[:d], s_l[d:d + nv], s_l[d + nv:d + 2 * nv]
    for a in range(d):
        x = 0.0
        for k in range(nv):
            x += b[k] * p[t[c, k], a]
        s_x[a] = x - org[c, a]
    loc0 = 0.0
    for a in range(d):
        loc0 += s_x[a] * frm[c, 0, a]
    for j in range(1, d):
        s = 0.0
        for a in range(d):
            s += s_x[a] * frm[c, j, a]
        s_b[j + 1] = s
    m1, m2 = mu[c, 0], mu[c, 1]
    p0, p1 = _phi(loc0, m1, m2)
    s_b[0], s_b[1] = p0, p1
    m = Vn[0]
    for k in range(1, nv):
        m = min(m, Vn[k])
    tot, tot_abs = 0.0, 0.0
    for k in range(nv):
        n_k = 0.0
        for j in range(nv):
            n_k += s_b[j] * coef[c, j, k]
        s_e[k] = math.exp(-(Vn[k] - m) / lam)
        tot += n_k * s_e[k]
        tot_abs += abs(n_k) * s_e[k]
    if not (tot > 1e-3 * tot_abs) or not math.isfinite(tot):  # _layer_eval._FLOOR
        return np.nan
    val = m - lam * math.log(tot)
    if want_grad:
        e1 = math.exp(min(max(m1 * loc0, -_EXP_MAX), _EXP_MAX))
        d0, d1 = -m1 * m2 * p1, e1 + m2 * p1  # φ₀', φ₁'
        for a in range(d):
            s = 0.0
            for k in range(nv):
                dn = (d0 * coef[c, 0, k] + d1 * coef[c, 1, k]) * frm[c, 0, a]
                for j in range(1, d):
                    dn += frm[c, j, a] * coef[c, j + 1, k]
                s += dn * s_e[k]
            g[a] = -lam * s / tot
    return val


@jit
def value_grad_p1(t, V, theta, gpsi, gnod, lay, lam, c, b, want_grad, g, s_v, s_w, s_g, s_l):
    """P1 V at barycentrics ``b`` of cell ``c`` (returned) and, with ``want_grad``, the
    smooth ∇V into ``g : (d,)`` (scratch ``s_v, s_w : (d+1,)``, ``s_g : (d,)``,
    ``s_l``: :func:`layer_p1`'s): the arithmetic of
    :meth:`NavigationField.evaluate_located` in its order (the same doubles
    outside layer-rule cells), the layer rule ``lay`` where its flag is 1 (V) or
    2 (V and ∇V: a wall cell), and in bare cells (3, or 4 with the rule's V: no free
    vertex) ∇V of the V recovery; no curved-wall shift."""
    nv, d = t.shape[1], g.shape[0]
    th = 0.0
    for k in range(nv):
        s_v[k] = V[t[c, k]]
        th += theta[t[c, k]]
    th /= nv
    val = _log_weights(s_v, b, lam, s_w)
    flag = lay[0][c] if lay[0].shape[0] > 0 else 0
    s_r, rule_g = s_l[s_l.shape[0] - d:], False
    if flag == 1 or flag == 2 or flag == 4:  # the layer rule's V (no blend into V's interpolant)
        vr = layer_p1(lay, t, c, b, s_v, lam, want_grad and flag == 2, s_r, s_l)
        if vr == vr:
            val, rule_g = vr, flag == 2
    elif th > 0.0:  # blended into the interpolant of V (raw barycentrics)
        val += th * (_einsum_dot(b, s_v, nv) - val)
    if not want_grad:
        return val
    for i in range(d):
        g[i] = 0.0
        s_g[i] = 0.0
    for k in range(nv):
        node, bk = t[c, k], max(b[k], 0.0)
        wb = s_w[k] * bk
        for i in range(d):
            g[i] += wb * gpsi[node, i]
            s_g[i] += bk * gnod[node, i]
    if th >= 1.0:
        for i in range(d):
            g[i] = s_g[i]
    elif th > 0.0:
        for i in range(d):
            g[i] = g[i] + th * (s_g[i] - g[i])
    if rule_g:  # a wall cell: the rule's own gradient
        for i in range(d):
            g[i] = s_r[i]
    elif flag >= 3:  # a bare cell (every vertex on a wall): the V recovery
        for i in range(d):
            g[i] = s_g[i]
    return val


@jit
def grad_p1(t, V, theta, gpsi, gnod, lay, lam, c, b, g, s_v, s_w, s_g, s_l):
    """P1 smooth ∇V at barycentrics ``b`` of cell ``c`` into ``g : (d,)``
    (:func:`value_grad_p1`; the rollout kernel's call)."""
    value_grad_p1(t, V, theta, gpsi, gnod, lay, lam, c, b, True, g, s_v, s_w, s_g, s_l)


@jit
def eval_p1(t, V, theta, gpsi, gnod, lay, lam, cells, bary, want_grad, val, grad):
    """:func:`value_grad_p1` at located points ``cells : (K,)``, ``bary : (K, d+1)`` into
    ``val : (K,)`` and (``want_grad``) ``grad : (K, d)``; NaN where ``cells < 0``."""
    nv, d = t.shape[1], gpsi.shape[1]
    s_v, s_w = np.empty(nv), np.empty(nv)
    s_g, g, s_l = np.empty(d), np.empty(d), np.empty(2 * d + 2 * nv)
    for j in range(cells.shape[0]):
        if cells[j] < 0:  # outside: NaN
            val[j] = np.nan
            if want_grad:
                for i in range(d):
                    grad[j, i] = np.nan
            continue
        val[j] = value_grad_p1(t, V, theta, gpsi, gnod, lay, lam, cells[j], bary[j], want_grad,
                               g, s_v, s_w, s_g, s_l)
        if want_grad:
            for i in range(d):
                grad[j, i] = g[i]


@jit
def _p2_shape(b, edges, N, dl):
    nv = b.shape[0]
    for k in range(N.shape[0]):
        for i in range(nv):
            dl[k, i] = 0.0
    for i in range(nv):
        N[i] = b[i] * (2 * b[i] - 1)
        dl[i, i] = 4 * b[i] - 1
    for k in range(edges.shape[0]):
        i, j = edges[k, 0], edges[k, 1]
        N[nv + k] = 4 * b[i] * b[j]
        dl[nv + k, i] = 4 * b[j]
        dl[nv + k, j] = 4 * b[i]


@jit
def _jac_inv(nodes_idx, doflocs, dl, J, Ji):
    """Isoparametric ``J = dx/dξ`` at the shape derivatives ``dl`` and its inverse (d ≤ 3)."""
    d = J.shape[0]
    for a in range(d):
        for j in range(d):
            s = 0.0
            for k in range(nodes_idx.shape[0]):
                s += doflocs[nodes_idx[k], a] * (dl[k, j + 1] - dl[k, 0])
            J[a, j] = s
    if d == 2:
        det = J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]
        Ji[0, 0], Ji[0, 1] = J[1, 1] / det, -J[0, 1] / det
        Ji[1, 0], Ji[1, 1] = -J[1, 0] / det, J[0, 0] / det
    else:
        det = (J[0, 0] * (J[1, 1] * J[2, 2] - J[1, 2] * J[2, 1])
               - J[0, 1] * (J[1, 0] * J[2, 2] - J[1, 2] * J[2, 0])
               + J[0, 2] * (J[1, 0] * J[2, 1] - J[1, 1] * J[2, 0]))
        for a in range(3):
            for j in range(3):
                a1, a2 = (j + 1) % 3, (j + 2) % 3
                j1, j2 = (a + 1) % 3, (a + 2) % 3
                Ji[a, j] = (J[a1, j1] * J[a2, j2] - J[a1, j2] * J[a2, j1]) / det


@jit
def grad_p2(t, dofs, V, lgs, curved, doflocs, p, subm, subs, edges, lam, floor, c, b0, g,
            b, lg, N, dl, Vd, e, J, Ji, x, sv, sw):
    """P2 ∇V (:func:`femnav.fem._p2.eval_p2`) at barycentrics ``b0`` of the straight
    cell ``c`` into ``g : (d,)``; the rest are scratch arrays."""
    nv, d, nl = b0.shape[0], g.shape[0], dofs.shape[1]
    cd = dofs[c]
    for i in range(nv):
        b[i] = b0[i]
        for a in range(d):
            lg[i, a] = lgs[c, i, a]
    if curved[c]:  # invert x(ξ) by Newton from the affine guess
        for a in range(d):
            s = 0.0
            for k in range(nv):
                s += b0[k] * p[t[c, k], a]
            x[a] = s
        for _ in range(4):
            _p2_shape(b, edges, N, dl)
            _jac_inv(cd, doflocs, dl, J, Ji)
            for a in range(d):
                r = x[a]
                for k in range(nl):
                    r -= N[k] * doflocs[cd[k], a]
                sv[a] = r
            tot = 0.0
            for j in range(d):
                s = 0.0
                for a in range(d):
                    s += Ji[j, a] * sv[a]
                b[j + 1] += s
                tot += b[j + 1]
            b[0] = 1.0 - tot
        _p2_shape(b, edges, N, dl)
        _jac_inv(cd, doflocs, dl, J, Ji)
        for a in range(d):
            s = 0.0
            for j in range(d):
                lg[j + 1, a] = Ji[j, a]
                s += Ji[j, a]
            lg[0, a] = -s
    _p2_shape(b, edges, N, dl)
    m = np.inf
    for k in range(nl):
        Vd[k] = V[cd[k]]
        m = min(m, Vd[k])
    s, sa = 0.0, 0.0
    for k in range(nl):
        e[k] = math.exp(-(Vd[k] - m) / lam)
        s += N[k] * e[k]
        sa += abs(N[k]) * e[k]
    if s > floor * sa:
        for a in range(d):
            acc = 0.0
            for k in range(nl):
                dn = 0.0
                for i in range(nv):
                    dn += dl[k, i] * lg[i, a]
                acc += e[k] * dn
            g[a] = -lam * acc / s
        return
    # Ψ_h not resolved: log-space P1 on the red refinement (the piece containing b)
    best, sb = -np.inf, 0
    for q in range(subm.shape[0]):
        mn = np.inf
        for i in range(nv):
            bi = 0.0
            for j in range(nv):
                bi += subm[q, i, j] * b[j]
            mn = min(mn, bi)
        if mn > best:
            best, sb = mn, q
    for i in range(nv):
        bi = 0.0
        for j in range(nv):
            bi += subm[sb, i, j] * b[j]
        N[i] = bi  # the piece's barycentrics
        sv[i] = Vd[subs[sb, i]]
    _log_weights(sv[:nv], N[:nv], lam, sw)
    for a in range(d):
        acc = 0.0
        for i in range(nv):
            gb = 0.0
            for j in range(nv):
                gb += subm[sb, i, j] * lg[j, a]
            acc += sw[i] * gb
        g[a] = -lam * acc
