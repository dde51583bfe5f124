"""Closed loops on n-dimensional grid fields: exits, distances and the wall layer."""

from functools import lru_cache

import numpy as np
import pytest
from test_implicit import A_IN, B_OUT, LAM, PHI_B, shell

import femnav as fn


def test_grid_rollouts_take_the_brownian_bridge_on_the_shell():
    """3D shell, exact V (Ψ = A + B/r) at r = 0.6, h = 0.05, default dt = h²/4: the
    closed-loop cost is V within 3 SE + |V_h − V|. Without the bridge the exits
    came late by O(√dt): cost − V = 0.131 ± 0.022 (the exact control too: 0.091);
    with it 0.037 (measured); the collision rate stays within the bound."""
    n = 3
    gb = np.exp(-PHI_B / LAM)
    B = (1 - gb) / (A_IN ** (2 - n) - B_OUT ** (2 - n))
    A = 1 - B * A_IN ** (2 - n)
    x0 = np.array([0.6, 0.0, 0.0])
    v_exact = -LAM * np.log(A + B * 0.6 ** (2 - n))
    field = fn.solve(shell(3), 0.05)
    assert field.rollout_domain.bridge
    r = field.simulate(x0, n_paths=4000, seed=0)
    assert abs(r.mean_cost - v_exact) <= 3 * r.cost_stderr + abs(field.value(x0) - v_exact)
    bound = np.exp(-(PHI_B - v_exact) / LAM)
    coll = np.mean(r.outcome == "collision")
    assert coll <= bound + 3 * np.sqrt(bound * (1 - bound) / 4000), (coll, bound)


def test_scaled_distances_are_calibrated_and_projected():
    """A part given by 0.25 × its signed distance (as ex12's clearance over the reach):
    the rollout table holds the true distance near the surface (d/|∇d|; the raw value
    is 4× too small, which made the bridge stop paths far from it), and
    ``project`` puts points on the sphere and the box face."""
    R = 0.5
    world = fn.ImplicitWorld(bounds=[(-1, 1)] * 3,
                             obstacles={"ball": lambda X: 0.25 * (np.linalg.norm(X, axis=1) - R)},
                             goals={"goal": lambda X: np.linalg.norm(X - 0.8, axis=1) - 0.1})
    field = fn.solve(fn.NavigationProblem(world, sigma=1.0, lam=1.0,
                                          costs={"goal": 0.0, "ball": 3.0, "wall": 3.0}), 0.1)
    dom = field.rollout_domain
    X = field.origin + np.indices(field.V.shape).reshape(3, -1).T * field.h
    true = np.linalg.norm(X, axis=1) - R
    near = (true > 0) & (true < 0.2) & (np.abs(X).max(axis=1) < 0.6)  # near the ball, outside
    assert np.abs(dom.table[near, 1] - true[near]).max() < 2e-3
    rng = np.random.default_rng(0)
    E = rng.normal(size=(50, 3))
    E /= np.linalg.norm(E, axis=1, keepdims=True)
    pts, part = dom.project(E * (R + rng.uniform(0.001, 0.05, (50, 1))))
    assert np.all(np.array(dom.part_names)[part] == "ball")
    assert np.abs(np.linalg.norm(pts, axis=1) - R).max() < 1e-6
    x = E[:5] * (R + np.array([0.001, 0.003, 0.01, 0.03, 0.1]))[:, None]
    got = dom.point_distances(x, np.full((5, 3), 0.1))
    assert np.allclose(got[:, 1], np.minimum(0.1, np.linalg.norm(x, axis=1) - R), rtol=1e-3)
    pts, part = dom.project(np.array([[0.99, 0.0, 0.2]]))
    assert dom.part_names[part[0]] == "wall" and np.allclose(pts, [[1.0, 0.0, 0.2]])


def test_declared_lower_bounds_limit_the_steps_as_given():
    """The same scaled ball declared a lower bound (``lower_bounds``): the step limits
    and the clearance (column 1) read the user's value, 0.25 × the distance, while the
    exits and the bridge (column 0) keep the calibrated distance; a non-obstacle
    name is refused."""
    R = 0.5

    def ball(X):
        return 0.25 * (np.linalg.norm(X, axis=1) - R)

    def goal(X):
        return np.linalg.norm(X - 0.8, axis=1) - 0.1

    world = fn.ImplicitWorld(bounds=[(-1, 1)] * 3, obstacles={"ball": ball},
                             goals={"goal": goal}, lower_bounds=("ball",))
    field = fn.solve(fn.NavigationProblem(world, sigma=1.0, lam=1.0,
                                          costs={"goal": 0.0, "ball": 3.0, "wall": 3.0}), 0.1)
    dom = field.rollout_domain
    X = field.origin + np.indices(field.V.shape).reshape(3, -1).T * field.h
    true = np.linalg.norm(X, axis=1) - R
    near = (true > 0) & (true < 0.2) & (np.abs(X).max(axis=1) < 0.6)
    assert np.allclose(dom.table[near, 1], 0.25 * true[near], rtol=1e-6)
    assert np.abs(dom.table[near, 0] - true[near]).max() < 2e-3
    E = np.random.default_rng(1).normal(size=(5, 3))
    x = E / np.linalg.norm(E, axis=1, keepdims=True) * (R + np.array([0.001, 0.003, 0.01, 0.03,
                                                                       0.1]))[:, None]
    got = dom.point_distances(x, np.full((5, 3), 0.1))
    d = np.linalg.norm(x, axis=1) - R
    assert np.allclose(got[:, 1], 0.25 * d, rtol=1e-6)
    assert np.allclose(got[:, 0], np.minimum(0.1, d), rtol=1e-3)
    with pytest.raises(fn.GeometryError, match="lower_bounds"):
        fn.ImplicitWorld(bounds=[(-1, 1)] * 3, obstacles={"ball": ball}, goals={"goal": goal},
                         lower_bounds=("goal",))


BALL_C, BALL_R = np.array([0.1, 0.1, 0.0, 0.0]), 0.3


@lru_cache(maxsize=None)
def ball_field_4d():
    """A 4D box with a costly ball (6, λ = 0.5) and a goal ball, on a grid of h = 1/6."""
    world = fn.ImplicitWorld(
        bounds=[(-1, 1)] * 4,
        obstacles={"ball": lambda X: np.linalg.norm(X - BALL_C, axis=1) - BALL_R},
        goals={"goal": lambda X: np.linalg.norm(X - [0.6, 0.6, 0.2, 0.0], axis=1) - 0.25})
    return fn.solve(fn.NavigationProblem(world, sigma=0.5, lam=0.5,
                                         costs={"goal": 0.0, "ball": 6.0, "wall": 6.0}), 1 / 6)


def test_cut_cells_repel_like_lambda_over_d():
    """Next to a costly ball Ψ is linear in d and −∂V/∂n = λ/d (a Bessel(3) radial
    process: it never reaches the wall). 4D, h = 1/6: at d = 0.003 and 0.01 the
    median of d (−∂V/∂n)/λ is 0.90 and 0.89 with the cut cells evaluated as
    Ψ_b + d(x) S(x); the multilinear Ψ with axis ghosts gave 0.14 and 0.40."""
    c, R = BALL_C, BALL_R
    field = ball_field_4d()
    assert field.layer is not None
    E = np.random.default_rng(0).normal(size=(400, 4))
    E /= np.linalg.norm(E, axis=1, keepdims=True)
    for d in (0.003, 0.01):
        X = c + (R + d) * E
        ratio = -np.einsum("ij,ij->i", field.gradient(X), E) * d / 0.5
        assert np.median(ratio) > 0.75, (d, np.quantile(ratio, [0.1, 0.5, 0.9]))
        # V and ∇V agree: a finite difference of the value along the normal
        # (a few points straddle a cell face, where the field is not smooth)
        dv = (field.value(X + 1e-6 * E) - field.value(X - 1e-6 * E)) / 2e-6
        rel = np.abs(dv / np.einsum("ij,ij->i", field.gradient(X), E) - 1)
        assert np.median(rel) < 1e-3 and np.mean(rel < 1e-2) > 0.95, np.quantile(rel, [.5, .95])


def test_paths_next_to_a_costly_wall_do_not_jump_in_from_the_step_floor():
    """2D box, a costly disc given by 0.3 × its distance (its surface between nodes), 400
    closed-loop paths started 5 σ√(10⁻⁶ dt) = 1.25e−4 from it. Under u* ≈ σ²/d (a
    Bessel(3) process) collisions are at most e^{−(φ−V)/λ} (≤ 1e−5 here). With the wall
    step floored at 10⁻⁶ dt, whose noise exceeds wall_noise · d below 1.7e−4, 26 of
    400 jumped in or were stopped by the bridge (measured); with 10⁻¹⁰ dt, none."""
    R, phi, lam, h = 0.4 + 0.05 / 3, 15.0, 0.5, 0.05
    world = fn.ImplicitWorld(
        bounds=[(-1, 1)] * 2,
        obstacles={"disc": lambda X: 0.3 * (np.linalg.norm(X, axis=1) - R)},
        goals={"goal": lambda X: np.linalg.norm(X - 0.75, axis=1) - 0.15})
    field = fn.solve(fn.NavigationProblem(world, sigma=0.5, lam=lam,
                                          costs={"goal": 0.0, "disc": phi, "wall": phi}), h)
    dt = h ** 2 / (4 * 0.5)
    ang = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    x0 = (R + 5 * np.sqrt(0.5 * 1e-6 * dt)) * np.c_[np.cos(ang), np.sin(ang)]
    r = field.simulate(x0, n_paths=50, seed=0, dt=dt, t_max=0.02, max_steps=20000)
    bound = np.exp(-(phi - np.max(field.value(x0))) / lam)
    n = len(r.outcome)
    coll = np.sum(r.outcome == "collision")
    assert coll <= n * bound + 3 * np.sqrt(n * bound), (coll, n, bound)
