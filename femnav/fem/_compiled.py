"""The compiled (numba) steps of the rollout kernel: mesh domains, u* or passive.

:func:`femnav.paths._kernel.run_rollouts` hands its stepping loop to
:func:`run_steps` when :func:`tables` says the case is compiled: a
:class:`RolloutDomain` (triangles, tetrahedra), no user callables in the loop
(no policy, drift, state-cost function or callable G; a constant state cost α,
a constant G and R are fine) and u* from a :class:`~femnav.NavigationField`
(P1 or P2) or no control. Everything else (policies, drifts, C-spaces, grid
domains) runs the numpy steps of the kernel, which remain the reference.

The compiled steps are the numpy steps path by path, in the same order: per
step, the noise of every running path (``rng.standard_normal`` drawn in path
order, the stream of ``rng.standard_normal((m, r))``), then the Brownian-bridge
uniforms of the paths near a wall (the stream of ``rng.random(near.size)``), so
a seed gives the same paths up to rounding (numba's ``Generator`` methods are
numpy's algorithms). A step's end is located by a walk from the path's cell
(:func:`~femnav.fem._compiled_eval.walk`); where the walk fails (an exit, a
concave corner) the kernel returns to Python, the :class:`PointLocator` locates
those points, and the step resumes. Recorded paths are flushed every
:data:`CHUNK` steps (also the progress-bar tick). The exits found are bisected
and classified afterwards by the kernel's shared numpy code.
"""

from __future__ import annotations

import math

import numpy as np

from ._compiled_eval import AVAILABLE, grad_p1, grad_p2, jit, walk

__all__ = ["tables", "run_steps", "CHUNK"]

CHUNK = 1024  # steps between returns to Python (records, progress)


def _empty(*shape, dtype=float):
    return np.zeros(shape, dtype)


def tables(dom, problem, fld, controlled, policy):
    """The arrays of the compiled case as a tuple for :func:`run_steps`, or None.

    ``fld`` is any field of the :class:`~femnav.field.Field` protocol: its
    :meth:`~femnav.field.Field.compiled_tables` (None: not compiled)."""
    if not AVAILABLE:
        return None
    if policy is not None or problem.drift is not None or problem.q is not None:
        return None
    d = dom.t.shape[1] - 1
    P2 = (_empty(0, 0, dtype=np.int64), _empty(0, 0, 0), _empty(0, dtype=np.bool_),
          _empty(0, 0), _empty(0, 0), _empty(0, 0, 0), _empty(0, 0, dtype=np.int64),
          _empty(0, 0, dtype=np.int64), 1.0)
    LAY = (_empty(0, dtype=np.int8), _empty(0, d), _empty(0, d), _empty(0, d, d), _empty(0, 2),
           _empty(0, d + 1, d + 1))
    P1 = (_empty(0), _empty(0, 0), _empty(0, 0), LAY)
    if not controlled:
        return (0, 1.0, dom.t.astype(np.int64), _empty(0)) + P1 + P2, _empty(d, d), _empty(0, d)
    tab = fld.compiled_tables() if fld.dim == d else None
    if tab is None or tab["t"].shape != dom.t.shape:
        return None  # no tables (a callable G, another evaluation): the numpy steps call it
    head = (tab["order"], tab["lam"], tab["t"], tab["V"])
    if tab["order"] == 1:
        ev = head + (tab["theta"], tab["psi_gradient"], tab["nodal_gradient"], tab["layer"]) + P2
    else:
        ev = head + P1 + (tab["dofs"], tab["lambda_grad"], tab["curved"], tab["doflocs"], tab["p"],
                          tab["sub_maps"], tab["sub_simplices"], tab["edges"], tab["floor"])
    return ev, tab["gain"], tab["GT"]  # GT (0, d): G = I


@jit
def _nmin(a, b):
    """``np.minimum`` of two floats (NaN propagates)."""
    return a if (a < b or a != a) else b


@jit
def _nmax(a, b):
    """``np.maximum`` of two floats (NaN propagates)."""
    return a if (a > b or a != a) else b


@jit
def _steps(rng, ev, gain, GT, R, geo, nbr, tt, T, L, par, flag, st_i, idx, X, cells, bary, tp, acc,
           info, Xn, nc, nb, step, pend, code, t_exit, run, length, clear, a_pt, b_pt, rec_i, rec_x,
           slot):
    """Advance the running paths (see the module notes); returns
    ``(status, n_pending)``: 0 finished, 1 chunk done, 2 points to locate in Python."""
    (order, lam, t, V, theta, gpsi, gnod, lay, dofs, lgs, curved, doflocs, pts, subm, subs, edges,
     floor) = ev
    dt, t_max, alpha, drift_step, wall_step, h, noisy, s2, floor_dt, wall_noise = (
        par[0], par[1], par[2], par[3], par[4], par[5], par[6], par[7], par[8], par[9])
    controlled, has_ds, has_ws, bridge, has_s2, has_wn = (
        flag[0] != 0, flag[1] != 0, flag[2] != 0, flag[3] != 0, flag[4] != 0, flag[5] != 0)
    k, m, phase, k_stop, max_steps, n_rec = st_i[0], st_i[1], st_i[2], st_i[3], st_i[4], st_i[5]
    d, r, nv = X.shape[1], L.shape[0], bary.shape[1]
    nl = max(dofs.shape[1], nv)
    z, vel, u, g, xi = np.empty(r), np.zeros(d), np.empty(gain.shape[0]), np.empty(d), np.empty(d)
    s_v, s_w, s_g, s_l = np.empty(nv), np.empty(nv), np.empty(d), np.empty(2 * d + 2 * nv)
    b_, lg_, N_, dl_ = np.empty(nv), np.empty((nv, d)), np.empty(nl), np.empty((nl, nv))
    Vd_, e_, J_, Ji_, sv_ = np.empty(nl), np.empty(nl), np.empty((d, d)), np.empty((d, d)), \
        np.empty(nl)
    n_out = st_i[6]
    status, npend = 0, 0
    while True:
        if phase == 0:
            if m == 0 or k >= max_steps:
                status = 0
                break
            if k >= k_stop:
                status = 1
                break
            for i in range(m):
                rate = alpha
                for a in range(d):
                    vel[a] = 0.0
                if controlled:
                    if order == 1:
                        grad_p1(t, V, theta, gpsi, gnod, lay, lam, cells[i], bary[i], g, s_v, s_w,
                                s_g, s_l)
                    else:
                        grad_p2(t, dofs, V, lgs, curved, doflocs, pts, subm, subs, edges, lam,
                                floor, cells[i], bary[i], g, b_, lg_, N_, dl_, Vd_, e_, J_, Ji_,
                                xi, sv_, s_w)
                    for b in range(u.shape[0]):
                        s = 0.0
                        for a in range(d):
                            s += g[a] * gain[b, a]
                        u[b] = -s
                    for a in range(d):
                        if GT.shape[0] == 0:  # G = I
                            vel[a] = u[a]
                            continue
                        s = 0.0
                        for b in range(u.shape[0]):
                            s += u[b] * GT[b, a]
                        vel[a] = s
                    q = 0.0
                    for b in range(u.shape[0]):
                        s = 0.0
                        for a in range(u.shape[0]):
                            s += u[a] * R[a, b]
                        q += s * u[b]
                    rate = rate + 0.5 * q
                st = min(dt, t_max - tp[i])
                if controlled and (has_ds or has_ws or has_wn):
                    sp = 0.0
                    for a in range(d):
                        sp += vel[a] * vel[a]
                    sp = math.sqrt(sp)
                    if has_ds:
                        st = _nmin(st, drift_step * h / sp)
                    if has_ws and info[i, 2] > noisy:
                        st = _nmin(st, _nmax(wall_step * info[i, 1] / sp, floor_dt))
                    if has_wn and info[i, 2] > noisy:
                        st = _nmin(st, _nmax((wall_noise * info[i, 1]) ** 2 / info[i, 2],
                                             floor_dt))
                sq = math.sqrt(st)
                for j in range(r):
                    z[j] = rng.standard_normal()
                ln = 0.0
                for a in range(d):
                    dx = 0.0
                    for j in range(r):
                        dx += (z[j] * sq) * L[j, a]
                    if controlled:
                        dx += vel[a] * st
                    Xn[i, a] = X[i, a] + dx
                    ln += dx * dx
                acc[i, 0] += rate * st
                acc[i, 1] += math.sqrt(ln)
                tp[i] += st
                step[i] = st
                nc[i] = walk(geo, nbr, cells[i], Xn[i], nb[i])
                if nc[i] < 0:
                    pend[npend] = i
                    npend += 1
            if npend:
                phase = 1
                status = 2
                break
        # the ends are located: exits, bridge crossings, timeouts; compact the running paths
        phase, w = 0, 0
        for i in range(m):
            j = idx[i]
            if nc[i] < 0:  # left the mesh
                code[j], t_exit[j] = 1, tp[i]
                for a in range(d):
                    a_pt[j, a], b_pt[j, a] = X[i, a], Xn[i, a]
                run[j], length[j], clear[j] = acc[i, 0], acc[i, 1], acc[i, 2]
                continue
            d_prev = info[i, 0]
            for a in range(d):
                X[i, a] = Xn[i, a]
            cells[i] = nc[i]
            for a in range(nv):
                bary[i, a] = nb[i, a]
            for col in range(3):
                s = bary[i, 0] * T[tt[nc[i], 0], col]
                for a in range(1, nv):
                    s += bary[i, a] * T[tt[nc[i], a], col]
                info[i, col] = s
            acc[i, 2] = _nmin(acc[i, 2], info[i, 1])
            keep = tp[i] < t_max * (1 - 1e-12)
            if bridge:
                nsn = s2 if has_s2 else info[i, 2]
                expo = 2 * d_prev * info[i, 0] / (nsn * step[i]) if nsn > 0 else np.inf
                if expo < 40 and rng.random() < math.exp(-expo):
                    code[j], t_exit[j] = 2, tp[i]
                    for a in range(d):
                        b_pt[j, a] = X[i, a]
                    keep = False
            if not keep:
                run[j], length[j], clear[j] = acc[i, 0], acc[i, 1], acc[i, 2]
                continue
            if w != i:
                idx[w], cells[w], tp[w] = j, cells[i], tp[i]
                for a in range(d):
                    X[w, a] = X[i, a]
                for a in range(nv):
                    bary[w, a] = bary[i, a]
                for a in range(3):
                    info[w, a], acc[w, a] = info[i, a], acc[i, a]
            if n_rec and slot[j] >= 0:
                rec_i[n_out] = j
                for a in range(d):
                    rec_x[n_out, a] = X[w, a]
                n_out += 1
            w += 1
        m, npend = w, 0
        k += 1
    st_i[0], st_i[1], st_i[2], st_i[6] = k, m, phase, n_out
    return status, npend


def run_steps(tabs, dom, rng, T, L, R, *, dt, t_max, alpha, drift_step, wall_step, wall_noise,
              wall_floor, noisy, s2, bridge, controlled, max_steps, slot, state, out, history,
              leave):
    """Run the compiled steps on the kernel's arrays (in place).

    ``state`` = ``(idx, X, cells, bary, tp, acc, info)`` of the running paths,
    ``out`` = ``(code, t_exit, run, length, clear, a_pt, b_pt)`` per path;
    ``slot : (n,) int`` is each path's place among the recorded ones (−1: not recorded);
    ``history`` gets ``(path indices, points)`` of the recorded paths after each
    step, ``leave(n)`` is told how many paths stopped (progress); ``wall_floor``
    is the shortest wall step as a fraction of dt. Returns the
    final ``state`` (the paths still running).
    """
    ev, gain, GT = tabs
    idx, X, cells, bary, tp, acc, info = (np.array(v, order="C") for v in state)
    idx, cells = idx.astype(np.int64), cells.astype(np.int64)
    m, d = X.shape
    Xn, nc, nb = np.empty_like(X), np.empty_like(cells), np.empty_like(bary)
    step, pend = np.empty(m), np.empty(m, np.int64)
    n_rec = int(np.count_nonzero(slot >= 0))
    slot = np.ascontiguousarray(slot, dtype=np.int64)
    chunk = max(1, min(CHUNK, (1 << 20) // max(n_rec, 1)))
    rec_i, rec_x = np.empty(n_rec * chunk if n_rec else 0, np.int64), np.empty(
        (n_rec * chunk if n_rec else 0, d))
    par = np.array([dt, t_max, alpha, np.nan if drift_step is None else drift_step,
                    np.nan if wall_step is None else wall_step, dom.h, noisy,
                    np.nan if s2 is None else s2, wall_floor * dt,
                    np.nan if wall_noise is None else wall_noise])
    flag = np.array([controlled, drift_step is not None, wall_step is not None, bridge,
                     s2 is not None, wall_noise is not None], np.int64)
    # k, m, phase, k_stop, max_steps, n_rec, rows recorded
    st_i = np.array([0, m, 0, chunk, max_steps, n_rec, 0], np.int64)
    geo, nbr, tt = dom.geo, np.ascontiguousarray(dom.nbr, dtype=np.int64), ev[2]
    T, L, R = (np.ascontiguousarray(a, dtype=float) for a in (T, L, R))
    args = (ev, gain, GT, R, geo, nbr, tt, T, L, par, flag, st_i, idx, X, cells, bary, tp, acc,
            info, Xn, nc, nb, step, pend, *out, rec_i, rec_x, slot)
    while True:
        m0 = st_i[1]
        status, npend = _steps(rng, *args)
        if npend:
            p = pend[:npend]
            nc[p], nb[p] = dom.locator.locate(Xn[p])
        if st_i[1] != m0:
            leave(m0 - st_i[1])
        if st_i[6]:
            history.append((rec_i[:st_i[6]].copy(), rec_x[:st_i[6]].copy()))
            st_i[6] = 0
        if status == 0:
            break
        if status == 1:
            st_i[3] += chunk
    m = st_i[1]
    return idx[:m], X[:m], cells[:m], bary[:m], tp[:m], acc[:m], info[:m]
