"""One time step of a finite-horizon solve against a stationary solve of the same problem.

Run:  python tests/benchmarks/horizon_step.py [--unknowns 1e5] [--steps 50] [--scheme euler]

A 2D world with obstacles and a dock (screened, α = 0.5), meshed once at about
``--unknowns`` P1 unknowns. Prints, in the same run:

* the reference: pyamg SA + CG on a 5-point Poisson matrix of as many unknowns
  (median of 3, ``reference.py``);
* the stationary solve on that mesh (``fn.solve(problem, mesh=...)``, median of 3);
* the horizon solve with ``--steps`` steps (``dt = T / steps``): total seconds,
  seconds per step, the share of steps that reused the factorization or multigrid,
  and the peak memory of the process;
* the ratio (one step) ÷ (stationary solve): the issue's goal is ≤ 0.25.

Not collected by pytest.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from reference import reference_seconds  # noqa: E402

import femnav as fn  # noqa: E402


def world():
    return fn.World(fn.box((0, 0), (6, 4)),
                    {"a": fn.disc((2.0, 2.0), 0.6), "b": fn.rectangle((3.5, 0.5), (4.2, 2.8))},
                    {"dock": fn.disc((5.4, 3.4), 0.3)})


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--unknowns", type=float, default=1e5)
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--scheme", default="euler", choices=("euler", "bdf2"))
    args = ap.parse_args()
    w = world()
    area = 24 - np.pi * 0.36 - 0.7 * 2.3
    h = float(np.sqrt(area * 2 / (np.sqrt(3) * args.unknowns)) * 1.07)
    mesh = fn.mesh_world(w, h)
    n = mesh.mesh.p.shape[1]
    ref = reference_seconds(n)
    costs = {"dock": 0.0, "obstacle": 10.0, "wall": 10.0}
    stat = fn.NavigationProblem(w, sigma=0.5, lam=0.5, alpha=0.5, costs=costs)
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        fn.solve(stat, mesh=mesh)
        times.append(time.perf_counter() - t0)
    t_stat = statistics.median(times)
    prob = stat.with_costs(horizon=5.0, terminal_cost=10.0)
    t0 = time.perf_counter()
    f = fn.solve(prob, mesh=mesh, dt=5.0 / args.steps, time_scheme=args.scheme)
    total = time.perf_counter() - t0
    per = statistics.median(f.info["seconds"]["per_step"])  # a step that reused the LU / multigrid
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    print(f"unknowns {n}  (h = {h:.4f}); reference SA+CG {ref['total']:.3f} s (median of 3)")
    print(f"stationary solve      {t_stat:8.3f} s   ({t_stat / ref['total']:.2f}× reference)")
    print(f"horizon, {f.info['steps']} steps    {total:8.3f} s total, median step {per:.4f} s, "
          f"{f.info.get('reused', 0)} of {f.info['steps']} steps reused, levels "
          f"{f.info['bytes'] / 2**20:.1f} MiB, peak RSS {peak:.2f} GiB")
    print(f"median step ÷ stationary solve = {per / t_stat:.3f}  (goal ≤ 0.25)")


if __name__ == "__main__":
    main()
