"""Solve-time scaling on the demo (corridor) world, screened problem.

Run:  python tests/benchmarks/solve_scaling.py [--sizes 1e4 1e5 1e6] [--solver auto]

For each target number of P1 unknowns prints mesh, assembly, solve and total
seconds, the solver used with its iterations, and the log–log slope of solve
and total time against unknowns. Not collected by pytest.
"""

import argparse
import time

import numpy as np

import femnav as fn
from femnav.geometry import corridor_world


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", nargs="+", type=float, default=[1e4, 1e5, 1e6])
    ap.add_argument("--solver", default="auto")
    ap.add_argument("--alpha", type=float, default=1.0)
    args = ap.parse_args()
    world = corridor_world(1.5)
    problem = fn.NavigationProblem(world, sigma=2.0, lam=1.0, alpha=args.alpha,
                                   costs={"goal": 0.0, "obstacle": 20.0, "wall": 20.0})
    area = world.free_space(0.05).area()
    rows = []
    print(f"{'unknowns':>9} {'mesh':>6} {'assemble':>8} {'solve':>6} {'total':>6}  solver")
    for n in args.sizes:
        h = 0.81 * np.sqrt(area / (n * 0.5 * 0.433 * 1.6))  # ~2 triangles per vertex
        t0 = time.perf_counter()
        f = fn.solve(problem, h=h, solver=args.solver)
        total = time.perf_counter() - t0
        s = f.info["seconds"]
        rows.append((f.basis.N, s["mesh"], s["assemble"], s["solve"], total))
        print(f"{f.basis.N:>9} {s['mesh']:6.2f} {s['assemble']:8.2f} {s['solve']:6.2f} "
              f"{total:6.2f}  {f.info['solver']} it={f.info.get('iterations')} "
              f"sweeps={f.info['sweeps']} res={f.info.get('residual'):.1e}", flush=True)
    r = np.array(rows)
    if len(r) > 1:
        for k, name in ((3, "solve"), (4, "total")):
            slope = np.polyfit(np.log(r[:, 0]), np.log(r[:, k]), 1)[0]
            print(f"log-log slope of {name} time vs unknowns: {slope:.2f}")


if __name__ == "__main__":
    main()
