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
    m_ok = field.info["m_matrix"]
    warned = any("maximum principle is not guaranteed" in str(w.message) for w in caught)
    assert m_ok != warned  # the record and the warning agree
    if m_ok:
        assert field.V.min() >= -1e-9 and field.V.max() <= 20.0 + 1e-9
