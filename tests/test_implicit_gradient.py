"""The grid field's gradient at and between nodes in a radially symmetric 4D world.

A costly 4-ball (φ = 6, radius 0.35) at the box centre inside the goal r ≥ 0.9
(ex13's noise and costs, h = 1/8): the exact ∇V points to the centre. The
multilinear ``−λ∇Ψ_h/Ψ_h`` is one-sided at a node (the cell floor(s) locates has
t = 0); the smooth gradient interpolates nodal central differences with Ψ-weights.
Measured (nodes / 20 000 random points, r from 0.35 + 2h to 0.9 − h): largest
direction error 0.88° / 1.85° (one-sided: 12.1° / 9.8°).
"""

from functools import lru_cache

import numpy as np

import femnav as fn

N_DIM, R_BALL, R_GOAL, H = 4, 0.35, 0.9, 0.125


@lru_cache(maxsize=None)
def centred_ball():
    world = fn.ImplicitWorld(
        bounds=[(-1, 1)] * N_DIM,
        obstacles={"ball": lambda X: np.linalg.norm(X, axis=1) - R_BALL},
        goals={"far": lambda X: R_GOAL - np.linalg.norm(X, axis=1)})
    problem = fn.NavigationProblem(world, sigma=0.5, lam=0.5, alpha=0.25,
                                   costs={"far": 0.0, "ball": 6.0, "wall": 6.0})
    return fn.solve(problem, H)


def _angle(g, X):
    cos = -np.einsum("ij,ij->i", g, X) / (np.linalg.norm(g, axis=1) * np.linalg.norm(X, axis=1))
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def _nodes(field):
    axes = [field.origin[k] + field.h[k] * np.arange(field.V.shape[k]) for k in range(N_DIM)]
    P = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, N_DIM)
    r = np.linalg.norm(P, axis=1)
    return P[field.free.ravel() & (r > R_BALL + 2 * H) & (r < R_GOAL - H)]


def _one_sided(field, X):
    return field.gradient(X, smooth=False)


def test_gradient_at_nodes_points_to_the_centre():
    field = centred_ball()
    X = _nodes(field)
    assert len(X) > 4000
    a = _angle(field.gradient(X), X)
    assert a.max() <= 2.0, a.max()
    assert _angle(_one_sided(field, X), X).max() > 8.0  # what the recovery fixes


def test_a_node_on_an_axis_has_no_sideways_gradient():
    """The issue's case: ∇V at (0.5, 0, 0, 0) was (2.52, 0.36, 0.36, 0.36)·sign."""
    field = centred_ball()
    g = field.gradient(np.array([0.5, 0.0, 0.0, 0.0]))
    assert g[0] < 0 and np.all(np.abs(g[1:]) < 1e-6 * abs(g[0])), g


def test_gradient_between_nodes_points_to_the_centre():
    field = centred_ball()
    rng = np.random.default_rng(0)
    E = rng.normal(size=(20000, N_DIM))
    E /= np.linalg.norm(E, axis=1, keepdims=True)
    X = E * rng.uniform(R_BALL + 2 * H, R_GOAL - H, len(E))[:, None]
    a = _angle(field.gradient(X), X)
    assert a.max() <= 2.0, a.max()
    assert np.mean(a) < 0.5 * np.mean(_angle(_one_sided(field, X), X))


def test_values_are_those_of_the_log_space_interpolant_and_the_gradient_is_continuous():
    field = centred_ball()
    rng = np.random.default_rng(1)
    X = rng.uniform(-0.8, 0.8, (3000, N_DIM))
    v, g = field.value_and_gradient(X)
    ok = np.isfinite(v)
    assert ok.sum() > 1000
    np.testing.assert_array_equal(v, field.value(X))  # V itself is the interpolant's
    cells, bary = field.domain().locate(X)  # the free space: −1 in the parts
    at = cells >= 0
    assert at.sum() > 1000
    v1, g1 = field.evaluate_located(cells[at], bary[at])
    np.testing.assert_array_equal(v1, v[at])
    np.testing.assert_allclose(g1, g[at], rtol=1e-12, atol=1e-14)
    # across a cell face between free cells the smooth gradient is continuous
    X = _nodes(field)[:500] + rng.uniform(0.1, 0.9, (500, N_DIM)) * H
    X[:, 0] = np.round((X[:, 0] - field.origin[0]) / H) * H + field.origin[0]
    lo, hi = field.gradient(X - [1e-9, 0, 0, 0]), field.gradient(X + [1e-9, 0, 0, 0])
    _, _, i, _ = field._locate(X + [1e-9, 0, 0, 0])
    both = field.free.ravel()[field._corner_index(i)].all(axis=1)
    i[:, 0] -= 1
    both &= field.free.ravel()[field._corner_index(i)].all(axis=1)
    assert both.sum() > 100
    scale = np.linalg.norm(hi[both], axis=1)
    assert np.all(np.linalg.norm(hi[both] - lo[both], axis=1) < 1e-6 * scale)
    jump = np.linalg.norm(_one_sided(field, X + [1e-9, 0, 0, 0])[both]
                          - _one_sided(field, X - [1e-9, 0, 0, 0])[both], axis=1)
    assert np.median(jump / scale) > 1e-3  # the multilinear gradient jumps there
