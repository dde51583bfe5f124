"""Discrete maximum principle in 2D: femnav's P1 matrix is checked after assembly
(``info["m_matrix"]``) and, for Laplace, every nodal V lies between the boundary costs."""

import warnings

import numpy as np

import femnav as fn


def test_two_hundred_overlapping_discs():
    rng = np.random.default_rng(0)
    c = rng.uniform(0.5, 3.5, (200, 2))
    world = fn.World(fn.box((0, 0), (4, 4)),
                     obstacles={f"d{i}": fn.disc(tuple(p), 0.05) for i, p in enumerate(c)},
                     goals={"goal": fn.disc((3.8, 3.8), 0.1)})
    costs = {"goal": 0.0, "obstacle": 20.0, "wall": 15.0}
    problem = fn.NavigationProblem(world, sigma=1.0, lam=1.0, costs=costs)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        field = fn.solve(problem, h=0.1)
    # 2D meshes femnav makes are Delaunay in the Σ⁻¹ metric (flipped after the boundary
    # vertices are put on the curves): an M-matrix, no warning, V within the costs
    assert field.info["m_matrix"] is True
    assert not any("maximum principle is not guaranteed" in str(w.message) for w in caught)
    assert field.V.min() >= -1e-9 and field.V.max() <= 20.0 + 1e-9


def test_warning_where_the_matrix_is_not_an_m_matrix():
    """3D tetrahedra are not Delaunay-monotone: the record says so and a warning is given."""
    import femnav.geometry as g3

    world = g3.World3D(g3.box3((0, 0, 0), (2, 2, 2)), goals={"g": g3.ball((1.5, 1.5, 1.5), 0.2)})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        field = fn.solve(fn.NavigationProblem(world), h=0.3)
    assert field.info["m_matrix"] is False
    assert any("maximum principle is not guaranteed" in str(w.message) for w in caught)
