"""Gradient-flow paths and closed-loop stochastic rollouts on a navigation field.

:func:`descend` follows the normalised flow ``ẋ = −speed · ∇V/|∇V|`` (or the
direction of ``G u*``) with adaptive Heun–Euler steps of at most about h/2.
:func:`simulate` runs Euler–Maruyama for ``dx = (f + G u) dt + Σ^{1/2} dW``
for many paths at once and stops each at its first exit from the meshed
free space; :func:`feynman_kac` turns uncontrolled rollouts into a Monte-Carlo
estimate of Ψ.

Exit detection. Each step locates the new points in the mesh, starting from
each path's previous simplex (cheaper than ``World.part_at``, and the same
location serves the control). A path that lands outside exits there; its
part is ``world.part_at`` of the landing point (the nearest boundary facet's
part when that point is free space, e.g. between a curve and its chords).
A path that stays inside may still have crossed the boundary during the
step: it is stopped with the Brownian-bridge probability
``exp(−2 d₀d₁ / (nᵀΣn · dt))`` (d₀, d₁ the distances to the boundary at both
ends, n its normal), which removes the O(√dt) late-exit bias of plain Euler.
Measured on a 2 × 2 box with a disc obstacle (σ² = 1, h = 0.032): with the
bridge the estimate of Ψ stayed within 0.005 of the FEM Ψ for dt from 4e-3
down to 5e-4; without it Ψ came out low by 0.04 (dt = 4e-3) to 0.015 (5e-4).
A strong drift shortens a path's step (``|f + G u| dt ≤ h/2``).

Optimality certificate. Under u* the mean total cost equals V(x0) (measured
on a screened test world with V = 0.88: 0.013 and 0.006 (± 0.003) above V at
dt = 4e-3 and 1e-3, an O(dt) Euler bias). Where a wall costs much more
than V nearby (φ − V ≫ λ), u* ≈ Σ∇Ψ/Ψ has a logarithmic layer thinner than
the mesh; the discrete u* then under-repels and the closed-loop cost exceeds
V by O(h) (the corridor world: 3.4, 1.7, 0.7 over V = 11.5 at h = 0.2, 0.1,
0.05) — refine the mesh along costly walls when the certificate matters.
"""


from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..errors import FemnavWarning, ProblemError
from ..field import NavigationField
from ..pde import NavigationProblem
from ._descent import Descent, descend  # noqa: F401  (re-exported
from ._domain import RolloutDomain, _apply_G, _interp, _points, boundary_crossing

__all__ = ["RolloutDomain", "Descent", "Rollouts", "FeynmanKac", "descend", "simulate",
           "feynman_kac", "boundary_crossing"]


@dataclass(frozen=True, eq=False, repr=False)
class Rollouts:
    """Closed-loop (or passive) stochastic rollouts; per-path arrays have length n.

    Attributes
    ----------
    x0 : (K, d) float
        The starts; ``start : (n,) int`` says which one each path left from.
    outcome : (n,) str
        ``"goal"``, ``"collision"`` or ``"timeout"``.
    part : (n,) int
        Index into ``part_names`` of the part where the path exited, −1 on timeout.
    exit_time : (n,) float
        τ (NaN on timeout).
    running_cost, boundary_cost, cost : (n,) float
        ``∫(q + ½uᵀRu) dt``, φ(X_τ) and their sum (NaN boundary/total on timeout).
    length : (n,) float
        Path length.
    min_clearance : (n,) float
        Smallest distance to an obstacle or the wall along the path (at the steps).
    exit_point : (n, d) float
        X_τ on the mesh boundary: the bisected crossing of the last step, or the
        nearest boundary point for a Brownian-bridge exit; NaN on timeout.
    paths : list of (k, d) float or None
        Recorded paths (``record``), in path order.
    """

    x0: np.ndarray
    start: np.ndarray
    outcome: np.ndarray
    part: np.ndarray
    part_names: tuple
    exit_time: np.ndarray
    running_cost: np.ndarray
    boundary_cost: np.ndarray
    length: np.ndarray
    min_clearance: np.ndarray
    exit_point: np.ndarray
    paths: list | None
    dt: float
    t_max: float
    controlled: bool
    single: bool

    @property
    def cost(self) -> np.ndarray:
        return self.running_cost + self.boundary_cost

    def _mean(self, values, mask):
        K = len(self.x0)
        cnt = np.bincount(self.start[mask], minlength=K)
        s1 = np.bincount(self.start[mask], values[mask], K)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = s1 / cnt
            dev = values[mask] - mean[self.start[mask]]
            se = np.sqrt(np.bincount(self.start[mask], dev ** 2, K) / (cnt - 1) / cnt)
        return (float(mean[0]), float(se[0])) if self.single else (mean, se)

    def _fraction(self, name):
        return self._mean((self.outcome == name).astype(float), np.ones(len(self.start), bool))[0]

    @property
    def success(self):
        """Fraction of paths reaching a goal (a float, or ``(K,)`` per start)."""
        return self._fraction("goal")

    @property
    def collision(self):
        """Fraction of paths hitting an obstacle or the wall."""
        return self._fraction("collision")

    @property
    def timeout(self):
        """Fraction of paths still running at ``t_max``."""
        return self._fraction("timeout")

    @property
    def mean_cost(self):
        """Mean total cost over the paths that exited (timeouts excluded)."""
        return self._mean(self.cost, self.outcome != "timeout")[0]

    @property
    def cost_stderr(self):
        """Standard error of :attr:`mean_cost`."""
        return self._mean(self.cost, self.outcome != "timeout")[1]

    @property
    def mean_exit_time(self):
        """Mean τ over the paths that exited."""
        return self._mean(self.exit_time, self.outcome != "timeout")[0]

    def __repr__(self):
        return (f"Rollouts(n={len(self.start)}, starts={len(self.x0)}, dt={self.dt:g}, "
                f"success={np.round(self.success, 4)}, collision={np.round(self.collision, 4)}, "
                f"timeout={np.round(self.timeout, 4)}, mean_cost={np.round(self.mean_cost, 4)} "
                f"± {np.round(self.cost_stderr, 4)})")


def _resolve(field, controlled, policy, domain, h):
    if isinstance(field, NavigationField):
        return field, field.problem, domain or field.rollout_domain
    if isinstance(field, NavigationProblem):
        if controlled and policy is None:
            raise ProblemError("field: a NavigationProblem has no u*; pass policy= or "
                               "controlled=False, or pass a NavigationField")
        return None, field, domain or RolloutDomain.for_problem(field, h)
    raise ProblemError(f"field must be a NavigationField or a NavigationProblem, "
                       f"got {type(field).__name__}")


def simulate(field, x0, n_paths=1000, dt=None, seed=0, t_max=None, controlled=True,
             policy=None, record=False, *, bridge=True, drift_step=0.5, max_steps=None,
             domain=None, h=None):
    """Euler–Maruyama rollouts of ``dx = (f + G u) dt + Σ^{1/2} dW`` until exit.

    All paths advance together (only the running ones); each stops at its
    first exit from the meshed free space (goal or collision) or at ``t_max``.

    Parameters
    ----------
    field : NavigationField or NavigationProblem
        A problem needs ``policy`` (or ``controlled=False``); its world is then
        meshed once (size ``h``) unless ``domain`` is given.
    x0 : (K, d) or (d,) float
        Starts; ``n_paths`` paths leave from each.
    n_paths : int
    dt : float, optional
        Time step; default ``h²/(4σ²_max)`` (h the mean mesh edge): a noise step
        of about half an element. Near costly walls a larger dt lets the discrete
        u* under-repel (corridor world, h = 0.2: 0.2% collisions at the default,
        10% at 4× the default).
    seed : int
    t_max : float, optional
        Default ``10 · size² / tr Σ`` (passive paths in a box leave long before).
    controlled : bool
        ``u = u*(x)`` from the field (or ``policy``); False: ``u = 0``.
    policy : callable, optional
        ``policy(x : (N, d)) -> u : (N, m)``, used instead of u*.
    record : bool or int
        Keep the paths (all, or the first ``record`` of them).
    bridge : bool
        Brownian-bridge exit test between steps (see the module notes).
    drift_step : float or None
        A path's step is shortened so that ``|f + G u| dt ≤ drift_step · h``
        (strong drift near costly walls); None: always ``dt``.
    max_steps : int, optional
        Limit on steps; default ``20 · t_max / dt``.
    domain : RolloutDomain, optional
    h : float, optional

    Returns
    -------
    Rollouts
    """
    fld, problem, dom = _resolve(field, controlled, policy, domain, h)
    d = problem.dim
    X0, single = _points(x0, d)
    if policy is not None and not callable(policy):
        raise ProblemError(f"policy must be a callable (N, {d}) -> (N, m), got {policy!r}")
    if int(n_paths) != n_paths or n_paths < 1:
        raise ProblemError(f"n_paths={n_paths!r} must be an integer >= 1")
    S = problem.sigma
    dt = float(dt) if dt is not None else dom.h ** 2 / (4 * np.linalg.eigvalsh(S)[-1])
    if not (math.isfinite(dt) and dt > 0):
        raise ProblemError(f"dt={dt!r} must be a finite number > 0")
    t_max = float(t_max) if t_max is not None else 10 * dom.world.scale ** 2 / np.trace(S)
    if not t_max > 0:
        raise ProblemError(f"t_max={t_max!r} must be > 0")
    max_steps = int(max_steps) if max_steps is not None else int(20 * math.ceil(t_max / dt))
    G = fld.G if fld is not None else None
    R = fld.control_cost if fld is not None else problem.control_cost
    w_, Q_ = np.linalg.eigh(S)  # a PSD factor: degenerate noise (e.g. on v only) is fine
    keep_ = w_ > 1e-12 * w_[-1]
    L = (Q_[:, keep_] * np.sqrt(w_[keep_])).T
    s2 = S[0, 0] if np.allclose(S, S[0, 0] * np.eye(d)) else None
    # one nodal table: distance to the boundary, to obstacles/walls, nᵀΣn (, V, ∇V)
    T = dom.noise_table(S)[:, [0, 1, 3]]
    u_star = controlled and policy is None
    p1 = u_star and fld.order == 1
    if p1:
        T = np.ascontiguousarray(np.column_stack([T, fld._p1_table]))
    has_q = problem.q is not None or problem.alpha > 0
    moving = controlled or problem.drift is not None
    rng = np.random.default_rng(seed)
    K, n = len(X0), len(X0) * int(n_paths)
    start = np.repeat(np.arange(K), int(n_paths))
    n_rec = n if record is True else min(n, max(0, int(record)))
    code = np.zeros(n, np.int8)  # 0 running/timeout, 1 crossed, 2 bridge, 3 started outside
    t_exit, run, length = np.full(n, np.nan), np.zeros(n), np.zeros(n)
    clear, a_pt, b_pt = np.full(n, np.inf), np.full((n, d), np.nan), np.full((n, d), np.nan)
    X = X0[start]
    cells, bary = dom.locator.locate(X)
    ins = cells >= 0
    code[~ins], b_pt[~ins], t_exit[~ins] = 3, X[~ins], 0.0
    idx = np.flatnonzero(ins)
    X, cells, bary, tp = X[idx], cells[idx], bary[idx], np.zeros(idx.size)
    info = _interp(T, dom.t, cells, bary)
    acc = np.zeros((idx.size, 3))  # running cost, length, clearance of the running paths
    acc[:, 2] = info[:, 1]

    def leave(j, rows):
        run[j], length[j], clear[j] = acc[rows].T

    history = [(idx[:np.searchsorted(idx, n_rec)], X[:np.searchsorted(idx, n_rec)])]
    warm = True
    for k in range(max_steps):
        if idx.size == 0:
            break
        m = idx.size
        vel = problem.drift_at(X) if problem.drift is not None else 0.0
        rate = problem.state_cost(X) if has_q else 0.0
        if controlled:
            if p1:
                u = fld._control_from_gradient(X, info[:, 4:])
            elif u_star:
                u = fld._control_from_gradient(X, fld._eval_located(cells, bary)[1])
            else:
                u = np.asarray(policy(X), dtype=float)
                if u.ndim != 2 or u.shape[0] != m or u.shape[1] != len(R):
                    raise ProblemError(f"policy returned shape {u.shape}; expected "
                                       f"({m}, {len(R)})")
            vel = vel + _apply_G(G, X, u)
            rate = rate + 0.5 * np.einsum("nb,nb->n", u.dot(R), u)
        step = np.minimum(dt, t_max - tp)
        if moving and drift_step is not None:
            with np.errstate(divide="ignore"):
                step = np.minimum(step, drift_step * dom.h / np.sqrt(np.einsum("nd,nd->n",
                                                                                vel, vel)))
        dX = (rng.standard_normal((m, L.shape[0])) * np.sqrt(step)[:, None]).dot(L)
        if moving:
            dX += vel * step[:, None]
        Xn = X + dX
        acc[:, 0] += rate * step
        acc[:, 1] += np.sqrt(np.einsum("nd,nd->n", dX, dX))
        tp = tp + step
        if warm:  # warm starts pay while most paths stay in their simplex
            cells, bary, stay = dom._relocate(Xn, cells)
            warm = stay > 0.5
        else:
            cells, bary = dom.locator.locate(Xn)
            warm = k % 64 == 63  # try again now and then
        ins = cells >= 0
        d_prev = info[:, 0]
        if not ins.all():
            j, o = idx[~ins], ~ins
            code[j], a_pt[j], b_pt[j], t_exit[j] = 1, X[o], Xn[o], tp[o]
            leave(j, o)
            idx, Xn, cells, bary, d_prev, tp, step, acc = (
                v[ins] for v in (idx, Xn, cells, bary, d_prev, tp, step, acc))
        X = Xn
        info = _interp(T, dom.t, cells, bary)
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
            idx, X, cells, bary, info, tp, acc = (
                v[keep] for v in (idx, X, cells, bary, info, tp, acc))
        if n_rec:
            r = np.searchsorted(idx, n_rec)
            history.append((idx[:r], X[:r].copy()))
    leave(idx, slice(None))  # still running: timeouts (or max_steps)
    # classify the exits, evaluate the boundary cost
    part, ex = np.full(n, -1), np.full((n, d), np.nan)
    j = np.flatnonzero(code == 1)
    ex[j] = boundary_crossing(dom.locator, a_pt[j], b_pt[j])
    pj = np.asarray(dom.world.part_at(b_pt[j]), int) if j.size else np.zeros(0, int)
    pj[pj < 0] = dom.nearest_part(ex[j][pj < 0])
    part[j] = pj
    j = np.flatnonzero(code == 2)
    ex[j], part[j] = dom.project(b_pt[j])  # crossed between steps: nearest boundary point
    j = np.flatnonzero(code == 3)
    ex[j], part[j] = b_pt[j], dom.classify(b_pt[j])
    phi = np.full(n, np.nan)
    for pi in np.unique(part[part >= 0]):
        j = np.flatnonzero(part == pi)
        phi[j] = problem.boundary_cost(dom.part_names[pi], ex[j])
    cls = np.array(dom.part_classes + ("none",))
    outcome = np.where(part < 0, "timeout", np.where(cls[part] == "goal", "goal", "collision"))
    paths = None
    if n_rec:
        end = np.flatnonzero((code > 0) & (np.arange(n) < n_rec))
        history.append((end, ex[end]))
        hi = np.concatenate([h_[0] for h_ in history])
        hx = np.concatenate([h_[1] for h_ in history])
        order = np.argsort(hi, kind="stable")
        paths = np.split(hx[order], np.cumsum(np.bincount(hi, minlength=n_rec))[:-1])
    return Rollouts(X0, start, outcome, part, dom.part_names, t_exit, run, phi, length,
                    clear, ex, paths, dt, t_max, bool(controlled), single)


class FeynmanKac(NamedTuple):
    """Monte-Carlo estimate of Ψ (a float, or ``(K,)`` for K starts) and its standard error."""

    psi: object
    stderr: object


def feynman_kac(field_or_problem, x0, n_paths=10_000, dt=None, seed=0, **kwargs):
    """Estimate ``Ψ(x0) = E[exp(−∫₀^τ q/λ dt) exp(−φ(X_τ)/λ)]`` from passive rollouts.

    Parameters
    ----------
    field_or_problem : NavigationField or NavigationProblem
    x0 : (K, d) or (d,) float
    n_paths : int
        Paths per start.
    dt : float, optional
        See :func:`simulate` (as are ``t_max``, ``bridge``, ``domain``, ``h``).
    seed : int

    Returns
    -------
    FeynmanKac
        ``(psi, stderr)``. Paths still running at ``t_max`` count as 0 (with a warning).
    """
    r = simulate(field_or_problem, x0, n_paths, dt, seed, controlled=False, **kwargs)
    lam = getattr(field_or_problem, "problem", field_or_problem).lam
    w = np.exp(-r.cost / lam)
    late = r.outcome == "timeout"
    if late.any():
        warnings.warn(f"{late.sum()} of {len(late)} paths did not exit by t_max={r.t_max:g}; "
                      "they count as 0 (raise t_max)", FemnavWarning, stacklevel=2)
    w[late] = 0.0
    mean, se = r._mean(w, np.ones(len(w), bool))
    return FeynmanKac(mean, se)
