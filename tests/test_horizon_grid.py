"""Finite horizons on the grid route (ImplicitWorld): exact solutions, rates in h and Δt,
the T → ∞ limit, a moving obstacle (exact and Feynman–Kac), goal-less worlds, bad input.

Exact solutions (Laplace, Σ = σ, no goal: the terminal cost is the target):

* the strip ``0 < x < L`` with walls of cost −λ log A,
  ``Ψ = A + B e^{−c(T−t)} sin(πx/L)``, ``c = σπ²/(2L²)``;
* the same behind a static obstacle ``x < a`` given by a signed distance (a
  stationary callable of X: Shortley–Weller rows), on a strip periodic in y;
* a slab obstacle given as a callable of ``(X, t)``, moving at speed v on a periodic
  line with the drift f = v: in ξ = x − vt the problem is the fixed strip, so
  ``Ψ = A + B e^{−c(T−t)} sin(πξ/ℓ)`` on the free interval ``0 < ξ < ℓ``.
"""

import functools
import math
from dataclasses import replace

import numpy as np
import pytest

import femnav as fn

LAM, SIG, A, B, T = 1.0, 0.5, 0.5, 0.4, 0.5
PHI_A = -LAM * math.log(A)


def strip_exact(x, t, a=0.0, L=1.0):
    c = SIG * math.pi ** 2 / (2 * (L - a) ** 2)
    return -LAM * np.log(A + B * np.exp(-c * (T - t)) * np.sin(np.pi * (x - a) / (L - a)))


def strip_problem():
    world = fn.ImplicitWorld(bounds=[(0.0, 1.0)], goals={})
    return fn.NavigationProblem(world, sigma=SIG, lam=LAM, costs={"wall": PHI_A}, horizon=T,
                                terminal_cost=lambda x: strip_exact(x[:, 0], T))


XS = np.linspace(0.05, 0.95, 19)[:, None]


@pytest.mark.parametrize("scheme, rate", [("euler", 1.8), ("bdf2", 3.5)])
def test_rates_in_dt(scheme, rate):
    """Max error at t = 0 falls ≥ 1.8× (backward Euler) or ≥ 3.5× (BDF2) per halving of
    Δt (h = 1/400: the spatial error is below the finest temporal one). Measured: Euler
    0.026, 0.014, 0.0070; BDF2 0.0052, 0.0011, 0.00026."""
    prob = strip_problem()
    errs = [float(np.abs(fn.solve(prob, h=1 / 400, dt=dt, time_scheme=scheme).value(XS, 0.0)
                         - strip_exact(XS[:, 0], 0.0)).max()) for dt in (0.1, 0.05, 0.025)]
    assert errs[0] / errs[1] >= rate and errs[1] / errs[2] >= rate, errs


def obstacle_strip(a, timed=False):
    f = (lambda X, t: X[:, 0] - a) if timed else (lambda X: X[:, 0] - a)
    world = fn.ImplicitWorld(bounds=[(0.0, 1.0), (0.0, 1.0)], periodic=[False, True],
                             obstacles={"slab": f}, goals={})
    return fn.NavigationProblem(world, sigma=SIG, lam=LAM, costs={"wall": PHI_A, "slab": PHI_A},
                                horizon=T, terminal_cost=lambda x: strip_exact(x[:, 0], T, a))


def test_rate_in_h_with_a_static_obstacle():
    """Behind a static obstacle given by a signed distance (Shortley–Weller rows), the
    BDF2 error at a small Δt falls ≥ 3× per halving of h (second order; measured
    0.0021, 0.00057, 0.00015)."""
    a = 0.137
    rng = np.random.default_rng(0)
    X = np.column_stack([rng.uniform(a + 0.03, 0.97, 200), rng.uniform(0, 1, 200)])
    prob = obstacle_strip(a)
    errs = [float(np.abs(fn.solve(prob, h=h, dt=0.005, time_scheme="bdf2").value(X, 0.0)
                         - strip_exact(X[:, 0], 0.0, a)).max()) for h in (0.1, 0.05, 0.025)]
    assert errs[0] / errs[1] >= 3.0 and errs[1] / errs[2] >= 3.0, errs


P, ELL, VEL = 1.5, 1.0, 0.6


def slab_xi(x, t):
    return np.mod(x - VEL * t, P)


def slab_exact(x, t):
    c = SIG * math.pi ** 2 / (2 * ELL ** 2)
    s = np.clip(slab_xi(x, t), 0, ELL)
    return -LAM * np.log(A + B * np.exp(-c * (T - t)) * np.sin(np.pi * s / ELL))


def slab(X, t):
    """Signed distance to the slab ``ℓ < ξ < P`` (negative inside), moving at VEL."""
    s = slab_xi(X[:, 0], t)
    return np.where(s > ELL, -np.minimum(s - ELL, P - s), np.minimum(s, ELL - s))


def moving_slab_problem(f=slab):
    world = fn.ImplicitWorld(bounds=[(0.0, P)], periodic=[True], obstacles={"slab": f}, goals={})
    return fn.NavigationProblem(world, sigma=SIG, lam=LAM, drift=lambda x: np.full_like(x, VEL),
                                costs={"slab": PHI_A}, horizon=T,
                                terminal_cost=lambda x: slab_exact(x[:, 0], T))


def test_moving_obstacle_first_order_in_h():
    """An obstacle that is a callable of (X, t), moving at speed v: the nodes it covers take
    its cost (the staircase) and the drift is upwinded, so V is first order in h: the max
    error at t = 0 and t = 0.25 falls ≥ 1.7× per halving (measured 0.023, 0.011, 0.0052)."""
    prob = moving_slab_problem()
    errs = []
    for h in (0.05, 0.025, 0.0125):
        f = fn.solve(prob, h=h, dt=0.002, time_scheme="bdf2")
        e = 0.0
        for t in (0.0, 0.25):
            x = np.mod(np.linspace(0.1, 0.9, 41) + VEL * t, P)[:, None]
            e = max(e, float(np.abs(f.value(x, t) - slab_exact(x[:, 0], t)).max()))
        errs.append(e)
    assert errs[0] / errs[1] >= 1.7 and errs[1] / errs[2] >= 1.7, errs
    assert errs[-1] < 0.006, errs


def test_values_between_levels_shapes_and_reuse():
    prob = strip_problem()
    f = fn.solve(prob, h=1 / 200, dt=0.025, time_scheme="bdf2")
    assert isinstance(f, fn.GridTimeField)
    assert f.times[0] == 0 and f.times[-1] == T and f.levels.shape == (21, f.info["unknowns"])
    assert f.info["reused"] >= 18  # one LU for backward Euler's first step, one for BDF2
    err = float(np.abs(f.value(XS, 0.2625) - strip_exact(XS[:, 0], 0.2625)).max())
    assert err < 2e-3  # between two levels: linear in t
    g = f.gradient(XS[:5], 0.1)
    assert g.shape == (5, 1)
    np.testing.assert_allclose(f.control(XS[:5], 0.1), -g * SIG, rtol=1e-12)
    dx = 1e-4  # ∇V of the field is its own V's derivative
    num = (f.value(XS[3:4] + dx, 0.1) - f.value(XS[3:4] - dx, 0.1)) / (2 * dx)
    assert abs(float(num[0]) - float(g[3, 0])) < 1e-3 * max(1.0, abs(float(num[0])))


def test_long_horizon_meets_the_stationary_grid_solve():
    """Screened (α = 2), a goal and an obstacle given by signed distances: V(x, 0)
    converges to the stationary grid solve's V exponentially in T, and at T = 8 matches
    it to the solver tolerance (the same rows)."""
    world = fn.ImplicitWorld(bounds=[(0, 2), (0, 1)],
                             obstacles={"post": lambda X: np.hypot(X[:, 0] - 1.0, X[:, 1] - 0.5) - 0.2},
                             goals={"dock": lambda X: np.hypot(X[:, 0] - 1.7, X[:, 1] - 0.5) - 0.15})
    costs = {"dock": 0.0, "obstacle": 4.0, "wall": 4.0}
    stat = fn.NavigationProblem(world, sigma=0.5, lam=0.5, alpha=2.0, costs=costs)
    opts = fn.SolverOptions(tol=1e-12)
    ref = fn.solve(stat, h=0.05, options=opts)
    free = ref.free.ravel()
    diffs = []
    for horizon in (1.0, 2.0, 8.0):
        f = fn.solve(stat.with_costs(horizon=horizon, terminal_cost=4.0), h=0.05, dt=0.05,
                     options=opts)
        diffs.append(float(np.abs(f.levels[0] - ref.V.ravel()[free]).max()))
    assert diffs[0] > diffs[1] > diffs[2], diffs
    assert diffs[1] < 0.5 * diffs[0]
    assert diffs[2] < 1e-6, diffs
    x = np.array([[0.3, 0.3], [1.4, 0.8]])
    np.testing.assert_allclose(f.value(x, 0.0), ref.value(x), atol=1e-6)


def test_time_dependent_state_cost_on_a_ring():
    """q(x, t) = 1 + t on a periodic line (no boundary at all, no goal):
    V = ∫_t^T q ds − λ log(A + B e^{−c(T−t)} cos 2πx), c = 2σπ²; BDF2 error < 2e-3 and
    it falls ≥ 3× when Δt halves."""
    c = 2 * SIG * math.pi ** 2

    def exact(x, t):
        return (T - t) + (T ** 2 - t ** 2) / 2 - LAM * np.log(
            A + B * np.exp(-c * (T - t)) * np.cos(2 * np.pi * x))
    world = fn.ImplicitWorld(bounds=[(0.0, 1.0)], periodic=[True], goals={})
    prob = fn.NavigationProblem(world, sigma=SIG, lam=LAM, q=lambda x, t: np.full(len(x), 1 + t),
                                horizon=T, terminal_cost=lambda x: exact(x[:, 0], T))
    errs = [float(np.abs(fn.solve(prob, h=1 / 200, dt=dt, time_scheme="bdf2").value(XS, 0.0)
                         - exact(XS[:, 0], 0.0)).max()) for dt in (0.05, 0.025)]
    assert errs[1] < 2e-3 and errs[0] / errs[1] >= 3.0, errs


# -- a moving obstacle in 2D: Feynman–Kac ----------------------------------------------
def person(X, t):
    """A disc of radius 0.25 crossing the corridor at x = 2.3 (signed distance)."""
    return np.hypot(X[:, 0] - 2.3, X[:, 1] - (-0.3 + 1.2 * t)) - 0.25


def crossing(with_person=True):
    obstacles = {"person": person} if with_person else {}
    world = fn.ImplicitWorld(bounds=[(0, 3), (0, 1)], obstacles=obstacles,
                             goals={"dock": lambda X: 2.8 - X[:, 0]})
    return fn.NavigationProblem(world, sigma=0.3, lam=0.6,
                                costs={"dock": 0.0, "obstacle": 6.0, "wall": 6.0},
                                horizon=1.5, terminal_cost=6.0)


@functools.lru_cache(maxsize=1)
def crossing_fields():
    prob = crossing()
    return prob, fn.solve(prob, h=0.05, dt=0.01), fn.solve(prob, h=0.1, dt=0.02)


def test_feynman_kac_with_a_moving_implicit_obstacle():
    """Ψ(x0, 0) against the Monte Carlo mean of exp(−φ_exit/λ) over the passive process,
    which meets the person where it is at each time: within 3 SE plus |Ψ_h − Ψ_2h|. The
    same check fails for the solve without the person."""
    prob, fine, coarse = crossing_fields()
    x0 = [2.1, 0.5]
    psi = float(fine.desirability(x0, 0.0))
    disc = abs(psi - float(coarse.desirability(x0, 0.0)))
    mc, se = fine.feynman_kac(x0, 0.0, n_paths=3000, dt=0.002, seed=3)
    assert abs(mc - psi) <= 3 * se + disc, (mc, se, psi, disc)
    blind = fn.solve(crossing(with_person=False), h=0.05, dt=0.01)
    assert abs(mc - float(blind.desirability(x0, 0.0))) > 3 * se + disc


def test_closed_loop_certificate_and_the_person_avoided():
    """The closed loop past the person (h = 0.025, Δt = 0.005): mean cost within
    3 SE + |V_h − V_2h| of V(x0, 0) (the certificate); the time-varying field hits the
    person less often than the person-blind field replayed in the true world; the
    noise-free descent reaches the dock. (At h = 0.05 the mean cost exceeds V by
    0.45 ± 0.11, at h = 0.025 by 0.13 ± 0.10: first order, the moving part's staircase;
    docs/validation/horizons.md.)"""
    x0 = [0.8, 0.5]
    prob = crossing()
    fine, coarse = fn.solve(prob, h=0.025, dt=0.005), fn.solve(prob, h=0.05, dt=0.01)
    V = float(fine.value(x0, 0.0))
    tol = abs(V - float(coarse.value(x0, 0.0)))
    r = fine.simulate(x0, 0.0, n_paths=400, dt=0.0025, seed=5)
    assert abs(r.mean_cost - V) <= 3 * r.se + tol, (r, V, tol)
    blind = fn.solve(crossing(with_person=False), h=0.05, dt=0.01)
    replay = replace(blind, problem=prob)  # the blind field's controls, the person there
    rb = replay.simulate(x0, 0.0, n_paths=300, dt=0.0025, seed=5)
    rm = coarse.simulate(x0, 0.0, n_paths=300, dt=0.0025, seed=5)
    assert rb.share("person") > rm.share("person") + 0.05, (rb, rm)
    d = fine.descend(x0, 0.0, dt=0.0025)
    assert d.outcome[0] == "goal", d


# -- goal-less worlds --------------------------------------------------------------------
def test_goal_less_worlds_need_a_horizon():
    """A world without goals is a problem only with a horizon; the stationary problem is
    refused, saying what to add (mesh worlds and ImplicitWorlds)."""
    for world in (fn.World(fn.box((0, 0), (1, 1)), goals={}),
                  fn.ImplicitWorld(bounds=[(0, 1)], goals={})):
        with pytest.raises(fn.GeometryError, match="add a goal, or give the problem a horizon"):
            fn.NavigationProblem(world)
        fn.NavigationProblem(world, horizon=1.0, terminal_cost=2.0)


def test_goal_less_mesh_world_exact():
    """The mesh route on a goal-less unit square with walls: the exact product
    Ψ = A + B e^{−σπ²(T−t)} sin πx sin πy (pure terminal cost, walls of cost −λ log A)."""
    def exact(x, t):
        return -LAM * np.log(A + B * np.exp(-SIG * math.pi ** 2 * (T - t))
                             * np.sin(np.pi * x[:, 0]) * np.sin(np.pi * x[:, 1]))
    world = fn.World(fn.box((0, 0), (1, 1)), goals={})
    prob = fn.NavigationProblem(world, sigma=SIG, lam=LAM, costs={"wall": PHI_A}, horizon=T,
                                terminal_cost=lambda x: exact(x, T))
    X = np.random.default_rng(2).uniform(0.05, 0.95, (200, 2))
    errs = [float(np.abs(fn.solve(prob, h=h, dt=0.005, time_scheme="bdf2").value(X, 0.0)
                         - exact(X, 0.0)).max()) for h in (0.1, 0.05)]
    assert errs[1] < 2e-3 and errs[0] / errs[1] >= 3.0, errs


# -- bad input ---------------------------------------------------------------------------
def test_bad_grid_horizons():
    prob = strip_problem()
    for dt in (0.0, -0.1, T, 2.0, float("nan"), "soon"):
        with pytest.raises(fn.ProblemError, match="dt="):
            fn.solve(prob, h=0.1, dt=dt)
    with pytest.raises(fn.ProblemError, match="GiB"):
        fn.solve(prob, h=0.01, dt=1e-3, max_bytes=10_000)
    with pytest.raises(fn.ProblemError, match="time_scheme"):
        fn.solve(prob, h=0.1, dt=0.1, time_scheme="rk4")
    with pytest.raises(fn.ProblemError, match="keyword 'goal_h'"):
        fn.solve(prob, h=0.1, dt=0.1, goal_h=0.1)
    world = fn.ImplicitWorld(bounds=[(0, 1)], obstacles={"o": lambda X, t: X[:, 0] - 0.2 - t},
                             goals={"g": lambda X: 0.9 - X[:, 0]})
    with pytest.raises(fn.ProblemError, match=r"obstacles\['o'\] takes \(X, t\)"):
        fn.NavigationProblem(world)


@pytest.mark.parametrize("f, match", [
    (lambda X, t: X[:1, 0], "shape"),
    (lambda X, t: np.full(len(X), np.nan), "NaN"),
    (lambda X, t: 1 / 0, "raised"),
])
def test_bad_time_dependent_parts(f, match):
    """Checked when the problem is made (at the box's centre and corners, t = 0 and T)
    and at every time level of the solve."""
    world = fn.ImplicitWorld(bounds=[(0, 1)], obstacles={"o": f}, goals={"g": lambda X: 0.9 - X[:, 0]})
    with pytest.raises(fn.ProblemError, match=match):
        fn.NavigationProblem(world, horizon=1.0, terminal_cost=1.0)
    late = fn.ImplicitWorld(bounds=[(0, 1)], goals={"g": lambda X: 0.9 - X[:, 0]},
                            obstacles={"o": lambda X, t: f(X, t) if 0.3 < t < 0.7 else X[:, 0] - 0.1})
    prob = fn.NavigationProblem(late, horizon=1.0, terminal_cost=1.0)
    with pytest.raises(fn.ProblemError, match=match):
        fn.solve(prob, h=0.1, dt=0.1)


def test_moving_obstacle_over_the_goal_and_starts_inside():
    goal = {"g": lambda X: np.hypot(X[:, 0] - 0.8, X[:, 1] - 0.5) - 0.1}
    sitter = fn.ImplicitWorld(bounds=[(0, 1), (0, 1)], goals=goal,
                              obstacles={"p": lambda X, t: np.hypot(X[:, 0] - 0.8, X[:, 1] - 0.5) - 0.3})
    with pytest.raises(fn.ProblemError, match="cover every goal"):
        fn.solve(fn.NavigationProblem(sitter, horizon=1.0, terminal_cost=1.0), h=0.1, dt=0.1)
    walker = fn.ImplicitWorld(bounds=[(0, 1), (0, 1)], goals=goal,
                              obstacles={"p": lambda X, t: np.hypot(X[:, 0] - 0.2 - 0.3 * t,
                                                                     X[:, 1] - 0.5) - 0.15})
    f = fn.solve(fn.NavigationProblem(walker, horizon=1.0, terminal_cost=1.0), h=0.1, dt=0.1)
    with pytest.raises(fn.ProblemError, match="not in the free space"):
        f.simulate([0.2, 0.5], 0.0, 10)
    f.simulate([0.2, 0.5], 1.0, 10)  # the walker has left by then
    with pytest.raises(fn.ProblemError, match=r"t=.* must be in"):
        f.value([0.2, 0.2], 1.5)


def test_fn_moving_parts_on_a_grid():
    """A :func:`femnav.moving` part on an ImplicitWorld is the same obstacle as the callable
    of (X, t) that describes it: the same covered nodes, the same V."""
    prob, fine, _ = crossing_fields()
    disc = fn.moving(fn.disc((0, 0), 0.25), path=lambda t: (2.3, -0.3 + 1.2 * t))
    plain = crossing(with_person=False)
    mov = fn.NavigationProblem(plain.world, sigma=0.3, lam=0.6, moving={"person": disc},
                               costs={"dock": 0.0, "person": 6.0, "wall": 6.0},
                               horizon=1.5, terminal_cost=6.0)
    f = fn.solve(mov, h=0.05, dt=0.01)
    x = np.array([[0.8, 0.5], [2.1, 0.5], [2.5, 0.2]])
    np.testing.assert_allclose(f.value(x, 0.0), fine.value(x, 0.0), atol=0.05)


def test_save_and_load(tmp_path):
    """A saved grid horizon field answers the same V, ∇V, u* at any (x, t); its moving part
    (a callable) is named as not stored."""
    prob = crossing()
    f = fn.solve(prob, h=0.1, dt=0.05)
    with pytest.warns(fn.FemnavWarning, match="person"):
        path = f.save(tmp_path / "crossing.npz")
    g = fn.load_field(path)
    assert isinstance(g, fn.GridTimeField)
    X = np.random.default_rng(4).uniform([0.05, 0.05], [2.95, 0.95], (300, 2))
    for t in (0.0, 0.37, 1.5):
        np.testing.assert_array_equal(g.value(X, t), f.value(X, t))
        np.testing.assert_array_equal(g.control(X, t), f.control(X, t))
    with pytest.raises(fn.FemnavError, match="person"):
        g.simulate([0.5, 0.5], 0.0, 5)
    with pytest.raises(fn.ProblemError, match="npz"):
        f.save(tmp_path / "crossing.vtu")
