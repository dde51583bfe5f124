"""The former spellings keep working for one release: each warns with its new spelling
(FemnavDeprecationWarning) and gives what the new spelling gives."""

from __future__ import annotations

import numpy as np
import pytest

import femnav as fn
import femnav.baselines
import femnav.cspace
import femnav.paths


@pytest.fixture(scope="module")
def grid_problem():
    world = fn.ImplicitWorld(bounds=[(-1, 1)] * 2,
                             obstacles={"ball": lambda X: np.linalg.norm(X, axis=1) - 0.3},
                             goals={"goal": lambda X: np.linalg.norm(X - 0.7, axis=1) - 0.2})
    return fn.NavigationProblem(world, sigma=1.0, lam=1.0,
                                costs={"goal": 0.0, "ball": 3.0, "wall": 3.0})


@pytest.fixture(scope="module")
def mesh_problem():
    world = fn.World(domain=fn.box((0, 0), (3, 3)), goals={"g": fn.disc((2.5, 2.5), 0.3)})
    return fn.NavigationProblem(world, sigma=1.0, lam=1.0, costs={"g": 0.0, "wall": 5.0})


def test_solve_implicit(grid_problem):
    with pytest.warns(fn.FemnavDeprecationWarning, match=r"fn\.solve\(problem, h"):
        old = fn.solve_implicit(grid_problem, 0.1, max_sweeps=6, tol=1e-10)
    new = fn.solve(grid_problem, 0.1, options=fn.SolverOptions(max_sweeps=6, tol=1e-10))
    np.testing.assert_array_equal(old.V, new.V)


def test_solve_grid(mesh_problem):
    with pytest.warns(fn.FemnavDeprecationWarning, match="scheme='fdm'"):
        old = femnav.baselines.solve_grid(mesh_problem, 0.1)
    new = fn.solve(mesh_problem, 0.1, scheme="fdm")
    np.testing.assert_array_equal(old.V, new.V)


def test_solve_cspace_and_its_aliases():
    from gripper import gripper_space

    space = gripper_space()
    params = dict(sigma=5.0, lam=0.1, alpha=0.02, costs={"goal": 0.0, "obstacle": 1.0, "wall": 1.0})
    with pytest.warns(fn.FemnavDeprecationWarning, match=r"fn\.NavigationProblem\(cspace"):
        old = fn.solve_cspace(space, h=0.4, n_theta=8, **params)
    new = fn.solve(fn.NavigationProblem(space, **params), 0.4, n_theta=8)
    np.testing.assert_array_equal(old.V, new.V)
    with pytest.warns(fn.FemnavDeprecationWarning, match="femnav.paths.Rollouts"):
        assert femnav.cspace.PoseRollouts is fn.Rollouts
    with pytest.warns(fn.FemnavDeprecationWarning, match="cspace.simulate"):
        assert femnav.cspace.rollout is femnav.cspace.simulate


def test_rollouts_and_result_alias(mesh_problem):
    f = fn.solve(mesh_problem, 0.3)
    with pytest.warns(fn.FemnavDeprecationWarning, match="simulate"):
        old = femnav.paths.rollouts(f, [[1.0, 1.0]], 20, seed=3)
    new = fn.simulate(f, [[1.0, 1.0]], 20, seed=3)
    np.testing.assert_array_equal(old.cost, new.cost)
    with pytest.warns(fn.FemnavDeprecationWarning, match="paths.Rollouts"):
        assert femnav.paths.RolloutResult is fn.Rollouts


def test_option_keywords_on_solve_basis(mesh_problem):
    with pytest.warns(fn.FemnavDeprecationWarning, match="options=fn.SolverOptions"):
        fn.solve_basis(mesh_problem, 0.4, tol=1e-9)


def test_femnav_itself_calls_no_deprecated_spelling(mesh_problem, recwarn):
    """The new spellings warn about nothing (the internals use them too)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", fn.FemnavDeprecationWarning)
        f = fn.solve(mesh_problem, 0.4, options=fn.SolverOptions.fast())
        fn.simulate(f, [1.0, 1.0], 10)
        fn.certify(f, [1.0, 1.0], 20, feynman_kac=False)
        fn.solve_basis(mesh_problem, 0.4).field(costs={"g": 1.0})
        fn.compare  # noqa: B018  (loads the baselines)
