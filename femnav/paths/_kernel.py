"""The one Euler–Maruyama rollout kernel, on any :class:`~femnav.paths.PathDomain`.

All paths advance together (only the running ones). Each step locates the new
points, starting from each path's previous cell (the same location serves the
control); a step the domain reports as an exit (landing outside the mesh; in a
C-space also an exact contact on the way) stops the path, and its exit point and
part are resolved for all such paths at the end. A path that stays inside may
still have crossed the boundary during the step: with ``bridge`` (domains with
boundary distances) it is stopped with the Brownian-bridge probability
``exp(−2 d₀d₁ / (nᵀΣn · dt))`` (d₀, d₁ the distances to the boundary at both
ends, n its normal), which removes the O(√dt) late-exit bias of plain Euler.
Where noise acts across the nearest obstacle or wall, a moving path's step is
shortened so that its drift is at most ``wall_step · d`` and its noise at most
``wall_noise · d`` (floored at ``_WALL_FLOOR · dt``; the measurements are in
:mod:`femnav.paths._rollouts`).

Two implementations of the steps, one per case (never both for one case): a
domain whose :meth:`~femnav.paths.PathDomain.compiled_steps` returns a runner
(the mesh domain :class:`femnav.fem.RolloutDomain` with nothing user-defined in the
loop: u* of a field's :meth:`~femnav.field.Field.compiled_tables` or no control;
constant G, R, α; no policy, drift or q callable) runs compiled steps
(:mod:`femnav.fem._compiled`, numba: a loop over paths per step, so a small batch
costs paths × steps, not numpy calls × steps); everything else — policies, drifts, state-cost functions, callable G,
C-spaces, grid domains — takes the numpy steps (:func:`_numpy_steps`), which
call the user's functions once per step for all paths. Without numba the numpy
steps run everywhere. Both draw the same random numbers in the same order (a
seed gives the same paths up to rounding); the set-up and the exit
classification below are shared.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._progress import stage
from ..errors import ProblemError
from ._domain import apply_control_matrix as _apply_G
from ._results import Rollouts

if TYPE_CHECKING:
    from ..field import Field
    from ._domain import PathDomain

__all__ = ["noise_factor", "run_rollouts"]

# Shortest step near walls, as a fraction of dt (below it: the bridge). A floored step's
# noise exceeds wall_noise · d once d < σ√(floor·dt)/wall_noise, and a path there lands in
# or is bridged with O(1) probability per step. Next to a costly wall u* ≈ σ²/d (a Bessel(3)
# process), so a path reaches that distance from a cell away with probability ≈ √floor:
# ex12 (48³, lower_bounds, 2000 paths) lost 2 paths so (hundreds of floored steps at
# f ≈ 1e−4, then a −1.1σ draw; a bridge stop), against a bound of 4e−9; 1e−10: none,
# rollouts ×1.4 (659 s against 470 s). A 2D disc, starts 1.25e−4 from it: 26 of 400 → 0.
_WALL_FLOOR = 1e-10

#: the running paths: ``(idx, X, cells, bary, tp, acc, info)`` (see :func:`_numpy_steps`)
_State = tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.intp], NDArray[np.float64],
               NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]
#: the per-path results: ``(code, t_exit, run, length, clear, a_pt, b_pt)``
_Out = tuple[NDArray[np.int8], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
             NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]
#: recorded points: ``(path indices, points)`` per step
_History = list[tuple[NDArray[np.intp], NDArray[np.float64]]]


class _Bar(Protocol):
    """What the steps tell the progress stage: paths that left."""

    def update(self, n: int = 1) -> None:
        """``n`` more paths done."""


def noise_factor(sigma: ArrayLike) -> NDArray[np.float64]:
    """``F : (d, r)`` with ``F Fᵀ = Σ`` for a positive semi-definite Σ of rank r."""
    w, Q = np.linalg.eigh(np.asarray(sigma, float))
    keep = w > 1e-12 * w[-1]
    F: NDArray[np.float64] = Q[:, keep] * np.sqrt(w[keep])
    return F


def _call_policy(policy: Callable[[NDArray[np.float64]], Any], X: NDArray[np.float64], m: int,
                 k: int) -> NDArray[np.float64]:
    """``policy(X)`` checked: a finite real ``(m, k)`` array, else :class:`ProblemError`."""
    try:
        u = policy(X)
    except Exception as exc:  # a user callable: any exception is the user's
        raise ProblemError(f"policy raised {type(exc).__name__}: {exc}") from exc
    try:
        u = np.asarray(u)
    except (TypeError, ValueError):
        u = np.asarray(None)
    if u.dtype.kind not in "iuf":
        raise ProblemError(f"policy returned {u.dtype} values; expected real numbers")
    u = u.astype(float)
    if u.ndim != 2 or u.shape[0] != m or u.shape[1] != k:
        raise ProblemError(f"policy returned shape {u.shape}; expected ({m}, {k})")
    if not np.all(np.isfinite(u)):
        raise ProblemError("policy returned non-finite values (NaN or inf)")
    return u


def run_rollouts(dom: PathDomain, problem: Any, fld: Field | None, X0: NDArray[np.float64],
                 single: bool, *, n_paths: int, dt: float, t_max: float,
                 seed: np.random.SeedSequence, controlled: bool,
                 policy: Callable[[NDArray[np.float64]], Any] | None, record: bool | int,
                 bridge: bool, drift_step: float | None, max_steps: int,
                 wall_step: float | None = None, wall_noise: float | None = None) -> Rollouts:
    """Euler–Maruyama rollouts of ``dx = (f + G u) dt + Σ^{1/2} dW`` on ``dom``.

    Arguments are validated by the callers (:func:`~femnav.paths.simulate`, the
    C-space :meth:`~femnav.cspace.CSpaceField.simulate`): ``X0 : (K, d)``, ``fld``
    the field giving u* (or None with ``policy`` or ``controlled=False``),
    ``seed`` a SeedSequence. ``problem`` gives f, q, φ and Σ at the domain's
    field coordinates (:meth:`PathDomain.wrap`).
    """
    d = X0.shape[1]
    G = fld.G if fld is not None else None
    R = fld.control_cost if fld is not None else problem.control_cost
    S = problem.sigma
    L = noise_factor(S).T
    s2 = S[0, 0] if np.allclose(S, S[0, 0] * np.eye(d)) else None
    noisy = 1e-9 * np.trace(S)  # nᵀΣn above this: noise acts across the nearest wall
    # one nodal table: distance to the boundary, to obstacles/walls, nᵀΣn
    T = np.ascontiguousarray(dom.noise_table(S)[:, [0, 1, 3]])  # C order: fast row gathers
    u_star = controlled and policy is None
    bridge = bridge and dom.bridge
    has_q = problem.q is not None or problem.alpha > 0
    moving = controlled or problem.drift is not None
    rng = np.random.default_rng(seed)
    K, n = len(X0), len(X0) * n_paths
    start = np.repeat(np.arange(K), n_paths)
    # the recorded paths: all, or the first ``record`` of each start (slot: their order)
    per = n_paths if record is True else min(n_paths, max(0, int(record)))
    rec = np.arange(n) % n_paths < per
    slot = np.where(rec, np.cumsum(rec) - 1, -1)
    n_rec = int(rec.sum())
    code = np.zeros(n, np.int8)  # 0 running/timeout, 1 crossed, 2 bridge, 3 started outside
    t_exit, run, length = np.full(n, np.nan), np.zeros(n), np.zeros(n)
    clear, a_pt, b_pt = np.full(n, np.inf), np.full((n, d), np.nan), np.full((n, d), np.nan)
    X = X0[start]
    cells, bary = dom.locate(X)
    ins = cells >= 0
    code[~ins], b_pt[~ins], t_exit[~ins] = 3, X[~ins], 0.0
    idx = np.flatnonzero(ins)
    X, cells, bary, tp = X[idx], cells[idx], bary[idx], np.zeros(idx.size)
    info = dom.interpolate(T, cells, bary)
    if hasattr(dom, "point_distances"):  # grid domains: the user's functions at the points
        info = dom.point_distances(dom.wrap(X), info)
    acc = np.zeros((idx.size, 3))  # running cost, length, clearance of the running paths
    acc[:, 2] = info[:, 1]

    out = (code, t_exit, run, length, clear, a_pt, b_pt)
    first = slot[idx] >= 0
    history = [(idx[first], X[first])]
    run_steps = dom.compiled_steps(problem, fld, controlled, policy)
    with stage("rollouts", total=n, unit="path") as bar:
        if run_steps is not None:  # the domain compiles this case (no callables in the loop)
            state = run_steps(rng, T, L, R, dt=dt, t_max=t_max,
                              alpha=problem.alpha if has_q else 0.0, drift_step=drift_step,
                              wall_step=wall_step, wall_noise=wall_noise,
                              wall_floor=_WALL_FLOOR, noisy=noisy,
                              s2=s2, bridge=bridge,
                              controlled=controlled, max_steps=max_steps, slot=slot,
                              state=(idx, X, cells, bary, tp, acc, info), out=out,
                              history=history, leave=bar.update)
        else:
            state = _numpy_steps(dom, problem, fld, rng, T, L, R, G, dt=dt, t_max=t_max,
                                 s2=s2, noisy=noisy, u_star=u_star, bridge=bridge, has_q=has_q,
                                 moving=moving, controlled=controlled, policy=policy,
                                 drift_step=drift_step, wall_step=wall_step,
                                 wall_noise=wall_noise, max_steps=max_steps, slot=slot,
                                 state=(idx, X, cells, bary, tp, acc, info), out=out,
                                 history=history, bar=bar)
        idx, acc = state[0], state[5]
        run[idx], length[idx], clear[idx] = acc.T  # still running: timeouts (or max_steps)
        bar.update(len(idx))
    # classify the exits, evaluate the boundary cost
    part, ex = np.full(n, -1), np.full((n, d), np.nan)
    j = np.flatnonzero(code == 1)
    ex[j], part[j] = dom.exits(a_pt[j], b_pt[j])
    j = np.flatnonzero(code == 2)
    if j.size:
        ex[j], part[j] = dom.project(b_pt[j])  # crossed between steps: nearest boundary point
    j = np.flatnonzero(code == 3)
    ex[j], part[j] = b_pt[j], dom.classify(b_pt[j])
    phi = np.full(n, np.nan)
    for pi in np.unique(part[part >= 0]):
        j = np.flatnonzero(part == pi)
        phi[j] = problem.boundary_cost(dom.part_names[pi], dom.wrap(ex[j]))
    outcome = np.array(tuple(dom.outcomes) + ("timeout",))[part]
    paths = None
    if n_rec:
        end = np.flatnonzero((code > 0) & rec)
        history.append((end, ex[end]))
        hi = slot[np.concatenate([h_[0] for h_ in history])]
        hx = np.concatenate([h_[1] for h_ in history])
        order = np.argsort(hi, kind="stable")
        paths = np.split(hx[order], np.cumsum(np.bincount(hi, minlength=n_rec))[:-1])
    return Rollouts(X0, start, outcome, part, tuple(dom.part_names), t_exit, run, phi, length,
                    clear, ex, paths, float(dt), float(t_max), bool(controlled), single)


def _numpy_steps(dom: PathDomain, problem: Any, fld: Field | None, rng: np.random.Generator,
                 T: NDArray[np.float64], L: NDArray[np.float64], R: NDArray[np.float64],
                 G: Any, *, dt: float, t_max: float, s2: float | None, noisy: float,
                 u_star: bool, bridge: bool, has_q: bool, moving: bool, controlled: bool,
                 policy: Callable[[NDArray[np.float64]], Any] | None, drift_step: float | None,
                 wall_step: float | None, wall_noise: float | None, max_steps: int,
                 slot: NDArray[np.intp], state: _State, out: _Out, history: _History,
                 bar: _Bar) -> _State:
    """The numpy steps of :func:`run_rollouts` (any domain, any callables): advances
    ``state`` = ``(idx, X, cells, bary, tp, acc, info)`` of the running paths and fills
    ``out`` = ``(code, t_exit, run, length, clear, a_pt, b_pt)``; returns the paths
    still running (as ``state``)."""
    idx, X, cells, bary, tp, acc, info = state
    code, t_exit, run, length, clear, a_pt, b_pt = out

    def leave(j: NDArray[np.intp], rows: NDArray[np.bool_]) -> None:
        run[j], length[j], clear[j] = acc[rows].T
        bar.update(len(j))

    warm = True
    for k in range(max_steps):
        if idx.size == 0:
            break
        m = idx.size
        Xw = dom.wrap(X)
        vel = problem.drift_at(Xw) if problem.drift is not None else 0.0
        rate = problem.state_cost(Xw) if has_q else 0.0
        if controlled:
            if u_star:  # the field's own ∇V (what field.control gives)
                assert fld is not None  # u* is a field's
                g = fld.evaluate_located(cells, bary)[1]
                assert g is not None  # want_grad=True: a gradient
                u = fld.control_from_gradient(Xw, g)
            else:
                assert policy is not None  # controlled, not by u*: by the policy
                u = _call_policy(policy, Xw, m, len(R))
            vel = vel + _apply_G(G, Xw, u)
            rate = rate + 0.5 * np.einsum("nb,nb->n", u.dot(R), u)
        step = np.minimum(dt, t_max - tp)
        if moving and (drift_step is not None or wall_step is not None
                       or wall_noise is not None):
            with np.errstate(divide="ignore", invalid="ignore"):
                speed = np.sqrt(np.einsum("nd,nd->n", vel, vel))
                if drift_step is not None:
                    step = np.minimum(step, drift_step * dom.h / speed)
                across = info[:, 2] > noisy  # noise acts across the nearest wall
                if wall_step is not None:  # |f + G u| dt ≤ wall_step · distance to a wall
                    # (the layer where u* ~ λ/d)
                    lim = np.maximum(wall_step * info[:, 1] / speed, _WALL_FLOOR * dt)
                    step = np.where(across, np.minimum(step, lim), step)
                if wall_noise is not None:  # √(nᵀΣn dt) ≤ wall_noise · distance to a wall
                    lim = np.maximum((wall_noise * info[:, 1]) ** 2 / info[:, 2],
                                     _WALL_FLOOR * dt)
                    step = np.where(across, np.minimum(step, lim), step)
        dX = (rng.standard_normal((m, L.shape[0])) * np.sqrt(step)[:, None]).dot(L)
        if moving:
            dX += vel * step[:, None]
        Xn = X + dX
        acc[:, 0] += rate * step
        acc[:, 1] += np.sqrt(np.einsum("nd,nd->n", dX, dX))
        tp = tp + step
        # warm starts pay while most paths stay in their cell; else try again now and then
        cells, bary, stay = dom.advance(X, Xn, cells, warm)
        warm = stay > 0.5 if warm else k % 64 == 63
        ins = cells >= 0
        d_prev = info[:, 0]
        if not ins.all():
            j, o = idx[~ins], ~ins
            code[j], a_pt[j], b_pt[j], t_exit[j] = 1, X[o], Xn[o], tp[o]
            leave(j, o)
            idx, Xn, cells, bary = idx[ins], Xn[ins], cells[ins], bary[ins]
            d_prev, tp, step, acc = d_prev[ins], tp[ins], step[ins], acc[ins]
        X = Xn
        info = dom.interpolate(T, cells, bary)
        if hasattr(dom, "point_distances"):
            info = dom.point_distances(dom.wrap(X), info)
        np.minimum(acc[:, 2], info[:, 1], out=acc[:, 2])
        keep = tp < t_max * (1 - 1e-12)  # False: timed out
        if bridge and idx.size:
            # nᵀΣn = 0 (no noise across the nearest boundary): no bridge crossing
            nsn = s2 if s2 is not None else info[:, 2]
            with np.errstate(divide="ignore", invalid="ignore"):
                expo = np.where(nsn > 0, 2 * d_prev * info[:, 0] / (nsn * step), np.inf)
            near = np.flatnonzero(expo < 40)
            kill = near[rng.random(near.size) < np.exp(-expo[near])]
            if kill.size:
                j = idx[kill]
                code[j], b_pt[j], t_exit[j] = 2, X[kill], tp[kill]
                keep[kill] = False
        if not keep.all():
            leave(idx[~keep], ~keep)
            idx, X, cells, bary = idx[keep], X[keep], cells[keep], bary[keep]
            info, tp, acc = info[keep], tp[keep], acc[keep]
        keep_rec = slot[idx] >= 0
        if keep_rec.any():
            history.append((idx[keep_rec], X[keep_rec].copy()))
    return idx, X, cells, bary, tp, acc, info
