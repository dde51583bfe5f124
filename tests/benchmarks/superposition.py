"""Superposition benchmark: time per extra cost vector against a full solve (not a pytest module).

Run from the repository root::

    python tests/benchmarks/superposition.py [--sizes 0.1,0.05,0.025] [--alpha 0.1]

World: the warehouse of ``examples/ex10_superposition.py`` (12 × 8, three shelf
rows, four docks in the wall), P1, direct or AMG solves as ``solver="auto"``
picks them. Per mesh size: DOFs, basis functions, the setup of
:func:`femnav.solve_basis` (reference solve + one solve per basis function),
a full :func:`femnav.solve` on the same mesh for a new cost vector (median of
3), the composition ``basis.field(costs)`` (median of 50; V by log-sum-exp and
the field object), the composed field's first ``control`` query (which builds
its gradient recovery) and ``probabilities`` at 1000 points, and max |ΔV| /
range of V against the re-solve. Times are wall-clock; the process CPU time of
the solve is printed too (on a loaded machine it is the better guide).
"""

import argparse
import pathlib
import runpy
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[2]))

import femnav as fn

ROOT = pathlib.Path(__file__).resolve().parents[2]


def _median(fn_, repeat):
    times, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn_()
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return float(np.median(times)), float(np.median(cpu)), out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="0.1,0.05,0.025")
    ap.add_argument("--alpha", type=float, default=0.1)
    args = ap.parse_args(argv)
    import os

    os.environ["FEMNAV_EXAMPLES_COARSE"] = "1"  # only the world is taken from the example
    ex = runpy.run_path(str(ROOT / "examples" / "ex10_superposition.py"), run_name="bench")
    world = ex["WORLD"]
    states = ex["dispatcher_states"](60, seed=3)

    def problem(costs=None):
        return fn.NavigationProblem(world, sigma=0.5, lam=1.0, alpha=args.alpha,
                                    costs={"wall": 20.0, "obstacle": 20.0, **(costs or {})})

    print(f"{'h':>6} {'DOFs':>8} {'G':>3} {'setup s':>8} {'solve s':>8} {'cpu s':>7} "
          f"{'field ms':>9} {'cpu ms':>7} {'1st query ms':>12} {'P(1e3) ms':>9} "
          f"{'speedup':>8} {'cpu speedup':>11} {'max dV/range':>12}")
    for h in (float(s) for s in args.sizes.split(",")):
        t0 = time.perf_counter()
        basis = fn.solve_basis(problem(), h=h, parts=list(ex["DOCKS"]))
        setup = time.perf_counter() - t0
        mesh = basis.reference.wmesh
        t_solve, c_solve, g = _median(lambda: fn.solve(problem(states[0]), mesh=mesh), 3)
        it = iter(states * 2)
        t_field, c_field, _ = _median(lambda: basis.field(next(it)), 50)
        f = basis.field(states[0])
        t0 = time.perf_counter()
        f.control(np.array([6.0, 3.0]))
        t_query = time.perf_counter() - t0
        x = np.random.default_rng(0).uniform((0, 0), (12, 8), size=(1000, 2))
        t_prob, _, _ = _median(lambda: basis.probabilities(x, states[0]), 5)
        err = np.max(np.abs(f.V - g.V)) / np.ptp(g.V)
        print(f"{h:6.3f} {len(g.V):8d} {len(basis.groups):3d} {setup:8.2f} {t_solve:8.3f} "
              f"{c_solve:7.3f} {1e3 * t_field:9.2f} {1e3 * c_field:7.2f} {1e3 * t_query:12.1f} "
              f"{1e3 * t_prob:9.2f} {t_solve / t_field:8.0f} {c_solve / max(c_field, 1e-6):11.0f} "
              f"{err:12.1e}", flush=True)


if __name__ == "__main__":
    main()
