"""P1 values between nodes by a per-cell rule exact for the cell's 1-D layer profile.

On a screened (q > 0) or drifted problem Ψ is not linear across a cell: in a
wall layer or along a plane wave it follows, along the direction ``n`` of its
gradient, a solution of the 1-D operator ``−½σₙΨ'' − fₙΨ' + (q/λ)Ψ = 0``
(``σₙ = nᵀΣn``), i.e. ``Ψ = a e^{μ₁s} + b e^{μ₂s}`` with ``μ₁,₂`` the roots of
``½σₙμ² + fₙμ − q/λ = 0``. Each cell carries the space

    span{φ₀(s), φ₁(s), t₁, …, t_{d−1}},
    φ₀ = e^{μ₂s} − μ₂φ₁,   φ₁ = (e^{μ₁s} − e^{μ₂s})/(μ₁ − μ₂),

(``s = n·(x − x_c)``, ``t`` the transverse coordinates, ``x_c`` the centroid)
and interpolates the nodal ``Ψₖ`` in it: it reproduces the nodes, is exact
for any such 1-D profile along ``n`` (the wall layer ``sinh``, the plane wave
``e^{−κs}``), and is the linear interpolant for ``μ → 0`` (Laplace). ``n`` is
the direction of the cell's P1 ∇Ψ_h. Values are taken in log space relative
to the cell's smallest V (no underflow), like :mod:`femnav.field._logspace`;
where the interpolant is not safely positive (``Σ Nₖeₖ ≤ 10⁻³ Σ|Nₖ|eₖ``) or a
cell's system is singular the caller keeps the log-space linear value.

Curved walls (:class:`CurvedWalls`): a cell with a facet on a curved
primitive is straight, so a point at distance ``d`` from the true wall is at
``d_h ≠ d`` from the chord; in a costly wall's layer (Ψ ≈ Ψ' d) that is a
relative error ``(d − d_h)/d_h`` of Ψ, unbounded at the chord (1.45 in V on the
annulus at h = 0.16, 400× the nodal error). The point is moved along the
chord's inward normal ``ν`` before evaluating, ``x' = x + (1 − b_k)(d⁺ − d_h)ν``
(``b_k`` the barycentric of the vertex off the facet, ``d`` the distance from
``x`` to the curve along ``−ν``, ``d⁺ = max(d, 0)``):
the distance to the chord becomes the distance to the curve near the facet,
and the vertices do not move (V at the nodes is unchanged).

The V interpolant, blended in before at κh ≥ 0.1, is far from the solution in
a wall layer (log Ψ is not linear there): it missed by a median of 10 at
κh = 0.31 on the annulus.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["CurvedWalls", "LayerRule", "curved_values", "curved_walls", "layer_rule", "layer_values",
           "linear_values"]

_FLOOR = 1e-3  # as P2_FLOOR: the interpolant must be this share of Σ|Nₖ|eₖ
_EXP = 700.0


def _phi(s: np.ndarray, m1: np.ndarray, m2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """φ₀(s), φ₁(s) (broadcast), stable for ``μ₁ → μ₂``."""
    dz = (m1 - m2) * s
    small = np.abs(dz) < 1e-9
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(small, 1.0 + 0.5 * dz, np.expm1(np.minimum(dz, _EXP)) / np.where(small, 1.0, dz))
    e2 = np.exp(np.clip(m2 * s, -_EXP, _EXP))
    p1 = e2 * s * ratio
    return e2 - m2 * p1, p1


class LayerRule:
    """Per-cell tables of the layer rule for a P1 field (see the module docstring).

    ``field`` is a :class:`~femnav.fem.NavigationField` (not imported: its module
    imports this one).

    Attributes
    ----------
    use : (n_cells,) bool
        Cells evaluated by the rule: θ < 1, and every cell with a vertex on a wall or
        obstacle (the rest keep θ's blend of log-space linear Ψ into the V
        interpolant; θ = 1 is the V interpolant).
    wall : (n_cells,) bool
        The cells of :attr:`use` with a vertex on a wall or obstacle: their smooth
        ∇V is the rule's own too.
    origin : (n_cells, d) float
    frame : (n_cells, d, d) float
        Rows ``n, t₁, …``.
    mu : (n_cells, 2) float
    coef : (n_cells, d+1, d+1) float
        Inverse of the nodal collocation matrix: coefficients = ``coef @ e``.
    """

    #: cells per chunk of the tables' construction (its temporaries are ~1.3 KB per 3D cell)
    CHUNK = 1 << 17

    def __init__(self, field: Any):
        p = field.mesh.p.T
        t = field._t
        nc, nv, d = t.shape[0], t.shape[1], p.shape[1]
        self.use = np.zeros(nc, bool)
        self.wall = np.zeros(nc, bool)
        self.origin = np.zeros((nc, d))
        self.frame = np.zeros((nc, d, d))
        self.mu = np.zeros((nc, 2))
        self.coef = np.zeros((nc, nv, nv))
        # rows of a C-ordered copy: np.take of them is 1.5x p[t] of mesh.p.T, 2.3x of a copy
        self._p, self._t = np.ascontiguousarray(p), t
        for a in range(0, nc, self.CHUNK):  # row by row the same arithmetic as in one pass
            self._build(field, slice(a, min(a + self.CHUNK, nc)))

    def _build(self, field: Any, rows: slice) -> None:
        """The tables of the cells ``rows`` (see the class docstring)."""
        p = self._p
        t = self._t[rows]
        lam, pr = field.lam, field.problem
        X = np.take(p, t, axis=0)  # (nc, d+1, d)
        nc, nv, d = X.shape
        Vn = field.V[t]
        e = np.exp(-(Vn - Vn.min(axis=1, keepdims=True)) / lam)
        lg = field._lambda_grad[rows]
        g = np.einsum("nk,nkd->nd", e, np.nan_to_num(lg))
        gn = np.linalg.norm(g, axis=1)
        live = np.isfinite(lg[:, 0, 0]) & (gn > 0)
        n = np.where(live[:, None], g / np.where(gn > 0, gn, 1.0)[:, None], 0.0)
        n[~live, 0] = 1.0
        frame = self.frame[rows]
        frame[:, 0] = n
        if d == 2:
            frame[:, 1] = np.c_[-n[:, 1], n[:, 0]]
        elif d == 3:
            a = np.eye(3)[np.argmin(np.abs(n), axis=1)]
            t1 = a - np.einsum("nd,nd->n", a, n)[:, None] * n
            t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
            frame[:, 1], frame[:, 2] = t1, np.cross(n, t1)
        xc = X.mean(axis=1)
        rates = np.take(field.vertex_rates, t, axis=0).mean(axis=1)  # q, f: the vertices' mean
        q, fn_ = rates[:, 0], np.einsum("nd,nd->n", rates[:, 1:], n)
        sn = np.einsum("na,ab,nb->n", n, pr.sigma, n)
        disc = np.sqrt(fn_ ** 2 + 2 * sn * q / lam)
        mu = np.stack([(-fn_ + disc) / sn, (-fn_ - disc) / sn], 1)
        loc = np.einsum("nkd,njd->nkj", X - xc[:, None], frame)  # (nc, nv, d): s, t…
        p0, p1 = _phi(loc[:, :, 0], mu[:, :1], mu[:, 1:])
        M = np.concatenate([p0[..., None], p1[..., None], loc[:, :, 1:]], axis=2)
        ok = live & np.isfinite(M).all(axis=(1, 2)) & (mu != 0).any(axis=1)
        # θ = 1 (κh ≥ 0.5 at every vertex: plane waves, V linear): the V interpolant stays,
        # except in wall cells; there the rule, along the P1 ∇Ψ_h direction, missed by 17×
        # more at κh = 5 (channel). In a cell on a costly wall log Ψ is far from linear at
        # any κh: V linear across it put ∇V ≈ (φ − V)/h (200 where λ/d ≈ 4 on the floor
        # plan, h = 0.1), and the closed loop paid 1.9× V in control effort
        wall = field.wall_vertices[t].any(axis=1)
        ok &= (field.vertex_blend[t].mean(axis=1) < 1.0) | wall
        coef = self.coef[rows]
        if ok.any():  # the Frobenius condition number ‖M‖‖M⁻¹‖ (≥ the 2-norm one), < 1e10
            sel = np.flatnonzero(ok)
            Ms = M[sel] if len(sel) < len(M) else M  # gathered once (not for det, inv, norm)
            nz = np.linalg.det(Ms) != 0  # exactly singular: no inverse
            sel, Ms = sel[nz], (Ms if nz.all() else Ms[nz])
            inv = np.linalg.inv(Ms)
            with np.errstate(over="ignore", invalid="ignore"):
                cond = np.linalg.norm(Ms, axis=(1, 2)) * np.linalg.norm(inv, axis=(1, 2))
            good = np.isfinite(cond) & (cond < 1e10)
            coef[sel[good]] = inv[good]
            ok[:] = False
            ok[sel[good]] = True
        self.wall[rows] = ok & wall
        self.use[rows] = ok
        self.origin[rows] = xc
        self.mu[rows] = mu

    def values(self, cells: np.ndarray, bary: np.ndarray, Vn: np.ndarray, lam: float,
               want_grad: bool = False) -> tuple[np.ndarray, np.ndarray] | tuple[
                   np.ndarray, np.ndarray, np.ndarray]:
        """V by the rule at points in ``cells`` (all in :attr:`use`) and where it holds.

        Parameters
        ----------
        cells : (K,) int
        bary : (K, d+1) float
        Vn : (K, d+1) float
            V at the cells' vertices.
        lam : float
        want_grad : bool
            Also return ``∇V = −λ Σ∇Nₖeₖ / Σ Nₖeₖ`` (the rule's own gradient).

        Returns
        -------
        V : (K,) float
            Meaningful where ``ok``.
        ok : (K,) bool
        grad : (K, d) float
            With ``want_grad`` only.
        """
        x = np.einsum("nk,nkd->nd", bary, np.take(self._p, self._t[cells], axis=0))
        loc = np.einsum("nd,njd->nj", x - self.origin[cells], self.frame[cells])
        mu = self.mu[cells]
        p0, p1 = _phi(loc[:, 0], mu[:, 0], mu[:, 1])
        basis = np.concatenate([p0[:, None], p1[:, None], loc[:, 1:]], axis=1)
        N = np.einsum("nj,njk->nk", basis, self.coef[cells])  # cardinal functions
        m = Vn.min(axis=1)
        e = np.exp(-(Vn - m[:, None]) / lam)
        s = np.einsum("nk,nk->n", N, e)
        ok = s > _FLOOR * np.einsum("nk,nk->n", np.abs(N), e)
        ok &= np.isfinite(s)
        sd = np.where(ok, s, 1.0)
        V = m - lam * np.log(sd)
        if not want_grad:
            return V, ok
        fr = self.frame[cells]
        e1 = np.exp(np.clip(mu[:, 0] * loc[:, 0], -_EXP, _EXP))
        d0, d1 = -mu[:, 0] * mu[:, 1] * p1, e1 + mu[:, 1] * p1  # φ₀', φ₁'
        dbasis = np.concatenate([(d0[:, None] * fr[:, 0])[:, None], (d1[:, None] * fr[:, 0])[:, None],
                                 fr[:, 1:]], axis=1)  # (K, d+1, d)
        dN = np.einsum("njd,njk->nkd", dbasis, self.coef[cells])
        return V, ok, -lam * np.einsum("nkd,nk->nd", dN, e) / sd[:, None]


def layer_rule(field: Any) -> LayerRule | None:
    """The :class:`LayerRule` of a P1 field, or None where it does not apply.

    None for Laplace problems without drift (the log-space linear Ψ is already
    exact for their 1-D profile), singular noise, a loaded field without stored
    :attr:`~NavigationField.vertex_rates` (an older file); the caller leaves out
    fields with their own nodal gradient (e.g. periodic).
    """
    if field.order != 1 or field.problem.singular or field.vertex_rates is None:
        return None
    rule = LayerRule(field)
    return rule if rule.use.any() else None


def linear_values(bary: np.ndarray, Vn: np.ndarray, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """Log-space linear Ψ at barycentrics that may be negative (points just outside
    the cell): ``V : (K,)`` and ``ok : (K,)`` (Ψ safely positive, as :meth:`LayerRule.values`)."""
    m = Vn.min(axis=1)
    e = np.exp(-(Vn - m[:, None]) / lam)
    s = np.einsum("nk,nk->n", bary, e)
    ok = s > _FLOOR * np.einsum("nk,nk->n", np.abs(bary), e)
    return m - lam * np.log(np.where(ok, s, 1.0)), ok


class CurvedWalls:
    """The cells of a P1 field with a facet on a curved primitive (see the module
    docstring), and the shift of points in them.

    Attributes
    ----------
    cell : (n_cells,) int
        Per cell the row into the tables below, or −1.
    normal : (k, d) float
        The facet's unit normal into the cell.
    anchor : (k, d) float
        A vertex of the facet.
    off : (k,) int
        The local index of the cell's vertex off the facet.
    curve : (k,) int
        Index into ``curves``.
    curves : tuple
        With ``project(x)`` (radial projection onto the curve).
    """

    def __init__(self, field: Any):
        wm = field.wmesh
        mesh = field.mesh
        p, t = mesh.p.T, field._t
        # the WorldMesh's compiled facet tables (scikit-fem's own, built on first use,
        # took 1.1 s at 364k tetrahedra): boundary facets have one cell in both
        facets = np.asarray(wm.facets).T[wm.curve_facets]  # (k, d)
        owner = np.asarray(wm.f2t)[0, wm.curve_facets]
        self.cell = np.full(len(t), -1)
        keep = np.ones(len(owner), bool)
        _, first = np.unique(owner, return_index=True)
        keep[:] = False
        keep[first] = True  # one curved facet per cell
        facets, owner, ci = facets[keep], owner[keep], np.asarray(wm.curve_index)[keep]
        tc = t[owner]
        off = np.argmax(~(tc[:, :, None] == facets[:, None, :]).any(axis=2), axis=1)
        F = p[facets]
        d = p.shape[1]
        if d == 2:
            e = F[:, 1] - F[:, 0]
            nrm = np.c_[-e[:, 1], e[:, 0]]
        else:
            nrm = np.cross(F[:, 1] - F[:, 0], F[:, 2] - F[:, 0])
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        opp = p[tc[np.arange(len(tc)), off]]
        nrm *= np.sign(np.einsum("kd,kd->k", opp - F[:, 0], nrm))[:, None]
        self.cell[owner] = np.arange(len(owner))
        self.normal, self.anchor, self.off, self.curve = nrm, F[:, 0], off, ci
        self.curves = tuple(wm.curves)
        self._p, self._t = p, t  # the cells' vertices gathered per query: p[t] whole was
        self._lg = field._lambda_grad  # 0.6 GB at 6.6M tetrahedra

    def shifted(self, cells: np.ndarray, bary: np.ndarray) -> np.ndarray:
        """Barycentrics ``(K, d+1)`` of the moved points ``x'`` (points in ``cells``,
        all with :attr:`cell` ≥ 0); they may be slightly negative."""
        row = self.cell[cells]
        x = np.einsum("nk,nkd->nd", bary, self._p[self._t[cells]])
        nu = self.normal[row]
        dh = np.einsum("nd,nd->n", x - self.anchor[row], nu)
        dist = np.zeros(len(x))
        for c in np.unique(self.curve[row]):
            sel = np.flatnonzero(self.curve[row] == c)
            xs, ns = x[sel], nu[sel]
            dn = np.zeros(sel.size)  # the distance from x to the curve along −ν
            for _ in range(4):  # the point x − dn ν onto the curve (radial projection)
                z = xs - dn[:, None] * ns
                dn += np.einsum("nd,nd->n", z - self.curves[c].project(z), ns)
            dist[sel] = np.maximum(dn, 0.0)
        boff = bary[np.arange(len(x)), self.off[row]]
        shift = ((1.0 - boff) * (dist - dh))[:, None] * nu
        return bary + np.einsum("nkd,nd->nk", self._lg[cells], shift)


def curved_walls(field: Any) -> CurvedWalls | None:
    """The :class:`CurvedWalls` of a P1 field, or None (no curved facets); the caller
    leaves out fields with their own nodal gradient (e.g. periodic)."""
    wm = field.wmesh
    if field.order != 1 or not len(getattr(wm, "curve_facets", ())) or not wm.curves:
        return None
    return CurvedWalls(field)


def layer_values(field: Any, cells: np.ndarray, bary: np.ndarray, Vn: np.ndarray, V: np.ndarray,
                 theta: np.ndarray, lin: np.ndarray, want_grad: bool, smooth: bool = False
                 ) -> tuple[np.ndarray, np.ndarray] | None:
    """Overwrite the log-space linear ``V : (K,)`` of P1 points by the layer rule and
    the curved-wall shift (in place), for :meth:`NavigationField.evaluate_located`.

    Parameters
    ----------
    field : NavigationField
        With ``_layer`` (:class:`LayerRule` or None) and ``_walls``
        (:class:`CurvedWalls` or None).
    cells : (K,) int
    bary : (K, d+1) float
    Vn : (K, d+1) float
        V at the cells' vertices.
    V : (K,) float
        The log-space linear values; changed in place.
    theta : (K,) float
        The cells' blend θ; ``lin`` the points with θ > 0. Points in cells the
        rule leaves out keep θ's blend into the V interpolant.
    lin : (K,) int
    want_grad : bool
        Also return the rule's own gradient.
    smooth : bool
        Which gradient the caller returns: the smooth one takes the rule's in the
        rule's wall cells only (:attr:`LayerRule.wall`), the element one wherever
        θ < 1 too.

    Returns
    -------
    None, or ``(points, grad)``: indices into the K points and their ∇V ``(k, d)``
    by the rule (``want_grad`` only; element gradient: points with θ < 1 or in a
    wall cell; where θ = 1 elsewhere the element gradient stays the V
    interpolant's, which the error estimator's recovery of V at κh ≥ 0.5 is
    compared with).
    """
    rule, lam = field._layer, field.lam
    out = None
    vlin = lin
    if rule is not None:
        on = rule.use[cells]
        vlin = lin[~on[lin]]
        idx = np.flatnonzero(on)
        if idx.size:
            res = rule.values(cells[idx], bary[idx], Vn[idx], lam, want_grad=want_grad)
            ok = res[1]
            V[idx[ok]] = res[0][ok]
            wall = rule.wall[cells[idx]]
            keep = ok & (wall if smooth else wall | (theta[idx] < 1.0))
            if want_grad:
                out = (idx[keep], res[2][keep])
    if vlin.size:
        V[vlin] += theta[vlin] * (np.einsum("nk,nk->n", bary[vlin], Vn[vlin]) - V[vlin])
    curved_values(field, cells, bary, V, Vn)
    return out


def curved_values(field: Any, cells: np.ndarray, bary: np.ndarray, V: np.ndarray,
                  Vn: np.ndarray | None = None) -> None:
    """Overwrite ``V : (K,)`` (in place) at the points in cells on a curved wall by V at
    the point moved to its distance from the curve (:class:`CurvedWalls`), by the
    layer rule where it applies; ``Vn : (K, d+1)`` V at the cells' vertices
    (gathered when None)."""
    rule, walls, lam = field._layer, field._walls, field.lam
    if walls is None:
        return
    jdx = np.flatnonzero(walls.cell[cells] >= 0)
    if not jdx.size:
        return
    Vj = field.V[field._t[cells[jdx]]] if Vn is None else Vn[jdx]
    b2 = walls.shifted(cells[jdx], bary[jdx])
    v, ok = linear_values(b2, Vj, lam)
    on = np.zeros(jdx.size, bool) if rule is None else rule.use[cells[jdx]]
    if on.any():
        v[on], ok[on] = rule.values(cells[jdx[on]], b2[on], Vj[on], lam)
    V[jdx[ok]] = v[ok]
