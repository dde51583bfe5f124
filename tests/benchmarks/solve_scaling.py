"""Solve-time scaling on the demo (corridor) world, screened problem.

Run:  python tests/benchmarks/solve_scaling.py [--sizes 1e4 1e5 1e6] [--solver auto]
      [--order 1|2] [--reference] [--breakdown]

For each target number of unknowns (P1 vertices, or P2 DOFs with ``--order 2``)
prints mesh, assembly, solve and total seconds, the solver used with its
iterations, and the log–log slope of solve and total time against unknowns;
``--reference`` adds the same-run reference (pyamg SA + CG on a 5-point Poisson
matrix of as many unknowns, median of 3, one BLAS thread) and the ratio;
``--breakdown`` the seconds of the solve stage's parts (the V estimate, the
symmetry test, the multigrid setup, the Krylov iterations). Not collected by
pytest.
"""

import argparse
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the reference (see reference.py)
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np

import femnav as fn
from femnav.geometry import corridor_world


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", nargs="+", type=float, default=[1e4, 1e5, 1e6])
    ap.add_argument("--solver", default="auto")
    ap.add_argument("--alpha", type=float, default=1.0)
    ap.add_argument("--order", type=int, default=1, choices=(1, 2))
    ap.add_argument("--reference", action="store_true")
    ap.add_argument("--breakdown", action="store_true")
    args = ap.parse_args()
    parts = _instrument() if args.breakdown else None
    world = corridor_world(1.5)
    problem = fn.NavigationProblem(world, sigma=2.0, lam=1.0, alpha=args.alpha,
                                   costs={"goal": 0.0, "obstacle": 20.0, "wall": 20.0})
    area = world.free_space(0.05).area()
    rows = []
    print(f"{'unknowns':>9} {'mesh':>6} {'assemble':>8} {'solve':>6} {'total':>6}  solver")
    for n in args.sizes:
        # ~2 triangles per vertex; a P2 mesh of the same DOFs has 4× fewer vertices
        h = 0.81 * np.sqrt(area / (n * 0.5 * 0.433 * 1.6)) * args.order
        t0 = time.perf_counter()
        f = fn.solve(problem, h=h, solver=args.solver, order=args.order)
        total = time.perf_counter() - t0
        s = f.info["seconds"]
        rows.append((f.basis.N, s["mesh"], s["assemble"], s["solve"], total))
        print(f"{f.basis.N:>9} {s['mesh']:6.2f} {s['assemble']:8.2f} {s['solve']:6.2f} "
              f"{total:6.2f}  {f.info['solver']} it={f.info.get('iterations')} "
              f"sweeps={f.info['sweeps']} res={f.info.get('residual'):.1e}", flush=True)
        if parts is not None:
            print(f"{'':>9} solve stage: " + ", ".join(f"{k} {v:.2f}" for k, v in parts.items()),
                  flush=True)
            parts.clear()
        if args.reference:
            from reference import reference_seconds

            ref = reference_seconds(f.basis.N, repeats=3)["total"]
            print(f"{'':>9} reference {ref:.2f} s, ratio {total / ref:.1f}x, "
                  f"load {os.getloadavg()[0]:.1f}", flush=True)
    r = np.array(rows)
    if len(r) > 1:
        for k, name in ((3, "solve"), (4, "total")):
            slope = np.polyfit(np.log(r[:, 0]), np.log(r[:, k]), 1)[0]
            print(f"log-log slope of {name} time vs unknowns: {slope:.2f}")


def _instrument() -> dict:
    """Wrap the solve stage's parts to add up their seconds (name → seconds)."""
    import femnav.fem._solve as drv
    import femnav.linalg._linear as lin

    spent = {}

    def timed(mod, name, label):
        fun = getattr(mod, name)

        def wrapper(*a, **k):
            t0 = time.perf_counter()
            try:
                return fun(*a, **k)
            finally:
                spent[label] = spent.get(label, 0.0) + time.perf_counter() - t0
        setattr(mod, name, wrapper)

    timed(drv, "estimate_value", "V estimate")
    # the symmetry test is scaled_system's pass (with the scaled system where it is used);
    # trees before it have the separate asymmetry
    timed(lin, "scaled_system" if hasattr(lin, "scaled_system") else "asymmetry",
          "symmetry test")
    timed(lin, "sa_hierarchy", "SA setup")
    timed(lin, "pointwise_cg", "CG")
    timed(lin, "_direct", "LU")
    timed(lin, "_amg_chain", "AMG-Krylov (scaled)")
    return spent


if __name__ == "__main__":
    main()
