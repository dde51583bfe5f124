"""C-space fields in femnav's own file: save, load without the original shapes, identical queries.

The loaded field rebuilds its C-space from the stored polygons; its pose tests, values,
gradients, controls, descents and rollouts are compared with the original's (not with
numbers of the code under test)."""

import numpy as np
import pytest

import femnav as fn
from femnav.cspace import TWO_PI, CSpace, CSpaceField, RigidRobot, solve_cspace


def gripper():
    return RigidRobot([fn.rectangle((-0.3, -1.05), (0.0, 1.05)),
                       fn.rectangle((0.0, 0.75), (1.2, 1.05)),
                       fn.rectangle((0.0, -1.05), (1.2, -0.75))],
                      grasp=fn.rectangle((0.0, -0.75), (1.2, 0.75)))


def poses(space, n, seed):
    rng = np.random.default_rng(seed)
    b = space.bounds
    return np.column_stack([rng.uniform(b[0], b[2], n), rng.uniform(b[1], b[3], n),
                            rng.uniform(-TWO_PI, 2 * TWO_PI, n)])


def _same_queries(f, g, P):
    for q in ("value", "desirability", "gradient", "control", "contains", "label"):
        np.testing.assert_array_equal(getattr(g, q)(P), getattr(f, q)(P), err_msg=q)
    np.testing.assert_array_equal(g.cspace.classify(P), f.cspace.classify(P))
    np.testing.assert_array_equal(g.cspace.clearance(P[:200]), f.cspace.clearance(P[:200]))


def test_box_domain_round_trip(tmp_path):
    space = CSpace(gripper(), ((-3.1, -3.03), (3.07, 3.1)),
                   obstacles={"nut": fn.rectangle((-0.55, -0.55), (0.55, 0.55)),
                              "post": fn.disc((-2.0, 2.0), 0.4)},
                   target="nut", ell=2.0)
    f = solve_cspace(space, h=0.4, n_theta=10, sigma=5.0, lam=0.1, alpha=0.02,
                     costs={"grasp": 0.0, "nut": 1.0, "post": 2.0, "wall": 1.0})
    path = f.save(tmp_path / "c.npz")
    g = fn.load_field(path)
    assert isinstance(g, CSpaceField) and g.cspace is not space
    assert g.cspace.part_names == space.part_names and g.mesh.n_theta == 10
    np.testing.assert_array_equal(g.V, f.V)
    _same_queries(f, g, poses(space, 3000, seed=1))
    P0 = poses(space, 400, seed=2)
    P0 = P0[f.contains(P0)][:2]
    for a, b in zip(f.descend(P0), g.descend(P0)):
        np.testing.assert_allclose(b.path, a.path)
    r_f, r_g = f.simulate(P0[0], n_paths=6, seed=3), g.simulate(P0[0], n_paths=6, seed=3)
    np.testing.assert_array_equal(r_g.outcome, r_f.outcome)
    np.testing.assert_allclose(r_g.exit_time, r_f.exit_time)
    np.testing.assert_allclose(r_g.cost, r_f.cost)


def test_world_domain_round_trip(tmp_path):
    world = fn.World(fn.box((-3.0, -3.0), (3.0, 3.0)), obstacles={"pillar": fn.disc((1.8, 1.8), 0.5)},
                     goals={"bay": fn.disc((-2.2, -2.2), 0.4)})
    robot = RigidRobot([fn.rectangle((-0.4, -0.2), (0.4, 0.2))])
    space = CSpace(robot, world, obstacles={"crate": fn.rectangle((0.5, -1.5), (1.3, -0.7))})
    f = solve_cspace(space, h=0.4, n_theta=8, sigma=2.0, lam=0.3,
                     costs={"bay": 0.0, "pillar": 5.0, "crate": 5.0, "wall": 5.0})
    g = fn.load_field(f.save(tmp_path / "w.npz"))
    assert g.cspace.world is not None and g.cspace.world.part_names == world.part_names
    _same_queries(f, g, poses(space, 3000, seed=4))


def test_vtu_stays_the_extruded_mesh_and_bad_names(tmp_path):
    space = CSpace(gripper(), ((-3.1, -3.03), (3.07, 3.1)),
                   obstacles={"nut": fn.rectangle((-0.55, -0.55), (0.55, 0.55))}, target="nut")
    f = solve_cspace(space, h=0.6, n_theta=6, sigma=5.0, lam=0.1,
                     costs={"grasp": 0.0, "nut": 1.0, "wall": 1.0})
    g = fn.load_field(f.save(tmp_path / "c.vtu"))  # ParaView's file: the scaled extruded field
    z = f.cspace.to_scaled(poses(space, 200, seed=5))
    np.testing.assert_allclose(g.value(z), f.nav.value(z), rtol=0, atol=1e-12 * f.V.max())
    with pytest.raises(fn.FemnavError, match="extension|suffix|\\.npz"):
        f.save(tmp_path / "c.txt")


def test_from_values_refuses_a_wrong_length():
    space = CSpace(gripper(), ((-3.1, -3.03), (3.07, 3.1)),
                   obstacles={"nut": fn.rectangle((-0.55, -0.55), (0.55, 0.55))}, target="nut")
    f = solve_cspace(space, h=0.8, n_theta=4, sigma=5.0, lam=0.1,
                     costs={"grasp": 0.0, "nut": 1.0, "wall": 1.0})
    with pytest.raises(fn.ProblemError, match="reduced DOFs"):
        CSpaceField.from_values(f.mesh, f.problem, f.V[:-1])
