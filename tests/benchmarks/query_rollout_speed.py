"""Speed of field queries and rollouts.

Plain script: ``python tests/benchmarks/query_rollout_speed.py [--quick]``.

Measures, on the paper's corridor world meshed with about 1e5 triangles (P1):

* value + gradient throughput for a batch of 1e6 points inside the free
  space (target ≥ 1e6 queries/s);
* single-point ``field.control(x)`` latency, median over many calls
  (target < 50 µs);
* closed-loop rollouts: 1e4 paths × 1e3 Euler–Maruyama steps with u* from
  the field (and the passive u = 0 case), as path-steps per second.

Prints the median of several repeats of each; ``--quick`` for a smoke run.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import femnav as fn
from femnav.geometry import CORRIDOR_PARAMETERS
from femnav.paths import simulate


def median_time(fn_, repeats, cpu=False):
    """Median wall-clock (or process CPU) seconds of ``fn_()`` over ``repeats`` calls."""
    clock = time.process_time if cpu else time.perf_counter
    ts = []
    for _ in range(repeats):
        t0 = clock()
        fn_()
        ts.append(clock() - t0)
    return float(np.median(ts))


def main(quick=False):
    problem = fn.NavigationProblem(fn.corridor_world(1.5), **CORRIDOR_PARAMETERS)
    t0 = time.perf_counter()
    field = fn.solve(problem, h=0.1 if quick else 0.055)
    t_solve = time.perf_counter() - t0
    t0 = time.perf_counter()
    field.locator, field.nodal_gradient, field.rollout_domain  # built once, cached
    t_setup = time.perf_counter() - t0
    print(f"mesh: {field.mesh.nelements} triangles, {field.mesh.nvertices} vertices; "
          f"solve {t_solve:.2f} s, locator + recovery + rollout domain {t_setup:.2f} s")

    rng = np.random.default_rng(0)
    n = 100_000 if quick else 1_000_000
    x = rng.uniform(0, 10, (int(1.5 * n), 2))
    x = x[field.contains(x)][:n]
    t = median_time(lambda: field.value_and_gradient(x), 3 if quick else 7)
    print(f"value+gradient, batch of {len(x)}: median {t:.3f} s = {len(x) / t / 1e6:.2f} M "
          "queries/s (target >= 1)")
    t = median_time(lambda: field.gradient(x), 3 if quick else 5)
    print(f"gradient only: {len(x) / t / 1e6:.2f} M queries/s")

    calls = 2_000 if quick else 20_000
    pts = x[:calls]
    for name, f in (("control", field.control), ("value", field.value),
                    ("contains", field.contains)):
        ts = np.empty(calls)
        for i, p in enumerate(pts):
            t0 = time.perf_counter()
            f(p)
            ts[i] = time.perf_counter() - t0
        print(f"single-point {name}: median {np.median(ts) * 1e6:.1f} µs, "
              f"90% {np.quantile(ts, 0.9) * 1e6:.1f} µs over {calls} calls"
              + (" (target < 50)" if name == "control" else ""))

    n_paths, n_steps, dt = (2_000, 200, 1e-4) if quick else (10_000, 1_000, 1e-4)
    x0 = np.array([1.5, 2.0])
    for controlled in (True, False):
        out = {}

        def run():
            out["r"] = simulate(field, x0, n_paths=n_paths, dt=dt, t_max=n_steps * dt,
                                seed=0, controlled=controlled)
        t = median_time(run, 1 if quick else 3)
        t_cpu = median_time(run, 1 if quick else 3, cpu=True)
        r = out["r"]
        steps = np.where(r.outcome == "timeout", r.t_max, r.exit_time).sum() / dt
        print(f"rollouts ({'u*' if controlled else 'u = 0'}): {n_paths} paths x {n_steps} "
              f"steps: median {t:.2f} s wall, {t_cpu:.2f} s CPU, {steps / t / 1e6:.2f} M "
              f"path-steps/s ({r.timeout:.1%} still running at the end)")

    starts = x[:200]
    t = median_time(lambda: field.descend(starts), 1 if quick else 3)
    print(f"descend: 200 starts to the goal in {t:.2f} s")

    p2 = fn.solve(problem, h=0.2 if quick else 0.1, order=2)
    xs = x[p2.contains(x)]
    t = median_time(lambda: p2.value_and_gradient(xs), 3)
    ts = np.empty(calls)
    for i, p in enumerate(xs[:calls]):
        t0 = time.perf_counter()
        p2.control(p)
        ts[i] = time.perf_counter() - t0
    print(f"P2 ({p2.mesh.nelements} triangles): value+gradient {len(xs) / t / 1e6:.2f} M "
          f"queries/s; single-point control median {np.median(ts) * 1e6:.1f} µs")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes (smoke run)")
    main(ap.parse_args().quick)
