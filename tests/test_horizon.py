"""Finite horizons: V(x, t) against exact solutions, rates in h and Δt, the T → ∞ limit,
Feynman–Kac with a moving obstacle, the closed-loop certificate, and bad input.

Exact solution: on the unit square (the bottom edge is a thin goal with the wall's
cost, so every edge carries Ψ = A), Laplace with Σ = σI,

    Ψ(x, t) = A + B e^{−c (T − t)} sin(πx) sin(πy),   c = σ π²,

solves −∂Ψ/∂t = ½σΔΨ with Ψ = A on the boundary and Ψ(·, T) = A + B sin sin.
"""

import dataclasses
import functools
import math

import numpy as np
import pytest

import femnav as fn

LAM, SIG, A, B, T = 1.0, 1.0, math.exp(-1.0), 0.3, 0.5
C = SIG * math.pi ** 2


def exact_psi(x, t):
    return A + B * np.exp(-C * (T - t)) * np.sin(np.pi * x[:, 0]) * np.sin(np.pi * x[:, 1])


def square_problem(**kw):
    world = fn.World(fn.box((0, -0.1), (1, 1)), {}, {"g": fn.box((0, -0.1), (1, 0.0))})
    c0 = -LAM * math.log(A)
    return fn.NavigationProblem(world, sigma=SIG, lam=LAM, costs={"g": c0, "wall": c0},
                                horizon=T, terminal_cost=lambda x: -LAM * np.log(exact_psi(x, T)),
                                **kw)


X = np.random.default_rng(1).uniform([0.05, 0.05], [0.95, 0.95], (400, 2))


def error(field, t=0.0):
    return float(np.abs(field.value(X, t) + LAM * np.log(exact_psi(X, t))).max())


@pytest.mark.parametrize("scheme, rate", [("euler", 1.8), ("bdf2", 3.5)])
def test_rates_in_dt(scheme, rate):
    """Error against the exact V at t = 0 falls by ≥ 1.8× (backward Euler, first order)
    or ≥ 3.5× (BDF2, second order) per halving of Δt (h = 0.05: the spatial error stays
    below the finest temporal one)."""
    prob = square_problem()
    mesh = fn.mesh_world(prob.world, 0.05)
    errs = [error(fn.solve(prob, mesh=mesh, dt=dt, time_scheme=scheme)) for dt in (0.1, 0.05, 0.025)]
    assert errs[0] / errs[1] >= rate and errs[1] / errs[2] >= rate, errs


def test_rate_in_h():
    """P1 in space: the error at a small BDF2 Δt falls ≥ 3× per halving of h (second order at nodes)."""
    prob = square_problem()
    errs = [error(fn.solve(prob, h=h, dt=0.005, time_scheme="bdf2")) for h in (0.1, 0.05)]
    assert errs[0] / errs[1] >= 3.0, errs


def test_values_between_levels_and_shapes():
    prob = square_problem()
    f = fn.solve(prob, h=0.05, dt=0.025, time_scheme="bdf2")
    assert f.times[0] == 0 and f.times[-1] == T and f.levels.shape == (21, f.basis.N)
    assert error(f, 0.2625) < 5e-3  # between two levels: linear in t
    v = f.value([0.5, 0.5], 0.1)
    assert isinstance(float(v), float)
    g = f.gradient(X[:5], 0.1)
    assert g.shape == (5, 2)
    u = f.control(X[:5], 0.1)
    np.testing.assert_allclose(u, -g * SIG, rtol=1e-12)  # R = λΣ⁻¹, G = I: u = −(Σ/λ)∇V


def test_long_horizon_meets_the_stationary_solve():
    """Screened (α = 2): as T grows, V(x, 0) converges to the stationary V exponentially
    in T, and at T = 8 matches it to the solver tolerance (same mesh, lumped P1, no fitting)."""
    world = fn.World(fn.box((0, 0), (2, 1)), {"post": fn.disc((1.0, 0.5), 0.2)},
                     {"dock": fn.disc((1.7, 0.5), 0.15)})
    costs = {"dock": 0.0, "obstacle": 4.0, "wall": 4.0}
    stat = fn.NavigationProblem(world, sigma=0.5, lam=0.5, alpha=2.0, costs=costs)
    mesh = fn.mesh_world(world, 0.1)
    ref = fn.solve(stat, mesh=mesh, options=fn.SolverOptions(fitted=False, tol=1e-12))
    diffs = []
    for horizon in (1.0, 2.0, 8.0):
        prob = stat.with_costs(horizon=horizon, terminal_cost=4.0)
        f = fn.solve(prob, mesh=mesh, dt=0.05, options=fn.SolverOptions(tol=1e-12))
        diffs.append(float(np.abs(f.levels[0] - ref.V).max()))
    assert diffs[0] > diffs[1] > diffs[2], diffs
    assert diffs[1] < 0.5 * diffs[0]  # exponential: at least halves per unit of T here
    assert diffs[2] < 1e-6, diffs


# -- a moving obstacle ---------------------------------------------------------------
def crossing(cost=6.0, horizon=1.5, at=1.5):
    world = fn.World(fn.box((0, 0), (3, 1)), {}, {"dock": fn.box((2.8, 0.0), (3.0, 1.0))})
    person = fn.moving(fn.disc((0, 0), 0.25), path=lambda t: (at, -0.3 + 1.2 * t))
    return fn.NavigationProblem(world, sigma=0.3, lam=0.6, moving={"person": person},
                                costs={"dock": 0.0, "person": cost, "wall": cost},
                                horizon=horizon, terminal_cost=cost)


@functools.lru_cache(maxsize=2)
def crossing_fields(at=1.5):
    """The crossing problem (the person at x = ``at``) solved at (h, Δt) = (0.05, 0.01)
    and (0.1, 0.02)."""
    prob = crossing(at=at)
    return prob, fn.solve(prob, h=0.05, dt=0.01), fn.solve(prob, h=0.1, dt=0.02)


def test_feynman_kac_with_a_moving_obstacle():
    """Ψ(x0, 0) of the solve against the Monte Carlo mean of exp(−φ_exit/λ) over the
    passive process, which meets the person where it is at each time (crossing between
    the start and the dock): within 3 SE plus the discretisation's own change
    |Ψ_h − Ψ_2h|. The same check fails for a solve that leaves the person out (its Ψ is
    more than twice as large)."""
    prob, fine, coarse = crossing_fields(at=2.3)
    x0 = [2.1, 0.5]
    psi = float(fine.desirability(x0, 0.0))
    disc = abs(psi - float(coarse.desirability(x0, 0.0)))
    mc, se = fine.feynman_kac(x0, 0.0, n_paths=3000, dt=0.002, seed=3)
    assert abs(mc - psi) <= 3 * se + disc, (mc, se, psi, disc)
    blind = fn.solve(fn.NavigationProblem(prob.world, sigma=0.3, lam=0.6, horizon=1.5,
                                          terminal_cost=6.0, costs={"dock": 0.0, "wall": 6.0}),
                     h=0.05, dt=0.01)
    assert abs(mc - float(blind.desirability(x0, 0.0))) > 3 * se + disc


def test_closed_loop_certificate_and_the_person_avoided():
    """The time-varying field's closed loop: mean cost within 3 SE + |V_h − V_2h| of
    V(x0, 0) (the certificate), and a stationary field that ignores the person
    collides with it more often."""
    prob, fine, coarse = crossing_fields()
    x0 = [0.8, 0.5]
    V = float(fine.value(x0, 0.0))
    tol = abs(V - float(coarse.value(x0, 0.0)))
    r = fine.simulate(x0, 0.0, n_paths=400, dt=0.0025, seed=5)
    assert abs(r.mean_cost - V) <= 3 * r.se + tol, (r, V, tol)
    ignore = fn.NavigationProblem(prob.world, sigma=0.3, lam=0.6,
                                  costs={"dock": 0.0, "wall": 6.0},
                                  horizon=1.5, terminal_cost=6.0)
    blind = fn.solve(ignore, h=0.05, dt=0.01)
    # the blind field's controls, but the person is there: replay with the true problem
    replay = fn.fem.TimeField(problem=prob, wmesh=blind.wmesh, basis=blind.basis,
                              times=blind.times, levels=blind.levels, info=blind.info)
    rb = replay.simulate(x0, 0.0, n_paths=400, dt=0.0025, seed=5)
    assert rb.share("person") > r.share("person") + 0.05, (rb, r)


def test_certify_a_time_field():
    """fn.certify on a time field: the closed loop's mean cost against V(x0, t0) (every
    path ends by T, so none times out); "holds" within |V_h − V_2h|, and "fails" for the
    same field with V raised by 1 at every level (a field that promises less than it
    delivers). Before the last step took level L−1's ∇V alone, 4 of these 400 paths paid
    200–870 in the last 1 % of the horizon (u* ≈ 10⁵ from the terminal data's jump at the
    dock) and the mean cost was 9.97 ± 2.70 against V = 5.23."""
    prob, fine, coarse = crossing_fields()
    x0 = np.array([[0.8, 0.5]])
    tol = np.abs(fine.value(x0, 0.0) - coarse.value(x0, 0.0))
    cert = fn.certify(fine, x0, n_paths=400, dt=0.0025, seed=5, feynman_kac=False)
    assert cert.timeout[0] == 0 and cert.verdict(tol)[0] == "holds", (str(cert), tol)
    assert cert.cost_stderr[0] < 0.2, str(cert)  # no heavy tail
    wrong = dataclasses.replace(fine, levels=fine.levels + 1.0)
    bad = fn.certify(wrong, x0, n_paths=400, dt=0.0025, seed=5, feynman_kac=False)
    assert bad.verdict(tol)[0] == "fails", str(bad)
    with pytest.raises(fn.ProblemError, match="feynman_kac"):
        fn.feynman_kac(fine, x0[0])


# -- bad input -----------------------------------------------------------------------
def test_bad_horizons_and_steps():
    world = fn.World(fn.box((0, 0), (1, 1)), {}, {"g": fn.disc((0.8, 0.8), 0.1)})
    for T_bad in (0.0, -1.0, float("nan"), "soon"):
        with pytest.raises(fn.ProblemError, match="horizon"):
            fn.NavigationProblem(world, horizon=T_bad, terminal_cost=1.0)
    with pytest.raises(fn.ProblemError, match="terminal_cost"):
        fn.NavigationProblem(world, horizon=1.0)
    with pytest.raises(fn.ProblemError, match="terminal_cost"):
        fn.NavigationProblem(world, terminal_cost=1.0)
    prob = fn.NavigationProblem(world, horizon=1.0, terminal_cost=1.0)
    for dt in (0.0, -0.1, 1.0, 2.0, float("nan")):
        with pytest.raises(fn.ProblemError, match="dt="):
            fn.solve(prob, h=0.2, dt=dt)
    with pytest.raises(fn.ProblemError, match="GiB"):
        fn.solve(prob, h=0.1, dt=1e-3, max_bytes=10_000)
    with pytest.raises(fn.ProblemError, match="horizon"):
        fn.solve(fn.NavigationProblem(world), h=0.2, dt=0.1)


def test_bad_trajectories_and_starts():
    world = fn.World(fn.box((0, 0), (2, 1)), {}, {"g": fn.disc((1.8, 0.5), 0.1)})
    for path, what in ((lambda t: (1.0,), "returned"), (lambda t: (np.nan, 0.5), "returned"),
                       (lambda t: 1 / 0, "raised")):
        with pytest.raises(fn.ProblemError, match=what):
            fn.NavigationProblem(world, horizon=1.0, terminal_cost=1.0,
                                 moving={"p": fn.moving(fn.disc((0, 0), 0.2), path)})
    with pytest.raises(fn.ProblemError, match="already has a part"):
        fn.NavigationProblem(world, horizon=1.0, terminal_cost=1.0,
                             moving={"g": fn.moving(fn.disc((0, 0), 0.2), lambda t: (0.5, 0.5))})
    sitter = fn.moving(fn.disc((0, 0), 0.3), lambda t: (1.8, 0.5))  # sits on the goal
    prob = fn.NavigationProblem(world, horizon=1.0, terminal_cost=1.0, moving={"p": sitter})
    with pytest.raises(fn.ProblemError, match="cover every goal"):
        fn.solve(prob, h=0.1, dt=0.1)
    walker = fn.moving(fn.disc((0, 0), 0.2), lambda t: (0.5 + t, 0.5))
    prob = fn.NavigationProblem(world, horizon=1.0, terminal_cost=1.0, moving={"p": walker})
    f = fn.solve(prob, h=0.1, dt=0.1)
    with pytest.raises(fn.ProblemError, match="not in the free space"):
        f.simulate([0.5, 0.5], 0.0, 10)
    with pytest.raises(fn.ProblemError, match=r"t=.* must be in"):
        f.value([0.2, 0.2], 1.5)


def test_save_and_load(tmp_path):
    """A saved horizon field answers the same V, ∇V and u* at any (x, t); what was a
    callable (the moving part, a callable terminal cost) is named when needed."""
    prob = crossing()
    f = fn.solve(prob, h=0.1, dt=0.05)
    path = f.save(tmp_path / "crossing.npz")
    with pytest.warns(fn.FemnavWarning, match="moving parts person"):
        f.save(tmp_path / "again.npz")
    g = fn.load_field(path)
    assert isinstance(g, fn.fem.TimeField)
    for t in (0.0, 0.37, 1.5):
        np.testing.assert_array_equal(g.value(X * [3, 1], t), f.value(X * [3, 1], t))
        np.testing.assert_array_equal(g.control(X * [3, 1], t), f.control(X * [3, 1], t))
    sq = fn.solve(square_problem(), h=0.2, dt=0.1)
    h = fn.load_field(sq.save(tmp_path / "square.npz"))
    with pytest.raises(fn.FemnavError, match="terminal cost"):
        h.simulate([0.5, 0.5], 0.45, 5)
    with pytest.raises(fn.ProblemError, match="npz"):
        f.save(tmp_path / "crossing.vtu")


def test_3d_moving_solid_feynman_kac():
    """A 3D moving part (a ball carried across a box toward the start): Ψ(x0, 0) of the
    solve against the Monte Carlo mean over the passive process, which meets the ball
    where it is at each time, within 3 SE + |Ψ_h − Ψ_2h|; a solve without the ball
    fails the same check. Inside the ball at time t, V is the ball's cost."""
    import femnav.geometry as g3

    world = g3.World3D(g3.box3((0, 0, 0), (2, 1, 1)), {},
                       {"dock": g3.ball((1.75, 0.5, 0.5), 0.2)})
    ball = fn.moving(g3.ball((0, 0, 0), 0.25), path=lambda t: (1.5 - 1.0 * t, 0.5, 0.5))
    costs = {"dock": 0.0, "wall": 4.0, "ball": 4.0}
    prob = fn.NavigationProblem(world, sigma=0.4, lam=0.8, horizon=1.0, terminal_cost=4.0,
                                costs=costs, moving={"ball": ball})
    fine, coarse = fn.solve(prob, h=0.1, dt=0.02), fn.solve(prob, h=0.2, dt=0.04)
    assert float(fine.value(np.array([1.0, 0.5, 0.5]), 0.5)) == pytest.approx(4.0)
    x0 = np.array([0.7, 0.5, 0.5])
    psi = float(fine.desirability(x0, 0.0))
    disc = abs(psi - float(coarse.desirability(x0, 0.0)))
    mc, se = fine.feynman_kac(x0, 0.0, n_paths=2000, dt=0.002, seed=3)
    assert abs(mc - psi) <= 3 * se + disc, (mc, se, psi, disc)
    blind = fn.solve(fn.NavigationProblem(world, sigma=0.4, lam=0.8, horizon=1.0,
                                          terminal_cost=4.0, costs={"dock": 0.0, "wall": 4.0}),
                     h=0.1, dt=0.02)
    assert abs(mc - float(blind.desirability(x0, 0.0))) > 3 * se + disc


def test_moving_part_dimension_must_match_the_world():
    import femnav.geometry as g3

    world = g3.World3D(g3.box3((0, 0, 0), (2, 1, 1)), {}, {"dock": g3.ball((1.75, 0.5, 0.5), 0.2)})
    with pytest.raises(fn.ProblemError, match=r"2D part \(a Shape\) in a 3D world: use a Solid"):
        fn.NavigationProblem(world, sigma=0.4, lam=0.8, horizon=1.0, terminal_cost=4.0,
                             moving={"p": fn.moving(fn.disc((0, 0), 0.2), path=lambda t: (t, 0.5))})
    m3 = fn.moving(g3.ball((0, 0, 0), 0.2), path=lambda t: (t, 0.5))  # 2 numbers for a 3D part
    with pytest.raises(fn.ProblemError, match=r"expected finite \(x, y, z\) or \(x, y, z, theta\)"):
        fn.NavigationProblem(world, sigma=0.4, lam=0.8, horizon=1.0, terminal_cost=4.0,
                             moving={"p": m3})
