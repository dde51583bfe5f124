"""NavigationProblem.with_costs: a validated copy with some costs (and fields) changed."""

import numpy as np
import pytest

import femnav as fn

WORLD = fn.World(fn.box((0, 0), (4, 2)), obstacles={"crate": fn.disc((2, 1), 0.4)},
                 goals={"a": fn.disc((3.5, 1.5), 0.2), "b": fn.disc((0.5, 0.5), 0.2)})


def test_with_costs_is_the_problem_with_those_costs():
    p = fn.NavigationProblem(WORLD, sigma=0.8, lam=0.5, costs={"wall": 10.0, "b": 3.0})
    q = p.with_costs({"a": 1.0, "b": 0.5}, alpha=0.2)
    assert p.costs == {"wall": 10.0, "b": 3.0}  # the original is unchanged
    assert q.costs == {"wall": 10.0, "b": 0.5, "a": 1.0} and q.alpha == 0.2 and q.lam == 0.5
    fresh = fn.NavigationProblem(WORLD, sigma=0.8, lam=0.5, alpha=0.2,
                                 costs={"wall": 10.0, "a": 1.0, "b": 0.5})
    m = fn.mesh_world(WORLD, 0.3)
    np.testing.assert_array_equal(fn.solve(q, mesh=m).V, fn.solve(fresh, mesh=m).V)


def test_with_costs_validates():
    p = fn.NavigationProblem(WORLD)
    with pytest.raises(fn.ProblemError, match="no part of the world"):
        p.with_costs({"c": 1.0})
    with pytest.raises(fn.ProblemError, match="lamb"):
        p.with_costs(lamb=1.0)
    with pytest.raises(fn.ProblemError, match="mapping"):
        p.with_costs([("a", 1.0)])
    with pytest.raises(fn.ProblemError, match="lam"):
        p.with_costs(lam=-1.0)
