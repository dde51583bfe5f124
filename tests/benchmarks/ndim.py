"""Implicit worlds in 4 to 6 dimensions: unknowns, peak memory and seconds per stage.

Run:  python tests/benchmarks/ndim.py [--cases 4:0.1 5:0.12 6:0.2] [--max-minutes 15]

Each case is the n-ball shell (goal ball r < 0.2 inside the ball r < 1, whose
outside is an obstacle; Laplace, Σ = I, λ = 1, costs 0 / 3) on the grid of
spacing h over [−1.05, 1.05]ⁿ, solved by ``fn.solve`` (multigrid) in its own
process, so that the peak resident memory (``ru_maxrss``) is that case's. It
prints the grid, the unknowns, classify / assemble / solve seconds, the peak
memory, and the max and mean |V − V_exact| (Ψ = A + B r^{2−n}) at 2000 random
points 0.1 away from both spheres. Also the same-run reference: pyamg SA + CG
on a 5-point Poisson matrix with as many unknowns (capped at 4e6). Not
collected by pytest.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
HERE = os.path.dirname(os.path.abspath(__file__))

CHILD = r"""
import json, resource, sys, time
import numpy as np
import femnav as fn
n, h = int(sys.argv[1]), float(sys.argv[2])
world = fn.ImplicitWorld(bounds=[(-1.05, 1.05)] * n,
                         obstacles={"outside": lambda X: 1.0 - np.linalg.norm(X, axis=1)},
                         goals={"goal": lambda X: np.linalg.norm(X, axis=1) - 0.2})
problem = fn.NavigationProblem(world, sigma=1.0, lam=1.0,
                               costs={"goal": 0.0, "outside": 3.0, "wall": 3.0})
t0 = time.perf_counter()
field = fn.solve(problem, h)
total = time.perf_counter() - t0
gb = np.exp(-3.0)
B = (1 - gb) / (0.2 ** (2 - n) - 1.0)
A = 1 - B * 0.2 ** (2 - n)
rng = np.random.default_rng(0)
X = rng.normal(size=(2000, n))
r = rng.uniform(0.3, 0.9, len(X))
X *= (r / np.linalg.norm(X, axis=1))[:, None]
err = np.abs(field.value(X) + np.log(A + B * r ** (2 - n)))
print(json.dumps({"n": n, "h": h, "grid": field.info["grid"], "unknowns": field.info["unknowns"],
                  "seconds": field.info["seconds"], "total": total,
                  "method": field.info.get("method", field.info.get("solver")),
                  "iterations": field.info.get("iterations"),
                  "peak_GiB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20,
                  "max_err": float(np.nanmax(err)), "mean_err": float(np.nanmean(err))}))
"""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", nargs="+", default=["4:0.1", "5:0.12", "6:0.2"],
                    help="n:h pairs")
    ap.add_argument("--max-minutes", type=float, default=15.0)
    args = ap.parse_args()
    sys.path.insert(0, HERE)
    from reference import reference_seconds

    print("uptime:", subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    print("| n | h | grid | unknowns | classify s | assemble s | solve s | total s | peak GiB "
          "| method | max / mean error | ref s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for case in args.cases:
        n, h = case.split(":")
        t0 = time.time()
        try:
            out = subprocess.run([sys.executable, "-c", CHILD, n, h], capture_output=True,
                                 text=True, timeout=60 * args.max_minutes)
        except subprocess.TimeoutExpired:
            print(f"| {n} | {h} | – | – | – | – | – | > {args.max_minutes:g} min | – | – | – | – |")
            continue
        if out.returncode != 0:
            print(f"| {n} | {h} | failed: {out.stderr.strip().splitlines()[-1][:80]} |")
            continue
        r = json.loads(out.stdout.strip().splitlines()[-1])
        ref = reference_seconds(min(r["unknowns"], 4_000_000), repeats=1)["total"]
        s = r["seconds"]
        print(f"| {r['n']} | {r['h']:g} | {'×'.join(map(str, r['grid']))} | {r['unknowns']:,} | "
              f"{s['classify']:.1f} | {s['assemble']:.1f} | {s['solve']:.1f} | {r['total']:.1f} | "
              f"{r['peak_GiB']:.2f} | {r['method']}, {r['iterations']} it | "
              f"{r['max_err']:.3g} / {r['mean_err']:.3g} | {ref:.1f} |", flush=True)
        del t0
    print("uptime:", subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())


if __name__ == "__main__":
    main()
