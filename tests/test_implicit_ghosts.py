"""Ghost values next to curved surfaces: Ψ beyond the surface follows the distance.

The world: a costly 4-ball (φ = 6) at a point off the grid's symmetry, inside a
goal region r ≥ 0.9 around it, with ex13's noise and costs (σ² = 0.5, λ = 0.5,
α = 0.25). Its exact solution is radial: ΔΨ = k²Ψ with k² = 2α/(λσ²), so
``Ψ = r^{−ν}(A I_ν(kr) + B K_ν(kr))``, ν = n/2 − 1, with Ψ = e^{−φ/λ} on the ball
and 1 on r = 0.9.
"""

from functools import lru_cache

import numpy as np
from scipy.special import iv, kv

import femnav as fn

N_DIM, CENTRE, R_BALL, R_GOAL = 4, np.array([0.1, 0.1, 0.0, 0.0]), 0.35, 0.9
SIG2, LAM, ALPHA, HIT = 0.5, 0.5, 0.25, 6.0
H = 2 / 15


@lru_cache(maxsize=None)
def ball_in_goal():
    world = fn.ImplicitWorld(
        bounds=[(-1, 1)] * N_DIM,
        obstacles={"ball": lambda X: np.linalg.norm(X - CENTRE, axis=1) - R_BALL},
        goals={"far": lambda X: R_GOAL - np.linalg.norm(X - CENTRE, axis=1)})
    problem = fn.NavigationProblem(world, sigma=SIG2, lam=LAM, alpha=ALPHA,
                                   costs={"far": 0.0, "ball": HIT, "wall": HIT})
    return fn.solve(problem, H)


def exact_value(r):
    k, nu = np.sqrt(2 * ALPHA / (LAM * SIG2)), N_DIM / 2 - 1
    f1, f2 = (lambda s: s ** -nu * iv(nu, k * s)), (lambda s: s ** -nu * kv(nu, k * s))
    A, B = np.linalg.solve([[f1(R_BALL), f2(R_BALL)], [f1(R_GOAL), f2(R_GOAL)]],
                           [np.exp(-HIT / LAM), 1.0])
    return -LAM * np.log(A * f1(r) + B * f2(r))


def test_ghost_slopes_agree_with_their_neighbours():
    """Next to the wall Ψ ≈ Ψ_b + S d with S varying O(h) between neighbours, so the
    slope (Ψ_j − Ψ_b)/d_j of a ghost node must be near those of its free neighbours.
    Measured: 0.88 … 1.41 of them. Extrapolated along grid lines (a line grazing the
    ball crosses it at θ ≈ ½ from a node just outside), 0.56 … 3.7 (ex13 at 16⁵: a
    ghost 4·10⁻⁴ inside read ~40×, and V had a false valley along the ball)."""
    field = ball_in_goal()
    dn, pn, phin = field.layer
    shape, V, free = field.V.shape, field.V.ravel(), field.free.ravel()
    sign = np.ones(V.size) if field.sign is None else field.sign.ravel()
    ghost = np.flatnonzero((pn >= 0) & (dn < 0) & ~np.isclose(V, phin, rtol=0, atol=1e-12))
    assert ghost.size > 1000
    G = np.array(np.unravel_index(ghost, shape)).T
    ratios = []
    for k in range(N_DIM):
        for s in (-1, 1):
            Gi = G.copy()
            Gi[:, k] += s
            ok = (Gi[:, k] >= 0) & (Gi[:, k] < shape[k])
            i, j = np.ravel_multi_index(tuple(Gi[ok].T), shape), ghost[ok]
            m = free[i] & (dn[i] > 0)
            i, j = i[m], j[m]
            ref = np.minimum(V[i], V[j])
            psi_b = np.exp(-(phin[j] - ref) / LAM)
            s_i = (np.exp(-(V[i] - ref) / LAM) - psi_b) / dn[i]
            s_j = (sign[j] * np.exp(-(V[j] - ref) / LAM) - psi_b) / dn[j]
            ratios.append(s_j / s_i)
    ratios = np.concatenate(ratios)
    assert 0.5 < ratios.min() and ratios.max() < 2.0, (ratios.min(), ratios.max())


def test_value_next_to_a_curved_wall_matches_the_exact_solution():
    """V within one cell of the ball (d from 0.002 to h) against the exact radial
    solution: the largest error measured 0.155 (mean 0.025); with ghosts extrapolated
    along grid lines 0.355 (the wall layer read their slopes)."""
    field = ball_in_goal()
    rng = np.random.default_rng(0)
    E = rng.normal(size=(4000, N_DIM))
    E /= np.linalg.norm(E, axis=1, keepdims=True)
    d = rng.uniform(0.002, H, len(E))
    err = np.abs(field.value(CENTRE + (R_BALL + d)[:, None] * E) - exact_value(R_BALL + d))
    assert err.max() < 0.25 and err.mean() < 0.05, (err.max(), err.mean())


def test_a_node_on_the_surface_is_the_surface():
    """Grid nodes that lie on a disc (here at rounding distance 1e−16: R = 8h) belong to it.
    They were free, with their Shortley–Weller link clipped at THETA_MIN: V there was that of
    a boundary 0.01 h away (4.28 against φ = 15), the wall layer skipped their cells, and the
    field's repulsion next to them fell to 0 (d·(−∂V/∂n)/λ = 0.002 at d = 1e−6). Next to a
    costly wall Ψ is linear in d: V rises like −λ log d and the repulsion is λ/d."""
    import femnav as fn

    R, lam = 0.4, 0.5
    world = fn.ImplicitWorld(bounds=[(-1, 1)] * 2,
                             obstacles={"disc": lambda X: np.linalg.norm(X, axis=1) - R},
                             goals={"goal": lambda X: np.linalg.norm(X - 0.75, axis=1) - 0.15})
    field = fn.solve(fn.NavigationProblem(world, sigma=0.5, lam=lam,
                                          costs={"goal": 0.0, "disc": 15.0, "wall": 15.0}), 0.05)
    for e in (np.array([1.0, 0.0]), np.array([0.0, 1.0])):  # along grid lines through nodes
        d = np.array([1e-3, 1e-6])
        X = (R + d)[:, None] * e
        v = field.value(X)
        assert v[1] - v[0] > 0.9 * lam * np.log(1e3), v
        rep = -field.gradient(X) @ e * d / lam
        assert np.all((rep > 0.8) & (rep < 1.2)), rep
