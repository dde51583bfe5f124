"""Large batches are located and evaluated in the locator's tile order
(:meth:`femnav.fem.PointLocator.spatial_order`) and answered in the caller's order:
every query of a batch must be the same doubles as the same points asked in small
batches (which keep their own order), for P1, P2 and 3D fields, with points inside,
outside, in the goal, on the walls and NaN."""

import numpy as np
import pytest

import femnav as fn
import femnav.geometry as g3
from femnav.fem._field import _SORT_MIN
from test_query_golden import field, points

SMALL = 1000  # below _SORT_MIN: no reordering


def _many(f, n):
    """``n`` points: the golden query set (walls, parts, NaN) tiled with jitter."""
    base = points(f)
    reps = -(-n // len(base))
    rng = np.random.default_rng(3)
    x = np.tile(base, (reps, 1))[:n]
    x[len(base):] += rng.normal(0, 1e-3, x[len(base):].shape)  # the first copy exact
    return x[rng.permutation(n)]


def _in_small_batches(query, x):
    parts = [query(x[i:i + SMALL]) for i in range(0, len(x), SMALL)]
    if isinstance(parts[0], tuple):
        return tuple(np.concatenate(p) for p in zip(*parts))
    return np.concatenate(parts)


def _same(a, b):
    a, b = (a if isinstance(a, tuple) else (a,)), (b if isinstance(b, tuple) else (b,))
    return all(np.array_equal(u, v, equal_nan=True) for u, v in zip(a, b))


def _field_3d():
    w = g3.World3D(g3.box3((0, 0, 0), (2, 2, 2)), obstacles={"o": g3.ball((1, 1, 1), 0.4)},
                   goals={"g": g3.ball((1.6, 1.6, 1.6), 0.25)})
    pr = fn.NavigationProblem(w, sigma=1.0, lam=1.0, alpha=0.5,
                              costs={"g": 0.0, "o": 10.0, "wall": 10.0})
    return fn.solve(pr, h=0.25)


@pytest.mark.parametrize("case", ["p1", "p2", "3d"])
def test_large_batches_answer_as_small_ones(case):
    if case == "3d":
        f = _field_3d()
        rng = np.random.default_rng(5)
        x = rng.uniform(-0.2, 2.2, (2 * _SORT_MIN, 3))
        x[::97] = np.nan
    else:
        f = field(1 if case == "p1" else 2)
        x = _many(f, 2 * _SORT_MIN)
    order = f.locator.spatial_order(x)
    assert np.array_equal(np.sort(order), np.arange(len(x)))  # a permutation
    assert not np.array_equal(order, np.arange(len(x)))  # that reorders random points
    queries = {n: getattr(f, n) for n in ("value", "gradient", "value_and_gradient", "control")}
    queries["raw gradient"] = lambda y: f.gradient(y, smooth=False)
    for name, q in queries.items():
        assert _same(q(x), _in_small_batches(q, x)), name


def test_tile_order_groups_points_by_tile():
    """Points of one tile are consecutive, and points off the grid or NaN come last."""
    f = field(1)
    loc = f.locator
    rng = np.random.default_rng(1)
    x = rng.uniform(-1.3, 1.3, (50_000, 2))
    x[::101] = np.nan
    order = loc.spatial_order(x)
    tile = loc._TILE[2]
    s = (x[order] - loc._origin) * loc._inv_h
    on = np.all((s >= 0) & (s < loc._shape), axis=1)
    n_on = int(on.sum())
    assert on[:n_on].all() and not on[n_on:].any()
    ij = (s[:n_on] // tile).astype(int)
    key = ij[:, 0] * (-(-loc._shape[1] // tile)) + ij[:, 1]
    assert np.all(np.diff(key) >= 0)
    inner = order[:n_on]
    for k in np.unique(key)[:50]:  # stable: the caller's order within a tile
        assert np.all(np.diff(inner[key == k]) > 0)
