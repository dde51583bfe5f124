"""Paths and closed-loop rollouts in a periodic configuration space.

:func:`descend` follows −∇V with every step certified collision-free on the exact
polygons (θ wrapped across the seam); :func:`rollout` simulates the noisy closed
loop with the same exact tests. Both work on a :class:`~femnav.cspace_mesh.CSpaceField`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import ProblemError
from ._space import TWO_PI, _poses

if TYPE_CHECKING:
    from ._field import CSpaceField

__all__ = ["PosePath", "PoseRollouts", "descend", "rollout"]


@dataclass(frozen=True, eq=False)
class PosePath:
    """A gradient-flow path: ``poses (k, 3)`` with θ unwrapped (continuous),
    ``reason`` ("goal", "collision", "wall", "stall", "time"), the ``part``
    reached, its scaled arc ``length``, the exact ``min_clearance`` along it."""

    poses: np.ndarray
    reason: str
    part: str | None
    length: float
    min_clearance: float


_K = np.arange(100) + 0.5  # 100 near-uniform directions (Fibonacci sphere)
_DIRS = np.column_stack([np.sqrt(1 - (1 - 2 * _K / 100) ** 2) * np.cos(np.pi * (1 + 5 ** 0.5) * _K),
                         np.sqrt(1 - (1 - 2 * _K / 100) ** 2) * np.sin(np.pi * (1 + 5 ** 0.5) * _K),
                         1 - 2 * _K / 100])


def _wrap(z, period):
    return np.column_stack([z[:, :2], np.mod(z[:, 2], period)])


def _exit_reason(cs, lab):
    return np.array(["" if i < 0 else ("goal" if cs.part_class(cs.part_names[i]) == "goal" else
                     "wall" if cs.part_names[i] == "wall" else "collision") for i in lab],
                    dtype=object)


def descend(field: CSpaceField, poses, *, step=None, max_steps=5000, flow="gradient"):
    """Steepest descent on V from ``poses : (N, 3)`` with an exact collision certificate.

    Each step moves ``step`` (scaled arc length, default half the smallest cell
    size) along ``−∇V/|∇V|`` (recovered gradient; the element gradient when that
    does not decrease V) or along u* (``flow="control"``); a step that does not
    decrease V is halved. Every accepted step is certified collision-free on the
    exact polygons (:meth:`~femnav.cspace.CSpace.segment_free`): a contact ends
    the path with ``reason="collision"``. The path ends in "goal" when a pose is
    in the exact C-goal, "stall" when no step decreases V.

    Returns
    -------
    PosePath, or list of PosePath
    """
    if flow not in ("gradient", "control"):
        raise ProblemError(f"flow={flow!r} must be 'gradient' or 'control'")
    cs, nav, cm = field.cspace, field.nav, field.mesh
    P0, single = _poses(poses)
    N, per = len(P0), TWO_PI * cs.ell
    Z = cs.to_scaled(P0, wrap=False)
    s_max = float(step) if step else 0.5 * min(cm.h_xy / math.sqrt(2), cs.ell * cm.h_theta)
    s_min = s_max / 256
    Rinv = np.linalg.inv(field.problem.control_cost)
    reason, part = _exit_reason(cs, cs.classify(P0)), cs.classify(P0)
    V = nav.value(_wrap(Z, per))
    reason[(reason == "") & ~np.isfinite(V)] = "wall"
    s, mode = np.full(N, s_max), np.zeros(N, int)  # recovered / element gradient, probe
    clear = np.atleast_1d(cs.clearance(P0)).astype(float)
    hist = [[z.copy()] for z in Z]
    for _ in range(max_steps):
        A = np.flatnonzero(reason == "")
        if A.size == 0:
            break
        zw = _wrap(Z[A], per)
        g = np.where((mode[A] == 1)[:, None], nav.gradient(zw, smooth=False), nav.gradient(zw))
        d = -g if flow == "gradient" else -(g @ Rinv.T)
        pr = np.flatnonzero(mode[A] == 2)  # probe: the best of 100 directions
        if pr.size:
            y = Z[A][pr, None] + s[A][pr, None, None] * _DIRS[None]
            vals = nav.value(_wrap(y.reshape(-1, 3), per)).reshape(pr.size, -1)
            d[pr] = _DIRS[np.argmin(np.where(np.isfinite(vals), vals, np.inf), axis=1)]
        nd = np.linalg.norm(d, axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            zc = Z[A] + (s[A] / nd)[:, None] * d
        Vc = nav.value(_wrap(zc, per))
        ok = Vc < V[A] - 1e-13 * (1 + np.abs(V[A]))
        bad = A[~ok]
        s[bad] /= 2
        small = bad[s[bad] < s_min]
        reason[small[mode[small] == 2]] = "stall"
        small = small[mode[small] < 2]
        mode[small] += 1
        s[small] = s_max
        good = A[ok]
        if good.size:
            pa, pb = cs.from_scaled(Z[good]), cs.from_scaled(zc[ok])
            free, tau, _ = cs.segment_free(pa, pb, start_free=True)
            clear[good[free]] = np.minimum(clear[good[free]],
                                           cs.clearance(pb[free], collision_free=True))
            clear[good[~free]] = 0.0
            for j, f, tt, zb in zip(good, free, tau, zc[ok]):
                hist[j].append(zb if f else Z[j] + tt * (zb - Z[j]))
            hit = good[~free]
            reason[hit] = "collision"
            part[hit] = [cs.part_names.index(list(cs.obstacles)[i]) if i >= 0 else -1 for i in
                         np.argmin(cs.clearance(pa[~free] + tau[~free, None] * (pb - pa)[~free],
                                                per_obstacle=True, collision_free=True), axis=1)]
            mv = good[free]
            Z[mv], V[mv], s[mv], mode[mv] = zc[ok][free], Vc[ok][free], np.minimum(
                2 * s[mv], s_max), 0
            lab = cs.classify(pb[free], collision_free=True)
            reason[mv], part[mv] = np.where(lab >= 0, _exit_reason(cs, lab), ""), lab
    reason[reason == ""] = "time"
    out = []
    for j in range(N):
        z = np.array(hist[j])
        out.append(PosePath(cs.from_scaled(z), str(reason[j]),
                            cs.part_names[part[j]] if part[j] >= 0 else None,
                            float(np.linalg.norm(np.diff(z, axis=0), axis=1).sum()),
                            float(clear[j])))
    return out[0] if single else out


@dataclass(frozen=True, eq=False)
class PoseRollouts:
    """Closed-loop rollouts; per-path arrays have length n.

    ``outcome`` ("goal", "collision", "wall", "timeout"), ``part`` (index into
    ``part_names``, −1 on timeout), ``exit_time``, ``running_cost``,
    ``boundary_cost`` (NaN on timeout), ``start`` (index of the start pose),
    ``paths`` (scaled, θ unwrapped; when recorded).
    """

    starts: np.ndarray
    start: np.ndarray
    outcome: np.ndarray
    part: np.ndarray
    part_names: tuple
    exit_time: np.ndarray
    running_cost: np.ndarray
    boundary_cost: np.ndarray
    paths: list | None
    dt: float

    @property
    def cost(self):
        return self.running_cost + self.boundary_cost

    @property
    def success(self) -> float:
        """Fraction of all paths that reached the goal."""
        return float(np.mean(self.outcome == "goal"))

    def success_per_start(self):
        """``(K,)`` fraction of goal outcomes per start pose."""
        K = len(self.starts)
        return np.bincount(self.start, self.outcome == "goal", K) / np.bincount(self.start, None, K)


def rollout(field: CSpaceField, poses, *, n_paths=1, dt=1e-3, t_max=20.0, seed=None,
            record=False):
    """Euler–Maruyama rollouts of ``dz = u* dt + Σ^{1/2} dW`` in scaled coordinates.

    Each step is certified on the exact polygons (:meth:`~femnav.cspace.CSpace.segment_free`:
    a contact is a collision) and its end pose classified exactly (wall, goal).
    Exits are detected at the steps only (an O(√dt) late-exit bias).

    Parameters
    ----------
    field : CSpaceField
    poses : (K, 3) float
        Start poses; ``n_paths`` paths leave from each.
    dt, t_max : float
    seed : int, optional
    record : bool
        Keep the paths.

    Returns
    -------
    PoseRollouts
    """
    cs, nav, pb_ = field.cspace, field.nav, field.problem
    P0, _ = _poses(poses)
    start = np.repeat(np.arange(len(P0)), int(n_paths))
    n, per = len(start), TWO_PI * cs.ell
    rng = np.random.default_rng(seed)
    L = np.linalg.cholesky(pb_.sigma)
    R = pb_.control_cost
    Z = cs.to_scaled(P0[start], wrap=False)
    lab = cs.classify(P0[start])
    outcome = _exit_reason(cs, lab)
    part, t_exit = lab, np.where(lab >= 0, 0.0, np.nan)
    run = np.zeros(n)
    paths = [[z.copy()] for z in Z] if record else None
    for k in range(int(math.ceil(t_max / dt))):
        A = np.flatnonzero(outcome == "")
        if A.size == 0:
            break
        zw = _wrap(Z[A], per)
        u = nav.control(zw)
        u = np.where(np.isfinite(u), u, 0.0)
        run[A] += (pb_.state_cost(zw) + 0.5 * np.einsum("ni,ij,nj->n", u, R, u)) * dt
        zn = Z[A] + u * dt + rng.standard_normal((A.size, 3)) @ L.T * math.sqrt(dt)
        pa, pb = cs.from_scaled(Z[A]), cs.from_scaled(zn)
        free, tau, _ = cs.segment_free(pa, pb, start_free=True)
        lab = np.full(A.size, -1)
        lab[free] = cs.classify(pb[free], collision_free=True)
        if (~free).any():
            ci = np.argmin(cs.clearance(pa[~free] + tau[~free, None] * (pb - pa)[~free],
                                        per_obstacle=True, collision_free=True), axis=1)
            lab[~free] = [cs.part_names.index(list(cs.obstacles)[i]) for i in ci]
            zn[~free] = Z[A][~free] + tau[~free, None] * (zn - Z[A])[~free]
        Z[A] = zn
        done = lab >= 0
        outcome[A[done]], part[A[done]], t_exit[A[done]] = _exit_reason(cs, lab[done]), \
            lab[done], (k + 1) * dt
        if record:
            for j, z in zip(A, zn):
                paths[j].append(z.copy())
    outcome[outcome == ""] = "timeout"
    part = np.where(outcome == "timeout", -1, part)
    bcost = np.full(n, np.nan)
    for i in np.unique(part[part >= 0]):
        sel = part == i
        bcost[sel] = pb_.boundary_cost(cs.part_names[i], _wrap(Z[sel], per))
    return PoseRollouts(P0, start, outcome.astype(str), part, cs.part_names, t_exit, run, bcost,
                        [np.array(p) for p in paths] if record else None, float(dt))
