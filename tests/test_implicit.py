"""ImplicitWorld: worlds given by functions, solved on n-dimensional grids (n ≤ 6)."""

import numpy as np
import pytest

import femnav as fn

LAM, PHI_B, A_IN, B_OUT = 1.0, 3.0, 0.2, 1.0


def shell(n, predicate=False):
    """Goal ball of radius A_IN inside the ball of radius B_OUT (obstacle outside)."""
    if predicate:
        out, goal = (lambda X: np.linalg.norm(X, axis=1) >= B_OUT,
                     lambda X: np.linalg.norm(X, axis=1) <= A_IN)
    else:
        out, goal = (lambda X: B_OUT - np.linalg.norm(X, axis=1),
                     lambda X: np.linalg.norm(X, axis=1) - A_IN)
    world = fn.ImplicitWorld(bounds=[(-1.05, 1.05)] * n, obstacles={"outside": out},
                             goals={"goal": goal})
    return fn.NavigationProblem(world, sigma=1.0, lam=LAM,
                                costs={"goal": 0.0, "outside": PHI_B, "wall": PHI_B})


def shell_error(field, n, margin, seed=0):
    """Max and mean |V − V_exact| at random points a margin away from both spheres:
    Laplace in n dimensions, Ψ = A + B r^{2−n}."""
    gb = np.exp(-PHI_B / LAM)
    B = (1 - gb) / (A_IN ** (2 - n) - B_OUT ** (2 - n))
    A = 1 - B * A_IN ** (2 - n)
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(5000, n))
    r = rng.uniform(A_IN + margin, B_OUT - margin, len(X))
    X *= (r / np.linalg.norm(X, axis=1))[:, None]
    err = np.abs(field.value(X) + LAM * np.log(A + B * r ** (2 - n)))
    return err.max(), err.mean()


def test_four_dimensional_shell_converges_to_the_exact_solution():
    e = [shell_error(fn.solve(shell(4), h), 4, margin=0.2) for h in (0.2, 0.1)]
    # measured max 0.275 -> 0.051 (Shortley–Weller; the staircase 1.14 -> 0.26)
    assert e[1][0] < 0.1 and np.log2(e[0][0] / e[1][0]) > 1.5, e


def test_five_dimensional_shell_keeps_the_maximum_principle():
    field = fn.solve(shell(5), 0.2)
    assert field.info["unknowns"] > 10_000
    V = field.V[field.free]
    assert V.min() >= 0.0 and V.max() <= PHI_B + 1e-9
    mx, mean = shell_error(field, 5, margin=0.25)
    assert mean < 0.2, (mx, mean)  # measured mean 0.084 (max 0.27) at 11^5 nodes
    # (the staircase: mean 0.40, max 0.78)


def test_predicates_work_like_signed_distances_on_the_staircase():
    f_sdf = fn.solve_implicit(shell(3), 0.1, shortley_weller=False)
    f_pred = fn.solve(shell(3, predicate=True), 0.1)
    assert np.allclose(f_sdf.V, f_pred.V)  # the same nodes are inside: the same solution


def test_periodic_strip_is_exact_for_a_linear_desirability():
    """x periodic, goal y ≤ 0.2, wall y = 1: Ψ is linear in y (Laplace), which central
    differences reproduce exactly; V must not depend on x."""
    world = fn.ImplicitWorld(bounds=[(0.0, 2 * np.pi), (0.0, 1.0)], periodic=[True, False],
                             goals={"band": lambda X: X[:, 1] - 0.2})
    problem = fn.NavigationProblem(world, sigma=0.5, lam=0.5, costs={"band": 0.0, "wall": 2.0})
    field = fn.solve(problem, (2 * np.pi / 40, 0.05))
    y = np.linspace(0.25, 0.95, 15)
    X = np.c_[np.random.default_rng(1).uniform(-3, 10, len(y)), y]  # x beyond the period too
    gb = np.exp(-2.0 / 0.5)
    exact = -0.5 * np.log(1 + (gb - 1) * (y - 0.2) / 0.8)
    assert np.allclose(field.value(X), exact, atol=1e-9)
    g = field.gradient(X)
    assert np.allclose(g[:, 0], 0.0, atol=1e-9)


def test_screened_strip_converges_at_second_order():
    world = fn.ImplicitWorld(bounds=[(0.0, 1.0), (0.0, 1.0)], periodic=[True, False],
                             goals={"band": lambda X: X[:, 1] - 0.2})
    lam, s2, alpha = 0.5, 0.5, 2.0
    problem = fn.NavigationProblem(world, sigma=s2, lam=lam, alpha=alpha,
                                   costs={"band": 0.0, "wall": 2.0})
    k = np.sqrt(2 * alpha / (lam * s2))
    gb = np.exp(-2.0 / lam)
    y = np.linspace(0.25, 0.95, 15)
    psi = (np.sinh(k * (1 - y)) + gb * np.sinh(k * (y - 0.2))) / np.sinh(0.8 * k)
    errs = []
    for h in (0.05, 0.025):
        f = fn.solve(problem, (0.1, h))
        errs.append(np.abs(f.value(np.c_[np.full_like(y, 0.3), y]) + lam * np.log(psi)).max())
    assert np.log2(errs[0] / errs[1]) > 1.7, errs  # nodes on the lines y = kh: no staircase


def test_two_dimensional_implicit_world_agrees_with_the_finite_elements():
    disc = fn.World(fn.box((0, 0), (4, 4)), obstacles={"o": fn.disc((2, 2), 0.7)},
                    goals={"g": fn.disc((3.5, 3.5), 0.3)})
    implicit = fn.ImplicitWorld(bounds=[(0, 4), (0, 4)],
                                obstacles={"o": lambda X: np.linalg.norm(X - 2, axis=1) - 0.7},
                                goals={"g": lambda X: np.linalg.norm(X - 3.5, axis=1) - 0.3})
    costs = {"g": 0.0, "o": 5.0, "wall": 5.0}
    fem = fn.solve(fn.NavigationProblem(disc, sigma=1.0, lam=1.0, costs=costs), h=0.04)
    grid = fn.solve(fn.NavigationProblem(implicit, sigma=1.0, lam=1.0, costs=costs), 0.02)
    rng = np.random.default_rng(2)
    X = rng.uniform(0.3, 3.7, (4000, 2))
    far = (np.linalg.norm(X - 2, axis=1) > 0.9) & (np.linalg.norm(X - 3.5, axis=1) > 0.5)
    d = np.abs(fem.value(X[far]) - grid.value(X[far]))
    assert np.nanmax(d) < 0.15 and np.nanmean(d) < 0.05, (np.nanmax(d), np.nanmean(d))


def test_bad_worlds_and_problems():
    with pytest.raises(fn.GeometryError, match="bounds"):
        fn.ImplicitWorld(bounds=[(0, 1)] * 7, goals={"g": lambda X: X[:, 0]})
    with pytest.raises(fn.GeometryError, match="lo < hi"):
        fn.ImplicitWorld(bounds=[(1, 0), (0, 1)], goals={"g": lambda X: X[:, 0]})
    with pytest.raises(fn.GeometryError, match="at least one goal"):
        fn.NavigationProblem(fn.ImplicitWorld(bounds=[(0, 1), (0, 1)]))
    w = fn.ImplicitWorld(bounds=[(0, 1), (0, 1)], goals={"g": lambda X: X[:, :1]})
    with pytest.raises(fn.GeometryError, match="shape"):
        fn.solve(fn.NavigationProblem(w), 0.1)
    ok = fn.ImplicitWorld(bounds=[(0, 1), (0, 1)], goals={"g": lambda X: X[:, 0] - 0.1})
    with pytest.raises(fn.ProblemError, match="diagonally dominant"):
        fn.solve(fn.NavigationProblem(ok, sigma=[[1.0, 0.8], [0.8, 1.0]]), (0.1, 0.2))
    with pytest.raises(fn.ProblemError, match="max_nodes"):
        fn.solve_implicit(fn.NavigationProblem(ok), 1e-4)


def test_closed_loop_in_four_dimensions_checks_the_users_functions():
    """Rollouts on a 4D grid field: exits found by the user's own functions; the mean
    cost under u* is V(x0) within 3 SE + the dt-bias + the grid's |V_h − V_2h|
    (measured with the staircase: V 1.024 (0.96 at 2h), cost 1.124 ± 0.039 at dt,
    0.993 ± 0.035 at dt/2; with Shortley–Weller V is 0.859, exact 0.869, see
    test_implicit_boundary)."""
    world = fn.ImplicitWorld(bounds=[(-1.05, 1.05)] * 4,
                             obstacles={"outside": lambda X: 1.0 - np.linalg.norm(X, axis=1)},
                             goals={"goal": lambda X: np.linalg.norm(X, axis=1) - 0.3})
    problem = fn.NavigationProblem(world, sigma=0.5, lam=0.5,
                                   costs={"goal": 0.0, "outside": 4.0, "wall": 4.0})
    fine, coarse = fn.solve(problem, 0.1), fn.solve(problem, 0.15)
    x0 = np.array([0.6, 0.0, 0.0, 0.0])
    V0, disc = float(fine.value(x0)), abs(float(fine.value(x0) - coarse.value(x0)))
    r1 = fine.simulate(x0, n_paths=1000, seed=0)
    r2 = fine.simulate(x0, n_paths=1000, seed=1, dt=r1.dt / 2)
    assert r2.success > 0.9 and set(r2.outcome) <= {"goal", "collision"}
    ends = r2.exit_point[r2.outcome == "goal"]
    assert np.all(np.abs(np.linalg.norm(ends, axis=1) - 0.3) < 0.02)  # on the goal sphere
    assert abs(r2.mean_cost - V0) <= 3 * r2.cost_stderr + abs(r1.mean_cost - r2.mean_cost) + disc


def test_gradient_paths_in_four_dimensions_reach_the_goal_downhill():
    field = fn.solve(shell(4), 0.15)
    rng = np.random.default_rng(0)
    x0 = rng.normal(size=(8, 4))
    x0 *= (rng.uniform(0.4, 0.9, 8) / np.linalg.norm(x0, axis=1))[:, None]
    for d in field.descend(x0):
        assert d.reason == "goal", d.reason
        assert abs(np.linalg.norm(d.path[-1]) - A_IN) < 1e-2  # ends on the goal sphere
        assert np.all(np.diff(field.value(d.path[:-1])) <= 1e-9)  # V never rises


def test_drift_rates_reproduce_the_drift_and_cut_the_spread_across_it():
    """The lattice-direction rates: all ≥ 0, first moment ``Σ r (a∘h) = f`` exactly
    (random 5D drifts, uneven h), and in 2D the variance across the drift is
    ``h|f| sinθ cosθ (cosθ − sinθ)`` (θ ≤ 45° from an axis; the axis split's is
    ``h|f| sinθ cosθ (sinθ + cosθ)``): 0 on a diagonal."""
    from femnav.grid._stencil import drift_rates

    rng = np.random.default_rng(3)
    f = rng.normal(size=(500, 5))
    f[:50, 3] = 0.0
    hs = np.array([0.1, 0.2, 0.15, 0.3, 0.05])
    r = drift_rates(f, hs)
    assert all(min(rp.min(), rm.min()) >= 0 for rp, rm in r.values())
    first = sum((rp - rm)[:, None] * (np.array(a) * hs) for a, (rp, rm) in r.items())
    assert np.allclose(first, f, atol=1e-12)
    h = 0.1
    th = np.deg2rad(np.linspace(0, 45, 10))
    v = np.c_[np.cos(th), np.sin(th)]
    r2 = drift_rates(v, np.array([h, h]))
    nperp = np.c_[-np.sin(th), np.cos(th)]
    var = sum((rp + rm) * (nperp @ (np.array(a) * h)) ** 2
              for a, (rp, rm) in r2.items())
    s, c = np.sin(th), np.cos(th)
    assert np.allclose(var, h * s * c * (c - s), atol=1e-12)
    assert var[-1] < 1e-12 and np.all(var <= h * s * c * (s + c) + 1e-15)


@pytest.mark.parametrize("goal", [
    lambda X: np.linalg.norm(X - 5.0, axis=1) - 0.3,            # outside the box
    lambda X: np.linalg.norm(X - 0.33, axis=1) < 0.01,           # a predicate thinner than h
    lambda X: np.full(len(X), False),                             # empty
    lambda X: np.linalg.norm(X - 0.1, axis=1) - 0.05,            # a distance between nodes
])
def test_a_goal_without_grid_nodes_is_refused(goal):
    """V would be the wall cost everywhere: refused with the h it was tried at."""
    world = fn.ImplicitWorld(bounds=[(-1, 1)] * 2, obstacles={}, goals={"goal": goal})
    pr = fn.NavigationProblem(world, sigma=1.0, lam=1.0, costs={"goal": 0.0, "wall": 3.0})
    with pytest.raises(fn.ProblemError, match=r"goals\['goal'\] holds no grid node"):
        fn.solve(pr, 0.2)
