"""Rimon–Koditschek navigation functions on sphere worlds (any dimension d).

Outer ball ``B(q0, r0)``, disjoint obstacle balls ``B(qi, ri)`` strictly
inside it, goal ``q_d`` free.  With ``γ = ‖q − q_d‖²``, ``β0 = r0² − ‖q −
q0‖²``, ``βi = ‖q − qi‖² − ri²``, ``β = ∏ βi`` (Rimon & Koditschek 1992)::

    φ_κ = γ / (γ^κ + β)^{1/κ}
    ∇φ_κ = (γ^κ + β)^{−1/κ−1} (β ∇γ − (γ/κ) ∇β)

Everything is evaluated in logarithms, so ``γ^κ`` never overflows.  Points
off the closed free space give NaN; a βi within a relative 1e-12 of zero is
set to 0, so points computed *on* a sphere count as boundary points.

Points are (N, d) arrays; a single (d,) point gives a scalar / (d,) back.

>>> w = SphereWorld((0, 0), 10, obstacles=[((3, 0), 1)], goal=(-5, 0))
>>> navigation_function(w, (-5, 0), kappa=4)
0.0
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .._validate import points, positive_number
from ..errors import GeometryError, ProblemError

__all__ = ["SphereWorld", "DescentResult", "KappaResult", "beta", "navigation_function",
           "navigation_gradient", "navigation_log_ratio", "sample_free", "gradient_descent",
           "find_kappa"]


def _vector(value, name, d=None):
    """A finite read-only ``(d,)`` vector (any length when ``d`` is None)."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise GeometryError(f"{name}={value!r} is not a vector of numbers") from None
    if arr.ndim != 1 or arr.size == 0 or (d is not None and arr.size != d):
        raise GeometryError(f"{name}={value!r} must have shape ({d or 'd'},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise GeometryError(f"{name}={value!r} must be finite")
    arr.setflags(write=False)
    return arr


def _positive(value, name, error=GeometryError):
    return positive_number(name, value, error)


def _points(x, d):
    """``x`` as (N, d) points and whether a single (d,) point was given."""
    return points(x, d, "x", ProblemError)


def _positive_kw(value, name):
    return _positive(value, name, ProblemError)


def _leave_one_out(b):
    """``∏_{j≠i} b[:, j]`` for every column i, without division: (N, K) → (N, K)."""
    ones = np.ones((b.shape[0], 1))
    pre = np.cumprod(np.hstack([ones, b[:, :-1]]), axis=1)
    suf = np.cumprod(np.hstack([ones, b[:, :0:-1]]), axis=1)[:, ::-1]
    return pre * suf


@dataclass(frozen=True, eq=False)
class SphereWorld:
    """An outer ball with disjoint ball obstacles and a goal, validated.

    Parameters
    ----------
    center0 : (d,) float
    radius0 : float
        Outer ball, radius > 0.
    obstacles : sequence of ((d,) float, float)
        ``(center, radius)`` balls: pairwise disjoint (not touching) and
        strictly inside the outer ball.
    goal : (d,) float
        Strictly inside the free space.

    Raises
    ------
    GeometryError
        Naming the offending obstacle (``obstacles[i]``) and its values.
    """

    center0: np.ndarray
    radius0: float
    obstacles: tuple
    goal: np.ndarray
    _centers: np.ndarray = field(init=False, repr=False)
    _radii: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        c0 = _vector(self.center0, "center0")
        r0, d, obs = _positive(self.radius0, "radius0"), c0.size, []
        if isinstance(self.obstacles, (str, bytes)) or not hasattr(self.obstacles, "__iter__"):
            raise GeometryError(f"obstacles={self.obstacles!r} must be a sequence of pairs")
        for i, item in enumerate(self.obstacles):
            try:
                c, r = item
            except (TypeError, ValueError):
                raise GeometryError(f"obstacles[{i}]={item!r} must be a (center, radius) pair"
                                    ) from None
            obs.append((_vector(c, f"obstacles[{i}] center", d),
                        _positive(r, f"obstacles[{i}] radius")))
        goal = _vector(self.goal, "goal", d)
        name = [f"obstacles[{i}] (center {c.tolist()}, radius {r:g})"
                for i, (c, r) in enumerate(obs)]
        outer = f"the outer ball (center {c0.tolist()}, radius {r0:g})"
        for i, (c, r) in enumerate(obs):
            dist = float(np.linalg.norm(c - c0))
            if dist + r >= r0:
                raise GeometryError(f"{name[i]} is not strictly inside {outer}: "
                                    f"|center - center0| + radius = {dist + r:g} >= {r0:g}")
            for j in range(i + 1, len(obs)):
                dist = float(np.linalg.norm(c - obs[j][0]))
                if dist <= r + obs[j][1]:
                    raise GeometryError(f"{name[i]} and {name[j]} overlap or touch: centre "
                                        f"distance {dist:g} <= sum of radii {r + obs[j][1]:g}")
        if np.linalg.norm(goal - c0) >= r0:
            raise GeometryError(f"goal {goal.tolist()} is not strictly inside {outer}")
        for i, (c, r) in enumerate(obs):
            if np.linalg.norm(goal - c) <= r:
                raise GeometryError(f"goal {goal.tolist()} is inside or on {name[i]}")
        centers = np.array([c for c, _ in obs], dtype=float).reshape(len(obs), d)
        radii = np.array([r for _, r in obs], dtype=float)
        centers.setflags(write=False)
        radii.setflags(write=False)
        for key, value in [("center0", c0), ("radius0", r0), ("obstacles", tuple(obs)),
                           ("goal", goal), ("_centers", centers), ("_radii", radii)]:
            object.__setattr__(self, key, value)

    dim = property(lambda self: self.center0.size, doc="Dimension d.")
    obstacle_centers = property(lambda self: self._centers, doc="(M, d) float centres.")
    obstacle_radii = property(lambda self: self._radii, doc="(M,) float radii.")

    def beta(self, x) -> float | np.ndarray:
        """See :func:`beta`."""
        return beta(self, x)

    def navigation_function(self, x, kappa: float) -> float | np.ndarray:
        """See :func:`navigation_function`."""
        return navigation_function(self, x, kappa)

    def navigation_gradient(self, x, kappa: float) -> np.ndarray:
        """See :func:`navigation_gradient`."""
        return navigation_gradient(self, x, kappa)


def _terms(world, pts, clip=True):
    """βi (snapped to 0 near the sphere if ``clip``), their gradients and the free-space mask.

    pts : (N, d) → b : (N, M+1), grads : (N, M+1, d), free : (N,) bool
    """
    centers = np.vstack([world.center0[None, :], world.obstacle_centers])
    radii = np.concatenate([[world.radius0], world.obstacle_radii])
    sign = np.where(np.arange(radii.size) == 0, -1.0, 1.0)
    diffs = pts[:, None, :] - centers[None, :, :]
    b = sign * (np.einsum("nkd,nkd->nk", diffs, diffs) - radii ** 2)
    tol = 1e-12 * radii * (radii + world.radius0 + float(np.max(np.abs(centers))))
    free = np.all(b >= -tol, axis=1)
    grads = 2.0 * sign[None, :, None] * diffs
    return (np.where(np.abs(b) <= tol, 0.0, b) if clip else b), grads, free


def beta(world: SphereWorld, x) -> float | np.ndarray:
    """Obstacle function ``β = ∏_{i=0}^{M} βi``: (N, d) or (d,) → (N,) or float.

    The raw product (> 0 in free space, not NaN-masked elsewhere).
    """
    pts, single = _points(x, world.dim)
    out = np.prod(_terms(world, pts, clip=False)[0], axis=1)
    return float(out[0]) if single else out


def _logs(world, pts, kappa):
    b, grads, free = _terms(world, pts)
    diff = pts - world.goal
    gam = np.einsum("nd,nd->n", diff, diff)
    bet = np.prod(b, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        lg, lb = np.log(gam), np.log(bet)
        ls = np.logaddexp(kappa * lg, lb)   # log(γ^κ + β)
    return b, grads, free, diff, lg, lb, ls


def navigation_function(world: SphereWorld, x, kappa: float) -> float | np.ndarray:
    """Rimon–Koditschek ``φ_κ = γ / (γ^κ + β)^{1/κ}``, κ > 0.

    x : (N, d) or (d,) float → (N,) or float in [0, 1]: 0 at the goal, 1 on
    every boundary sphere, NaN off the closed free space.
    """
    kappa = _positive_kw(kappa, "kappa")
    pts, single = _points(x, world.dim)
    _, _, free, _, lg, _, ls = _logs(world, pts, kappa)
    phi = np.clip(np.exp(lg - ls / kappa), 0.0, 1.0)
    phi[~free] = np.nan
    return float(phi[0]) if single else phi


def navigation_gradient(world: SphereWorld, x, kappa: float) -> np.ndarray:
    """Analytic ``∇φ_κ = (γ^κ+β)^{−1/κ−1} (β ∇γ − (γ/κ) ∇β)``.

    Both scalar factors are one exponential of a sum of logarithms (no
    overflow for large κ); ``∇β`` uses leave-one-out products (finite on the
    boundary spheres too).  x : (N, d) or (d,) → (N, d) or (d,); NaN rows
    off the closed free space.
    """
    kappa = _positive_kw(kappa, "kappa")
    pts, single = _points(x, world.dim)
    b, grads, free, diff, lg, lb, ls = _logs(world, pts, kappa)
    grad_beta = np.einsum("nk,nkd->nd", _leave_one_out(b), grads)
    log_f = -(1.0 + 1.0 / kappa) * ls
    c_gamma = np.exp(log_f + lb)
    c_beta = np.exp(log_f + lg - np.log(kappa))
    g = c_gamma[:, None] * 2.0 * diff - c_beta[:, None] * grad_beta
    g[~free] = np.nan
    return g[0] if single else g


def navigation_log_ratio(world: SphereWorld, x, kappa: float) -> float | np.ndarray:
    """``ψ = log(φ^κ / (1 − φ^κ)) = κ log γ − log β``, increasing in φ.

    φ rounds to 1 far from the goal for large κ; ψ keeps the order there,
    so line searches compare ψ.  x : (N, d) or (d,) → (N,) or float; −inf at
    the goal, +inf on the boundary, NaN off the free space.
    """
    kappa = _positive_kw(kappa, "kappa")
    pts, single = _points(x, world.dim)
    _, _, free, _, lg, lb, _ = _logs(world, pts, kappa)
    psi = kappa * lg - lb
    psi[~free] = np.nan
    return float(psi[0]) if single else psi


def sample_free(world: SphereWorld, n: int, seed=0, margin: float = 0.0) -> np.ndarray:
    """``n`` uniform free points (n, d), farther than ``margin`` from every sphere."""
    rng = np.random.default_rng(seed)
    d, out, count = world.dim, [], 0
    while count < n:
        p = world.center0 + world.radius0 * rng.uniform(-1, 1, size=(4 * n + 16, d))
        dist0 = world.radius0 - np.linalg.norm(p - world.center0, axis=1)
        ok = dist0 > margin
        for c, r in zip(world.obstacle_centers, world.obstacle_radii):
            ok &= np.linalg.norm(p - c, axis=1) - r > margin
        out.append(p[ok])
        count += int(ok.sum())
    return np.vstack(out)[:n]


@dataclass(frozen=True, eq=False)
class DescentResult:
    """Outcome of :func:`gradient_descent`: final points ``x`` (N, d),
    ``reached`` (N,) bool (ended within ``tol`` of the goal), ``n_iter`` and,
    if recorded, ``path`` (n_iter + 1, N, d) (finished runs repeat).
    """

    x: np.ndarray
    reached: np.ndarray
    n_iter: int
    path: np.ndarray | None = None


def gradient_descent(value: Callable, gradient: Callable, x0, goal, *, tol=1e-6,
                     max_step=0.5, min_step=1e-12, max_iter=5000, record_path=False):
    """Normalised gradient descent with step halving, vectorised over starts.

    Each run steps ``x ← x − t ∇f/|∇f|`` and accepts a step only if
    ``value`` strictly decreases (NaN, i.e. leaving the free space, is
    rejected); accepted steps double ``t`` (up to ``max_step``), rejected
    ones halve it.  A run stops when within ``tol`` of ``goal`` or when
    ``t < min_step`` (a critical point: counted as not reached).

    Parameters
    ----------
    value : callable (N, d) → (N,)
        A strictly increasing function of the potential (e.g. ψ).
    gradient : callable (N, d) → (N, d)
        Gradient of the potential (only its direction is used).
    x0 : (N, d) float
    goal : (d,) float
    """
    x, goal = np.array(x0, dtype=float, ndmin=2), np.asarray(goal, dtype=float)
    f, t = value(x), np.full(x.shape[0], float(max_step))
    done = np.linalg.norm(x - goal, axis=1) < tol
    stuck = ~np.isfinite(f) & ~done
    path, it = [x.copy()], 0
    for it in range(1, max_iter + 1):
        act = np.flatnonzero(~(done | stuck))
        if act.size == 0:
            it -= 1
            break
        g = gradient(x[act])
        gn = np.linalg.norm(g, axis=1)
        valid = np.isfinite(gn) & (gn > 0)
        stuck[act[~valid]] = True
        act, g, gn = act[valid], g[valid], gn[valid]
        trial = x[act] - t[act, None] * g / gn[:, None]
        ft = value(trial)
        ok = ft < f[act]
        x[act[ok]], f[act[ok]] = trial[ok], ft[ok]
        t[act] = np.where(ok, np.minimum(2.0 * t[act], max_step), 0.5 * t[act])
        done[act] = np.linalg.norm(x[act] - goal, axis=1) < tol
        stuck[act] |= t[act] < min_step
        if record_path:
            path.append(x.copy())
    return DescentResult(x, done, it, np.array(path) if record_path else None)


@dataclass(frozen=True, eq=False)
class KappaResult:
    """Outcome of :func:`find_kappa`: ``kappa`` (first tried κ with every
    sampled descent reaching the goal), ``tried`` ((κ, failed starts) per κ),
    ``starts`` and ``final_points`` (n_samples, d) of the descents at kappa.
    """

    kappa: float
    tried: tuple
    starts: np.ndarray
    final_points: np.ndarray


def find_kappa(world, kappa0=2.0, kappa_max=50.0, n_samples=200, seed=0, *,
               kappa_step=1.0, tol=1e-6, max_iter=5000):
    """Raise κ until sampled descents of φ_κ all reach the goal.

    For κ = kappa0, kappa0 + kappa_step, ... runs :func:`gradient_descent`
    (direction ``−∇φ_κ``, acceptance on ψ) from ``n_samples`` uniform free
    points.  A run that stalls is kicked by 1e-3·r0 at random and rerun
    (a saddle then lets it go on, a spurious minimum does not); the first κ
    with no failure is returned.  A sampled check, not a proof.

    Parameters
    ----------
    world : SphereWorld
    kappa0, kappa_max, kappa_step : float
    n_samples, seed : int
    tol : float
        Distance to the goal counted as reached.

    Returns
    -------
    KappaResult

    Raises
    ------
    ProblemError
        If some start still fails at kappa_max.
    """
    kappa, kappa_max, kappa_step = (_positive_kw(v, n) for v, n in [
        (kappa0, "kappa0"), (kappa_max, "kappa_max"), (kappa_step, "kappa_step")])
    if int(n_samples) < 1:
        raise ProblemError(f"n_samples={n_samples!r} must be >= 1")
    starts = sample_free(world, int(n_samples), seed)
    rng, tried = np.random.default_rng(seed + 1), []
    while kappa <= kappa_max * (1 + 1e-12):
        def run(x0, k=kappa):
            return gradient_descent(lambda p: navigation_log_ratio(world, p, k),
                                    lambda p: navigation_gradient(world, p, k), x0, world.goal,
                                    tol=tol, max_step=world.radius0 / 20, max_iter=max_iter)
        res = run(starts)
        final, reached = res.x.copy(), res.reached.copy()
        bad = np.flatnonzero(~reached)
        if bad.size:   # a saddle lets a kicked run go on; a spurious minimum does not
            kick = 1e-3 * world.radius0 * rng.standard_normal((bad.size, world.dim))
            retry = run(final[bad] + kick)
            final[bad], reached[bad] = retry.x, retry.reached
        tried.append((kappa, int(np.count_nonzero(~reached))))
        if reached.all():
            return KappaResult(kappa=kappa, tried=tuple(tried), starts=starts, final_points=final)
        kappa += kappa_step
    raise ProblemError(
        f"find_kappa: kappa_max={kappa_max:g} reached and descents still fail; "
        f"(kappa, failed starts of {int(n_samples)}) = {tried}")
