"""The compiled multilinear evaluation of grid fields (femnav.grid._eval) against the
numpy formulas it transcribes, 2–6D, with ghosts of negative Ψ, cut cells (the layer
rule stays numpy) and a periodic axis: the same V and ∇V to rounding (the sums over
the 2ⁿ corners are taken in corner order; numpy's einsum may pair them otherwise)."""

import numpy as np
import pytest

import femnav as fn
import femnav.grid._field as grid_field


def ball_world(n, periodic=False):
    c = np.r_[0.1, 0.1, np.zeros(n - 2)]
    g = np.r_[2 / 3, 2 / 3, np.zeros(n - 2)]  # holds nodes at h = 1/3
    per = [False] * (n - 1) + [bool(periodic)]
    return fn.ImplicitWorld(bounds=[(-1, 1)] * n, periodic=per,
                            obstacles={"ball": lambda X: np.linalg.norm(X - c, axis=1) - 0.3},
                            goals={"goal": lambda X: np.linalg.norm(X - g, axis=1) - 0.3})


@pytest.mark.parametrize("n,h,periodic", [(2, 0.05, False), (3, 0.1, True), (4, 1 / 6, False),
                                          (5, 0.25, False), (6, 1 / 3, True)])
def test_compiled_grid_eval_is_the_numpy_one(n, h, periodic, monkeypatch):
    f = fn.solve(fn.NavigationProblem(ball_world(n, periodic), sigma=0.5, lam=0.5,
                                      costs={"goal": 0.0, "ball": 6.0, "wall": 6.0}), h)
    rng = np.random.default_rng(n)
    X = rng.uniform(-1.05, 1.05, (4000, n))
    X[:50] = f.origin + f.h * rng.integers(0, 4, (50, n))  # grid nodes (central differences)
    v, g = f.value_and_gradient(X)
    with monkeypatch.context() as m:
        m.setattr(grid_field, "HAVE_NUMBA", False)
        v0, g0 = f.value_and_gradient(X)
    assert np.isfinite(v).sum() > 1000
    assert np.array_equal(np.isnan(v), np.isnan(v0)) and np.array_equal(np.isnan(g), np.isnan(g0))
    ok = np.isfinite(v0)
    assert np.allclose(v[ok], v0[ok], rtol=1e-12, atol=1e-12)
    assert np.allclose(g[ok], g0[ok], rtol=1e-9, atol=1e-9 * np.abs(g0[ok]).max())
