"""MPPI (femnav.baselines.mppi_rollouts): the facts ex09 relies on, at test size."""

import numpy as np
import pytest

import femnav as fn
from femnav.baselines import mppi_rollouts, straight_line_cost

WORLD = fn.World(fn.box((0, 0), (10, 10)),
                 obstacles={"west": fn.rectangle((3, 4), (6.5, 6)), "east": fn.rectangle((8, 4), (11, 6))},
                 goals={"dock": fn.disc((9, 9), 0.5)})
COSTS = {"goal": 0.0, "obstacle": 20.0, "wall": 20.0}


@pytest.fixture(scope="module")
def field():
    problem = fn.NavigationProblem(WORLD, sigma=2.0, lam=1.0, alpha=0.5, costs=COSTS)
    return fn.solve(problem, h=0.25)


def test_u_star_at_the_same_rate_matches_simulate(field):
    """policy='optimal' is the same robot as field.simulate: same mean cost within 3 SE
    (and the bias of holding u* over a control step, measured small at 0.005)."""
    x0 = (2.0, 8.0)  # open side: no wall layer on the way
    m = mppi_rollouts(field, x0, policy="optimal", n_episodes=400, control_dt=0.005, t_max=30,
                      seed=2).rollouts
    r = field.simulate(x0, n_paths=400, seed=3)
    assert m.success > 0.95 and r.success > 0.95
    assert abs(m.mean_cost - r.mean_cost) <= 3 * np.hypot(m.cost_stderr, r.cost_stderr) + 0.3


def test_straight_line_mppi_presses_into_the_obstacle_and_v_gets_round_it(field):
    """The goal is behind the west block: a short-horizon MPPI with the straight-line
    cost-to-go collides with it; the same MPPI with V as terminal cost reaches the goal."""
    x0 = (5.0, 2.5)
    V0 = float(field.value(x0))
    line = straight_line_cost((9, 9), V0 / np.hypot(4, 6.5))
    kw = dict(horizon=4, n_samples=128, n_episodes=8, control_dt=0.005, t_max=15, seed=1)
    with_v = mppi_rollouts(field, x0, terminal="value", **kw).rollouts
    alone = mppi_rollouts(field, x0, terminal=line, **kw).rollouts
    assert alone.success <= 0.25, alone  # measured 0 of 8
    assert with_v.success >= 0.5 and with_v.success > alone.success + 0.25, with_v


def test_bad_arguments(field):
    with pytest.raises(fn.ProblemError, match="policy"):
        mppi_rollouts(field, (1, 1), policy="greedy")
    with pytest.raises(fn.ProblemError, match="terminal"):
        mppi_rollouts(field, (1, 1), terminal="distance")
    with pytest.raises(fn.GeometryError, match="free space"):
        mppi_rollouts(field, (4, 5))  # inside the west block
    with pytest.raises(fn.FemnavError, match="horizon"):
        mppi_rollouts(field, (1, 1), horizon=0)
