"""Tests of the Rimon–Koditschek star-world → sphere-world baseline."""

import numpy as np
import pytest

from femnav.baselines import (
    StarObstacle,
    StarWorld,
    boundary_points,
    ellipse_obstacle,
    find_kappa,
    gradient_descent,
    h_jacobian,
    h_lambda,
    navigation_function,
    polygon_star_obstacle,
    star_log_ratio,
    star_navigation_function,
    star_navigation_gradient,
    star_obstacle,
    unit_directions,
)
from femnav.errors import GeometryError

LAM = 1e6      # large enough for h_λ to be a diffeomorphism in these worlds
STAR_ANGLE = 0.3


def world_2d():
    ellipse = ellipse_obstacle((-4, 2), (2.5, 1.2), 0.6)
    star = star_obstacle((3.5, -1), 2.8, 1.3, 5, angle=STAR_ANGLE)
    return StarWorld(((0, 0), 10), [ellipse, star], goal=(-1, -7))


def world_3d():
    rot = np.linalg.qr(np.random.default_rng(1).standard_normal((3, 3)))[0]
    return StarWorld(((0, 0, 0), 8), [ellipse_obstacle((2, 0, 1), (1.5, 1, 0.8), rot),
                                      ellipse_obstacle((-3, 1, -1), (1, 1, 2))], goal=(0, -5, 0))


def world_star_outer():
    """Outer set an ellipse (model outer ball of radius 10), one square obstacle."""
    square = polygon_star_obstacle((2, 0), [(1, -1), (3, -1), (3, 1), (1, 1)], name="square")
    return StarWorld(ellipse_obstacle((0, 0), (10, 7), 0.2, name="room"), [square], (-4, 0))


def sample_free(world, n, seed, margin=1e-3):
    rng = np.random.default_rng(seed)
    d, r0 = world.model.dim, world.model.radius0
    x = world.outer.center + rng.uniform(-r0, r0, (50 * n, d))
    ok = world.outer.beta(x) < -margin
    for o in world.obstacles:
        ok &= o.beta(x) > margin
    return x[ok][:n]


def away_from_star_rays(x, center, n_points=5, angle=STAR_ANGLE, gap=1e-4):
    """Drop points near the rays through the star's vertices (b is only C⁰ there)."""
    th = np.arctan2(x[:, 1] - center[1], x[:, 0] - center[0])
    vert = angle + np.pi * np.arange(2 * n_points) / n_points
    dist = np.abs(np.angle(np.exp(1j * (th[:, None] - vert[None, :]))))
    return x[dist.min(axis=1) > gap]


def centred_fd(f, x, h=1e-6):
    return np.stack([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(x.shape[1])], -1)


def test_polygon_beta_is_zero_on_its_edges_and_signs_are_right():
    star = star_obstacle((1, 2), 2.0, 0.8, 5, angle=0.1)
    k = np.arange(10)
    th = 0.1 + np.pi * k / 5
    r = np.where(k % 2 == 0, 2.0, 0.8)
    v = np.array([1, 2]) + np.stack([r * np.cos(th), r * np.sin(th)], 1)
    s = np.linspace(0, 1, 37)[:, None, None]
    edges = ((1 - s) * v[None] + s * np.roll(v, -1, axis=0)[None]).reshape(-1, 2)
    assert np.abs(star.beta(edges)).max() < 1e-12
    assert star.beta(np.array([[1.0, 2.0]]))[0] == -1.0
    assert np.all(star.beta(1.01 * (v - [1, 2]) + [1, 2]) > 0)
    assert star.r_min == pytest.approx(0.8) and star.r_max == pytest.approx(2.0)
    pts = boundary_points(star, unit_directions(2, 500))
    assert np.abs(star.beta(pts)).max() < 1e-12
    mid = 0.5 * (v[:, :] + np.roll(v, -1, axis=0))         # edge midpoints, off the kinks
    np.testing.assert_allclose(star.grad_beta(mid), centred_fd(star.beta, mid), rtol=1e-6)


def test_polygon_needs_to_be_star_shaped_about_its_center():
    square = np.array([[0, 0], [2, 0], [2, 2], [0, 2]], dtype=float)
    p = polygon_star_obstacle((1, 1), square[::-1])          # clockwise is fine
    assert p.beta(np.array([[2.0, 1.5]]))[0] == pytest.approx(0.0, abs=1e-14)
    with pytest.raises(GeometryError, match="not strictly star-shaped"):
        polygon_star_obstacle((3, 1), square)


@pytest.mark.parametrize("make", [world_2d, world_3d, world_star_outer])
def test_h_maps_boundaries_onto_model_spheres_and_goal_to_goal(make):
    world = make()
    model, d = world.model, world.model.dim
    dirs = unit_directions(d, 400, seed=5)
    for i, o in enumerate(world.obstacles):
        h = h_lambda(world, boundary_points(o, dirs), LAM)
        dev = np.linalg.norm(h - model.obstacle_centers[i], axis=1) - model.obstacle_radii[i]
        assert np.abs(dev).max() < 1e-8
        assert np.allclose(model.obstacle_centers[i], o.center)
        assert model.obstacle_radii[i] == o.r_min
    h = h_lambda(world, boundary_points(world.outer, dirs), LAM)
    assert np.abs(np.linalg.norm(h - model.center0, axis=1) - model.radius0).max() < 1e-8
    for o in (world.outer,) + world.obstacles:
        phi = star_navigation_function(world, boundary_points(o, dirs), LAM, 3.0)
        np.testing.assert_allclose(phi, 1.0, rtol=0, atol=1e-12)
    assert star_navigation_function(world, world.goal, LAM, 3.0) == 0.0
    np.testing.assert_allclose(h_lambda(world, world.goal, LAM), model.goal, atol=1e-15)
    x = sample_free(world, 500, seed=6)
    assert np.all(np.isfinite(navigation_function(model, h_lambda(world, x, LAM), 3)))


@pytest.mark.parametrize("make", [world_2d, world_3d])
@pytest.mark.parametrize("lam", [1e3, LAM])
def test_h_jacobian_matches_finite_differences(make, lam):
    world = make()
    x = sample_free(world, 300, seed=7)
    if world.model.dim == 2:
        x = away_from_star_rays(x, world.obstacles[1].center)
    J = h_jacobian(world, x, lam)
    fd = centred_fd(lambda p: h_lambda(world, p, lam), x)
    rel = np.linalg.norm(fd - J, axis=(1, 2)) / np.linalg.norm(J, axis=(1, 2))
    assert rel.max() < 1e-5
    if lam == LAM:
        assert np.linalg.det(J).min() > 0


@pytest.mark.parametrize("kappa", [2.0, 4.0])
def test_star_navigation_gradient_matches_finite_differences(kappa):
    world = world_2d()
    x = away_from_star_rays(sample_free(world, 400, seed=8), world.obstacles[1].center)
    g = star_navigation_gradient(world, x, LAM, kappa)
    fd = centred_fd(lambda p: star_navigation_function(world, p, LAM, kappa), x)
    norm = np.linalg.norm(g, axis=1)
    keep = norm > 1e-4
    assert keep.mean() > 0.5
    assert (np.linalg.norm(fd - g, axis=1)[keep] / norm[keep]).max() < 1e-5
    phi = star_navigation_function(world, x, LAM, kappa)
    assert np.all((phi > 0) & (phi < 1))


def test_descent_reaches_goal_without_entering_obstacles():
    world = world_2d()
    kappa = find_kappa(world.model, n_samples=200).kappa
    starts = sample_free(world, 50, seed=9)
    out = gradient_descent(lambda p: star_log_ratio(world, p, LAM, kappa),
                           lambda p: star_navigation_gradient(world, p, LAM, kappa),
                           starts, world.goal, max_step=0.1, record_path=True)
    assert out.reached.all()
    s = np.linspace(0, 1, 11)[:, None, None, None]
    path = ((1 - s) * out.path[None, :-1] + s * out.path[None, 1:]).reshape(-1, 2)
    assert np.all(world.outer.beta(path) < 0)
    for o in world.obstacles:
        assert np.all(o.beta(path) > 0)


def test_generic_star_obstacle_by_bisection():
    # superellipse |x/a|^4 + |y/b|^4 = 1 without a radial function
    c, a, b = np.array([2.0, 1.0]), 1.5, 1.0
    sup = StarObstacle(c, lambda q: ((q[:, 0] - c[0]) / a) ** 4 + ((q[:, 1] - c[1]) / b) ** 4 - 1,
                       lambda q: np.stack([4 * (q[:, 0] - c[0]) ** 3 / a ** 4,
                                           4 * (q[:, 1] - c[1]) ** 3 / b ** 4], 1))
    A, B = a ** -4, b ** -4      # largest radius where A cos⁴ + B sin⁴ is least
    assert sup.r_min == pytest.approx(1.0, rel=1e-9)
    assert sup.r_max == pytest.approx(((A + B) / (A * B)) ** 0.25, rel=1e-5)
    world = StarWorld(((0, 0), 6), [sup], goal=(-3, -2))
    h = h_lambda(world, boundary_points(sup, unit_directions(2, 200)), LAM)
    assert np.abs(np.linalg.norm(h - c, axis=1) - sup.r_min).max() < 1e-8


@pytest.mark.parametrize("obstacles, goal, pattern", [
    (lambda: [ellipse_obstacle((-4, 2), (2.5, 1.2), 0.6)], (-4, 2.5), r"goal .*obstacles\[0\]"),
    (lambda: [ellipse_obstacle((0, 0), (2, 1)), star_obstacle((2.5, 0), 2, 1, 5)], (0, -7),
     r"obstacles\[0\].*obstacles\[1\].*overlap"),
    (lambda: [ellipse_obstacle((0, 0), (2, 1)), star_obstacle((8.5, 0), 2, 1, 5)], (0, -7),
     r"obstacles\[1\] \(star.*not strictly inside outer ball"),
    (lambda: [ellipse_obstacle((0, 0), (2, 1))], (0, 11), r"goal .*not strictly inside"),
    (lambda: [ellipse_obstacle((0, 0), (2, -1))], (0, 5), r"semi_axes"),
    (lambda: [star_obstacle((0, 0), 2, 1, 1.5)], (0, 5), r"n_points"),
    (lambda: [ellipse_obstacle((0, 0, 0), (2, 1, 1))], (0, 5), r"obstacles\[0\] must be a 2-D"),
])
def test_invalid_star_worlds_name_the_offender(obstacles, goal, pattern):
    with pytest.raises(GeometryError, match=pattern):
        StarWorld(((0, 0), 10), obstacles(), goal)
