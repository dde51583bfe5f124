"""∇V of a grid field at grid nodes: central differences on the axes where the point
is on a grid line, the multilinear gradient between them (issue 32, item 7).

A radially symmetric 4D world (a goal ball of radius 0.3 inside a costly shell of
radius 0.9) has a radial ∇V. At the nodes the multilinear gradient is one-sided
(the forward difference): 4–16° off the radius, (2.52, 0.36, 0.36, 0.36) where
(g, 0, 0, 0) is expected. The central difference is within 2° at h = 0.1.
"""

from functools import lru_cache
from itertools import product

import numpy as np

import femnav as fn
import femnav.grid._field as grid_field


@lru_cache(maxsize=None)
def radial_field(h=0.1):
    world = fn.ImplicitWorld(bounds=[(-1, 1)] * 4,
                             obstacles={"shell": lambda X: 0.9 - np.linalg.norm(X, axis=1)},
                             goals={"goal": lambda X: np.linalg.norm(X, axis=1) - 0.3})
    return fn.solve(fn.NavigationProblem(world, sigma=0.5, lam=0.5,
                                         costs={"goal": 0.0, "shell": 6.0, "wall": 6.0}), h)


def nodes(lo=0.45, hi=0.7, h=0.1):
    ax = np.arange(-10, 11) * h
    N = np.array(list(product(ax, repeat=4)))
    r = np.linalg.norm(N, axis=1)
    return N[(r >= lo) & (r <= hi)]


def angles(g, X):
    cos = np.einsum("ij,ij->i", g, X) / np.linalg.norm(g, axis=1) / np.linalg.norm(X, axis=1)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def test_gradient_at_nodes_is_radial(monkeypatch):
    field = radial_field()
    X = nodes()
    assert len(X) > 1000
    err = angles(field.gradient(X), X)
    assert err.max() <= 2.0, np.quantile(err, [0.5, 0.9, 1.0])
    # on the axis: exactly (g, 0, 0, 0) up to the solver's symmetry
    g = field.gradient(np.array([0.5, 0.0, 0.0, 0.0]))
    assert g[0] > 0 and np.all(np.abs(g[1:]) < 1e-6 * g[0]), g
    # value_and_gradient and control read the same rule
    v, g2 = field.value_and_gradient(X)
    assert np.array_equal(g2, field.gradient(X))
    # the old rule (one-sided at every node) fails the same check
    monkeypatch.setattr(grid_field, "NODE_TOL", -1.0)
    old = angles(field.gradient(X), X)
    assert old.max() > 5.0 and np.median(old) > 2.0, np.quantile(old, [0.5, 1.0])


def test_between_nodes_unchanged(monkeypatch):
    """Off the grid lines the gradient is the multilinear one (bit for bit); on a grid
    line only that axis's component changes, to the mean of the two cells'."""
    field = radial_field()
    rng = np.random.default_rng(1)
    X = rng.uniform(-0.7, 0.7, size=(2000, 4))
    X = X[np.linalg.norm(X, axis=1) > 0.45]
    new = field.gradient(X)
    monkeypatch.setattr(grid_field, "NODE_TOL", -1.0)
    assert np.array_equal(new, field.gradient(X), equal_nan=True)
    # a point on the grid line x0 = 0.5 (other axes between lines)
    y = np.array([0.5, 0.137, -0.071, 0.023])
    one = field.gradient(y)
    left = field.gradient(y - [1e-7, 0, 0, 0])
    right = field.gradient(y + [1e-7, 0, 0, 0])
    monkeypatch.undo()
    mid = field.gradient(y)
    assert np.allclose(mid[0], 0.5 * (left[0] + right[0]), rtol=1e-5)
    assert np.array_equal(mid[1:], one[1:])
