"""The reference every femnav timing is reported against, measured in the same run.

pyamg's smoothed aggregation + CG (setup and solve to a relative residual of
1e-10) on the 5-point Poisson matrix of an m × m grid with m² ≈ n unknowns: the
cost of one multigrid solve of the same size on this machine, now. Machines
differ by 3–4× and are noisy, so femnav's benchmarks print their seconds next to
this number (median of ``repeats`` runs) and report the ratio.

Run alone:  python tests/benchmarks/reference.py [--sizes 1e4 1e5 1e6]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def poisson_5pt(m: int):
    """The 5-point Laplacian of an ``m × m`` interior grid (Dirichlet), CSR."""
    import pyamg

    return pyamg.gallery.poisson((m, m), format="csr")


def reference_seconds(n: float, repeats: int = 3, tol: float = 1e-10) -> dict:
    """Median seconds of SA setup + CG solve at about ``n`` unknowns, and its parts.

    Returns
    -------
    dict
        ``unknowns``, ``setup``, ``solve``, ``total`` (medians, seconds), ``iterations``.
    """
    import pyamg

    m = max(4, int(round(np.sqrt(n))))
    A = poisson_5pt(m)
    b = np.random.default_rng(0).random(A.shape[0])
    setups, solves, its = [], [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        ml = pyamg.smoothed_aggregation_solver(A)
        t1 = time.perf_counter()
        res = []
        ml.solve(b, tol=tol, accel="cg", residuals=res, maxiter=500)
        t2 = time.perf_counter()
        setups.append(t1 - t0)
        solves.append(t2 - t1)
        its.append(len(res) - 1)
    setup, solve = statistics.median(setups), statistics.median(solves)
    return {"unknowns": A.shape[0], "setup": setup, "solve": solve,
            "total": statistics.median([a + b for a, b in zip(setups, solves)]),
            "iterations": int(statistics.median(its))}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", nargs="+", type=float, default=[1e4, 1e5, 1e6])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    print(f"{'unknowns':>9} {'setup':>7} {'solve':>7} {'total':>7} {'it':>4}   (medians, s)")
    for n in args.sizes:
        r = reference_seconds(n, args.repeats)
        print(f"{r['unknowns']:>9} {r['setup']:7.3f} {r['solve']:7.3f} {r['total']:7.3f} "
              f"{r['iterations']:>4}")


if __name__ == "__main__":
    main()
