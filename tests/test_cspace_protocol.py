"""The C-space field answers NavigationField's protocol; its paths and rollouts are
femnav.paths' integrator and kernel on the exact C-space domain.

Checks against facts independent of the code under test: finite differences of V,
Ψ = exp(−V/λ), the exact polygon tests of CSpace, the inverse-Gaussian mean exit
time ``a/c`` of a drifted Brownian motion, the file read back by meshio."""

import dataclasses
import inspect

import numpy as np
import pytest

import femnav as fn
import femnav.cspace
from femnav.cspace import TWO_PI, CSpace, RigidRobot, solve_cspace
from femnav.fem import NavigationField
from femnav.paths import Descent, PathDomain, Rollouts
from conftest import require

NUT = fn.rectangle((-0.55, -0.55), (0.55, 0.55))
DOMAIN = ((-3.1, -3.03), (3.07, 3.1))


def gripper():
    return RigidRobot([fn.rectangle((-0.3, -1.05), (0.0, 1.05)),
                       fn.rectangle((0.0, 0.75), (1.2, 1.05)),
                       fn.rectangle((0.0, -1.05), (1.2, -0.75))],
                      grasp=fn.rectangle((0.0, -0.75), (1.2, 0.75)))


@pytest.fixture(scope="module")
def space():
    return CSpace(gripper(), DOMAIN, obstacles={"nut": NUT}, target="nut", ell=2.0)


@pytest.fixture(scope="module")
def field(space):
    return solve_cspace(space, h=0.3, n_theta=12, sigma=5.0, lam=0.1, alpha=0.02,
                        costs={"goal": 0.0, "obstacle": 1.0, "wall": 1.0})


def free_poses(space, n, seed):
    rng = np.random.default_rng(seed)
    b = space.bounds
    P = np.column_stack([rng.uniform(b[0], b[2], 6 * n), rng.uniform(b[1], b[3], 6 * n),
                         rng.uniform(-TWO_PI, 2 * TWO_PI, 6 * n)])
    return P[space.classify(P) == -1][:n]


def test_the_whole_navigation_field_protocol(field):
    for name in ("value", "gradient", "value_and_gradient", "desirability", "control",
                 "contains", "descend", "simulate", "save"):
        assert callable(getattr(field, name)), name
        assert callable(getattr(NavigationField, name)), name
    with pytest.deprecated_call(match="femnav.paths.Rollouts"):
        assert femnav.cspace.PoseRollouts is Rollouts
    with pytest.deprecated_call(match="CSpaceField.simulate"):
        field.rollout([0.0, 0.0, 0.0], n_paths=1, t_max=0.01)


def test_values_gradients_and_desirability(space, field):
    P = free_poses(space, 200, seed=1)
    v, g = field.value_and_gradient(P)
    assert np.array_equal(v, field.value(P)) and np.allclose(g, field.gradient(P))
    assert np.allclose(field.desirability(P), np.exp(-v / 0.1))
    one_v, one_g = field.value_and_gradient(P[0])
    assert np.isclose(one_v, v[0]) and np.allclose(one_g, g[0])
    # ∂V/∂θ (per radian, ℓ = 2) of the P1 interpolant against central differences
    eps = 1e-6
    fd = (field.value(P + [0, 0, eps]) - field.value(P - [0, 0, eps])) / (2 * eps)
    el = field.gradient(P, smooth=False)
    same = field.label(P + [0, 0, eps], True)[1] == field.label(P - [0, 0, eps], True)[1]
    near = np.abs(fd - el[:, 2]) < 1e-5 * (1 + np.abs(fd))
    assert near[same].mean() > 0.9  # poses away from cell faces (same labelling vertex)
    scaled = field.gradient(P, scaled=True, smooth=False)
    assert np.allclose(scaled[:, 2] * space.ell, el[:, 2])
    u = field.control(P)  # u* = −R⁻¹∇V, R = λΣ⁻¹ = 0.02 I in scaled units
    assert np.allclose(field.control(P, scaled=True), -g * [1, 1, 1 / space.ell] / 0.02)
    assert np.allclose(u[:, 2] * space.ell, field.control(P, scaled=True)[:, 2])


def test_contains_is_the_exact_free_space(space, field):
    rng = np.random.default_rng(2)
    b = space.bounds
    P = np.column_stack([rng.uniform(b[0] - 0.5, b[2] + 0.5, 3000),
                         rng.uniform(b[1] - 0.5, b[3] + 0.5, 3000), rng.uniform(-7, 7, 3000)])
    inside = field.contains(P)
    assert np.array_equal(inside, space.classify(P) == -1)
    assert inside.sum() > 500 and (~inside).sum() > 500
    assert field.contains(P[np.flatnonzero(inside)[0]]) is True


def test_descend_is_the_shared_integrator(space, field):
    P = free_poses(space, 20, seed=3)
    paths = field.descend(P)
    assert all(isinstance(p, Descent) for p in paths)
    for p in paths:
        assert np.allclose(space.to_scaled(p.poses, wrap=False), p.path)
        assert p.reason in ("goal", "stall", "time", "collision", "wall")
        v = field.value(p.poses)
        assert np.all(np.diff(v) < 0)  # every accepted step decreases V
        assert p.min_clearance == pytest.approx(np.min(space.clearance(p.poses)))
    goal = [p for p in paths if p.reason == "goal"]
    assert len(goal) >= 18 and all(space.in_goal(p.poses[-1]) for p in goal)
    inside_nut = field.descend([0.0, 0.0, 0.0])
    assert inside_nut.reason == "collision" and inside_nut.part == "nut"
    with pytest.raises(fn.GeometryError, match="poses"):
        field.descend([[0.0, 0.0]])


def test_simulate_is_the_shared_kernel(space, field):
    P = free_poses(space, 30, seed=4)
    r = field.simulate(P, n_paths=4, dt=2e-3, t_max=10.0, record=2)
    assert isinstance(r, Rollouts) and np.array_equal(r.x0, P) and r.success.shape == (30,)
    again = field.rollout(P, n_paths=4, dt=2e-3, t_max=10.0, record=2)  # seed=0 by default
    assert np.array_equal(r.outcome, again.outcome) and np.array_equal(r.exit_time,
                                                                       again.exit_time)
    assert set(r.outcome) <= {"goal", "collision", "wall", "timeout"}
    assert r.fraction("goal") > 0.5
    # exits checked against the exact polygon tests
    ex = space.from_scaled(r.exit_point)
    goal, hit = r.outcome == "goal", r.outcome == "collision"
    assert np.all(space.in_goal(ex[goal]))
    if hit.any():
        assert np.all(space.clearance(ex[hit]) < 1e-6)
    assert np.all(r.boundary_cost[goal] == 0) and np.all(r.boundary_cost[~goal & ~np.isnan(
        r.boundary_cost)] == 1.0)
    assert np.all(np.isnan(r.min_clearance))
    # the first two paths of every start, start by start
    kept = (np.arange(30)[:, None] * 4 + np.arange(2)).ravel()
    assert len(r.paths) == 60 and np.allclose([p[0] for p in r.paths],
                                              space.to_scaled(P[r.start[kept]], wrap=False))
    # a start in the nut ends at once as a collision; one pose gives float statistics
    one = field.simulate([0.0, 0.0, 0.3], n_paths=3)
    assert one.outcome.tolist() == ["collision"] * 3 and one.collision == 1.0
    assert np.all(one.exit_time == 0) and one.part_name.tolist() == ["nut"] * 3
    with pytest.raises(fn.ProblemError, match="n_paths"):
        field.simulate(P, n_paths=0)
    with pytest.raises(fn.GeometryError, match="poses"):
        field.simulate(np.zeros((2, 2)))


def test_rollouts_follow_the_drift():
    """Passive rollouts with a constant drift c along x from x0: the exit time at the
    wall a = 1.5 away has the inverse-Gaussian mean a / c (the old C-space rollout
    ignored the drift)."""
    world = fn.World(fn.box((0, 0), (2, 1)), goals={"g": fn.disc((0.15, 0.15), 0.1)})
    space = CSpace(RigidRobot([fn.rectangle((-0.1, -0.1), (0.1, 0.1))]), world)
    c, sigma = 4.0, 0.02  # upstream goal: the paths drift to the wall x = 2
    kw = dict(sigma=sigma, lam=0.1, costs={"g": 0.0, "wall": 1.0})
    f = solve_cspace(space, h=0.2, n_theta=6, **kw)  # V is not used by passive rollouts
    drifting = fn.NavigationProblem(space, drift=lambda z: np.tile([c, 0.0, 0.0], (len(z), 1)),
                                    **kw)
    f = dataclasses.replace(f, nav=dataclasses.replace(f.nav, problem=drifting))
    r = f.simulate([0.5, 0.5, 1.0], n_paths=400, controlled=False, t_max=5.0)
    assert r.outcome.tolist() == ["wall"] * 400
    assert np.all(r.exit_point[:, 0] > 1.99)
    se = np.std(r.exit_time) / np.sqrt(400)
    assert abs(r.mean_exit_time - 1.5 / c) <= 3 * se + 2e-3  # + the step: exits at its end
    back = f.simulate([1.5, 0.5, 1.0], n_paths=100, controlled=False, t_max=5.0)
    assert np.all(back.exit_point[:, 0] > 1.99)  # downstream from either side


def test_save_writes_the_scaled_extruded_mesh(field, tmp_path):
    meshio = require("meshio")
    out = tmp_path / "cspace.vtu"
    field.save(out)
    m = meshio.read(out)
    nav = field.nav
    assert len(m.points) == nav.mesh.nvertices
    assert np.allclose(m.points, nav.mesh.p.T)
    assert np.allclose(m.point_data["V"], nav.V[: nav.mesh.nvertices])
    assert m.points[:, 2].max() == pytest.approx(TWO_PI * field.cspace.ell)
    assert "poses" in inspect.getdoc(field.save) or "scaled" in inspect.getdoc(field.save)


def test_cspace_domain_is_a_path_domain(field):
    from femnav.cspace import CSpaceDomain

    assert isinstance(CSpaceDomain(field), PathDomain)
    assert isinstance(field.nav.rollout_domain, PathDomain)
