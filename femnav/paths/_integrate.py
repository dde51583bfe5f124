"""The one deterministic path integrator: adaptive Heun–Euler steps on a PathDomain.

Used by :func:`~femnav.paths.descend` (normalised gradient or control flow),
:func:`~femnav.paths.trajectory` (the noise-free closed loop ``ẋ = f + G u*``),
the C-space ``descend`` (exact certificates, V-monotone steps with fall-back
directions) and the comparison's noise-free path lengths.

A step of size s from x: ``k₁ = v(x)``, ``x_e = x + s k₁``, ``k₂ = v(x_e)``,
``x_n = x + s (k₁ + k₂)/2``; it is rejected (s shrinks) when the error estimate
``s/2·|k₂ − k₁|`` exceeds ``tol``, and s grows (≤ 2×, ≤ ``step``) after an
accepted one. A step that leaves the free space (:meth:`PathDomain.advance`)
ends the path at its exit point if it reaches a goal or is already as small
as ``step·1e-4``; otherwise s /= 4 (paths slow down towards obstacles).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from ._domain import PathDomain

__all__ = ["Descent", "integrate"]

#: ``flow(x, cells, bary, mode, s) -> (V or None, velocity, flat)`` (see :func:`integrate`)
_Flow = Callable[[NDArray[np.float64], NDArray[np.intp], NDArray[np.float64], NDArray[np.intp],
                  NDArray[np.float64]],
                 tuple[NDArray[np.float64] | None, NDArray[np.float64], NDArray[np.bool_]]]


@dataclass(frozen=True, eq=False)
class Descent:
    """One deterministic path.

    Attributes
    ----------
    path : (k, d) float
        From the start to the last point (on the boundary for an exit).
    reason : str
        The exit part's outcome (``"goal"``, ``"collision"``; ``"wall"`` in a
        C-space), ``"time"`` (``t_max`` or ``max_steps``) or ``"stall"`` (no
        decrease of V over 50 steps, e.g. at a saddle, or ``|∇V| h ≤ 1e-12 (1 + |V|)``:
        V flat to rounding, as where a goal is numerically out of reach and V
        equals the wall cost; for a plain velocity: zero or undefined).
    part : str or None
        The boundary part reached, else None.
    length : float
        Arc length of ``path``.
    time : (k,) float or None
        Flow parameter at the points (arc length for a normalised flow, else time).
    """

    path: NDArray[np.float64]
    reason: str
    part: str | None
    length: float
    time: NDArray[np.float64] | None = None


def _unit(v: NDArray[np.float64], normalise: bool) -> NDArray[np.float64]:
    if not normalise:
        return v
    with np.errstate(invalid="ignore", divide="ignore"):
        u: NDArray[np.float64] = v / np.linalg.norm(v, axis=1, keepdims=True)
    return u


def integrate(domain: PathDomain, flow: _Flow, x0: NDArray[np.float64], *, step: float,
              t_max: float, max_steps: int = 100_000, tol: float | None = None,
              normalise: bool = True, monotone: bool = False, n_modes: int = 1,
              goal_tol: float = 0.0, stall_steps: int | None = 50,
              value: Callable[[NDArray[np.float64]], NDArray[np.float64]] | None = None,
              arc_step: float | None = None) -> list[Descent]:
    """Adaptive Heun–Euler paths of ``ẋ = v(x)`` (or ``v/|v|``) from every row of ``x0``.

    Parameters
    ----------
    domain : PathDomain
    flow : callable
        ``flow(x, cells, bary, mode, s) -> (V, v, flat)`` at located points
        ``x : (K, d)``: V ``(K,)`` (or None: no stall test), the velocity
        ``(K, d)`` and ``(K,) bool`` where it gives no direction; ``mode`` ``(K,)``
        selects a fall-back (``0 .. n_modes−1``), ``s`` ``(K,)`` the step.
    x0 : (N, d) float
    step : float
        Largest step (arc length; for an unnormalised flow also the largest time step).
    t_max : float
        Limit on the flow parameter (arc length, or time).
    max_steps : int
        Limit on step attempts per path.
    tol : float, optional
        Local error per step (a length); default ``arc_step / 10``.
    normalise : bool
        Follow ``v/|v|`` (arc-length parameter) instead of ``v``.
    monotone : bool
        Accept only steps that decrease V (by more than 1e-13 (1 + |V|)); a
        rejected step halves, and below ``step/256`` the path moves to the next
        ``mode`` (fall-back modes take Euler steps) or stalls after the last.
    goal_tol : float
        Also stop ("goal") within this distance of a goal (domains with distance tables).
    stall_steps : int or None
        "stall" after this many accepted steps without a decrease of V.
    value : callable, optional
        ``value(x) -> (K,)`` V at exit points; with ``monotone`` an exit must
        decrease it too.
    arc_step : float, optional
        Unnormalised flows: largest arc length of a step (default ``step``).

    Returns
    -------
    list of Descent
    """
    X = np.array(x0, dtype=float)  # advanced in place
    N, d = X.shape
    if N == 0:
        return []
    s_max, outcomes = float(step), np.array(tuple(domain.outcomes), dtype=object)
    arc = s_max if arc_step is None else float(arc_step)
    tol = float(tol) if tol is not None else 0.1 * arc
    s_min = (s_max / 256) if monotone else 1e-4 * s_max
    s, tau, best = np.full(N, s_max), np.zeros(N), np.full(N, np.inf)
    since, tries, mode = np.zeros(N, int), np.zeros(N, int), np.zeros(N, int)
    reason, part = np.full(N, "", dtype=object), np.full(N, -1)
    final, K1, Vc = np.full((N, d), np.nan), np.full((N, d), np.nan), np.full(N, np.nan)
    cells, bary = domain.locate(X)
    ins = cells >= 0
    part[~ins] = domain.classify(X[~ins])
    reason[~ins] = outcomes[part[~ins]]
    stale = ins.copy()  # K1 to (re)compute at the current point
    dgoal = domain.noise_table(np.eye(d))[:, 2] if goal_tol > 0 else None
    history = [(np.arange(N), X.copy(), tau.copy())]

    def fall_back(j: NDArray[np.intp]) -> None:
        """Paths ``j`` with no usable step: the next mode, or stall after the last."""
        last = mode[j] >= n_modes - 1
        reason[j[last]] = "stall"
        j = j[~last]
        mode[j] += 1
        s[j], stale[j] = s_max, True

    while True:
        A = np.flatnonzero(reason == "")
        need = A[stale[A] | (mode[A] > 0)]  # fall-back directions depend on the step
        if need.size:
            Vs, vel, flat = flow(X[need], cells[need], bary[need], mode[need], s[need])
            Vc[need] = np.nan if Vs is None else Vs
            K1[need], stale[need] = _unit(vel, normalise), False
            fall_back(need[flat | ~np.isfinite(K1[need]).all(axis=1)])
            if Vs is not None:
                best[need] = np.minimum(best[need], Vs)
            A = A[(reason[A] == "") & ~stale[A]]
        if not (reason == "").any():
            break
        xa, k1, heun = X[A], K1[A], mode[A] == 0
        sa = np.minimum(s[A], t_max - tau[A])
        if not normalise:
            with np.errstate(divide="ignore"):
                sa = np.minimum(sa, arc / np.linalg.norm(k1, axis=1))
        tries[A] += 1
        xe = xa + sa[:, None] * k1
        k2 = k1.copy()  # fall-back modes: Euler steps
        ie = np.ones(len(A), bool)
        h = np.flatnonzero(heun)
        if h.size:
            ce, be = domain.locate(xe[h])
            ie[h] = ce >= 0
            k2[h] = np.nan
            ok = h[ie[h]]
            if ok.size:
                k2[ok] = _unit(flow(xe[ok], ce[ie[h]], be[ie[h]], mode[A[ok]], sa[ok])[1],
                               normalise)
        xn = xa + 0.5 * sa[:, None] * (k1 + k2)
        valid = np.isfinite(xn).all(axis=1)
        cn, bn, _ = domain.advance(xa, np.where(valid[:, None], xn, xe), cells[A], warm=False)
        inn = cn >= 0
        left = np.flatnonzero(~inn)
        if left.size:  # the step left the free space: an exit, or a smaller step
            y = np.where((ie[left] & valid[left])[:, None], xn[left], xe[left])
            ex, pj = domain.exits(xa[left], y)
            jl, sl = A[left], sa[left]
            done = (outcomes[pj] == "goal") | (sl <= s_min)
            up = np.zeros(left.size, bool)
            if monotone and value is not None:  # an exit must decrease V as well
                vy, v0 = value(y), Vc[jl]
                up = np.isfinite(vy) & ~(vy < v0 - 1e-13 * (1 + np.abs(v0)))
            done &= ~up
            reason[jl[done]], final[jl[done]], part[jl[done]] = (outcomes[pj[done]], ex[done],
                                                                 pj[done])
            s[jl[~done & ~up]] = sl[~done & ~up] / 4
            s[jl[up]] = sl[up] / 2
            fall_back(jl[up][s[jl[up]] < s_min])
        shrink = inn & ~valid  # no velocity at the predictor: a smaller step
        s[A[shrink]] = sa[shrink] / 4
        reason[A[shrink & (sa <= s_min)]] = "stall"
        err = 0.5 * sa * np.linalg.norm(k2 - k1, axis=1)
        reject = inn & valid & (err > tol) & (sa > s_min)
        s[A[reject]] = np.maximum(s_min, sa[reject] * np.maximum(
            0.2, 0.9 * np.sqrt(tol / err[reject])))
        acc = np.flatnonzero(inn & valid & ~reject)
        if acc.size:
            ja = A[acc]
            Vn, vel, flat = flow(xn[acc], cn[acc], bn[acc], mode[ja], sa[acc])
            if monotone:
                assert Vn is not None, "integrate: monotone needs V from the flow"
                down = Vn < Vc[ja] - 1e-13 * (1 + np.abs(Vc[ja]))
                no = ja[~down]
                s[no] = sa[acc][~down] / 2
                fall_back(no[s[no] < s_min])
                acc, ja, Vn, vel, flat = acc[down], ja[down], Vn[down], vel[down], flat[down]
            X[ja], cells[ja], bary[ja], K1[ja] = xn[acc], cn[acc], bn[acc], _unit(vel, normalise)
            tau[ja] += sa[acc]
            history.append((ja, xn[acc], tau[ja].copy()))
            with np.errstate(divide="ignore"):
                grow = np.where(mode[ja] == 0, np.minimum(2.0, 0.9 * np.sqrt(tol / err[acc])), 2.0)
            s[ja] = np.minimum(s_max, sa[acc] * grow)
            stale[ja[mode[ja] > 0]] = True  # back to the first mode after a move
            mode[ja] = 0
            if Vn is not None:
                Vc[ja] = Vn
                better = Vn < best[ja] - 1e-12 * (1 + np.abs(best[ja]))
                best[ja] = np.where(better, Vn, best[ja])
                since[ja] = np.where(better, 0, since[ja] + 1)
                if stall_steps is not None:
                    reason[ja[since[ja] > stall_steps]] = "stall"
            bad = ja[(flat | ~np.isfinite(K1[ja]).all(axis=1)) & (reason[ja] == "")]
            fall_back(bad)
            if dgoal is not None:
                near = ja[(domain.interpolate(dgoal[:, None], cn[acc], bn[acc])[:, 0] < goal_tol)
                          & (reason[ja] == "")]
                reason[near], part[near] = "goal", domain.project(X[near])[1]
            reason[ja[(tau[ja] >= t_max * (1 - 1e-12)) & (reason[ja] == "")]] = "time"
        reason[A[(tries[A] >= max_steps) & (reason[A] == "")]] = "time"
    ends = np.flatnonzero(np.isfinite(final[:, 0]))
    history.append((ends, final[ends], tau[ends]))
    idx = np.concatenate([h_[0] for h_ in history])
    pts = np.concatenate([h_[1] for h_ in history])
    tt = np.concatenate([h_[2] for h_ in history])
    order = np.argsort(idx, kind="stable")
    cut = np.cumsum(np.bincount(idx, minlength=N))[:-1]
    names = tuple(domain.part_names)
    return [Descent(p, str(reason[j]), names[part[j]] if part[j] >= 0 else None,
                    float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()), t)
            for j, (p, t) in enumerate(zip(np.split(pts[order], cut), np.split(tt[order], cut)))]
