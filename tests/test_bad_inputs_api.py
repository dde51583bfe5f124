"""Bad input at the front door is a clear ValueError (a FemnavError naming the argument),
never a raw exception or a hang: the cases an independent check found."""

from __future__ import annotations

import numpy as np
import pytest

import femnav as fn
from femnav.baselines import mppi_rollouts


@pytest.fixture(scope="module")
def problem():
    world = fn.World(domain=fn.box((0, 0), (4, 4)), goals={"g": fn.disc((3.5, 3.5), 0.3)})
    return fn.NavigationProblem(world, sigma=1.0, lam=1.0, costs={"g": 0.0, "wall": 5.0})


@pytest.fixture(scope="module")
def field(problem):
    return fn.solve(problem, 0.4)


CASES = {
    "solve(world)": (lambda pr, f: fn.solve(pr.world, 0.5), "must be a femnav.NavigationProblem"),
    "h=-1": (lambda pr, f: fn.solve(pr, -1), r"h=-1 must be a finite number > 0"),
    "order=3": (lambda pr, f: fn.solve(pr, 0.5, order=3), "order=3 must be 1 or 2"),
    "a C-space keyword on a World": (lambda pr, f: fn.solve(pr, 0.5, n_theta=4),
                                     "n_theta.*belongs to cspace"),
    "unknown adapt key": (lambda pr, f: fn.solve(pr, 0.5, adapt={"tol": 0.1, "bogus": 1}),
                          "adapt: unknown key 'bogus'"),
    "adapt without tol": (lambda pr, f: fn.solve(pr, 0.5, adapt={"norm": "max"}), "at least 'tol'"),
    "SolverOptions(tol=-1)": (lambda pr, f: fn.SolverOptions(tol=-1), "tol=-1 must be > 0"),
    "SolverOptions(solver='lu')": (lambda pr, f: fn.SolverOptions(solver="lu"), "solver='lu'"),
    "options and keywords": (lambda pr, f: fn.solve(pr, 0.5, options=fn.SolverOptions(), tol=1e-9),
                             "either as options= or as keywords"),
    "options not SolverOptions": (lambda pr, f: fn.solve(pr, 0.5, options={"tol": 1e-9}),
                                  "must be a femnav.SolverOptions"),
    "solve_basis(parts=5)": (lambda pr, f: fn.solve_basis(pr, 0.5, parts=5),
                             "must be a list of part names"),
    "from_dynamics(q='abc')": (lambda pr, f: fn.NavigationProblem.from_dynamics(pr.world, q="abc"),
                               "q='abc' is not a number"),
    "G that raises": (lambda pr, f: f.with_control_matrix(lambda x: 1 / 0).control([1.0, 1.0]),
                      "G raised ZeroDivisionError"),
    "MPPI control_dt=1e-7": (lambda pr, f: mppi_rollouts(f, [1, 1], n_episodes=2, control_dt=1e-7),
                             "more than max_steps"),
    "MPPI terminal raises": (lambda pr, f: mppi_rollouts(f, [1, 1], n_episodes=2, n_samples=8,
                                                         terminal=lambda x: 1 / 0),
                             "terminal raised ZeroDivisionError"),
    "MPPI terminal NaN": (lambda pr, f: mppi_rollouts(f, [1, 1], n_episodes=2, n_samples=8,
                                                      terminal=lambda x: np.full(len(x), np.nan)),
                          "finite costs"),
    "simulate a problem without a policy": (lambda pr, f: fn.simulate(pr, [1.0, 1.0]),
                                            "has no u\\*"),
    "certify a problem": (lambda pr, f: fn.certify(pr, [1.0, 1.0]), "must be a femnav field"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_input_is_a_value_error_naming_the_argument(case, problem, field):
    call, message = CASES[case]
    with pytest.raises(fn.FemnavError, match=message) as info:
        call(problem, field)
    assert isinstance(info.value, ValueError), type(info.value).__mro__


def test_runtime_failures_are_not_value_errors():
    """MeshError and SolverError stay for runtime failures; a mesher's bad argument is
    both a MeshError (as before) and a ValueError."""
    assert not issubclass(fn.SolverError, ValueError)
    assert not issubclass(fn.MeshError, ValueError)
    from femnav.errors import MeshOptionError

    with pytest.raises(MeshOptionError) as info:
        fn.mesh_world(fn.World(domain=fn.box((0, 0), (1, 1)), goals={"g": fn.disc((.5, .5), .1)}),
                      -0.1)
    assert isinstance(info.value, ValueError) and isinstance(info.value, fn.MeshError)


def test_old_option_keywords_warn_with_the_new_spelling(problem):
    with pytest.warns(fn.FemnavDeprecationWarning, match=r"options=fn.SolverOptions\(tol=1e-09\)"):
        old = fn.solve(problem, 0.5, tol=1e-9)
    new = fn.solve(problem, 0.5, options=fn.SolverOptions(tol=1e-9))
    np.testing.assert_array_equal(old.V, new.V)
