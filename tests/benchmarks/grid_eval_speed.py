"""Evaluation speed of an n-D grid field beside scipy.ndimage.map_coordinates(order=1)
(not a pytest module).

Run from the repository root::

    python tests/benchmarks/grid_eval_speed.py [--dim 5] [--h 0.125] [--n 1000000]

A box (−1, 1)ⁿ with a costly ball and a goal ball (tests/test_grid_eval.py's world),
solved on the grid; 1e6 uniform points. Reported (median of 3): ``value(X)`` and
``value_and_gradient(X)`` compiled, the same with the numpy formulas
(``femnav.grid._field.HAVE_NUMBA = False``: the implementation before), and
``map_coordinates(V, coords, order=1)`` on the same nodal array (the plain
multilinear interpolant of V: no log space, no gradient, no cut cells).
"""

import argparse
import pathlib
import sys
import time

import numpy as np

if "PYTHONPATH" not in __import__("os").environ:
    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[2]))

import femnav as fn  # noqa: E402
import femnav.grid._field as grid_field  # noqa: E402


def median_time(f, repeat=3):
    """Median wall and CPU seconds of ``repeat`` calls."""
    ts, cs = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        f()
        ts.append(time.perf_counter() - t0)
        cs.append(time.process_time() - c0)
    return float(np.median(ts)), float(np.median(cs))


def main(argv=None):
    from scipy.ndimage import map_coordinates

    ap = argparse.ArgumentParser()
    ap.add_argument("--dim", type=int, default=5)
    ap.add_argument("--h", type=float, default=0.125)
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--no-numpy", action="store_true", help="skip the numpy formulas' rows")
    a = ap.parse_args(argv)
    n = a.dim
    c = np.r_[0.1, 0.1, np.zeros(n - 2)]
    g = np.r_[0.5, 0.5, np.zeros(n - 2)]
    world = fn.ImplicitWorld(bounds=[(-1, 1)] * n,
                             obstacles={"ball": lambda X: np.linalg.norm(X - c, axis=1) - 0.3},
                             goals={"goal": lambda X: np.linalg.norm(X - g, axis=1) - 0.3})
    t0 = time.perf_counter()
    f = fn.solve(fn.NavigationProblem(world, sigma=0.5, lam=0.5,
                                      costs={"goal": 0.0, "ball": 6.0, "wall": 6.0}), a.h)
    print(f"{n}D, h = {a.h}: {f.V.size} nodes, solved in {time.perf_counter() - t0:.1f} s")
    X = np.random.default_rng(0).uniform(-1, 1, (a.n, n))
    f.value_and_gradient(X[:100])
    coords = ((X - f.origin) / f.h).T
    rows = []
    for name, fun in (("value(X) compiled", lambda: f.value(X)),
                      ("value_and_gradient(X) compiled", lambda: f.value_and_gradient(X)),
                      ("map_coordinates(order=1)", lambda: map_coordinates(f.V, coords, order=1))):
        rows.append((name, median_time(fun)))
    if not a.no_numpy:
        grid_field.HAVE_NUMBA = False
        for name, fun in (("value(X) numpy formulas", lambda: f.value(X)),
                          ("value_and_gradient(X) numpy formulas",
                           lambda: f.value_and_gradient(X))):
            rows.append((name, median_time(fun)))
        grid_field.HAVE_NUMBA = True
    for name, (t, c) in rows:
        print(f"  {name:40s} wall {t:8.3f} s  cpu {c:8.3f} s  {a.n / c / 1e6:6.2f} M pts/s (cpu)")


if __name__ == "__main__":
    main()
