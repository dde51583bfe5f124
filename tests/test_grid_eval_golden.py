"""The user's queries of n-D grid fields (``value``, ``value_and_gradient``, ``gradient``,
``control``, batches and single points) against golden arrays written by the
implementation before the grid-evaluation speed work (commit 1b35405: the first
compiled kernel, one corner at a time), in 2–5D with a periodic axis, ghosts of
negative Ψ and cut cells (the wall layer, which calls the user's distances).

The node arrays of each field (V, free, sign, the layer) are stored with the answers
(``tests/data/golden_grid_eval.npz``) and put back into a field solved afresh (for its
problem and the user's functions), so the evaluation reads the same numbers on every
machine. Points: uniform in the box, outside it, on the obstacle's and the goal's
surfaces, on the box faces, at grid nodes (central differences), and a NaN row.
Regenerate (only on purpose) with ``python tests/test_grid_eval_golden.py``.
"""

import dataclasses
import pathlib
import sys

import numpy as np
import pytest

import femnav as fn

DATA = pathlib.Path(__file__).resolve().parent / "data" / "golden_grid_eval.npz"
CASES = {"2d": (2, 0.05, False), "3d_periodic": (3, 0.1, True), "4d": (4, 0.2, False),
         "5d": (5, 1 / 3, False)}


def world(n, periodic):
    c = np.r_[0.1, 0.1, np.zeros(n - 2)]
    g = np.r_[0.55, 0.55, np.zeros(n - 2)]
    per = [False] * (n - 1) + [bool(periodic)]
    return fn.ImplicitWorld(bounds=[(-1, 1)] * n, periodic=per,
                            obstacles={"ball": lambda X: np.linalg.norm(X - c, axis=1) - 0.3},
                            goals={"goal": lambda X: np.linalg.norm(X - g, axis=1) - 0.3}), c, g


def solved(name):
    n, h, per = CASES[name]
    w, c, g = world(n, per)
    f = fn.solve(fn.NavigationProblem(w, sigma=0.5, lam=0.5,
                                      costs={"goal": 0.0, "ball": 6.0, "wall": 6.0}), h)
    return f, c, g


def points(f, c, g):
    n = f.dim
    rng = np.random.default_rng(11 + n)
    inside = rng.uniform(-1, 1, (1500, n))
    outside = rng.uniform(-1.3, 1.3, (300, n))
    u = rng.normal(size=(400, n))
    u /= np.linalg.norm(u, axis=1)[:, None]
    ball, goal = c + 0.3 * u[:200], g + 0.3 * u[200:]
    faces = rng.uniform(-1, 1, (200, n))
    faces[np.arange(200), rng.integers(0, n, 200)] = rng.choice([-1.0, 1.0], 200)
    nodes = f.origin + f.h * rng.integers(0, np.array(f.V.shape), (200, n))
    return np.vstack([inside, outside, ball, goal, faces, nodes, np.full((1, n), np.nan)])


def answers(f, X):
    v, g = f.value_and_gradient(X)
    one = X[::37]
    return {"X": X, "value": f.value(X), "vg_value": v, "vg_gradient": g,
            "gradient": f.gradient(X), "control": f.control(X),
            "one_value": np.array([f.value(x) for x in one]),
            "one_gradient": np.array([f.gradient(x) for x in one])}


def arrays(f):
    d, part, phi = f.layer
    return {"V": f.V, "free": f.free, "sign": f.sign, "layer_d": d, "layer_part": part,
            "layer_phi": phi}


def stored(name, gold):
    f, c, g = solved(name)
    a = {k: gold[f"{name}/{k}"] for k in ("V", "free", "sign", "layer_d", "layer_part", "layer_phi")}
    f = dataclasses.replace(f, V=a["V"], free=a["free"], sign=a["sign"],
                            layer=(a["layer_d"], a["layer_part"], a["layer_phi"]))
    return f, c, g


def cut_rows(f, X):
    """True where the point's cell has a corner inside a part given by a distance, and
    (second array) also where the point is on a grid line (its gradient then reads the
    neighbour cell too)."""
    _, ok, i, t = f._locate(X)
    cut = np.zeros(len(X), bool)
    cut[ok] = (f.layer[1][f._corner_index(i[ok])] >= 0).any(axis=1)
    near = ((t < 1e-9) | (t > 1 - 1e-9)).any(axis=1)
    return cut, cut | near


@pytest.mark.parametrize("name", list(CASES))
def test_grid_queries_are_the_golden_ones(name):
    """Bit for bit except in the cells a surface cuts, where the layer rule and the
    multilinear sums are compiled and sum the 2ⁿ corners in another order than
    numpy's einsum (ghosts of negative Ψ cancel there): V to 1e-12 and ∇V, u* to
    1e-10 relative per component (measured: 3.8e-13 and 5.7e-12, 2D)."""
    with np.load(DATA) as gold:
        f, c, g = stored(name, gold)
        X = gold[f"{name}/X"]
        assert np.array_equal(X, points(f, c, g), equal_nan=True)
        new = answers(f, X)
        cut, cut_or_line = cut_rows(f, X)
        assert 0.05 < cut.mean() < 0.5
        keys = [k[len(name) + 1:] for k in gold.files if k.startswith(name + "/")]
        for key in keys:
            if key in arrays(f) or key == "X":
                continue
            old, now = gold[f"{name}/{key}"], new[key]
            assert np.array_equal(np.isnan(now), np.isnan(old)), (key, np.isnan(now).sum(),
                                                                   np.isnan(old).sum())
            rows = cut if "value" in key else cut_or_line
            rows = rows[::37] if key.startswith("one_") else rows
            assert np.array_equal(now[~rows], old[~rows], equal_nan=True), key
            ok = ~np.isnan(old)
            assert ok.sum() > 0.5 * ok.size, key
            err, ref = np.abs(now[ok] - old[ok]), np.abs(old[ok])
            rtol = 1e-12 if "value" in key else 1e-10
            tol = rtol * (ref + 1e-3 * np.median(ref))  # a floor for components ≈ 0
            assert np.all(err <= tol), (key, (err / tol).max())


@pytest.mark.parametrize("name", ["3d_periodic", "5d"])
def test_large_batches_are_the_golden_ones(name):
    """A batch large enough to be evaluated in the order of its cells (the compiled
    query's counting sort): each point's answer is the one it gets alone, bit for bit."""
    from femnav.grid._field import SORT_MIN

    with np.load(DATA) as gold:
        f, c, g = stored(name, gold)
        X = gold[f"{name}/X"]
        reps = SORT_MIN // len(X) + 2
        big = np.tile(X[::-1], (reps, 1))
        assert len(big) >= SORT_MIN
        v, gr = f.value_and_gradient(big)
        v1, gr1 = f.value_and_gradient(X[::-1])
        assert np.array_equal(v, np.tile(v1, reps), equal_nan=True)
        assert np.array_equal(gr, np.tile(gr1, (reps, 1)), equal_nan=True)
        assert np.array_equal(f.value(big), np.tile(f.value(X[::-1]), reps), equal_nan=True)


def generate():
    out = {}
    for name in CASES:
        f, c, g = solved(name)
        for k, v in arrays(f).items():
            out[f"{name}/{k}"] = v
        for k, v in answers(f, points(f, c, g)).items():
            out[f"{name}/{k}"] = v
    np.savez_compressed(DATA, **out)


if __name__ == "__main__":
    sys.exit(generate())
