"""The user's queries of a mesh field (``value``, ``gradient``, ``value_and_gradient``,
``control``, one point and batches) bit for bit against golden arrays written by the
implementation before the compiled query path (commit 82e8045, numpy evaluation and
the numpy point-in-polygon ``part_at``).

The fields are stored in ``tests/data/golden_fields_p{1,2}.npz`` (femnav's own file,
so the mesh is the same on every machine) and re-attached to the live World (the
goal's part test reads it); the points are random inside the box, outside it, in the
obstacles and the goal, on the walls (boundary vertices and facet midpoints), and a
NaN. Regenerate (only on purpose) with ``python tests/test_query_golden.py``.
"""

import dataclasses
import pathlib
import sys

import numpy as np
import pytest

import femnav as fn

DATA = pathlib.Path(__file__).resolve().parent / "data"
WORLD = fn.World(fn.box((-1, -1), (1, 1)),
                 obstacles={"ball": fn.disc((0.1, 0.1), 0.3), "block": fn.box((-0.8, 0.3), (-0.5, 0.7))},
                 goals={"goal": fn.disc((0.6, 0.6), 0.25)})
PROBLEM = fn.NavigationProblem(WORLD, sigma=0.5, lam=0.5,
                               costs={"goal": 0.0, "obstacle": 6.0, "wall": 6.0})


def field(order):
    stored = fn.load_field(DATA / f"golden_fields_p{order}.npz")
    return dataclasses.replace(stored, problem=PROBLEM)


def points(f):
    rng = np.random.default_rng(7)
    inside = rng.uniform(-1, 1, (3000, 2))
    outside = rng.uniform(-1.5, 1.5, (500, 2))
    r = rng.uniform(0, 1, 300) ** 0.5
    a = rng.uniform(0, 2 * np.pi, 300)
    goal = np.c_[0.6 + 0.25 * r * np.cos(a), 0.6 + 0.25 * r * np.sin(a)]
    ball = np.c_[0.1 + 0.3 * r * np.cos(a), 0.1 + 0.3 * r * np.sin(a)]
    m = f.mesh
    bf = m.facets[:, m.boundary_facets()]
    walls = np.vstack([m.p[:, bf[0]].T, 0.5 * (m.p[:, bf[0]] + m.p[:, bf[1]]).T])
    return np.vstack([inside, outside, goal, ball, walls, [[np.nan, 0.0]]])


def answers(f, X):
    v, g = f.value_and_gradient(X)
    out = {"X": X, "value": f.value(X), "gradient": f.gradient(X), "raw": f.gradient(X, smooth=False),
           "vg_value": v, "vg_gradient": g, "control": f.control(X)}
    G = np.array([[1.0, 0.2], [0.0, 0.7]])
    fg = f.with_control_matrix(G, R=G.T @ G)  # matched: λ G R⁻¹ Gᵀ = Σ
    out["control_G"] = fg.control(X)
    one = X[::25]
    out["one_value"] = np.array([f.value(x) for x in one])
    out["one_gradient"] = np.array([f.gradient(x) for x in one])
    out["one_control"] = np.array([f.control(x) for x in one])
    out["one_control_G"] = np.array([fg.control(x) for x in one])
    return out


def same_cpu() -> bool:
    """Whether numpy here has the vector features of the CPU the goldens were written on
    (``tests/data/golden_cpu.json``): numpy's summation order, and so the last bit of the
    old implementation's own answers, follows the vector width."""
    import json

    from numpy._core._multiarray_umath import __cpu_features__ as features

    here = sorted(k for k, v in features.items() if v)
    return here == json.loads((DATA / "golden_cpu.json").read_text())["numpy_cpu_features"]


@pytest.mark.parametrize("order", [1, 2])
def test_queries_bit_for_bit(order):
    """Bit for bit on the goldens' CPU; within 4 units in the last place elsewhere (where
    even the old implementation would not reproduce its own last bits)."""
    f = field(order)
    exact = same_cpu()
    with np.load(DATA / f"golden_queries_p{order}.npz") as gold:
        X = gold["X"]
        assert np.array_equal(X, points(f), equal_nan=True)
        new = answers(f, X)
        for key in gold.files:
            if exact:
                assert np.array_equal(new[key], gold[key], equal_nan=True), (
                    key, np.nanmax(np.abs(new[key] - gold[key])))
            else:
                assert np.array_equal(np.isnan(new[key]), np.isnan(gold[key])), key
                ok = ~np.isnan(gold[key])
                np.testing.assert_array_max_ulp(new[key][ok], gold[key][ok], maxulp=4)


def generate():
    import warnings

    for order in (1, 2):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            f = fn.solve(PROBLEM, h=0.06, order=order)
        f.save(DATA / f"golden_fields_p{order}.npz")
        g = field(order)
        np.savez_compressed(DATA / f"golden_queries_p{order}.npz", **answers(g, points(g)))


if __name__ == "__main__":
    sys.exit(generate())


def compiled_and_numpy(f, X, monkeypatch):
    import femnav.fem._field as fem_field

    cells, bary = f.locator.locate(X)
    ok = cells >= 0
    a = f.evaluate_located(cells[ok], bary[ok]), f.evaluate_located(cells[ok], bary[ok], False)
    with monkeypatch.context() as m:
        m.setattr(fem_field, "AVAILABLE", False)
        b = f.evaluate_located(cells[ok], bary[ok]), f.evaluate_located(cells[ok], bary[ok], False)
    return a, b, ok


@pytest.mark.parametrize("case", ["screened_2d", "ball_3d"])
def test_compiled_p1_is_the_numpy_evaluation(case, monkeypatch):
    """The compiled P1 pass gives the numpy formulas' doubles where the blend θ of the
    V interpolant is between 0 and 1 (a state cost: κh neither small nor large) and
    in 3D (4 nodes per cell)."""
    import femnav.geometry as g3

    rng = np.random.default_rng(3)
    if case == "screened_2d":
        pr = fn.NavigationProblem(WORLD, sigma=0.5, lam=0.5, alpha=2.0,
                                  costs={"goal": 0.0, "obstacle": 6.0, "wall": 6.0})
        f = fn.solve(pr, h=0.06)
        X = rng.uniform(-1, 1, (20000, 2))
        theta = f.vertex_blend
        assert ((theta > 0) & (theta < 1)).mean() > 0.5
    else:
        w = g3.World3D(g3.box3((-1, -1, -1), (1, 1, 1)), obstacles={"b": g3.ball((0.2, 0, 0), 0.3)},
                       goals={"g": g3.ball((0.6, 0.6, 0.5), 0.25)})
        f = fn.solve(fn.NavigationProblem(w, sigma=0.5, lam=0.5,
                                          costs={"g": 0.0, "obstacle": 6.0, "wall": 6.0}), h=0.2)
        X = rng.uniform(-1, 1, (20000, 3))
    (vg, v), (vg0, v0), ok = compiled_and_numpy(f, X, monkeypatch)
    assert ok.sum() > 10000
    assert np.array_equal(vg[0], vg0[0]) and np.array_equal(vg[1], vg0[1])
    assert np.array_equal(v[0], v0[0]) and v[1] is None and v0[1] is None
