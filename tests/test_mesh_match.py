"""solve(problem, mesh=m) with a mesh of another world is an error that names the difference."""

import numpy as np
import pytest

import femnav as fn
import femnav.geometry as g3

BOX = fn.box((0, 0), (6, 4))
OBST = {"pillar": fn.disc((3, 2), 0.8), "r": fn.rectangle((4, 0), (4.5, 1.5))}
WORLD = fn.World(BOX, obstacles=OBST, goals={"dock": fn.disc((5.3, 3.3), 0.3)})
MESH = fn.mesh_world(WORLD, 0.2)


def test_same_world_solves():
    """The mesh of this world, or of an equal world built anew, is accepted and solved on as
    given: the field lives on that very mesh and each named part's nodes carry its cost."""
    twin = fn.World(fn.box((0, 0), (6, 4)),
                    obstacles={"pillar": fn.disc((3, 2), 0.8), "r": fn.rectangle((4, 0), (4.5, 1.5))},
                    goals={"dock": fn.disc((5.3, 3.3), 0.3)})
    costs = {"dock": 1.5, "pillar": 30.0, "r": 25.0, "wall": 20.0}
    for world in (WORLD, twin):
        field = fn.solve(fn.NavigationProblem(world, costs=costs), mesh=MESH)
        assert field.wmesh is MESH
        assert np.all(np.isfinite(field.V))
        for part in ("dock", "pillar"):  # (r touches the wall: their shared nodes are either's)
            nodes = np.unique(MESH.facets[:, MESH.mesh.boundaries[part]])
            assert len(nodes) > 5
            np.testing.assert_allclose(field.V[nodes], costs[part], err_msg=part)
        assert costs["dock"] <= field.V.min() and field.V.max() <= costs["pillar"]


@pytest.mark.parametrize("world, match", [
    (fn.World(BOX, obstacles=OBST, goals={"dock": fn.disc((5.0, 3.3), 0.3)}), "'dock'.*lie on it"),
    (fn.World(BOX, obstacles=OBST, goals={"dock": fn.disc((5.3, 3.3), 0.2)}), "'dock'"),
    (fn.World(BOX, obstacles={"pillar": OBST["pillar"]}, goals={"dock": fn.disc((5.3, 3.3), 0.3)}),
     r"parts \['r'\] that the world does not have"),
    (fn.World(BOX, obstacles={**OBST, "new": fn.disc((1, 1), 0.3)},
              goals={"dock": fn.disc((5.3, 3.3), 0.3)}), r"no boundary for the world's parts \['new'\]"),
])
def test_mesh_of_another_world_is_refused(world, match):
    with pytest.raises(fn.MeshError, match=match):
        fn.solve(fn.NavigationProblem(world), mesh=MESH)


def test_3d_moved_goal_refused():
    dom = g3.box3((0, 0, 0), (3, 2, 2))
    w = g3.World3D(dom, obstacles={"b": g3.ball((1.5, 1, 1), 0.4)},
                   goals={"g": g3.ball((2.5, 0.5, 1), 0.25)})
    wm = fn.mesh_world3d(w, 0.3)
    fn.solve(fn.NavigationProblem(w), mesh=wm)
    moved = g3.World3D(dom, obstacles={"b": g3.ball((1.5, 1, 1), 0.4)},
                       goals={"g": g3.ball((2.4, 1.5, 1), 0.25)})
    with pytest.raises(fn.MeshError, match="'g'"):
        fn.solve(fn.NavigationProblem(moved), mesh=wm)
