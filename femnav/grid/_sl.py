"""A semi-Lagrangian grid chain for :func:`~femnav.grid.solve_implicit` (``scheme="semi-lagrangian"``).

The finite-difference rows (:mod:`._implicit_stencil`) are a continuous-time
Markov chain: a node hops to a neighbour after an exponential holding time. Its
transport therefore spreads along the drift by ``h|f|`` per second (and across
it, between lattice directions), and where the noise is degenerate and λ small
the optimal control of the discrete model exploits that spread as free luck:
ex11 (a double integrator, noise on the velocity only) braked too late in the
discrete model, and its closed loop hit the discs in 27 % of the paths.

Here each unknown ``x`` takes one step of a fixed length ``Δt(x)`` instead
(Kushner–Dupuis' discrete-time approximation; a semi-Lagrangian scheme):

    Ψ(x) = Σ_ε p_ε · e^{−q(x) τ_ε/λ} · Ψ(x + τ_ε/Δt · D_ε),   D_ε = f(x)Δt + ξ_ε,

over noise displacements ``ξ_ε`` of whole cells on the noisy axes, with mean 0
and covariance ΣΔt exactly (:func:`sl_steps`; Σ diagonal). A step that leaves
the free space along its segment (the box's faces exactly; the parts'
functions at :data:`SAMPLES` points of it, the crossing between two of them
interpolated linearly in f) ends there, ``τ_ε = θΔt``, with the part's cost φ
(``problem.boundary_cost``). Otherwise ``τ_ε = Δt`` and Ψ at the end point is
the multilinear interpolant of its cell's corners (along the axes the drift
moved; the noise lands on nodes), a corner that is not free holding its
node's φ (the staircase: a part given by a distance is first-order here, not
Shortley–Weller). All weights are ≥ 0 and sum to at most 1 (``e^{−qΔt/λ}``
where no step exits): divided by Δt, the rows form an M-matrix, solved by the
same scaled sweeps.

The transport moves by a fixed length: no spread along the drift from the
holding times, and from the interpolation at most ``h²/(4Δt)`` per axis
(against ``h|f|`` of the hops). The step is

    Δt(x) = min(COURANT · min_k h_k/|f_k(x)|, NOISE_CELLS² · min_k h_k²/Σ_kk),

the drift moving :data:`COURANT` cells along its fastest axis, the noise's
standard deviation at most :data:`NOISE_CELLS` cells on every axis. The time
step is a first-order error of its own (the drift is f at the step's start),
and each row has up to (noise patterns) × 2^(axes the drift moves) entries
before they merge: ex11 (4D, noise on two axes) 16 × 4.
"""

from __future__ import annotations

import itertools

import numpy as np

from ..errors import ProblemError

__all__ = ["sl_rows", "sl_steps", "COURANT", "NOISE_CELLS", "SAMPLES"]

COURANT = 2.0  # cells the drift moves per step along its fastest axis
NOISE_CELLS = 1.5  # largest standard deviation of a step's noise, in cells of each axis
LAZY = 0.25  # probability that a noisy axis stays put (no even/odd split of its nodes)
SAMPLES = 4  # points of a step's segment at which the parts' functions are checked
_PRODUCT_RANK = 2  # a noise on more axes moves one axis per step (4m patterns, not 4^m)
_MAX_ENTRIES = 4e8  # entries of the assembled rows (before merging) a solve may make


def sl_steps(drift: np.ndarray, sigma: np.ndarray, hs: np.ndarray):
    """The time step of each unknown and its noise displacements, which land on nodes.

    Per noisy axis k, with ``v = Σ_kk Δt/h_k²`` (the step's variance in cells²) and
    ``c = ⌊√v⌋``, the noise moves ``±c`` cells with probability ``(1 − b)/2`` each
    and ``±(c + 1)`` cells with ``b/2`` each, ``b = (v − c²)/(2c + 1)``: mean 0 and
    variance Σ_kk Δt exactly, at whole cells. Two neighbouring lengths, so that the
    even and odd nodes stay coupled (steps of ±2 cells alone split the velocity
    grid into sublattices: ex11's closed loop then cost 10.4 against 8.8). An
    interpolated noise step of 1.5 cells would overstate the variance by 11 % at
    every h: no convergence. Independent axes (4^m patterns) for a noise on
    m ≤ 2 axes; else one axis at a time, chosen with probability 1/m and moved
    with the variance ``m Σ_kk Δt`` (4m patterns).

    Parameters
    ----------
    drift : (nf, n) float
    sigma : (n, n) float
        Σ, diagonal, positive semi-definite.
    hs : (n,) float

    Returns
    -------
    dt : (nf,) float
    disp : list of (nf, n) float
        The noise displacement of each pattern (``D = fΔt + disp``).
    prob : list of (nf,) float
        Its probability (they sum to 1 per unknown).

    Raises
    ------
    ProblemError
        A Σ that is not diagonal.
    """
    S = np.asarray(sigma, dtype=float)
    hs = np.asarray(hs, dtype=float)
    if np.any(np.abs(S - np.diag(np.diag(S))) > 1e-12 * np.abs(S).max(initial=1e-300)):
        raise ProblemError("scheme='semi-lagrangian' takes a diagonal Σ (its noise steps land "
                           "on nodes axis by axis); use scheme='upwind' for a full Σ")
    s = np.diag(S)
    noisy = np.flatnonzero(s > 0)
    m = len(noisy)
    g = np.abs(np.asarray(drift, dtype=float)) / hs
    gmax = g.max(axis=1) if g.size else np.zeros(0)
    dt_noise = np.min((NOISE_CELLS * hs[noisy]) ** 2 / s[noisy])  # Σ ≠ 0: every node moves
    with np.errstate(divide="ignore"):
        dt = np.minimum(COURANT / gmax, dt_noise)
    nf, n = len(dt), len(hs)
    star = m > _PRODUCT_RANK
    lengths = {}  # per noisy axis: c (cells) and the probability b of c + 1
    for k in noisy:
        v = s[k] * dt / hs[k] ** 2 * (m if star else 1) / (1.0 - LAZY)
        c = np.floor(np.sqrt(v) + 1e-12)
        lengths[k] = (c, np.clip((v - c * c) / (2 * c + 1), 0.0, 1.0))
    slots = ((0, 0), (-1, 1), (-1, 0), (1, 0), (1, 1))  # (sign, +1 cell or not)
    if star:
        pats = [((k, sl),) for k in noisy for sl in slots]
    else:
        pats = list(itertools.product(*[[(k, sl) for sl in slots] for k in noisy]))
    disp, prob = [], []
    for pat in pats:
        d = np.zeros((nf, n))
        pr = np.full(nf, 1.0 / m if star else 1.0)
        for k, (sg, up) in pat:
            c, b = lengths[k]
            d[:, k] = sg * (c + up) * hs[k]
            pr = pr * (LAZY if sg == 0 else (1.0 - LAZY) * 0.5 * (b if up else 1.0 - b))
        disp.append(d)
        prob.append(pr)
    return dt, disp, prob


def _exits(world, X, D, names, f0):
    """The first exit of each segment ``X → X + D`` (both ``(M, n)``): ``θ (M,)``
    (inf: none) and the part, an index into ``names`` (−1: the box's wall).
    ``f0``: each part's function at ``X`` (the same for every noise pattern)."""
    M, n = X.shape
    b = np.asarray(world.bounds)
    theta = np.full(M, np.inf)
    which = np.full(M, -2)
    for k in range(n):
        if world.periodic[k]:
            continue
        with np.errstate(divide="ignore", invalid="ignore"):
            tk = np.where(D[:, k] > 0, (b[k, 1] - X[:, k]) / D[:, k],
                          np.where(D[:, k] < 0, (b[k, 0] - X[:, k]) / D[:, k], np.inf))
        hit = (tk <= 1.0) & (tk < theta)
        theta[hit] = tk[hit]
        which[hit] = -1
    for p, name in enumerate(names):
        f_prev, t_prev = f0[p], 0.0
        first = np.full(M, np.inf)
        for s in range(1, SAMPLES + 1):
            t = s / SAMPLES
            f = world.evaluate(name, world.wrap(X + t * D))
            new = (f <= 0) & ~np.isfinite(first)
            if new.any():  # the linear crossing of f between the two samples
                fp = np.maximum(f_prev[new], 0.0)
                first[new] = t_prev + (t - t_prev) * fp / np.maximum(fp - f[new], 1e-300)
            f_prev, t_prev = f, t
        hit = first < theta
        theta[hit] = first[hit]
        which[hit] = p
    return theta, which


def sl_rows(problem, origin, hs, shape, free, phi_node, chunk: int = 1 << 16):
    """The semi-Lagrangian matrix of the grid, in the layout of :func:`._implicit_stencil.grid_rows`.

    Parameters
    ----------
    problem : NavigationProblem
        On an ImplicitWorld; Σ diagonal, positive semi-definite.
    origin, hs : (n,) float
    shape : (n,) int
    free : (total,) bool
        The unknowns (flat node order).
    phi_node : (total,) float
        φ at the other nodes (the parts' exit costs; NaN is refused).
    chunk : int
        Unknowns assembled at a time.

    Returns
    -------
    A : (N, N) csr_matrix
        Rows ``0…nf−1`` the unknowns, divided by their Δt (rates); rows
        ``nf…N−1`` empty.
    x : (N, n) float
        The unknowns' points, then the boundary values' (nodes, then exit points).
    phi : (N − nf,) float
    bnode : (N − nf,) int
        The node of each boundary value (−1: an exit point).

    Raises
    ------
    ProblemError
        A part without a cost where the chain exits, too many entries, or a Σ that
        is not diagonal (:func:`sl_steps`).
    """
    import scipy.sparse as sp

    world = problem.world
    shape = np.asarray(shape)
    n = len(shape)
    lam = problem.lam
    total = int(np.prod(shape))
    itype = np.int64 if total >= 2 ** 31 - 1 else np.int32
    fi = np.flatnonzero(free)
    nf = len(fi)
    flat = np.full(total, -1, itype)
    flat[fi] = np.arange(nf, dtype=itype)
    strides = np.array([int(np.prod(shape[k + 1:])) for k in range(n)], np.int64)
    names = [p for p in world.part_names if p != "wall"]
    S = np.asarray(problem.sigma, dtype=float)
    _, disp0, _ = sl_steps(np.zeros((0, n)), S, hs)
    n_moved = sum(1 for k in range(n) if S[k, k] == 0)  # interpolated (a drift on a noisy
    # axis interpolates there too: then this count is low)
    if nf * len(disp0) * 2 ** n_moved > _MAX_ENTRIES:
        raise ProblemError(f"the semi-Lagrangian rows would hold {nf} × {len(disp0)} × "
                           f"{2 ** n_moved} entries (more than {_MAX_ENTRIES:.0e}); use a larger "
                           "h or scheme='upwind'")
    blocks, node_b, node_w, node_r = [], [], [], []
    exit_x, exit_phi, exit_r, exit_w = [], [], [], []
    dts = np.empty(nf)
    for s0 in range(0, nf, chunk):
        r0 = np.arange(s0, min(nf, s0 + chunk))
        g = np.array(np.unravel_index(fi[r0], tuple(shape))).T
        X = origin + g * hs
        F = problem.drift_at(X)
        dt, disp, prob = sl_steps(F, S, hs)
        dts[r0] = dt
        decay = problem.state_cost(X) / lam
        f0 = [world.evaluate(name, X) for name in names]
        rows, cols, wts = [], [], []
        for dn, pr in zip(disp, prob):
            D = F * dt[:, None] + dn
            theta, which = _exits(world, X, D, names, f0)
            ex = np.flatnonzero(np.isfinite(theta))
            if ex.size:
                xb = world.wrap(X[ex] + theta[ex, None] * D[ex])
                ph = np.empty(ex.size)
                for p in np.unique(which[ex]):
                    m = which[ex] == p
                    ph[m] = problem.boundary_cost("wall" if p < 0 else names[p], xb[m])
                if np.isnan(ph).any():
                    p = int(which[ex][np.isnan(ph)][0])
                    bad = "wall" if p < 0 else names[p]
                    raise ProblemError(f"scheme='semi-lagrangian': the chain exits through "
                                       f"{bad!r}, which has no cost there (NO_CONDITION or a "
                                       "Condition's mask); give it a cost, or use "
                                       "scheme='upwind'")
                exit_x.append(xb)
                exit_phi.append(ph)
                exit_r.append(r0[ex])
                exit_w.append(pr[ex] * np.exp(-decay[ex] * theta[ex] * dt[ex]))
            stay = np.flatnonzero(~np.isfinite(theta))
            u = (world.wrap(X[stay] + D[stay]) - origin) / hs
            i0 = np.floor(u).astype(np.int64)
            for k in range(n):
                if not world.periodic[k]:
                    i0[:, k] = np.clip(i0[:, k], 0, shape[k] - 2)
            t = u - i0
            t = np.where(np.abs(t) < 1e-9, 0.0, np.where(np.abs(t - 1) < 1e-9, 1.0, t))
            t = np.clip(t, 0.0, 1.0)
            c = pr[stay] * np.exp(-decay[stay] * dt[stay])
            moved = np.flatnonzero((t > 0).any(axis=0))  # axes that interpolate
            for bits in itertools.product((0, 1), repeat=len(moved)):
                cr = np.zeros(n, np.int64)
                cr[moved] = bits
                w = c * np.prod(np.where(cr == 1, t, 1.0 - t), axis=1)
                idx = i0 + cr
                for k in range(n):
                    if world.periodic[k]:
                        idx[:, k] = np.mod(idx[:, k], shape[k])
                node = idx @ strides
                on = w > 0
                node, w, rr = node[on], w[on], r0[stay[on]]
                isf = free[node]
                rows.append(rr[isf] - s0)
                cols.append(flat[node[isf]])
                wts.append(w[isf])
                node_b.append(node[~isf])
                node_r.append(rr[~isf])
                node_w.append(w[~isf])
        blocks.append(sp.csr_matrix((np.concatenate(wts), (np.concatenate(rows),
                                                           np.concatenate(cols))),
                                    shape=(len(r0), nf)))
    P = sp.vstack(blocks, format="csr")
    # boundary values: nodes (unique) then exit points
    nb_all = np.concatenate(node_b) if node_b else np.zeros(0, np.int64)
    ub, inv = np.unique(nb_all, return_inverse=True)
    phi_b = phi_node[ub]
    if np.isnan(phi_b).any():
        raise ProblemError("scheme='semi-lagrangian': a step ends in a cell whose corner "
                           "lies in a part without a cost (NO_CONDITION or a Condition's mask); "
                           "give it a cost, or use scheme='upwind'")
    # exits: one boundary value per row and cost (the first exit point stands for the
    # row's others of that cost: the points only place the graph estimate's sources)
    er = np.concatenate(exit_r) if exit_r else np.zeros(0, np.int64)
    ep = np.concatenate(exit_phi) if exit_phi else np.zeros(0)
    ew = np.concatenate(exit_w) if exit_w else np.zeros(0)
    exx = np.vstack(exit_x) if exit_x else np.zeros((0, n))
    order = np.lexsort((ep, er))
    er, ep, ew, exx = er[order], ep[order], ew[order], exx[order]
    first = np.flatnonzero(np.r_[True, (er[1:] != er[:-1]) | (ep[1:] != ep[:-1])]) \
        if er.size else np.zeros(0, np.int64)
    ew = np.add.reduceat(ew, first) if er.size else ew
    er, ep, exx = er[first], ep[first], exx[first]
    nx = len(er)
    N = nf + len(ub) + nx
    inv_dt = 1.0 / dts
    brow = np.r_[np.concatenate(node_r) if node_r else np.zeros(0, np.int64), er]
    bcol = np.r_[inv, len(ub) + np.arange(nx)]
    bw = np.r_[np.concatenate(node_w) if node_w else np.zeros(0), ew]
    del node_r, node_w, exit_r, exit_w, exit_x, exit_phi
    Pb = sp.csr_matrix((-bw * inv_dt[brow], (brow, bcol)), shape=(nf, N - nf))
    P.data *= -np.repeat(inv_dt, np.diff(P.indptr))
    P = P + sp.diags(inv_dt)
    H = sp.hstack([P, Pb], format="csr")
    del P, Pb
    H.sum_duplicates()
    # rows nf…N−1 (the boundary values) are empty
    indptr = np.r_[H.indptr, np.full(N - nf, H.indptr[-1], H.indptr.dtype)]
    A = sp.csr_matrix((H.data, H.indices, indptr), shape=(N, N))
    grid_x = origin + np.array(np.unravel_index(ub, tuple(shape))).T * hs
    x = np.vstack([origin + np.array(np.unravel_index(fi, tuple(shape))).T * hs, grid_x, exx])
    phi = np.r_[phi_b, ep]
    bnode = np.r_[ub, np.full(nx, -1)]
    return A, x, phi, bnode
