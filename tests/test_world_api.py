"""One world API across 2D and 3D: ``fn.World`` takes shapes or solids, the same
method names on both, one point-in-polygon test, one cylinder convention."""

import pickle
from dataclasses import replace

import numpy as np
import pytest

import femnav as fn
from femnav.geometry import inside_contours, points_in_polygons

A, B = 0.5, 1.0  # spherical shell a < r < b: goal ball in a ball domain


def _shell_exact(r):
    """Laplace on the shell, Ψ(a) = 1, Ψ(b) = e^{-1}: Ψ = c0 + c1 / r."""
    ga, gb = 1.0, np.exp(-1.0)
    c1 = (ga - gb) / (1 / A - 1 / B)
    return ga - c1 / A + c1 / r


def test_world_with_solids_is_a_world3d_and_solves_to_the_exact_shell():
    world = fn.World(domain=fn.ball((0, 0, 0), B), goals={"goal": fn.ball((0, 0, 0), A)})
    assert isinstance(world, fn.World3D) and world.dim == 3
    problem = fn.NavigationProblem(world, sigma=1.0, lam=1.0, costs={"goal": 0.0, "wall": 1.0})
    field = fn.solve(problem, h=0.15)
    rng = np.random.default_rng(0)
    u = rng.normal(size=(200, 3))
    r = rng.uniform(0.6, 0.9, 200)
    x = u / np.linalg.norm(u, axis=1, keepdims=True) * r[:, None]
    err = np.abs(field.desirability(x) - _shell_exact(r))
    assert err.max() < 0.02, err.max()  # P1 at h = 0.15: O(h²) of Ψ's range 0.63
    # positional arguments dispatch too; 2D shapes still make a World
    w2 = fn.World(fn.ball((0, 0, 0), B), {}, {"goal": fn.ball((0, 0, 0), A)})
    assert isinstance(w2, fn.World3D)
    assert type(fn.corridor_world()) is fn.World


def test_world_with_a_wrong_domain_names_both_worlds():
    with pytest.raises(fn.GeometryError, match="World3D"):
        fn.World(domain="room", goals={"g": fn.disc((0, 0), 1.0)})
    with pytest.raises(fn.GeometryError, match="Solid for a World3D"):
        fn.World3D(domain=fn.box((0, 0), (1, 1)), goals={"g": fn.ball((0, 0, 0), 1.0)})


def test_worlds_copy_and_pickle():
    w = fn.corridor_world()
    w2 = replace(w, obstacles={})
    assert type(w2) is fn.World and w2.obstacles == {}
    assert pickle.loads(pickle.dumps(w)).part_names == w.part_names


def test_same_method_names_in_2d_and_3d_and_old_aliases():
    w2 = fn.corridor_world()
    w3 = fn.World(fn.box3((0, 0, 0), (2, 2, 2)),
                  obstacles={"post": fn.cylinder((1, 1, 0), (1, 1, 1.5), 0.3)},
                  goals={"g": fn.ball((1.7, 1.7, 1.7), 0.2)})
    for w, h in ((w2, 0.1), (w3, 0.1)):
        regions = w.regions(h)
        assert len(regions) == 4
        old = w.sections(h) if w.dim == 2 else w.solids(h)
        measure = (lambda r: r.area()) if w.dim == 2 else (lambda r: r.volume())
        assert [measure(r) for r in regions] == [measure(r) for r in old]
        assert measure(w.free_space(h)) > 0 and w.validate()
    # free volume of the 3D world: box − cylinder − goal ball (faceted: within 1 %)
    exact = 8 - np.pi * 0.3**2 * 1.5 - 4 / 3 * np.pi * 0.2**3
    assert abs(w3.regions(0.02)[3].volume() - exact) < 0.01 * exact


def test_part_at_precedence_is_the_same_in_2d_and_3d():
    """Goals beat obstacles beat the wall; −1 is free space."""
    w2 = fn.World(fn.box((0, 0), (4, 4)),
                  obstacles={"o": fn.rectangle((1, 1), (3, 3))},
                  goals={"g": fn.disc((3, 3), 0.5)})  # a quarter in the obstacle
    x2 = np.array([[2.8, 2.8], [1.2, 1.2], [0.5, 0.5], [5, 5], [3.2, 3.2]])
    assert w2.part_at(x2).tolist() == [2, 1, -1, 0, 2]
    assert w2.part_at(x2, segment_length=0.01).tolist() == [2, 1, -1, 0, 2]
    w3 = fn.World(fn.box3((0, 0, 0), (4, 4, 4)),
                  obstacles={"o": fn.box3((1, 1, 1), (3, 3, 3))},
                  goals={"g": fn.ball((3, 3, 3), 0.6)})
    x3 = np.array([[2.8, 2.8, 2.8], [1.2, 1.2, 1.2], [0.5, 0.5, 0.5], [5, 5, 5], [3.2, 3.2, 3.2]])
    assert w3.part_at(x3).tolist() == [2, 1, -1, 0, 2]
    with pytest.raises(fn.GeometryError, match="shape"):
        w3.part_at(np.zeros((2, 2)))


def test_point_in_polygon_is_exact_on_a_disc_and_a_square_with_a_hole():
    rng = np.random.default_rng(3)
    x = rng.uniform(-2, 2, (5000, 2))
    th = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    circle = np.c_[np.cos(th), np.sin(th)]
    r = np.linalg.norm(x, axis=1)
    got = inside_contours(x, [circle])
    sure = np.abs(r - 1) > 1e-3  # chords of the 400-gon are within 3.1e-5 of the circle
    assert np.array_equal(got[sure], (r < 1)[sure])
    frame = [np.array([[-1.5, -1.5], [1.5, -1.5], [1.5, 1.5], [-1.5, 1.5]]), 0.5 * circle]
    got = inside_contours(x, frame)
    box = np.all(np.abs(x) < 1.5, axis=1)
    sure = np.abs(r - 0.5) > 1e-3
    assert np.array_equal(got[sure], (box & (r > 0.5))[sure])
    # the batched kernel: one region per row
    a = np.stack([circle, 2 * circle])
    b = np.roll(a, -1, axis=1)
    pts = np.broadcast_to(np.array([[1.5, 0.0]]), (2, 1, 2))
    assert points_in_polygons(pts, a, b)[:, 0].tolist() == [False, True]


def test_cylinder_takes_the_capsule_convention_and_the_old_call():
    new = fn.cylinder((1, 2, 0), (1, 2, 3), 0.5)
    old = fn.cylinder((1, 2, 0), 0.5, 3)
    kw = fn.cylinder((1, 2, 0), radius=0.5, height=3.0)
    assert new.args == old.args == kw.args
    tilted = fn.cylinder((0, 0, 0), (1, 1, 1), 0.2)
    axis = np.ones(3) / np.sqrt(3)
    ref = fn.cylinder((0, 0, 0), 0.2, np.sqrt(3), axis=axis)
    assert fn.cylinder((0, 0, 0), 0.2, np.sqrt(3), axis).args[0] == ref.args[0]
    np.testing.assert_allclose(tilted.args[0].matrix, ref.args[0].matrix, atol=1e-15)
    x = np.array([[0.5, 0.5, 0.5], [0.5, 0.5, 0.8], [1.0, 1.0, 1.05]])
    assert tilted.contains(x).tolist() == [True, False, False]
    cap = fn.capsule((0, 0, 0), (1, 1, 1), 0.2)
    assert cap.contains(x).tolist() == [True, False, True]
    assert abs(new.volume(0.01) - np.pi * 0.25 * 3) < 0.01 * np.pi * 0.25 * 3
    with pytest.raises(fn.GeometryError, match="radius"):
        fn.cylinder((0, 0, 0), (0, 0, 1))
    with pytest.raises(fn.GeometryError, match="p1"):
        fn.cylinder((0, 0, 0), (0, 0, 0), 1.0)


@pytest.mark.parametrize("h", [np.float32(0.5), np.float64(0.5), 0.5, 1])
def test_mesh_sizes_accept_numpy_scalars(h):
    wm = fn.mesh_world(fn.corridor_world(), h)
    assert wm.mesh.nelements > 0


@pytest.mark.parametrize("bad,match", [(0.0, "h=0.0"), (float("nan"), "h=nan"), ("x", "h='x'"),
                                       (-1, "h=-1")])
def test_bad_mesh_sizes_name_h(bad, match):
    with pytest.raises(fn.MeshError, match=match):
        fn.mesh_world(fn.corridor_world(), bad)
    with pytest.raises(fn.MeshError, match=match):
        fn.mesh_world3d(fn.World(fn.box3((0, 0, 0), (1, 1, 1)),
                                 goals={"g": fn.ball((0.5, 0.5, 0.5), 0.2)}), bad)


def test_mesh_world_validates_sigma():
    with pytest.raises(fn.MeshError, match="sigma.*positive definite"):
        fn.mesh_world(fn.corridor_world(), 1.0, sigma=[[1.0, 2.0], [2.0, 1.0]])
    with pytest.raises(fn.MeshError, match=r"sigma.*\(2, 2\)"):
        fn.mesh_world(fn.corridor_world(), 1.0, sigma=np.eye(3))
    assert fn.mesh_world(fn.corridor_world(), 1.0, sigma=2.0).mesh.nelements > 0
