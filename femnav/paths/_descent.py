"""Gradient-flow paths: :func:`descend` follows ``ẋ = −speed · ∇V/|∇V|``.

(or the direction of ``G u*``) with adaptive Heun–Euler steps of at most about
h/2, all starts at once, stopping at a goal, a collision, the time limit or a
stall (V flat to rounding).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ProblemError
from ._domain import _apply_G, _points, boundary_crossing

__all__ = ["Descent", "descend"]

_FLAT = 1e-12  # |∇V| h / (1 + |V|) below this: V is flat to rounding, the flow stalls


def _velocity(field, x, cells, bary, flow, h):
    """V ``(K,)``, the flow's unnormalised velocity ``(K, d)`` and whether V is flat
    there ``(K,) bool``: |∇V| at the rounding level of V (no usable direction).

    P1: where the recovered ∇V is no descent direction of the P1 V itself (angle
    to the element gradient above ~84°, seen in layers the mesh does not resolve,
    e.g. a narrow gap between costly walls), the element gradient is used.
    """
    v, g = field._eval_located(cells, bary)
    if field.order == 1:
        g0 = field._eval_located(cells, bary, smooth=False)[1]
        cos = np.einsum("nd,nd->n", g, g0)
        bad = ~(cos > 0.1 * np.linalg.norm(g, axis=1) * np.linalg.norm(g0, axis=1))
        g[bad] = g0[bad]
    flat = ~(np.linalg.norm(g, axis=1) > _FLAT * (1.0 + np.abs(v)) / h)
    if flow == "gradient":
        return v, -g, flat
    return v, _apply_G(field.G, x, field._control_from_gradient(x, g)), flat


@dataclass(frozen=True, eq=False)
class Descent:
    """One gradient-flow path.

    Attributes
    ----------
    path : (k, d) float
        From the start to the last point (on the boundary for goal/collision).
    reason : str
        ``"goal"``, ``"collision"``, ``"time"`` (``t_max`` or ``max_steps``) or
        ``"stall"`` (no decrease of V over 50 steps, e.g. at a saddle, or
        ``|∇V| h ≤ 1e-12 (1 + |V|)``: V flat to rounding, as where a goal is
        numerically out of reach and V equals the wall cost).
    part : str or None
        The boundary part reached (goal or collision), else None.
    length : float
        Arc length of ``path``.
    """

    path: np.ndarray
    reason: str
    part: str | None
    length: float


def descend(field, x0, *, step=None, t_max=None, max_steps=100_000, goal_tol=0.0,
            speed=1.0, flow="gradient", tol=None):
    """Follow the normalised gradient flow of V from one or many starts.

    ``ẋ = speed · v/|v|`` with ``v = −∇V`` (``flow="gradient"``) or ``v = G u*``
    (``flow="control"``; the same path for G = I and R ∝ I), integrated with
    adaptive Heun–Euler steps (error ``s/2·|k₂ − k₁| ≤ tol``) no longer than
    ``step``. All starts advance together.

    Parameters
    ----------
    field : NavigationField
    x0 : (N, d) or (d,) float
        Start points.
    step : float, optional
        Largest step (arc length); default half the mean mesh edge.
    t_max : float, optional
        Time limit (arc length / speed); default 100 · domain size / speed.
    max_steps : int
        Limit on step attempts per path.
    goal_tol : float
        Also stop ("goal") within this distance of a goal's mesh boundary.
    speed : float
    flow : {"gradient", "control"}
    tol : float, optional
        Local error per step; default ``step / 10``.

    Returns
    -------
    Descent, or list of Descent (one per row of ``x0``)
    """
    if flow not in ("gradient", "control"):
        raise ProblemError(f"flow={flow!r} must be 'gradient' or 'control'")
    if not hasattr(field, "rollout_domain"):
        raise ProblemError(f"field must be a NavigationField, got {type(field).__name__}")
    dom = field.rollout_domain
    X, single = _points(x0, field.dim)
    X = X.copy()  # advanced in place
    if len(X) == 0:
        return []
    s_max = float(step) if step is not None else dom.h / 2
    if not s_max > 0:
        raise ProblemError(f"step={step!r} must be > 0")
    tol = float(tol) if tol is not None else 0.1 * s_max
    s_min = 1e-4 * s_max
    t_max = float(t_max) if t_max is not None else 100 * dom.world.scale / speed
    N, d = X.shape
    s, t, best = np.full(N, s_max), np.zeros(N), np.full(N, np.inf)
    since, tries = np.zeros(N, int), np.zeros(N, int)
    reason, part = np.full(N, "", dtype=object), np.full(N, -1)
    final = np.full((N, d), np.nan)
    K1 = np.full((N, d), np.nan)
    cells, bary = dom.locator.locate(X)
    ins = cells >= 0
    part[~ins] = dom.classify(X[~ins])
    V0 = np.full(N, np.nan)
    if ins.any():
        V0[ins], vel, flat = _velocity(field, X[ins], cells[ins], bary[ins], flow, dom.h)
        with np.errstate(invalid="ignore", divide="ignore"):
            K1[ins] = np.where(flat[:, None], np.nan, vel / np.linalg.norm(vel, axis=1,
                                                                          keepdims=True))
    history = [(np.arange(N), X.copy())]

    def finish(j, why, where=None, which=None):
        reason[j] = why
        if where is not None:
            final[j] = where
        if which is not None:
            part[j] = which

    for j in np.flatnonzero(~ins):
        finish(j, "goal" if dom.part_classes[part[j]] == "goal" else "collision")
    finish(np.flatnonzero(ins & ~np.isfinite(K1[:, 0])), "stall")
    best[ins] = V0[ins]
    while True:
        A = np.flatnonzero(reason == "")
        if A.size == 0:
            break
        xa, sa, k1 = X[A], np.minimum(s[A], (t_max - t[A]) * speed), K1[A]
        tries[A] += 1
        xe = xa + sa[:, None] * k1
        ce, be = dom.locator.locate(xe)
        k2 = np.full_like(xe, np.nan)
        ie = ce >= 0
        if ie.any():
            vel = _velocity(field, xe[ie], ce[ie], be[ie], flow, dom.h)[1]
            with np.errstate(invalid="ignore", divide="ignore"):
                k2[ie] = vel / np.linalg.norm(vel, axis=1, keepdims=True)
        xn = xa + 0.5 * sa[:, None] * (k1 + k2)
        cn, bn = dom.locator.locate(xn)
        inn = cn >= 0
        # the step left the mesh: goal, or shrink the step, or collision
        left = ~inn
        if left.any():
            y = np.where(ie[left, None], xn[left], xe[left])
            pj = dom.classify(y)
            crossing = boundary_crossing(dom.locator, xa[left], y)
            goal = np.array([dom.part_classes[i] == "goal" for i in pj])
            small = sa[left] <= s_min
            jl = A[left]
            for j, pi, c, g, sm in zip(jl, pj, crossing, goal, small):
                if g or sm:
                    finish(j, "goal" if g else "collision", c, pi)
            s[jl[~goal & ~small]] /= 4
        err = 0.5 * sa * np.linalg.norm(k2 - k1, axis=1)
        reject = inn & (err > tol) & (sa > s_min)
        s[A[reject]] = np.maximum(s_min, sa[reject] * np.maximum(
            0.2, 0.9 * np.sqrt(tol / err[reject])))
        acc = inn & ~reject
        ja = A[acc]
        if ja.size:
            Vn, vel, flat = _velocity(field, xn[acc], cn[acc], bn[acc], flow, dom.h)
            nv = np.linalg.norm(vel, axis=1)
            with np.errstate(invalid="ignore", divide="ignore"):
                X[ja], K1[ja] = xn[acc], vel / nv[:, None]
            t[ja] += sa[acc] / speed
            history.append((ja, xn[acc]))
            with np.errstate(divide="ignore"):
                s[ja] = np.minimum(s_max, sa[acc] * np.minimum(
                    2.0, 0.9 * np.sqrt(tol / err[acc])))
            better = Vn < best[ja] - 1e-12 * (1 + np.abs(best[ja]))
            best[ja] = np.where(better, Vn, best[ja])
            since[ja] = np.where(better, 0, since[ja] + 1)
            finish(ja[(since[ja] > 50) | flat], "stall")
            if goal_tol > 0:
                dg = dom.interpolate(dom.table, cn[acc], bn[acc])[:, 2]
                near = ja[dg < goal_tol]
                finish(near, "goal", which=dom.nearest_part(X[near]))
            finish(ja[(t[ja] >= t_max * (1 - 1e-12)) & (reason[ja] == "")], "time")
        late = A[(tries[A] >= max_steps) & (reason[A] == "")]
        finish(late, "time")
    ends = np.flatnonzero(np.isfinite(final[:, 0]))
    history.append((ends, final[ends]))
    idx = np.concatenate([h[0] for h in history])
    pts = np.concatenate([h[1] for h in history])
    order = np.argsort(idx, kind="stable")
    paths = np.split(pts[order], np.cumsum(np.bincount(idx, minlength=N))[:-1])
    out = [Descent(pth, str(reason[j]), dom.part_names[part[j]] if part[j] >= 0 else None,
                   float(np.linalg.norm(np.diff(pth, axis=0), axis=1).sum()))
           for j, pth in enumerate(paths)]
    return out[0] if single else out
