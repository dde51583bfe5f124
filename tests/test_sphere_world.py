"""Tests of the Rimon–Koditschek sphere-world baseline."""

import numpy as np
import pytest
from scipy.special import expit

from femnav.baselines import (
    SphereWorld,
    beta,
    find_kappa,
    gradient_descent,
    navigation_function,
    navigation_gradient,
    navigation_log_ratio,
    sample_free,
)
from femnav.errors import GeometryError, ProblemError


def world_2d():
    """Three obstacles; the goal hides below the big one, so κ = 2 fails."""
    return SphereWorld((0, 0), 10, obstacles=[((0.3, -5), 3.0), ((5, 3), 2.5),
                                              ((-4.5, 3.5), 2.0)], goal=(0.2, -8.8))


def world_3d():
    return SphereWorld((1, 0, -1), 6, obstacles=[((3, 0, -1), 1.5), ((-1, 2, 0), 1.0),
                                                 ((0, -2, -2), 1.2)], goal=(-3, -1, 0))


def centred_fd(f, x, h=1e-6):
    """(N, d) centred differences of a (N, d) → (N,) function."""
    return np.stack([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(x.shape[1])], 1)


def descend(world, kappa, starts):
    return gradient_descent(lambda p: navigation_log_ratio(world, p, kappa),
                            lambda p: navigation_gradient(world, p, kappa),
                            starts, world.goal, max_step=0.5)


@pytest.mark.parametrize("make, kappa", [(world_2d, 2), (world_2d, 4), (world_3d, 3),
                                         (world_3d, 5)])
def test_gradient_matches_finite_differences(make, kappa):
    world = make()
    x = sample_free(world, 300, seed=1, margin=1e-3)
    g = navigation_gradient(world, x, kappa)
    fd = centred_fd(lambda p: navigation_function(world, p, kappa), x)
    norm = np.linalg.norm(g, axis=1)
    keep = norm > 1e-4          # where differences of φ resolve 1e-5 relative
    assert keep.mean() > 0.5
    rel = np.linalg.norm(fd - g, axis=1)[keep] / norm[keep]
    assert rel.max() < 1e-5


@pytest.mark.parametrize("make", [world_2d, world_3d])
@pytest.mark.parametrize("kappa", [10, 30, 50])
def test_gradient_is_finite_and_exact_for_large_kappa(make, kappa):
    # φ rounds to 1 here, so check ∇φ = φ (1 − φ^κ) ∇ψ / κ with ψ differenced.
    world = make()
    x = sample_free(world, 300, seed=2, margin=1e-3)
    g = navigation_gradient(world, x, kappa)
    phi, psi = navigation_function(world, x, kappa), navigation_log_ratio(world, x, kappa)
    assert np.all(np.isfinite(g)) and np.all(np.isfinite(phi)) and np.all(np.isfinite(psi))
    dpsi = centred_fd(lambda p: navigation_log_ratio(world, p, kappa), x)
    expected = (phi * expit(-psi) / kappa)[:, None] * dpsi
    keep = np.linalg.norm(dpsi, axis=1) > 1e-3
    assert keep.mean() > 0.9
    rel = np.linalg.norm(g - expected, axis=1)[keep] / np.linalg.norm(expected, axis=1)[keep]
    assert rel.max() < 1e-5


@pytest.mark.parametrize("make", [world_2d, world_3d])
def test_values_on_boundaries_goal_and_inside(make):
    world = make()
    d, kappa = world.dim, 3.0
    u = np.random.default_rng(0).standard_normal((200, d))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    spheres = [(world.center0, world.radius0)] + list(world.obstacles)
    for c, r in spheres:
        phi = navigation_function(world, c + r * u, kappa)
        np.testing.assert_allclose(phi, 1.0, rtol=0, atol=1e-12)
    assert navigation_function(world, world.goal, kappa) == 0.0
    x = sample_free(world, 2000, seed=3, margin=1e-6)
    phi = navigation_function(world, x, kappa)
    assert np.all((phi > 0) & (phi < 1))
    assert navigation_function(world, x[:1], kappa).shape == (1,)
    assert navigation_gradient(world, x[0], kappa).shape == (d,)
    inside = world.obstacle_centers + 0.5 * world.obstacle_radii[:, None] * u[:len(spheres) - 1]
    outside = world.center0 + 1.01 * world.radius0 * u[:5]
    assert np.all(np.isnan(navigation_function(world, np.vstack([inside, outside]), kappa)))
    assert np.all(np.isnan(navigation_gradient(world, inside, kappa)))
    assert np.all(beta(world, x) > 0) and np.all(beta(world, inside) < 0)


def test_gradient_zero_at_goal_and_finite_on_spheres():
    world = world_2d()
    assert np.array_equal(navigation_gradient(world, world.goal, 4), [0.0, 0.0])
    c, r = world.obstacles[0]
    g = navigation_gradient(world, c + r * np.array([[0.6, 0.8]]), 4)
    assert np.all(np.isfinite(g)) and np.linalg.norm(g) > 0


@pytest.mark.parametrize("obstacles, goal, pattern", [
    ([((0, 0), 2), ((3, 0), 1.5)], (5, 5), r"obstacles\[0\].*obstacles\[1\].*overlap"),
    ([((0, 0), 2), ((3, 0), 1)], (5, 5), r"obstacles\[0\].*obstacles\[1\].*touch"),
    ([((1, 1), 1), ((8, 0), 3)], (-5, 0), r"obstacles\[1\] \(center \[8.0, 0.0\].*not strictly"),
    ([((1, 1), 1), ((-4, 0), 2)], (-4.5, 0.5), r"goal .*inside or on obstacles\[1\]"),
    ([((1, 1), 1)], (12, 0), r"goal .*not strictly inside the outer ball"),
    ([((1, 1), -1)], (5, 0), r"obstacles\[0\] radius"),
    ([((1, 1, 0), 1)], (5, 0), r"obstacles\[0\] center"),
    ([((1, np.nan), 1)], (5, 0), r"obstacles\[0\] center.*finite"),
    ([(1, 1, 1)], (5, 0), r"obstacles\[0\].*pair"),
])
def test_invalid_worlds_name_the_offender(obstacles, goal, pattern):
    with pytest.raises(GeometryError, match=pattern):
        SphereWorld((0, 0), 10, obstacles=obstacles, goal=goal)


def test_invalid_queries():
    world = world_2d()
    with pytest.raises(ProblemError, match="kappa"):
        navigation_function(world, world.goal, 0)
    with pytest.raises(ProblemError, match="shape"):
        navigation_gradient(world, np.zeros((4, 3)), 2)


def test_find_kappa_gives_a_kappa_that_navigates():
    world = world_2d()
    res = find_kappa(world, kappa0=2, kappa_max=20, n_samples=200, seed=0)
    assert res.kappa > 2 and res.tried[0][0] == 2 and res.tried[0][1] > 0
    starts = sample_free(world, 100, seed=123)
    assert not descend(world, 2.0, starts).reached.all()   # the check can fail
    out = descend(world, res.kappa, starts)
    assert out.reached.all()
    assert np.all(np.linalg.norm(out.x - world.goal, axis=1) < 1e-6)


def test_find_kappa_raises_when_kappa_max_is_too_small():
    with pytest.raises(ProblemError, match="kappa_max=3"):
        find_kappa(world_2d(), kappa0=2, kappa_max=3, n_samples=100)
