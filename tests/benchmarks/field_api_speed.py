"""The user's query calls of a mesh field beside femnav's raw kernels (not a pytest module).

Run from the repository root::

    python tests/benchmarks/field_api_speed.py [--h 0.0081] [--order 1]

World: the box (−1, 1)² with a disc and a box obstacle and a disc goal (the golden
queries' world, tests/test_query_golden.py), P1 at h = 0.0081 (~190k triangles).
Reported, each the median of 3 batches (1e4 calls for one point):

* ``value_and_gradient(X)``, ``value(X)``, ``control(X)`` on 1e6 uniform points of
  the box (~12 % outside the mesh: in the parts, where the goal's test runs);
* ``control(x)`` and ``value(x)`` for one point inside;
* the raw kernels: ``locator.locate`` alone, and locate + the evaluation at the
  located points (``field.evaluate_located``), and the goal test of the points
  outside (``world.part_at``), so the gap between the user's call and its kernels
  stays visible; ``locate`` and ``evaluate_located`` in the locator's tile order
  (``locator.spatial_order``, which batches of 32 768 points or more use), and
  ``value_and_gradient`` with that order off (the points in the caller's order);
* the same-run reference: pyamg SA + CG on a 5-point Poisson matrix of 1e6 unknowns
  (median of 3, one BLAS thread; ``--no-reference`` to skip).
"""

import argparse
import os
import pathlib
import sys
import time
import warnings

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the reference (see reference.py)

import numpy as np  # noqa: E402

if "PYTHONPATH" not in os.environ:
    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[2]))
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

import femnav as fn  # noqa: E402


def median_time(fn_, repeat=3):
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn_()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def world():
    return fn.World(fn.box((-1, -1), (1, 1)),
                    obstacles={"ball": fn.disc((0.1, 0.1), 0.3),
                               "block": fn.box((-0.8, 0.3), (-0.5, 0.7))},
                    goals={"goal": fn.disc((0.6, 0.6), 0.25)})


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--h", type=float, default=0.0081)
    ap.add_argument("--order", type=int, default=1)
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--no-reference", action="store_true")
    a = ap.parse_args(argv)
    pr = fn.NavigationProblem(world(), sigma=0.5, lam=0.5,
                              costs={"goal": 0.0, "obstacle": 6.0, "wall": 6.0})
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        f = fn.solve(pr, h=a.h, order=a.order)
    print(f"P{a.order} h = {a.h}: {f.mesh.nelements} cells, solved in {time.perf_counter() - t0:.1f} s")
    X = np.random.default_rng(0).uniform(-1, 1, (a.n, 2))
    f.value_and_gradient(X[:1000])
    f.control(X[0])  # caches and compilation outside the timings
    cells, bary = f.locator.locate(X)
    out = X[cells < 0]
    print(f"{a.n} points, {len(out) / a.n:.1%} outside the mesh")
    rows = []

    def row(name, t, n):
        rows.append((name, t, n))
        rate = f"{n / t / 1e6:8.2f} M pts/s" if n > 1 else f"{t * 1e6:8.1f} µs"
        print(f"  {name:44s} {t:8.4f} s  {rate}")

    print("user API")
    row("value_and_gradient(X)", median_time(lambda: f.value_and_gradient(X)), a.n)
    import femnav.fem._field as fem_field

    sort_min, fem_field._SORT_MIN = fem_field._SORT_MIN, 1 << 62  # batches in the caller's order
    row("value_and_gradient(X), random order", median_time(lambda: f.value_and_gradient(X)), a.n)
    fem_field._SORT_MIN = sort_min
    row("value(X)", median_time(lambda: f.value(X)), a.n)
    row("control(X)", median_time(lambda: f.control(X)), a.n)
    x1 = X[cells >= 0][:10_000]

    def per_call(g):
        t0 = time.perf_counter()
        for x in x1:
            g(x)
        return (time.perf_counter() - t0) / len(x1)

    row("control(x), one point", float(np.median([per_call(f.control) for _ in range(3)])), 1)
    row("value(x), one point", float(np.median([per_call(f.value) for _ in range(3)])), 1)
    print("raw kernels")
    row("locator.locate(X)", median_time(lambda: f.locator.locate(X)), a.n)
    ok = cells >= 0

    def located():
        c, b = f.locator.locate(X)
        f.evaluate_located(c[c >= 0], b[c >= 0])

    row("locate + evaluate_located (inside)", median_time(located), a.n)
    row("evaluate_located only (inside)",
        median_time(lambda: f.evaluate_located(cells[ok], bary[ok])), int(ok.sum()))
    row("world.part_at (outside points)", median_time(lambda: pr.world.part_at(out)), len(out))
    order = f.locator.spatial_order(X)
    if order is not None:
        row("spatial_order(X)", median_time(lambda: f.locator.spatial_order(X)), a.n)
        Xs = X[order]
        row("locator.locate, tile order", median_time(lambda: f.locator.locate(Xs)), a.n)
        cs, bs = f.locator.locate(Xs)
        ins = cs >= 0
        cs, bs = cs[ins], bs[ins]
        row("evaluate_located only (inside), tile order",
            median_time(lambda: f.evaluate_located(cs, bs)), int(ins.sum()))
    if not a.no_reference:
        from reference import reference_seconds

        ref = reference_seconds(1e6)["total"]
        print(f"reference: pyamg SA + CG, 5-point Poisson, 1e6 unknowns: {ref:.2f} s "
              f"(median of 3); value_and_gradient(X) took {rows[0][1] / ref:.3f} x that")
    return rows


if __name__ == "__main__":
    main()
