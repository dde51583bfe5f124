"""The grid and its rows (2n + 1 points, more for a full Σ) for :func:`~femnav.grid.solve_implicit`.

(About 500 lines, because the rows, the surface crossings they need and the ghost
values those crossings leave share one bookkeeping of links, kept in one place.)

:func:`grid_axes` places the nodes; :func:`grid_rows` builds, axis by axis,
the weights of each unknown's 2n neighbours: ``½Σ_kk`` times the
Shortley–Weller second difference and the upwinded drift, as jump rates along
the axes and one face diagonal (:func:`drift_rates`, each divided by the link's
θ), all ≥ 0, so the matrix is an M-matrix. A neighbour inside a part given by a
signed distance is replaced by the point where the grid line crosses the
part's surface (found by :func:`crossings`), at distance ``θh`` (θ ∈ (0, 1]);
its cost φ there becomes a boundary value of its own. The second difference
on the uneven spacing ``θ₋h, θ₊h``,

    Ψ_kk ≈ 2/(θ₋ + θ₊)h² · [(Ψ₊ − Ψ₀)/θ₊ − (Ψ₀ − Ψ₋)/θ₋],

keeps positive weights and is first order locally, which makes V second order
(the local error O(h) sits on O(1/h) nodes next to a surface of codimension
one, against O(h²) elsewhere). Parts given by predicates keep the staircase
(θ = 1, the node inside). θ is clipped at :data:`THETA_MIN` (weights up to
1/θ_min times the usual ones; a node nearer a surface than that belongs to the
part, :func:`femnav.grid._solve._on_surface`). A part thinner than a cell that lies between
two unknowns is caught where ``d_i + d_j`` is below the link's length
(:func:`_thin_links`). A general Σ is split over lattice directions, the
axes and face diagonals (:func:`directions`), when it is diagonally dominant
in grid units.

Degenerate noise (Σ_kk = 0 on some axes). The weight toward a neighbour is 0
where neither diffusion (Σ_kk = 0) nor drift (``±f_k ≤ 0``) carries the process
there; such links are dropped, so a boundary node is used exactly where the
process can exit through it (Fichera's condition, as ``dirichlet="exit"`` of
the finite elements; ``"all"`` is the same on a grid: a boundary value with
zero weight has no effect). A boundary value that is not imposed (NaN:
:data:`~femnav.NO_CONDITION` or a :class:`~femnav.Condition` whose mask is
False) drops its link too: no flux through that face (the natural outflow
condition there).
"""

from __future__ import annotations

import numpy as np

from ..errors import ProblemError
from ..field import PSI_FLOOR

__all__ = ["grid_axes", "grid_rows", "directions", "crossings", "ghost_values", "THETA_MIN"]

THETA_MIN = 1e-2
_ILLINOIS_STEPS = 4


def grid_axes(world, h):
    """Origin ``(n,)``, spacing ``(n,)`` and node counts ``(n,)`` of the grid of ``world``
    at spacing ``h`` (a number or one per axis), rounded to fit the box."""
    b = np.asarray(world.bounds)
    n = world.dim
    try:
        hs = np.broadcast_to(np.asarray(h, dtype=float), (n,)).copy()
    except (TypeError, ValueError):
        raise ProblemError(f"h={h!r} must be a number > 0 or one per axis ({n})") from None
    if not np.all(np.isfinite(hs) & (hs > 0)):
        raise ProblemError(f"h={h!r} must be a number > 0 or one per axis ({n})")
    L = b[:, 1] - b[:, 0]
    counts = np.empty(n, np.int64)
    for k, per in enumerate(world.periodic):
        m = int(round(L[k] / hs[k]))
        counts[k] = max(3, m) if per else max(3, m + 1)
    spacing = np.where(world.periodic, L / counts, L / (counts - 1))
    return b[:, 0].copy(), spacing, counts


def crossings(world, xi: np.ndarray, xj: np.ndarray, only: str | None = None):
    """First crossing of a signed-distance part on the segments ``xi → xj``.

    Parameters
    ----------
    world : ImplicitWorld
    xi : (K, n) float
        Free points (every part's function > 0 there).
    xj : (K, n) float
        Points inside some part (periodic coordinates unwrapped).
    only : str, optional
        Test this part only.

    Returns
    -------
    theta : (K,) float
        Fraction of the segment at the first crossing (Illinois regula falsi on
        the signed distance, :data:`_ILLINOIS_STEPS` steps), 1 where no part
        with a distance contains ``xj``; clipped to ``[THETA_MIN, 1]``.
    part : (K,) int
        Index into ``world.part_names`` of the crossed part, −1 where none.
    """
    K = len(xi)
    theta, part = np.ones(K), np.full(K, -1)
    names = world.part_names
    for name in (*world.obstacles, *world.goals) if only is None else (only,):
        dj = world.distance(name, world.wrap(xj.copy()))
        if dj is None:
            continue  # a predicate: the staircase
        sel = np.flatnonzero(dj <= 0)
        if sel.size == 0:
            continue
        a, b = xi[sel], xj[sel]
        fa = world.distance(name, world.wrap(a.copy()))
        fa = np.maximum(fa, 0.0)
        fb = dj[sel]
        lo, hi, side = np.zeros(sel.size), np.ones(sel.size), np.zeros(sel.size)
        for _ in range(_ILLINOIS_STEPS):
            t = np.clip((lo * fb - hi * fa) / np.minimum(fb - fa, -1e-300), lo, hi)
            ft = world.distance(name, world.wrap(a + t[:, None] * (b - a)))
            pos = ft > 0
            lo, fa_new = np.where(pos, t, lo), np.where(pos, ft, fa)
            hi, fb_new = np.where(pos, hi, t), np.where(pos, fb, ft)
            fb_new = np.where(pos & (side == 1), 0.5 * fb_new, fb_new)  # Illinois
            fa_new = np.where(~pos & (side == -1), 0.5 * fa_new, fa_new)
            fa, fb, side = fa_new, fb_new, np.where(pos, 1, -1)
        t = np.clip((lo * fb - hi * fa) / np.minimum(fb - fa, -1e-300), lo, hi)
        better = t < theta[sel]
        theta[sel[better]] = t[better]
        part[sel[better]] = names.index(name)
    return np.clip(theta, THETA_MIN, 1.0), part


def directions(sigma, hs):
    """The monotone decomposition ``Σ = Σ_e w_e (a_e∘h)(a_e∘h)ᵀ`` over lattice directions.

    In grid units ``S̃ = Σ / (h hᵀ)``, each pair of axes k < l with ``S̃_kl ≠ 0``
    takes the diagonal ``a = e_k + sign(S̃_kl) e_l`` with ``w = |S̃_kl|``, and each
    axis ``w_k = S̃_kk − Σ_{l≠k} |S̃_kl|``, which must be ≥ 0 (Σ diagonally
    dominant in grid units; then every weight is ≥ 0 and the matrix an M-matrix).

    Parameters
    ----------
    sigma : (n, n) float
    hs : (n,) float

    Returns
    -------
    list of (a : (n,) int, w : float)
        ``½w`` is the weight of the second difference along ``±a∘h`` (the drift's
        rates along the same directions: :func:`drift_rates`).

    Raises
    ------
    ProblemError
        When some ``w_k < 0``: no decomposition within the 3ⁿ stencil's axes and
        face diagonals; the message names Σ, h and what to change.
    """
    S = np.asarray(sigma, dtype=float)
    n = len(S)
    St = S / np.outer(hs, hs)
    scale = np.abs(St).max()
    off = np.where(np.abs(St) > 1e-12 * scale, St, 0.0)
    np.fill_diagonal(off, 0.0)
    wk = np.diag(St) - np.abs(off).sum(axis=1)
    if np.any(wk < -1e-12 * scale):
        k = int(np.argmin(wk))
        raise ProblemError(
            f"sigma={S.tolist()} with h={hs.tolist()}: no monotone stencil on the grid's axes "
            f"and face diagonals (axis {k}: Σ_kk/h_k² = {St[k, k]:.4g} < Σ_l |Σ_kl|/(h_k h_l) "
            f"= {np.abs(off[k]).sum():.4g}); Σ must be diagonally dominant in grid units: "
            "choose h per axis so that it is, or rotate the coordinates to Σ's axes")
    out = [(np.eye(n, dtype=int)[k], max(float(wk[k]), 0.0)) for k in range(n)]
    for k in range(n):
        for m in range(k + 1, n):
            if off[k, m] != 0.0:
                a = np.zeros(n, int)
                a[k], a[m] = 1, int(np.sign(off[k, m]))
                out.append((a, abs(float(off[k, m]))))
    return out


def _thin_links(world, Xf, step, flat, nb, free, dist, rows=None):
    """Links between two unknowns that pass through a part given by a signed distance.

    A link of length L can only meet the part where ``d_i + d_j < L`` (d is
    1-Lipschitz); there the points at 1/4, 1/2 and 3/4 of it are tested, and
    the first inside one brackets the crossing (:func:`crossings`). Thinner
    slivers that miss all three points are not seen. ``rows : (nf,) bool``, if
    given, limits the search to those unknowns.

    Returns
    -------
    links : (K,) int
        Unknowns (ranks) whose link ``+step`` crosses a part.
    theta : (K,) float
    part : (K,) int
    """
    L = float(np.linalg.norm(step))
    fr = np.flatnonzero(free[nb] if rows is None else free[nb] & rows)
    found = np.zeros(len(Xf), bool)
    theta, part = np.ones(len(Xf)), np.full(len(Xf), -1)
    for p, d in dist.items():
        cand = fr[d[fr] + d[flat[nb[fr]]] < L]
        cand = cand[~found[cand]]
        if cand.size == 0:
            continue
        name = world.part_names[p]
        t_in = np.full(cand.size, np.nan)
        for t in (0.25, 0.5, 0.75):
            open_ = np.isnan(t_in)
            if not open_.any():
                break
            inside = world.evaluate(name, world.wrap(Xf[cand[open_]] + t * step)) <= 0
            t_in[np.flatnonzero(open_)[inside]] = t
        hit = ~np.isnan(t_in)
        if not hit.any():
            continue
        c, tin = cand[hit], t_in[hit]
        th, _ = crossings(world, Xf[c], Xf[c] + tin[:, None] * step, only=name)
        theta[c], part[c], found[c] = np.maximum(th * tin, THETA_MIN), p, True
    links = np.flatnonzero(found)
    return links, theta[links], part[links]


def grid_rows(problem, origin, hs, shape, free, phi_node, *, sw: bool = True):
    """The matrix of the grid: rows of the unknowns, columns unknowns then boundary values.

    Parameters
    ----------
    problem : NavigationProblem
        Σ positive semi-definite, diagonally dominant in grid units (:func:`directions`).
    origin, hs : (n,) float
    shape : (n,) int
    free : (total,) bool
        The unknowns (flat node order).
    phi_node : (total,) float
        φ at the other nodes (NaN: not imposed).
    sw : bool
        Shortley–Weller crossings of signed-distance parts (else the staircase).

    Returns
    -------
    A : (N, N) csr_matrix
        Rows ``0…nf−1`` the unknowns (in flat node order), rows ``nf…N−1`` empty.
    x : (N, n) float
        The unknowns' and boundary values' points.
    phi : (N − nf,) float
        The boundary values.
    bnode : (N − nf,) int
        The node of each boundary value (−1: a crossing point).
    """
    import scipy.sparse as sp

    world = problem.world
    n = len(shape)
    itype = np.int64 if int(np.prod(shape)) >= 2 ** 31 - 1 else np.int32
    fi = np.flatnonzero(free).astype(itype)
    nf = len(fi)
    gf = np.array(np.unravel_index(fi, tuple(shape)), dtype=itype).T  # (nf, n)
    Xf = origin + gf * hs
    drift = problem.drift_at(Xf)
    strides = np.array([int(np.prod(shape[k + 1:])) for k in range(n)], np.int64)
    flat = np.full(len(free), -1, itype)
    flat[fi] = np.arange(nf, dtype=itype)
    degenerate = getattr(problem, "degenerate", False)
    cost = problem.dirichlet_cost if degenerate else problem.boundary_cost
    names = world.part_names
    dist = {}  # signed distances at the unknowns: thin parts between two of them
    if sw:
        for name in (*world.obstacles, *world.goals):
            d = world.distance(name, Xf)
            if d is not None:
                dist[names.index(name)] = d
    rows, cols, wts = [], [], []
    bnodes, cut_x, cut_phi = [], [], []
    ghosts = []  # (free index, node, θ, φ at the crossing; NaN: no flux) of unused neighbours
    n_cut = 0
    rates = drift_rates(drift, hs)
    dirs = directions(problem.sigma, hs)
    known = {tuple(a) for a, _ in dirs}
    n_diff = len(dirs)  # then the transport-only diagonals
    dirs += [(np.array(a), 0.0) for a in rates if a not in known]
    for di, (a, wd) in enumerate(dirs):
        only = di >= n_diff
        r = rates.get(tuple(a))
        # a transport-only diagonal: only the rows that hop along it need its crossings
        act = (r[0] > 0) | (r[1] > 0) if only else np.ones(nf, bool)
        th, nbs = {}, {}
        for s in (1, -1):
            nb = fi.astype(np.int64)
            for ax in np.flatnonzero(a):
                j = gf[:, ax].astype(np.int64) + s * a[ax]
                if world.periodic[ax]:
                    j = np.mod(j, shape[ax])
                nb = nb + (j - gf[:, ax]) * strides[ax]
            t = np.ones(nf)
            lk = np.flatnonzero(~free[nb] & act)
            part = np.full(lk.size, -1)
            if sw and lk.size:
                t[lk], part = crossings(world, Xf[lk], Xf[lk] + s * a * hs)
            if sw and dist:
                thin, tt, pt = _thin_links(world, Xf, s * a * hs, flat, nb, free, dist, act)
                lk, part = np.r_[lk, thin], np.r_[part, pt]
                t[thin] = tt
            th[s], nbs[s] = t, (nb, lk, part)
        tsum = th[1] + th[-1]
        for s in (1, -1):
            t = th[s]
            w = wd / (t * tsum)
            if r is not None:
                w = w + r[0 if s == 1 else 1] / t
            nb, lk, part = nbs[s]
            col = np.empty(nf, np.int64)
            col[:] = -1
            fr = free[nb]
            col[fr] = flat[nb[fr]]
            node = lk[part < 0]  # the neighbour node itself is the boundary value
            w[node[np.isnan(phi_node[nb[node]])]] = 0.0
            cut = lk[part >= 0]
            if cut.size:
                xb = world.wrap(Xf[cut] + (s * t[cut])[:, None] * (a * hs))
                pc = np.empty(cut.size)
                pp = part[part >= 0]
                for p in np.unique(pp):
                    m = pp == p
                    pc[m] = cost(names[p], xb[m])
                w[cut[np.isnan(pc)]] = 0.0
                ok = ~np.isnan(pc)
                col[cut[ok]] = -2 - (n_cut + np.arange(int(ok.sum())))  # crossing ids, decoded below
                cut_x.append(xb[ok])
                cut_phi.append(pc[ok])
                n_cut += int(ok.sum())
            keep = w > 0
            # a transport-only diagonal leaves ghosts only where it carries flux
            g = keep[cut] if only else np.ones(cut.size, bool)
            if g.any():  # a link without flux extrapolates Ψ constantly (NaN)
                cg = cut[g]
                te = _ghost_theta(world, cg, Xf[cg] + s * a * hs, part[part >= 0][g], t[cg],
                                  dist)
                ghosts.append((cg, nb[cg], te, np.where(w[cg] > 0, pc[g], np.nan)))
            dead = node[~keep[node]] if not only else node[:0]
            if dead.size:
                ghosts.append((dead, nb[dead], np.ones(dead.size), np.full(dead.size, np.nan)))
            bn = keep.copy()
            bn[fr] = False
            bn[cut] = False
            col[bn] = -(2 + 2 ** 62)  # placeholder: a node boundary value
            bnodes.append(nb[bn])
            rows.append(np.flatnonzero(keep).astype(itype))
            cols.append(col[keep])
            wts.append(w[keep])
    # boundary values: nodes (unique) then crossing points
    allb = np.concatenate(bnodes) if bnodes else np.zeros(0, np.int64)
    ub, inv = np.unique(allb, return_inverse=True)
    nbn = len(ub)
    col = np.concatenate(cols)
    node_col = col == -(2 + 2 ** 62)
    col[node_col] = nf + inv
    cutc = col <= -2
    col[cutc] = nf + nbn + (-2 - col[cutc])
    row = np.concatenate(rows)
    w = np.concatenate(wts)
    diag = np.bincount(row, weights=w, minlength=nf) + problem.state_cost(Xf) / problem.lam
    N = nf + nbn + n_cut
    A = sp.csr_matrix((np.r_[-w, diag], (np.r_[row, np.arange(nf)], np.r_[col, np.arange(nf)])),
                      shape=(N, N))
    grid_x = lambda idx: origin + np.array(np.unravel_index(idx, tuple(shape))).T * hs  # noqa: E731
    x = np.vstack([Xf, grid_x(ub)] + cut_x) if N > nf else Xf
    phi = np.r_[phi_node[ub], np.concatenate(cut_phi) if cut_phi else np.zeros(0)]
    bnode = np.r_[ub, np.full(n_cut, -1)]
    ghost = tuple(np.concatenate(g) for g in zip(*ghosts)) if ghosts else None
    return A, x, phi, bnode, ghost


def drift_rates(drift, hs) -> dict:
    """The upwinded drift as jump rates along lattice directions: ``f = Σ_a r_a (a∘h)``.

    In grid units ``g = f/h``, a node's two largest ``|g_k|`` (axes i, j) share the
    face diagonal ``sign(g_i) e_i + sign(g_j) e_j`` at the rate ``|g_j|``; axis i
    keeps ``|g_i| − |g_j|`` and the others their own ``|g_k|``. All rates are ≥ 0
    (an M-matrix, as the axis-by-axis upwinding) and the first moment is f
    exactly; the numerical diffusion across the drift, ``h|f| sinθ cosθ (sinθ +
    cosθ)`` per axis pair at the angle θ from an axis, falls to ``h|f| sinθ cosθ
    (cosθ − sinθ)`` (θ ≤ 45°; none along an axis or a diagonal). Across it the
    axis-split chain had a free spread that its optimal control exploited:
    ex11 (a double integrator, noise on the velocity only) paths slid around a
    disc in the discrete model and into it in the closed loop.

    Parameters
    ----------
    drift : (nf, n) float
    hs : (n,) float

    Returns
    -------
    dict
        ``{a: (r₊, r₋)}``, ``a`` a tuple with entries in {−1, 0, 1} (first nonzero
        +1), ``r± : (nf,)`` the rates of the jumps to ``x ± a∘h``.
    """
    g = np.asarray(drift, dtype=float) / np.asarray(hs, dtype=float)
    nf, n = g.shape
    ag = np.abs(g)
    rate = ag.copy()
    out = {}
    if n >= 2 and nf:
        order = np.argsort(-ag, axis=1, kind="stable")
        rows = np.arange(nf)
        i1, i2 = order[:, 0], order[:, 1]
        rd = ag[rows, i2]
        rate[rows, i1] -= rd
        rate[rows, i2] = 0.0
        lo, hi = np.minimum(i1, i2), np.maximum(i1, i2)
        sg = np.sign(g)
        s_lo, s_hi = sg[rows, lo], sg[rows, hi]
        has = rd > 0
        for p in np.unique(lo[has] * n + hi[has]):
            a_, b_ = divmod(int(p), n)
            for sab in (1, -1):
                m = has & (lo == a_) & (hi == b_) & (s_lo * s_hi == sab)
                if not m.any():
                    continue
                a = np.zeros(n, int)
                a[a_], a[b_] = 1, sab
                out[tuple(a)] = (np.where(m & (s_lo > 0), rd, 0.0),
                                 np.where(m & (s_lo < 0), rd, 0.0))
    for k in range(n):
        a = tuple(np.eye(n, dtype=int)[k])
        out[a] = (np.where(g[:, k] > 0, rate[:, k], 0.0), np.where(g[:, k] < 0, rate[:, k], 0.0))
    return out


def _ghost_theta(world, cut, xj, part, theta, dist):
    """The θ ``(K,)`` of the ghost extrapolation of the cut links from the unknowns
    ``cut : (K,)`` (ranks) to the nodes ``xj : (K, n)`` across the parts ``part : (K,)``:
    ``d_i/(d_i − d_j)`` with the part's signed distances at both ends (``dist``: per
    part, at the unknowns), the axis crossing ``theta`` where ``d_j ≥ 0`` (the node is
    not inside that part).

    The extrapolation along the grid line, ``Ψ_j = Ψ_i + (Ψ_b − Ψ_i)/θ``, is the linear
    function of the distance to the surface only where the surface is flat. A line
    that grazes a curved surface crosses it at θ ≈ ½ from a node a small d_i away,
    and a node just inside (d_j → 0⁻) then got Ψ_j ≈ −Ψ_i: ex13 at 16⁵, a node at
    d_j = −4·10⁻⁴ held −0.11 … −0.43 × the Ψ of its seven free neighbours (the mean
    of their extrapolations), where Ψ linear in d gives −0.003 … −0.033. The field's
    wall layer reads the slope (Ψ_j − Ψ_b)/d_j of such a node
    (:mod:`femnav.grid._layer`): it was 10–100× the neighbours' slopes, V had a
    false valley along the surface (V 1.81 at d = 0.06, 2.34 at d = 0.13) and the
    closed-loop cost rose 0.6 above V. With the distances, every link gives
    ``Ψ_b + d_j (Ψ_i − Ψ_b)/d_i``: the slope of the unknown, carried to the ghost.
    """
    te = np.array(theta, dtype=float)
    names = world.part_names
    for p in np.unique(part):
        m = np.flatnonzero(part == p)
        if int(p) not in dist:
            continue
        di = dist[int(p)][cut[m]]
        dj = world.distance(names[p], world.wrap(xj[m].copy()))
        ok = (dj < 0) & (di > 0)
        te[m[ok]] = di[ok] / (di[ok] - dj[ok])
    return np.clip(te, THETA_MIN, 1.0)


def ghost_values(V, free, used, ghost, lam):
    """V at the non-free nodes next to the unknowns whose own value no row uses.

    Where a grid line crosses a surface (value ``Ψ_b``), the node beyond gets
    the linear extrapolation ``Ψ_i + (Ψ_b − Ψ_i)/θ`` of Ψ (negative when
    Ψ_b ≪ Ψ_i), so that the field's Ψ meets ``Ψ_b`` at the surface; θ is
    ``d_i/(d_i − d_j)`` of the part's signed distance where both are known
    (:func:`_ghost_theta`: Ψ linear in the distance), else the axis crossing;
    across a link without flux (no condition, or no noise nor drift toward it)
    it gets ``Ψ_i``. A node reached from several
    unknowns takes the mean of their extrapolations.

    Parameters
    ----------
    V : (total,) float
        Solved at the unknowns; changed in place at the ghost nodes.
    free, used : (total,) bool
        The unknowns; the nodes whose own φ some row uses (kept).
    ghost : tuple of (K,) arrays or None
        ``(unknown's rank among the free nodes, node, θ, φ_b)`` from :func:`grid_rows`.
    lam : float

    Returns
    -------
    sign : (total,) int8 or None
        −1 where the extrapolated Ψ is negative (V then holds ``−λ log|Ψ|``).
    """
    if ghost is None:
        return None
    gi, gj, th, pb = ghost
    fi = np.flatnonzero(free)
    Vi = V[fi[gi]]
    sel = ~used[gj] & ~free[gj]  # a thin part between two unknowns: no ghost
    gj, th, pb, Vi = gj[sel], th[sel], pb[sel], Vi[sel]
    if gj.size == 0:
        return None
    with np.errstate(over="ignore"):
        ratio = np.where(np.isnan(pb), 1.0,
                         1.0 + (np.exp(-(np.nan_to_num(pb) - Vi) / lam) - 1.0) / th)
    nodes, inv = np.unique(gj, return_inverse=True)
    m = np.full(len(nodes), np.inf)
    np.minimum.at(m, inv, Vi)
    acc = np.bincount(inv, weights=np.exp(-(Vi - m[inv]) / lam) * ratio, minlength=len(nodes))
    acc /= np.bincount(inv, minlength=len(nodes))
    sign = np.ones(len(V), np.int8)
    sign[nodes] = np.where(acc < 0, -1, 1)
    V[nodes] = m - lam * np.log(np.maximum(np.abs(acc), PSI_FLOOR))
    return sign if (sign < 0).any() else None
