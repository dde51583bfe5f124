"""Grid fields of ImplicitWorld solves in femnav's own file: save, load without the callables.

The loaded field's arrays are the original's, so its queries are the original's bit for
bit except in the cells a signed-distance part cuts, where the field calls the part's
distance at the query point (the wall layer) and the loaded world answers with the
multilinear interpolant of the distance's node values instead of the user's function.
Those interpolants are checked against scipy's, the exits of rollouts and descents on
the loaded field against the true surfaces, and its rollouts against the original's
statistically."""

import json
import warnings
from dataclasses import replace
from functools import lru_cache
from itertools import product
from pathlib import Path

import numpy as np
import pytest

import femnav as fn
from femnav.grid import GridFieldND
from femnav.io._store_grid import StoredImplicitWorld

TWO_PI = 2 * np.pi


def world_2d():
    """A disc (signed distance) and a crate (predicate) between the start and a dock."""
    return fn.ImplicitWorld(
        bounds=[(0, 3), (0, 2)],
        obstacles={"disc": lambda X: np.linalg.norm(X - [1.5, 1.0], axis=1) - 0.4,
                   "crate": lambda X: (np.abs(X[:, 0] - 0.8) < 0.15)
                   & (np.abs(X[:, 1] - 1.5) < 0.15)},
        goals={"dock": lambda X: np.linalg.norm(X - [2.6, 1.6], axis=1) - 0.2})


def world_4d():
    """A ball in (x, y, z) × a periodic angle, and a goal whose radius varies with the angle."""
    return fn.ImplicitWorld(
        bounds=[(-1, 1)] * 3 + [(0, TWO_PI)], periodic=[False] * 3 + [True],
        obstacles={"ball": lambda X: np.linalg.norm(X[:, :3], axis=1) - 0.35},
        goals={"goal": lambda X: np.linalg.norm(X[:, :3] - 0.6, axis=1)
               - (0.25 + 0.05 * np.cos(X[:, 3]))},
        lower_bounds=("ball",))


#: dim -> (world, h, rollout starts)
CASES = {
    2: (world_2d, 0.1, [[1.0, 0.4], [2.0, 0.5]]),
    4: (world_4d, (0.2, 0.2, 0.2, TWO_PI / 8), [[0.0, -0.5, 0.0, 1.0], [0.6, -0.3, 0.0, 4.0]]),
}


@lru_cache(maxsize=None)
def solved(dim):
    make, h, _ = CASES[dim]
    world = make()
    costs = {n: 0.0 if world.part_class(n) == "goal" else 6.0 for n in world.part_names}
    return fn.solve(fn.NavigationProblem(world, sigma=0.5, lam=0.5, costs=costs), h)


@lru_cache(maxsize=None)
def loaded(dim, folder):
    f = solved(dim)
    with warnings.catch_warnings():
        warnings.simplefilter("error", fn.FemnavWarning)  # nothing is missing: no warning
        path = f.save(f"{folder}/grid{dim}.npz")
    return fn.load_field(path)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return str(tmp_path_factory.mktemp("grid_store"))


def sample_points(world, n=3000, seed=0):
    """Uniform in the box grown by 10 % on each side (outside, inside parts, free space,
    periodic coordinates beyond their interval), plus points within 0.05 of each
    distance part's surface."""
    rng = np.random.default_rng(seed)
    b = np.array(world.bounds)
    L = b[:, 1] - b[:, 0]
    P = rng.uniform(b[:, 0] - 0.1 * L, b[:, 1] + 0.1 * L, (n, len(b)))
    near = []
    for name in (*world.obstacles, *world.goals):
        X = rng.uniform(b[:, 0], b[:, 1], (20 * n, len(b)))
        d = world.distance(name, X)
        if d is not None:
            near.append(X[np.abs(d) < 0.05][: n // 3])
    return np.vstack([P, *near])


def cut_cells(f, P):
    """``(N,) bool``: the point's grid cell has a corner inside a part with a distance
    (where the field evaluates the wall layer with the part's function)."""
    shape = np.array(f.V.shape)
    s = (P - f.origin) / f.h
    i = np.floor(s).astype(int)
    for k, per in enumerate(f.periodic):  # the field's own rule (outside the box: NaN anyway)
        i[:, k] = np.floor(np.mod(s[:, k], shape[k])) if per else np.clip(i[:, k], 0, shape[k] - 2)
    idx = i[:, None, :] + np.array(list(product((0, 1), repeat=f.dim)))[None]
    idx = np.where(np.array(f.periodic), idx % shape, idx)
    flat = np.ravel_multi_index(tuple(np.moveaxis(idx, -1, 0)), f.V.shape)
    return (f.layer[1][flat] >= 0).any(axis=1)


def multilinear(f, values, X):
    """The multilinear interpolant of node ``values`` at ``X`` inside the box, by scipy
    (independent of femnav's): periodic axes get the first slice again after the last."""
    from scipy.interpolate import RegularGridInterpolator

    axes = [f.origin[k] + f.h[k] * np.arange(n + per)
            for k, (n, per) in enumerate(zip(f.V.shape, f.periodic))]
    values = np.pad(values, [(0, int(p)) for p in f.periodic], mode="wrap")
    X = np.array(X)
    for k, per in enumerate(f.periodic):
        if per:
            X[:, k] = f.origin[k] + np.mod(X[:, k] - f.origin[k], f.h[k] * f.V.shape[k])
    return RegularGridInterpolator(axes, values.astype(float))(X)


@lru_cache(maxsize=None)
def surface_error(dim, name):
    """Largest |interpolant − f| within 0.02 of a distance part's surface (in the box): how
    far from the true surface the loaded world's surface can be (measured: 2D disc 0.0033,
    dock 0.0072; 4D ball 0.031, goal 0.048)."""
    f = solved(dim)
    w = f.problem.world
    b = np.array(w.bounds)
    X = np.random.default_rng(1).uniform(b[:, 0], b[:, 1], (400_000, dim))
    d = w.distance(name, X)
    X = X[np.abs(d) < 0.02]
    return float(np.abs(multilinear(f, w.evaluate(name, nodes_of(f)).astype(np.float32)
                                    .reshape(f.V.shape), X) - w.distance(name, X)).max())


def nodes_of(f):
    return f.origin + np.indices(f.V.shape).reshape(f.dim, -1).T * f.h


@pytest.mark.parametrize("dim", [2, 4])
def test_round_trip_identical_queries(folder, dim):
    f, g = solved(dim), loaded(dim, folder)
    assert isinstance(g, GridFieldND) and isinstance(g.problem.world, StoredImplicitWorld)
    w, wg = f.problem.world, g.problem.world
    assert wg.part_names == w.part_names and wg.periodic == w.periodic
    assert wg.bounds == w.bounds and wg.lower_bounds == w.lower_bounds
    assert [wg.part_class(n) for n in w.part_names] == [w.part_class(n) for n in w.part_names]
    assert g.problem.missing == () and g.info["unknowns"] == f.info["unknowns"]
    for a in ("V", "free", "sign", "origin", "h"):
        np.testing.assert_array_equal(getattr(g, a), getattr(f, a), err_msg=a)
    for a, b in zip(g.layer, f.layer):
        assert a.dtype == b.dtype
        np.testing.assert_array_equal(a, b)
    P = sample_points(w)
    cut = cut_cells(f, P)
    assert 0.02 < cut.mean() < 0.5  # both kinds of points are tested
    np.testing.assert_array_equal(g.contains(P), f.contains(P))
    for q in ("value", "desirability", "gradient", "control"):
        np.testing.assert_array_equal(getattr(g, q)(P[~cut]), getattr(f, q)(P[~cut]),
                                      err_msg=q)
    # in cut cells: the original's arrays with the stored world's part functions
    same = replace(f, problem=g.problem)
    for q in ("value", "gradient", "control"):
        np.testing.assert_array_equal(getattr(g, q)(P[cut]), getattr(same, q)(P[cut]),
                                      err_msg=q)
    # the stored world: the user's functions at the nodes (in float32), between them their
    # multilinear interpolant; predicates stay predicates
    nodes = nodes_of(f)
    inbox = P[np.all((P >= np.array(w.bounds)[:, 0]) & (P <= np.array(w.bounds)[:, 1]), axis=1)]
    for name in (*w.obstacles, *w.goals):
        at_nodes = w.evaluate(name, nodes).astype(np.float32)
        np.testing.assert_array_equal(wg.evaluate(name, nodes), at_nodes)
        if w.distance(name, P[:3]) is None:
            assert wg.distance(name, P[:3]) is None
            continue
        np.testing.assert_allclose(wg.distance(name, inbox),
                                   multilinear(f, at_nodes.reshape(f.V.shape), inbox),
                                   rtol=0, atol=1e-12)
        for k, per in enumerate(w.periodic):  # unwrapped angles: the same values
            if per:
                shift = np.zeros(dim)
                shift[k] = w.bounds[k][1] - w.bounds[k][0]
                for sgn in (-1, 2):
                    np.testing.assert_allclose(wg.distance(name, inbox + sgn * shift),
                                               wg.distance(name, inbox), rtol=0, atol=1e-9)
    U = P[:3000]  # the uniform points: the same part but within the interpolation error
    assert np.mean(wg.part_at(U) == w.part_at(U)) > 0.98  # of surfaces (measured 0.998, 0.994)


@pytest.mark.parametrize("dim", [2, 4])
def test_paths_and_rollouts_on_a_loaded_field(folder, dim):
    """descend and simulate(n_paths=50) run on the loaded field: each descent reaches the
    original's part, every exit on a distance part lies on its true surface within the
    interpolation bound, and per start the goal rate and the mean cost agree with the
    original's within 3 standard errors (same seed; measured: 70–99 % of the outcomes
    equal path by path, never the exit times: the node table of distances and the exits
    come from the interpolants, so identical paths are not to be expected)."""
    f, g = solved(dim), loaded(dim, folder)
    w = f.problem.world
    x0 = np.array(CASES[dim][2])
    for a, b in zip(f.descend(x0), g.descend(x0)):
        assert b.reason == a.reason == "goal" and b.part == a.part
        assert abs(w.distance(b.part, b.path[-1:])[0]) <= 1.2 * surface_error(dim, b.part) + 1e-3
    n = 50
    rf, rg = f.simulate(x0, n_paths=n, seed=1), g.simulate(x0, n_paths=n, seed=1)
    names = rg.part_name
    for name in set(names) - {"wall"}:
        if w.distance(name, x0) is not None:
            d = np.abs(w.distance(name, rg.exit_point[names == name]))
            assert d.max() <= 1.2 * surface_error(dim, name) + 1e-3, (name, d.max())
    for k in range(len(x0)):
        sl = slice(k * n, (k + 1) * n)
        pf, pg = np.mean(rf.outcome[sl] == "goal"), np.mean(rg.outcome[sl] == "goal")
        se = max(np.sqrt((pf * (1 - pf) + pg * (1 - pg)) / n), 1 / n)
        assert abs(pf - pg) <= 3 * se, (k, pf, pg)
        cf, cg = rf.cost[sl], rg.cost[sl]
        se = np.sqrt((cf.var(ddof=1) + cg.var(ddof=1)) / n)
        assert abs(cf.mean() - cg.mean()) <= 3 * se, (k, cf.mean(), cg.mean(), se)


def test_a_loaded_field_saves_again(folder, tmp_path):
    g = loaded(2, folder)
    h = fn.load_field(g.save(tmp_path / "again.npz"))
    P = sample_points(g.problem.world, 500)
    np.testing.assert_array_equal(h.value(P), g.value(P))
    np.testing.assert_array_equal(h.control(P), g.control(P))


@pytest.mark.parametrize("suffix", [".vtu", ".vtk", ".xdmf", ".txt"])
def test_grid_fields_are_saved_as_npz_only(tmp_path, suffix):
    path = tmp_path / f"f{suffix}"
    with pytest.raises(fn.ProblemError, match=r"'\.npz'") as exc:
        solved(2).save(path)
    assert isinstance(exc.value, ValueError) and not path.exists()


def test_callables_are_named_not_stored(tmp_path):
    world = world_2d()
    problem = fn.NavigationProblem(world, sigma=0.5, lam=0.5,
                                   drift=lambda X: np.full_like(X, 0.1),
                                   costs={"dock": 0.0, "disc": lambda X: 5 + X[:, 0],
                                          "crate": 6.0, "wall": 6.0})
    f = fn.solve(problem, 0.1)
    with pytest.warns(fn.FemnavWarning, match="drift"):
        path = f.save(tmp_path / "f.npz")
    g = fn.load_field(path)
    assert set(g.problem.missing) == {"drift", "cost of 'disc'"}
    P = sample_points(world, 500)
    ok = ~cut_cells(f, P)
    np.testing.assert_array_equal(g.value(P[ok]), f.value(P[ok]))  # queries need no callable
    assert g.descend([1.0, 0.4]).reason == "goal"
    with pytest.raises(fn.FemnavError, match="drift"):
        g.simulate([1.0, 0.4], n_paths=5)


def _edit(path, out, arrays=None, meta=None, drop=()):
    with np.load(path) as data:
        a = {k: data[k] for k in data.files}
    m = json.loads(str(a.pop("meta")))
    for k in drop:
        (m if k in m else a).pop(k)
    a.update(arrays or {})
    m.update(meta or {})
    np.savez(out, meta=np.array(json.dumps(m)), **a)
    return out


def _nan_at_a_free_node(a):
    V = a["V"].copy()
    V[a["free"]] = np.where(np.arange(a["free"].sum()) == 7, np.nan, V[a["free"]])
    return V


EDITS = {
    "key 'free' is missing": dict(drop=["free"]),
    "meta entry 'periodic' is missing": dict(drop=["periodic"]),
    "key 'part_1' is missing": dict(drop=["part_1"]),
    "key 'V'.*NaN or inf at free nodes": dict(arrays=lambda a: {"V": _nan_at_a_free_node(a)}),
    "key 'sigma'.*not positive definite": dict(arrays=lambda a: {"sigma": -a["sigma"]}),
    "key 'lam'.*must be > 0": dict(meta={"lam": -1.0}),
    "key 'part_0' has shape": dict(arrays=lambda a: {"part_0": a["part_0"][:-1]}),
    "key 'bounds'.*not the box": dict(arrays=lambda a: {"bounds": a["bounds"] + 0.5}),
    "key 'layer_part'.*outside": dict(arrays=lambda a: {"layer_part": a["layer_part"] + 9}),
    "key 'h'.*> 0": dict(arrays=lambda a: {"h": -a["h"]}),
}


@pytest.mark.parametrize("message", sorted(EDITS))
def test_edited_files_raise_naming_the_key(folder, tmp_path, message):
    loaded(2, folder)  # writes the file
    path = f"{folder}/grid2.npz"
    edit = dict(EDITS[message])
    if callable(edit.get("arrays")):
        with np.load(path) as data:
            edit["arrays"] = edit["arrays"]({k: data[k] for k in data.files})
    bad = _edit(path, tmp_path / "bad.npz", **edit)
    with pytest.raises(fn.FemnavError, match=message) as exc:
        fn.load_field(bad)
    assert not isinstance(exc.value, KeyError)


def test_truncated_file(folder, tmp_path):
    loaded(2, folder)
    data = Path(f"{folder}/grid2.npz").read_bytes()
    bad = tmp_path / "cut.npz"
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(fn.FemnavError, match="not a femnav field file"):
        fn.load_field(bad)
