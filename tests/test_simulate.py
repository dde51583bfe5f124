"""Gradient-flow paths and stochastic rollouts against the theory (REFERENCES.md).

Time-step tolerances, measured by halving dt:

* Feynman–Kac on FK_WORLD (20 000 paths per point, SE ≤ 0.0025): with the
  Brownian-bridge exit test the estimate stayed within 0.005 of Ψ for every dt
  from 4e-3 to 5e-4; without it, Euler exits late and Ψ came out low by up to
  0.04 at dt = 4e-3 (0.015 at 5e-4).
* Certificate on CERT_WORLD (20 000 paths, SE 0.003): mean cost − V = 0.013,
  0.011, 0.006 at dt = 4e-3, 2e-3, 1e-3 (h = 0.04; 0.011, 0.007, 0.007 at
  h = 0.02): an O(dt) bias of the Euler closed loop, not of the mesh.
"""

import dataclasses

import numpy as np
import pytest

import femnav as fn
from femnav.io import (
    plot_field,
    plot_paths,
    plot_quiver,
    plot_rollouts,
    plot_streamlines,
)
from femnav import descend, feynman_kac, simulate
from femnav.fem import RolloutDomain

PSI_DT_TOL = 0.01  # stated time-step tolerance on Ψ at dt <= 4e-3 (measured < 0.005)
COST_DT_TOL = 0.02  # ... on the mean cost at dt = 4e-3 (measured 0.013 ± 0.003)

FK_WORLD = fn.World(fn.box((0, 0), (2, 2)), obstacles={"rock": fn.disc((0.9, 0.9), 0.3)},
                    goals={"goal": fn.disc((1.55, 1.55), 0.25)})
CERT_WORLD = fn.World(fn.box((0, 0), (2, 2)), obstacles={"rock": fn.disc((0.8, 0.8), 0.3)},
                      goals={"goal": fn.disc((1.4, 1.4), 0.3)})
CLUTTER = fn.World(
    fn.box((0, 0), (10, 10)),
    obstacles={"d1": fn.disc((2.5, 2.5), 0.8), "d2": fn.disc((7.0, 3.0), 1.0),
               "d3": fn.disc((3.0, 7.5), 0.7), "r1": fn.rectangle((4.5, 4.0), (5.5, 8.5)),
               "r2": fn.rectangle((6.5, 6.0), (9.0, 6.8)), "s1": fn.star((7.5, 8.6), 0.9, 0.4, 5)},
    goals={"dock": fn.disc((9.0, 9.2), 0.4)})


@pytest.fixture(scope="module")
def fk_field():
    problem = fn.NavigationProblem(FK_WORLD, sigma=1.0, lam=1.0, alpha=0.5,
                                   costs={"goal": 0.0, "obstacle": 1.0, "wall": 1.5})
    return fn.solve(problem, h=0.04, order=2)


@pytest.fixture(scope="module")
def cert_field():
    problem = fn.NavigationProblem(CERT_WORLD, sigma=0.25, lam=0.25, alpha=0.5,
                                   costs={"goal": 0.0, "obstacle": 1.0, "wall": 1.0})
    return fn.solve(problem, h=0.04)


@pytest.fixture(scope="module")
def clutter_field():
    problem = fn.NavigationProblem(CLUTTER, sigma=1.0, lam=1.0, alpha=0.0,
                                   costs={"goal": 0.0, "obstacle": 20.0, "wall": 20.0})
    return fn.solve(problem, h=0.15)


def test_feynman_kac_matches_desirability(fk_field):
    x0 = np.array([[0.4, 0.4], [1.5, 0.6], [1.1, 1.55]])
    psi = fk_field.desirability(x0)
    coarse = feynman_kac(fk_field, x0, n_paths=5000, dt=4e-3, seed=1)
    fine = feynman_kac(fk_field, x0, n_paths=5000, dt=2e-3, seed=2)
    for est in (coarse, fine):
        assert np.all(np.abs(est.psi - psi) <= 3 * est.stderr + PSI_DT_TOL), (est, psi)
    # the measured dt bias (halving dt) stays within the stated tolerance
    se = np.hypot(coarse.stderr, fine.stderr)
    assert np.all(np.abs(coarse.psi - fine.psi) <= 3 * se + PSI_DT_TOL)
    # the test can fail: plain Euler exits (no bridge) are late by more than the tolerance
    plain = feynman_kac(fk_field, x0[2], n_paths=5000, dt=4e-3, seed=1, bridge=False)
    assert psi[2] - plain.psi > 3 * plain.stderr + 0.5 * PSI_DT_TOL


def test_optimality_certificate(cert_field):
    """E[∫(q + ½u*ᵀRu*)dt + φ(X_τ)] = V(x0); a half-strength feedback costs more."""
    x0 = np.array([0.5, 1.2])
    V = cert_field.value(x0)
    opt = simulate(cert_field, x0, n_paths=4000, dt=4e-3, seed=2)
    assert opt.timeout == 0 and 0.5 < opt.success < 0.9  # a real trade-off goal/wall
    assert abs(opt.mean_cost - V) <= 3 * opt.cost_stderr + COST_DT_TOL, (opt, V)
    half = simulate(cert_field, x0, n_paths=4000, dt=4e-3, seed=3,
                    policy=lambda x: 0.5 * cert_field.control(x))
    gap = half.mean_cost - opt.mean_cost
    assert gap > 3 * np.hypot(half.cost_stderr, opt.cost_stderr) + COST_DT_TOL, (half, opt)
    # the cost splits into running and boundary parts; exits are classified by part
    assert np.allclose(opt.cost, opt.running_cost + opt.boundary_cost)
    goal = opt.outcome == "goal"
    assert np.all(opt.boundary_cost[goal] == 0) and np.all(opt.boundary_cost[~goal] == 1.0)


def test_descend_reaches_goal_from_200_random_starts(clutter_field):
    f = clutter_field
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 10, (600, 2))
    x = x[f.contains(x)][:200]
    assert len(x) == 200
    res = descend(f, x)
    assert [r.reason for r in res] == ["goal"] * 200
    assert {r.part for r in res} == {"dock"}
    for r in res:
        assert np.all(f.contains(r.path[:-1]))  # never left the free space on the way
        assert abs(np.linalg.norm(r.path[-1] - [9.0, 9.2]) - 0.4) < 0.02  # ends on the dock
        v = f.value(r.path[:-1])
        assert np.all(np.diff(v) <= 1e-9 * (1 + np.abs(v[:-1])))  # V decreases along it
    one = f.descend(x[0])
    assert one.reason == "goal" and one.path.shape[1] == 2
    assert np.isclose(one.length, np.linalg.norm(np.diff(one.path, axis=0), axis=1).sum())


def test_descend_reports_collision_stall_and_time(clutter_field):
    f = clutter_field
    x = np.array([[1.0, 1.0], [6.0, 2.0], [2.5, 4.0]])
    up = dataclasses.replace(f, V=-f.V)  # ascent: runs into obstacles and walls
    res = descend(up, x)
    assert [r.reason for r in res] == ["collision"] * 3
    assert all(r.part in CLUTTER.part_names and r.part != "dock" for r in res)
    flat = dataclasses.replace(f, V=np.zeros_like(f.V))
    assert descend(flat, x[0]).reason == "stall"
    short = descend(f, x[0], t_max=0.5)
    assert short.reason == "time" and short.length == pytest.approx(0.5, rel=0.05)
    inside_obstacle = descend(f, [2.5, 2.5])
    assert inside_obstacle.reason == "collision" and inside_obstacle.part == "d1"


def test_rollouts_with_a_policy_on_a_problem():
    """A classical-style policy on a bare problem: the world is meshed for the exit test."""
    problem = fn.NavigationProblem(FK_WORLD, sigma=0.5, lam=1.0, alpha=0.2,
                                   costs={"goal": 0.0, "rock": 3.0, "wall": 2.0})
    goal = np.array([1.55, 1.55])

    def policy(x):
        return 2.0 * (goal - x)

    dom = RolloutDomain.for_problem(problem, h=0.05)
    r = simulate(problem, [[0.3, 0.3], [1.6, 0.3]], n_paths=300, dt=2e-3, seed=0,
                 policy=policy, record=20, domain=dom)
    assert r.success.shape == (2,)
    assert np.allclose(r.success + r.collision + r.timeout, 1.0)
    assert len(r.paths) == 40 and all(p.shape[1] == 2 for p in r.paths)  # 20 per start
    assert np.allclose([p[0] for p in r.paths], np.repeat([[0.3, 0.3], [1.6, 0.3]], 20, axis=0))
    # every exit point lies on the boundary of the part it is attributed to
    names = np.array(r.part_names)[r.part]
    ex = r.exit_point
    on = {"goal": np.abs(np.linalg.norm(ex - goal, axis=1) - 0.25),
          "rock": np.abs(np.linalg.norm(ex - [0.9, 0.9], axis=1) - 0.3),
          "wall": np.minimum(np.abs(ex), np.abs(2 - ex)).min(axis=1)}
    for name, dist in on.items():
        sel = names == name
        assert np.all(dist[sel] < 0.05), name
    assert np.all(r.boundary_cost[names == "rock"] == 3.0)
    assert np.all(r.min_clearance >= 0) and np.all(r.length > 0)
    # cost is ∫(α + ½uᵀRu)dt + φ with R = λΣ⁻¹
    passive = simulate(problem, [0.3, 0.3], n_paths=200, controlled=False, domain=dom)
    assert np.allclose(passive.running_cost, 0.2 * passive.exit_time)
    coarse = fn.solve(problem, h=0.1)
    ax = plot_field(coarse, colorbar=False)
    assert plot_quiver(coarse, ax) is ax and plot_streamlines(coarse, ax, n=20) is ax
    assert plot_rollouts(r, ax) is ax and plot_paths(r, ax) is ax
    assert plot_paths(descend(coarse, [0.3, 0.3]), ax) is ax


def test_simulate_argument_errors(fk_field):
    problem = fk_field.problem
    with pytest.raises(fn.ProblemError, match="policy"):
        simulate(problem, [0.4, 0.4])
    with pytest.raises(fn.ProblemError, match="dt"):
        simulate(fk_field, [0.4, 0.4], dt=-1.0)
    with pytest.raises(fn.ProblemError, match="n_paths"):
        simulate(fk_field, [0.4, 0.4], n_paths=0)
    with pytest.raises(fn.GeometryError, match="x0"):  # points: as field.value
        simulate(fk_field, [0.4, 0.4, 0.4])
    with pytest.raises(fn.GeometryError, match="x0"):
        descend(fk_field, [[0.4, 0.4, 0.4]])
    for bad in (dict(n_paths=1.5), dict(seed=-1), dict(t_max=float("inf")),
                dict(policy="optimal")):
        with pytest.raises(fn.ProblemError, match=next(iter(bad))):
            simulate(fk_field, [0.4, 0.4], **bad)
    with pytest.raises(fn.ProblemError, match="speed"):
        descend(fk_field, [0.4, 0.4], speed=0.0)
    with pytest.raises(fn.ProblemError, match="policy returned shape"):
        simulate(fk_field, [0.4, 0.4], n_paths=5, policy=lambda x: x[:, :1])
    with pytest.raises(fn.ProblemError, match="field"):
        simulate("not a field", [0.4, 0.4])
    # starts outside the free space end at once, classified by the part they are in
    r = simulate(fk_field, [[0.9, 0.9], [1.55, 1.55], [5.0, 5.0]], n_paths=2)
    assert r.outcome.tolist() == ["collision"] * 2 + ["goal"] * 2 + ["collision"] * 2
    assert np.array(r.part_names)[r.part].tolist() == ["rock"] * 2 + ["goal"] * 2 + ["wall"] * 2
    assert np.all(r.exit_time == 0)


def test_descend_leaves_its_input_alone(clutter_field):
    x = np.array([[1.0, 1.0], [6.0, 2.0]])
    before = x.copy()
    descend(clutter_field, x)
    assert np.array_equal(x, before)
    assert descend(clutter_field, np.zeros((0, 2))) == []


def test_paths_and_rollouts_in_3d():
    """Dimension-agnostic paths on a tet mesh of a box (only the wall is meshed)."""
    import skfem

    from femnav.fem import NavigationField
    from femnav.geometry import World3D, ball, box3
    from femnav.mesh import WorldMesh

    world = World3D(box3((0, 0, 0), (1, 1, 1)), goals={"g": ball((0.8, 0.8, 0.8), 0.1)})
    problem = fn.NavigationProblem(world, sigma=0.1, lam=0.1, alpha=1.0)
    mesh = skfem.MeshTet.init_tensor(*(np.linspace(0, 1, 6),) * 3)
    mesh = mesh.with_boundaries({"wall": mesh.boundary_facets()})
    field = NavigationField(problem, WorldMesh(mesh, {"wall": "wall"}),
                            skfem.CellBasis(mesh, skfem.ElementTetP1()),
                            V=mesh.p[0].copy())  # V = x: the flow runs to the wall x = 0
    res = field.descend([0.5, 0.4, 0.3])
    assert res.reason == "collision" and res.part == "wall"
    assert np.allclose(res.path[-1], [0.0, 0.4, 0.3], atol=1e-3)
    r = simulate(field, [0.5, 0.5, 0.5], n_paths=200, seed=0, record=5)
    assert r.timeout == 0 and r.collision == 1.0 and r.paths[0].shape[1] == 3
    ex = r.exit_point
    assert np.all(np.minimum(ex, 1 - ex).min(axis=1) < 1e-3)  # on the box surface
    assert np.all(r.boundary_cost == 20.0)


def test_feynman_kac_counts_goal_paths_against_the_exact_hitting_probability():
    """Annulus a < |x| < b, passive Brownian paths: P(reach the goal disc first) =
    log(b/r) / log(b/a) exactly; n_goal is a binomial count of it, and Ψ = p + (1 − p) e^{−φ/λ}."""
    a, b, r, phi = 0.3, 1.5, 0.8, 3.0
    world = fn.World(fn.disc((0, 0), b), goals={"g": fn.disc((0, 0), a)})
    problem = fn.NavigationProblem(world, sigma=1.0, lam=1.0, alpha=0.0,
                                   costs={"goal": 0.0, "wall": phi})
    n = 4000
    est = feynman_kac(problem, (r, 0.0), n_paths=n, dt=1e-3, seed=3, h=0.05)
    p = np.log(b / r) / np.log(b / a)
    assert est.n_paths == n and est.meaningful
    assert abs(est.n_goal / n - p) <= 3 * np.sqrt(p * (1 - p) / n) + PSI_DT_TOL
    assert abs(est.psi - (p + (1 - p) * np.exp(-phi))) <= 3 * est.stderr + PSI_DT_TOL
    psi, se = est  # still unpacks as (psi, stderr)
    assert psi == est.psi and se == est.stderr


def test_feynman_kac_warns_when_no_path_reaches_the_goal():
    """A tiny far goal: passive paths end at the wall, the estimate's standard error
    is tiny and the estimate is far below Ψ; it must say so."""
    world = fn.World(fn.box((0, 0), (2, 2)), goals={"g": fn.disc((1.8, 1.8), 0.03)})
    field = fn.solve(fn.NavigationProblem(world, sigma=0.5, lam=1.0, alpha=0.0,
                                          costs={"goal": 0.0, "wall": 20.0}), h=0.05)
    x0 = np.array([0.2, 0.2])
    with pytest.warns(fn.FemnavWarning, match="not meaningful.*reached a goal"):
        est = feynman_kac(field, x0, n_paths=300, seed=0)
    assert est.n_goal < 10 and not est.meaningful
    # the reason for the warning: Ψ_h (all paths pay at least e^{-20} at the wall, and
    # the goal is reachable) lies many standard errors above the estimate
    assert field.desirability(x0) > est.psi + 10 * est.stderr
    with pytest.warns(fn.FemnavWarning, match="not meaningful"):
        cert = fn.certify(field, [x0, (1.6, 1.6)], n_paths=300, seed=1)
    assert not cert.psi_meaningful[0] and cert.psi_goal_paths[0] < 10
    assert cert.goal_paths.shape == (2,) and np.all(cert.goal_paths <= 300)
    assert "too few goal paths" in str(cert).splitlines()[1]


def test_certificate_without_exits_is_inconclusive(cert_field):
    """t_max far below the exit time: no mean cost to compare, so no verdict."""
    x0 = np.array([0.5, 1.2])
    with pytest.warns(fn.FemnavWarning, match="no verdict"):
        cert = fn.certify(cert_field, x0, n_paths=200, seed=0, t_max=1e-3,
                          feynman_kac=False)
    assert cert.timeout[0] > 0.9
    assert cert.verdict()[0].startswith("inconclusive")
    full = fn.certify(cert_field, x0, n_paths=2000, seed=0, dt=4e-3, feynman_kac=False)
    assert full.verdict(COST_DT_TOL)[0] == ("holds" if full.holds(COST_DT_TOL)[0] else "fails")


def test_control_matrix_returning_nan_is_an_error():
    w = fn.World(fn.box((0, 0), (4, 4)), goals={"g": fn.disc((3, 3), 0.3)})
    f = fn.solve(fn.NavigationProblem(w), h=0.4)
    bad = f.with_control_matrix(lambda x: np.full((len(x), 2, 2), np.nan))
    with pytest.raises(fn.ProblemError, match="non-finite"):
        bad.control([1.0, 1.0])
    with pytest.raises(fn.ProblemError, match="non-finite"):
        bad.simulate([1.0, 1.0], n_paths=3)


def test_record_keeps_the_first_paths_of_every_start():
    """``record=k`` keeps k paths of each start (a figure of several starts shows them
    all), listed start by start, each beginning at its start; ``record=True`` all."""
    world = fn.World(fn.box((0, 0), (4, 4)), goals={"g": fn.disc((3, 3), 0.3)})
    field = fn.solve(fn.NavigationProblem(world, sigma=0.5, lam=0.5), 0.25)
    starts = np.array([[0.5, 0.5], [0.5, 3.5], [3.5, 0.5]])
    r = simulate(field, starts, n_paths=6, seed=1, record=2)
    assert len(r.paths) == 6
    np.testing.assert_allclose([p[0] for p in r.paths], np.repeat(starts, 2, axis=0))
    full = simulate(field, starts, n_paths=6, seed=1, record=True)
    assert len(full.paths) == 18
    for k, p in zip((0, 1, 6, 7, 12, 13), r.paths):  # the same paths as in the full record
        np.testing.assert_allclose(p, full.paths[k])
