"""The noise limit of the rollout steps near walls (``wall_noise``, femnav.paths._kernel).

The wall-step limit bounds the drift of a step (|f + G u| dt ≤ wall_step · d); the
noise limit bounds its noise across the nearest wall, √(nᵀΣn dt) ≤ wall_noise · d.
Without it a step of noise ≈ d jumps into a curved obstacle (or is stopped by the
Brownian bridge) from where u* does not repel like λ/d yet. The checks are
against the bound e^{−(φ−V)/λ} on the collision rate (the closed loop under u* is
the Doob transform of the passive paths by Ψ: P(collision) ≤ Ψ_b/Ψ(x₀)) and the
closed-loop cost against V, each within 3 standard errors.
"""

import numpy as np
import pytest
from test_implicit_closed_loop import ball_field_4d
from test_rollout_speed import agree, both

import femnav as fn

DISC_WORLD = fn.World(fn.box((-1, -1), (1, 1)), obstacles={"ball": fn.disc((0.1, 0.1), 0.3)},
                      goals={"goal": fn.disc((0.6, 0.6), 0.25)})
COSTS = {"goal": 0.0, "obstacle": 6.0, "wall": 6.0}


def bound_and_se(V, n, phi=6.0, lam=0.5):
    b = np.exp(-(phi - V) / lam)
    return b, np.sqrt(b * (1 - b) / n)


@pytest.fixture(scope="module")
def disc_fields():
    problem = fn.NavigationProblem(DISC_WORLD, sigma=0.5, lam=0.5, costs=COSTS)
    return fn.solve(problem, h=0.07), fn.solve(problem, h=0.07, order=2)


def test_compiled_and_numpy_steps_agree_with_the_noise_limit(disc_fields, monkeypatch):
    """The noise limit is in both step implementations: the same paths from one seed
    (the same random numbers in the same order), and it binds (more steps than
    without it)."""
    field = disc_fields[0]
    x0 = [(-0.3, 0.0), (0.1, -0.3)]  # 0.13 and 0.1 from the disc
    a, b = both(field, x0, monkeypatch, n_paths=40, seed=3, record=5)
    same = agree(a, b)
    for p, q, s in zip(a.paths, b.paths, same[np.r_[0:5, 40:45]]):
        if s:
            assert p.shape == q.shape and np.allclose(p, q, atol=1e-9)
    free = field.simulate(x0, n_paths=40, seed=3, record=5, wall_noise=None)
    steps = [len(p) for p in a.paths]
    assert sum(steps) > 1.2 * sum(len(p) for p in free.paths), steps


def test_mesh_disc_collisions_and_cost_with_the_noise_limit(disc_fields):
    """2D box with a costly disc, P1 h = 0.07, 8000 paths, default dt: collisions
    within e^{−(φ−V)/λ} + 3 SE, and the cost at dt/2 within 3 SE + |V_P1 − V_P2| + the
    dt bias |m(dt) − m(dt/2)| of V (the certificates' rule, tests/test_certificates.py).
    Measured: collisions 0.29 % (bound 0.35 % + 3 SE = 0.55 %), cost − V
    0.016 ± 0.020; without the noise limit 0.60 % and 0.086 ± 0.021 (both fail). With
    the oldest pinned dependencies (another mesh) cost − V was
    0.067 ± 0.020 at dt (3.3 SE): the dt bias term covers such a mesh."""
    field, fine = disc_fields
    x0 = np.array([-0.4, -0.4])
    V = float(field.value(x0))
    r = field.simulate(x0, n_paths=8000, seed=0)
    b, se = bound_and_se(V, 8000)
    coll = np.mean(r.outcome == "collision")
    assert coll <= b + 3 * se, (coll, b, se)
    half = field.simulate(x0, n_paths=8000, seed=1, dt=r.dt / 2)
    tol = (3 * half.cost_stderr + abs(V - float(fine.value(x0)))
           + abs(r.mean_cost - half.mean_cost))
    assert abs(half.mean_cost - V) <= tol, (half.mean_cost - V, tol)


def test_grid_ball_collisions_with_the_noise_limit():
    """4D box with a costly ball (a grid field, the numpy steps with the user's own
    distances), h = 1/6, 1500 paths: collisions within the bound + 3 SE
    (measured 0.6 % against 0.33 % + 3 SE = 0.77 %); without the noise limit
    2.5 % (and 0.9 % with wall_noise = 0.2)."""
    field = ball_field_4d()
    x0 = np.array([-0.4, -0.4, -0.1, 0.0])
    r = field.simulate(x0, n_paths=1500, seed=0)
    b, se = bound_and_se(float(field.value(x0)), 1500)
    coll = np.mean(r.outcome == "collision")
    assert coll <= b + 3 * se, (coll, b, se)


def test_wall_noise_is_validated():
    field = fn.solve(fn.NavigationProblem(DISC_WORLD, sigma=0.5, lam=0.5, costs=COSTS), h=0.25)
    for bad in (0.0, -1.0, np.nan):
        with pytest.raises(fn.FemnavError, match="wall_noise"):
            field.simulate((-0.4, -0.4), n_paths=2, wall_noise=bad)
