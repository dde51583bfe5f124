"""Rimon–Koditschek star worlds, mapped onto a model sphere world.

Each star-shaped set (obstacle, or the outer workspace) has a centre ``q_i``
and an implicit shape function ``b_i`` (< 0 inside, 0 on the boundary).  The
world's obstacle functions are ``β_i = b_i`` (i ≥ 1) and ``β_0 = −b_0``, both
> 0 in free space.  Following Rimon & Koditschek (TAMS 1991; TRA 1992),

    T_i(q) = ρ_i (1 + b_i(q)) (q − q_i) / ‖q − q_i‖ + p_i
    σ_i = γ β̄_i / (γ β̄_i + λ β_i),  β̄_i = ∏_{j≠i} β_j,  σ_d = 1 − Σ σ_i
    h_λ(q) = σ_d (q − q_d + p_d) + Σ σ_i T_i(q),   γ = ‖q − q_d‖²

(for i = 0, ``ν_0 = ρ_0 (1 − β_0)/‖q − q_0‖``).  On the boundary of set i,
``b_i = 0``, so ``σ_i = 1`` and ``h = T_i`` lies on the model sphere
``(p_i, ρ_i)``.  Model spheres: ``p_i = q_i``, ``ρ_i = r_min`` (largest ball
about ``q_i`` inside obstacle i); outer ``ρ_0 = r_max`` (smallest ball about
``q_0`` holding the outer set); ``p_d = q_d``.  So disjoint obstacles give
disjoint model balls inside the model outer ball, with the goal free.

``h_λ`` is a diffeomorphism only for λ large enough: σ_i is small away from
set i only where ``λ β_i ≫ γ β̄_i``.  With the normalised shape functions
below, ``b = (‖q − c‖ / ρ(u))² − 1`` (ρ the radial function), a world of
radius 10 needed λ ≈ 1e5–1e6 (λ = 1e3 folds: det J < 0); the tests use 1e6.
Polygon shape functions are piecewise quadratic (C⁰ across the rays through
the vertices).  The Jacobian of ``h_λ`` is analytic.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..errors import GeometryError
from ._sphere_world import (
    SphereWorld,
    _leave_one_out,
    _points,
    _positive,
    _positive_kw,
    _vector,
    navigation_function,
    navigation_gradient,
    navigation_log_ratio,
)

__all__ = ["StarObstacle", "StarWorld", "ellipse_obstacle", "polygon_star_obstacle",
           "star_obstacle", "unit_directions", "boundary_points", "h_lambda", "h_jacobian",
           "star_navigation_function", "star_navigation_gradient", "star_log_ratio"]


def unit_directions(d: int, n: int, seed=0) -> np.ndarray:
    """(n, d) unit vectors: equally spaced angles in 2D, seeded random otherwise."""
    if d == 2:
        th = 2 * np.pi * np.arange(n) / n
        return np.stack([np.cos(th), np.sin(th)], axis=1)
    u = np.random.default_rng(seed).standard_normal((n, d))
    return u / np.linalg.norm(u, axis=1, keepdims=True)


def _bisect_radial(beta, center):
    """Radial function by bisection of ``beta`` along rays (generic fallback)."""
    def radial(u):
        hi = np.ones(len(u))
        for _ in range(200):
            out = beta(center + hi[:, None] * u) <= 0
            if not out.any():
                break
            hi[out] *= 2.0
        lo = np.zeros(len(u))
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            inside = beta(center + mid[:, None] * u) < 0
            lo, hi = np.where(inside, mid, lo), np.where(inside, hi, mid)
        return 0.5 * (lo + hi)
    return radial


@dataclass(frozen=True, eq=False)
class StarObstacle:
    """A set star-shaped about ``center`` given by an implicit function.

    Parameters
    ----------
    center : (d,) float
        Centre ``q_i``; must satisfy ``beta(center) < 0``.
    beta : callable (N, d) → (N,)
        Shape function: < 0 inside, 0 on the boundary, > 0 outside.
    grad_beta : callable (N, d) → (N, d)
    radial : callable (N, d) → (N,), optional
        Boundary distance from ``center`` along unit directions; bisection on
        ``beta`` if omitted.
    r_min, r_max : float, optional
        Inscribed / enclosing radii about ``center``; sampled from
        ``radial`` (4096 directions) if omitted.
    name : str
    """

    center: np.ndarray
    beta: Callable
    grad_beta: Callable
    radial: Callable | None = None
    r_min: float | None = None
    r_max: float | None = None
    name: str = "star obstacle"

    def __post_init__(self):
        c = _vector(self.center, f"{self.name} center")
        if not (callable(self.beta) and callable(self.grad_beta)):
            raise GeometryError(f"{self.name}: beta and grad_beta must be callables")
        if not float(self.beta(c[None, :])[0]) < 0:
            raise GeometryError(f"{self.name}: beta(center={c.tolist()}) must be < 0")
        radial = self.radial if self.radial is not None else _bisect_radial(self.beta, c)
        if self.r_min is None or self.r_max is None:
            rr = radial(unit_directions(c.size, 4096))
        r_min = float(np.min(rr)) if self.r_min is None else self.r_min
        r_max = float(np.max(rr)) if self.r_max is None else self.r_max
        object.__setattr__(self, "center", c)
        object.__setattr__(self, "radial", radial)
        object.__setattr__(self, "r_min", _positive(r_min, f"{self.name} r_min"))
        object.__setattr__(self, "r_max", _positive(r_max, f"{self.name} r_max"))


def boundary_points(obstacle: StarObstacle, directions) -> np.ndarray:
    """Boundary points ``c + ρ(u) u`` along unit ``directions`` (n, d) → (n, d)."""
    u = np.asarray(directions, dtype=float)
    return obstacle.center + obstacle.radial(u)[:, None] * u


def ellipse_obstacle(center, semi_axes, angle: float = 0.0, name: str = "ellipse") -> StarObstacle:
    """Ellipsoid ``b(q) = (q − c)ᵀ A (q − c) − 1``, ``A = R diag(a⁻²) Rᵀ``.

    ``center`` (d,), ``semi_axes`` (d,) > 0; ``angle`` is the rotation in
    radians (2D) or an orthogonal (d, d) matrix R.  Returns a StarObstacle.
    """
    c = _vector(center, f"{name} center")
    d = c.size
    a = _vector(semi_axes, f"{name} semi_axes", d)
    if np.any(a <= 0):
        raise GeometryError(f"{name} semi_axes={a.tolist()} must all be > 0")
    R = np.asarray(angle, dtype=float)
    if R.ndim == 0:
        if d != 2 and float(R) != 0.0:
            raise GeometryError(f"{name}: a scalar angle needs d = 2; give a (d, d) rotation")
        R = np.array([[np.cos(R), -np.sin(R)], [np.sin(R), np.cos(R)]]) if d == 2 else np.eye(d)
    if R.shape != (d, d) or not np.allclose(R @ R.T, np.eye(d), atol=1e-10):
        raise GeometryError(f"{name}: angle must be a number or an orthogonal ({d}, {d}) matrix")
    A = R @ np.diag(a ** -2.0) @ R.T
    return StarObstacle(
        c, lambda q: np.einsum("nd,de,ne->n", q - c, A, q - c) - 1.0,
        lambda q: 2.0 * (q - c) @ A,
        radial=lambda u: 1.0 / np.sqrt(np.einsum("nd,de,ne->n", u, A, u)),
        r_min=float(a.min()), r_max=float(a.max()), name=name)


def polygon_star_obstacle(center, vertices, name: str = "polygon") -> StarObstacle:
    """Polygon star-shaped about ``center`` (2D), exactly ``b = 0`` on its edges.

    In the sector of edge k (outward unit normal ``n_k``, distance ``h_k`` of
    its line from the centre), ``b(q) = (n_k·(q − c)/h_k)² − 1``.

    ``vertices`` (n, 2), n ≥ 3, in order (either orientation), each seen
    from ``center`` (2,) at a strictly increasing angle (steps < π).
    Returns a StarObstacle with exact radial function and r_min / r_max.
    """
    c = _vector(center, f"{name} center", 2)
    v = np.array(vertices, dtype=float)
    if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 3 or not np.all(np.isfinite(v)):
        raise GeometryError(f"{name} vertices must be a finite (n >= 3, 2) array, got {v.shape}")
    rel = v - c
    if np.sum(rel[:, 0] * np.roll(rel[:, 1], -1) - rel[:, 1] * np.roll(rel[:, 0], -1)) < 0:
        rel = rel[::-1]
    th = np.arctan2(rel[:, 1], rel[:, 0])
    inc = np.mod(np.roll(th, -1) - th, 2 * np.pi)
    if np.any(inc <= 1e-12) or np.any(inc >= np.pi) or abs(inc.sum() - 2 * np.pi) > 1e-9:
        raise GeometryError(f"{name}: polygon is not strictly star-shaped about "
                            f"center {c.tolist()} (vertex angles must wind once, steps < pi)")
    edge = np.roll(rel, -1, axis=0) - rel
    nrm = np.stack([edge[:, 1], -edge[:, 0]], axis=1)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    off = np.einsum("kd,kd->k", nrm, rel)
    start = np.concatenate([[0.0], np.cumsum(inc)[:-1]])

    def sector(q):
        s = np.mod(np.arctan2(q[:, 1], q[:, 0]) - th[0], 2 * np.pi)
        return np.clip(np.searchsorted(start, s, side="right") - 1, 0, len(start) - 1)

    def beta(q):
        k = sector(q - c)
        return (np.einsum("nd,nd->n", nrm[k], q - c) / off[k]) ** 2 - 1.0

    def grad(q):
        k = sector(q - c)
        s = np.einsum("nd,nd->n", nrm[k], q - c) / off[k]
        return (2.0 * s / off[k])[:, None] * nrm[k]

    t = np.clip(np.einsum("kd,kd->k", -rel, edge) / np.einsum("kd,kd->k", edge, edge), 0, 1)
    r_min = float(np.min(np.linalg.norm(rel + t[:, None] * edge, axis=1)))
    return StarObstacle(c, beta, grad, radial=lambda u: off[sector(u)] / np.einsum(
        "nd,nd->n", nrm[sector(u)], u), r_min=r_min,
        r_max=float(np.max(np.linalg.norm(rel, axis=1))), name=name)


def star_obstacle(center, r_outer: float, r_inner: float, n_points: int, angle: float = 0.0,
                  name: str = "star") -> StarObstacle:
    """Star polygon: 2·n_points vertices alternating radii r_outer, r_inner.

    The first outer tip is at ``angle``; see :func:`polygon_star_obstacle`.
    """
    ro, ri = _positive(r_outer, f"{name} r_outer"), _positive(r_inner, f"{name} r_inner")
    if int(n_points) != n_points or n_points < 2:
        raise GeometryError(f"{name} n_points={n_points!r} must be an integer >= 2")
    k = np.arange(2 * int(n_points))
    th = float(angle) + np.pi * k / n_points
    r = np.where(k % 2 == 0, ro, ri)
    c = _vector(center, f"{name} center", 2)
    return polygon_star_obstacle(c, c + np.stack([r * np.cos(th), r * np.sin(th)], 1), name)


@dataclass(frozen=True, eq=False)
class StarWorld:
    """Star-shaped outer set, star obstacles and a goal, with its model world.

    Parameters
    ----------
    outer : ((d,) float, float) or StarObstacle
        Outer ball ``(center0, radius0)`` or a star set (workspace inside).
    obstacles : sequence of StarObstacle
    goal : (d,) float

    Attributes
    ----------
    model : SphereWorld
        The model sphere world (module docstring).

    Raises
    ------
    GeometryError
        Goal not free, or (checked on 720 boundary samples per obstacle)
        overlapping obstacles / an obstacle not inside the outer set.
    """

    outer: object
    obstacles: tuple
    goal: np.ndarray
    model: SphereWorld = field(init=False, repr=False)

    def __post_init__(self):
        outer = self.outer
        if not isinstance(outer, StarObstacle):
            try:
                c0, r0 = outer
            except (TypeError, ValueError):
                raise GeometryError(f"outer={outer!r} must be (center0, radius0) or a "
                                    "StarObstacle") from None
            c0 = _vector(c0, "outer center0")
            outer = ellipse_obstacle(c0, [_positive(r0, "outer radius0")] * c0.size,
                                     np.eye(c0.size), name="outer ball")
        d = outer.center.size
        obs = tuple(self.obstacles)
        for i, o in enumerate(obs):
            if not isinstance(o, StarObstacle) or o.center.size != d:
                raise GeometryError(f"obstacles[{i}] must be a {d}-D StarObstacle, got {o!r}")
        goal = _vector(self.goal, "goal", d)
        if not outer.beta(goal[None])[0] < 0:
            raise GeometryError(f"goal {goal.tolist()} is not strictly inside {outer.name}")
        for i, o in enumerate(obs):
            if not o.beta(goal[None])[0] > 0:
                raise GeometryError(f"goal {goal.tolist()} is inside or on obstacles[{i}] "
                                    f"({o.name}, center {o.center.tolist()})")
        dirs = unit_directions(d, 720)
        for i, o in enumerate(obs):
            pts = boundary_points(o, dirs)
            if not np.all(outer.beta(pts) < 0):
                raise GeometryError(f"obstacles[{i}] ({o.name}, center {o.center.tolist()}) "
                                    f"is not strictly inside {outer.name}")
            for j, other in enumerate(obs):
                if j != i and not np.all(other.beta(pts) > 0):
                    raise GeometryError(
                        f"obstacles[{i}] ({o.name}, center {o.center.tolist()}) and "
                        f"obstacles[{j}] ({other.name}, center {other.center.tolist()}) "
                        "overlap or touch")
        try:
            model = SphereWorld(outer.center, outer.r_max,
                                [(o.center, o.r_min) for o in obs], goal)
        except GeometryError as err:
            raise GeometryError(f"the model sphere world is invalid: {err}") from None
        object.__setattr__(self, "outer", outer)
        object.__setattr__(self, "obstacles", obs)
        object.__setattr__(self, "goal", goal)
        object.__setattr__(self, "model", model)


def _h(world, pts, lam, jacobian):
    """h_λ (N, d) and, if asked, its Jacobian (N, d, d); NaN off free space."""
    sets = (world.outer,) + world.obstacles
    sign = np.array([-1.0] + [1.0] * len(world.obstacles))
    s = np.stack([o.beta(pts) for o in sets], axis=1)                 # (N, K)
    gs = np.stack([o.grad_beta(pts) for o in sets], axis=1)           # (N, K, d)
    free = np.all(sign * s >= -1e-12, axis=1)
    b, gb = np.maximum(sign * s, 0.0), sign[None, :, None] * gs
    centers = np.stack([o.center for o in sets])
    rho = np.concatenate([[world.model.radius0], world.model.obstacle_radii])
    dg, dq = 2.0 * (pts - world.goal), pts - world.goal + world.model.goal
    gam = 0.25 * np.einsum("nd,nd->n", dg, dg)
    bbar = _leave_one_out(b)
    a = gam[:, None] * bbar
    with np.errstate(divide="ignore", invalid="ignore"):
        sig = a / (a + lam * b)
        diff = pts[:, None, :] - centers[None]
        r = np.linalg.norm(diff, axis=2)
        nu = rho * (1.0 + s) / r
        T = nu[..., None] * diff + centers[None]
        sig_d = 1.0 - sig.sum(axis=1)
        h = sig_d[:, None] * dq + np.einsum("nk,nkd->nd", sig, T)
        h[~free] = np.nan
        if not jacobian:
            return h, None
        K, d = len(sets), pts.shape[1]
        dbbar = np.zeros_like(gb)
        for i in range(K):
            keep = np.arange(K) != i
            dbbar[:, i] = np.einsum("nk,nkd->nd", _leave_one_out(b[:, keep]), gb[:, keep])
        da = bbar[..., None] * dg[:, None, :] + gam[:, None, None] * dbbar
        dsig = lam * (b[..., None] * da - a[..., None] * gb) / ((a + lam * b) ** 2)[..., None]
        dnu = rho[None, :, None] * (gs / r[..., None]
                                    - ((1.0 + s) / r ** 3)[..., None] * diff)
        eye = np.eye(d)
        dT = nu[..., None, None] * eye + diff[..., :, None] * dnu[..., None, :]
        J = (sig_d[:, None, None] * eye - dq[:, :, None] * dsig.sum(axis=1)[:, None, :]
             + np.einsum("nk,nkab->nab", sig, dT) + np.einsum("nka,nkb->nab", T, dsig))
        J[~free] = np.nan
    return h, J


def h_lambda(world: StarWorld, x, lam: float) -> np.ndarray:
    """The star-to-sphere map ``h_λ`` (module docstring).

    Parameters
    ----------
    world : StarWorld
    x : (N, d) or (d,) float
    lam : float
        λ > 0.

    Returns
    -------
    (N, d) float or (d,) float
        NaN rows off the closed free space.
    """
    pts, single = _points(x, world.model.dim)
    h, _ = _h(world, pts, _positive_kw(lam, "lam"), False)
    return h[0] if single else h


def h_jacobian(world: StarWorld, x, lam: float) -> np.ndarray:
    """Analytic Jacobian ``∂h_λ/∂x``: (N, d) or (d,) → (N, d, d) or (d, d)."""
    pts, single = _points(x, world.model.dim)
    _, J = _h(world, pts, _positive_kw(lam, "lam"), True)
    return J[0] if single else J


def star_navigation_function(world: StarWorld, x, lam: float, kappa: float) -> float | np.ndarray:
    """``φ_κ(h_λ(x))`` on the model world: (N, d) → (N,) (or scalar)."""
    return navigation_function(world.model, h_lambda(world, x, lam), kappa)


def star_navigation_gradient(world: StarWorld, x, lam: float, kappa: float) -> np.ndarray:
    """``J_hᵀ ∇φ_κ(h_λ(x))``: (N, d) → (N, d) (or (d,))."""
    pts, single = _points(x, world.model.dim)
    h, J = _h(world, pts, _positive_kw(lam, "lam"), True)
    g = np.einsum("nab,na->nb", J, navigation_gradient(world.model, h, kappa))
    return g[0] if single else g


def star_log_ratio(world: StarWorld, x, lam: float, kappa: float) -> float | np.ndarray:
    """``ψ(h_λ(x))`` (see :func:`navigation_log_ratio`), increasing in φ∘h."""
    return navigation_log_ratio(world.model, h_lambda(world, x, lam), kappa)
