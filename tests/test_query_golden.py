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


BATCH_OF = {"one_value": "value", "one_gradient": "gradient", "one_control": "control",
            "one_control_G": "control_G"}


def answer_size(a: np.ndarray, lam: float) -> np.ndarray:
    """The size each answer's rounding is measured against: ``max(|V|, λ)`` for values
    (V is near 0 in the goal, where its last bits are not its accuracy), and for
    vectors the row's largest component (floored at 1e-6 of the largest row)."""
    if a.ndim == 1:
        return np.maximum(np.abs(a), lam)
    row = np.abs(a).max(axis=-1, keepdims=True)
    return np.maximum(row, 1e-6 * row.max())


# off the goldens' CPU: numpy's vector width changes its summation order, so the old
# implementation's last bits move by up to ~250 ulp of the answer's size (measured on
# another x86 CPU: P2 control_G 247, gradient 173; P1 raw 32); 2^-40 relative leaves a
# factor of ~16 above that and is 1e-4 of the P1/P2 discretisation error it guards
OFF_CPU = 2.0 ** -40


def mismatch(new: np.ndarray, gold: np.ndarray, lam: float, rel: float) -> float:
    """Largest ``|new − gold| / size`` in units of ``rel`` (≤ 1 passes); NaN must match."""
    assert np.array_equal(np.isnan(new), np.isnan(gold))
    rows = ~np.isnan(gold) if gold.ndim == 1 else ~np.isnan(gold).any(axis=-1)
    if not rows.any():
        return 0.0
    size = answer_size(gold[rows], lam)
    return float(np.max(np.abs(new[rows] - gold[rows]) / (rel * size)))


@pytest.mark.parametrize("order", [1, 2])
def test_queries_bit_for_bit(order):
    """Bit for bit on the goldens' CPU; within 2^-40 of each answer's size elsewhere
    (where even the old implementation would not reproduce its own last bits). One P1
    point is located and evaluated in one compiled call with the batch pass's
    arithmetic (femnav.fem._one_point): V and ∇V bit for bit the batch's answer at that
    point, and all four within 8 units of 2^-52 of each answer's size (measured 5 for
    the gradient against its row's largest component) of the old single-point path (a
    Python-float twin summing in another order) on the goldens' CPU."""
    f = field(order)
    exact = same_cpu()
    lam = PROBLEM.lam
    with np.load(DATA / f"golden_queries_p{order}.npz") as gold:
        X = gold["X"]
        assert np.array_equal(X, points(f), equal_nan=True)
        new = answers(f, X)
        for key in gold.files:
            one_p1 = order == 1 and key in BATCH_OF
            if one_p1 and key in ("one_value", "one_gradient"):  # u = −R⁻¹Gᵀ∇V: a matrix-vector product
                assert np.array_equal(new[key], new[BATCH_OF[key]][::25], equal_nan=True), key
            if exact and not one_p1:
                assert np.array_equal(new[key], gold[key], equal_nan=True), (
                    key, np.nanmax(np.abs(new[key] - gold[key])))
            else:
                rel = 8 * 2.0 ** -52 if exact else OFF_CPU
                assert mismatch(new[key], gold[key], lam, rel) <= 1, (key, mismatch(new[key], gold[key], lam, rel))


def test_off_cpu_tolerance_catches_a_changed_formula():
    """The off-CPU tolerance is not a pass for everything: V scaled by 1 + 1e-10 (a
    constant slipped into the formula) and a gradient off by 1e-10 relative both fail."""
    f = field(1)
    with np.load(DATA / "golden_queries_p1.npz") as gold:
        v, g = gold["value"], gold["gradient"]
        assert mismatch(v, v, PROBLEM.lam, OFF_CPU) == 0
        assert mismatch(v * (1 + 1e-10), v, PROBLEM.lam, OFF_CPU) > 1
        assert mismatch(g + 1e-10 * np.nanmax(np.abs(g)), g, PROBLEM.lam, OFF_CPU) > 1
        assert mismatch(f.value(gold["X"]), v, PROBLEM.lam, OFF_CPU) <= 1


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
    import femnav.fem._field_tables as fem_field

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
    in 3D (4 nodes per cell), on the goldens' CPU; elsewhere within :data:`OFF_CPU`
    (measured on an AVX-512 CPU: 3 ulp in V, 256 ulp of a small ∇V component, on 0.5 %
    and 5 % of the 3D points)."""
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
    # the layer rule's cells (screened: next to the walls) to rounding, the rest bit for bit
    rule = f._layer
    lay = np.zeros(ok.sum(), bool) if rule is None else rule.use[f.locator.locate(X)[0][ok]]
    assert lay.mean() > 0.5 if case == "screened_2d" else not lay.any()
    assert v[1] is None and v0[1] is None
    pairs = ((vg[0], vg0[0]), (vg[1], vg0[1]), (v[0], v0[0]))
    if same_cpu():  # the compiled sums follow numpy's order on the goldens' vector width
        for a, b in pairs:
            assert np.array_equal(a[~lay], b[~lay])
    else:  # elsewhere (AVX-512: numpy's einsum adds 4 products in another order) to rounding
        for a, b in pairs:
            assert mismatch(a[~lay], b[~lay], f.lam, OFF_CPU) <= 1
    np.testing.assert_allclose(vg[0][lay], vg0[0][lay], rtol=1e-12)
    np.testing.assert_allclose(v[0][lay], v0[0][lay], rtol=1e-12)
    np.testing.assert_allclose(vg[1][lay], vg0[1][lay], rtol=1e-9, atol=1e-9)
