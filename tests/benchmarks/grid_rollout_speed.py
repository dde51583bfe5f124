"""Closed-loop rollouts of a 4D grid field beside the 2D mesh kernel (not a pytest module).

Run from the repository root::

    python tests/benchmarks/grid_rollout_speed.py [--paths 1000] [--steps 1000]

4D: the box (−1, 1)⁴ with a costly ball and a goal ball, h = 1/6
(tests/test_implicit_closed_loop.py's ``ball_field_4d``), the numpy steps with the
user's functions called per step; 2D: the disc world of tests/test_wall_noise.py,
P1 h = 0.07, the compiled kernel. Both ``paths`` paths, at most ``steps`` steps
(``max_steps``), the same start distance class; reported: CPU seconds (median of
``--repeats``), and the ratio (the goal: 4D within 3× the 2D time for the same count),
beside the same-run reference (pyamg SA + CG on a 5-point Poisson matrix of as many
unknowns as the 4D grid, median of 3).

Both fields first run a warm-up of 50 full-length paths: a short warm-up that never
reaches a wall leaves the wall layers' kernels to compile inside the timed run when
numba's cache is cold (after a change to femnav's sources, or on a fresh copy), which
is first-use time (``first_use.py``), not rollout speed.
"""

import argparse
import os
import pathlib
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the reference (see reference.py)

import numpy as np  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]
if "PYTHONPATH" not in os.environ:
    sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

import femnav as fn  # noqa: E402


def timed(f):
    t0, c0 = time.perf_counter(), time.process_time()
    r = f()
    return r, time.perf_counter() - t0, time.process_time() - c0


def main(argv=None):
    from test_implicit_closed_loop import ball_field_4d

    ap = argparse.ArgumentParser()
    ap.add_argument("--paths", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args(argv)
    f4 = ball_field_4d()
    world = fn.World(fn.box((-1, -1), (1, 1)), obstacles={"ball": fn.disc((0.1, 0.1), 0.3)},
                     goals={"goal": fn.disc((0.6, 0.6), 0.25)})
    f2 = fn.solve(fn.NavigationProblem(world, sigma=0.5, lam=0.5,
                                       costs={"goal": 0.0, "obstacle": 6.0, "wall": 6.0}), h=0.07)
    x4, x2 = np.array([-0.4, -0.4, -0.1, 0.0]), np.array([-0.4, -0.4])
    for f, x in ((f4, x4), (f2, x2)):
        f.simulate(x, n_paths=50, seed=1, max_steps=a.steps)  # every kernel, walls included
    from reference import reference_seconds

    n4 = int(np.size(f4.V))
    ref = reference_seconds(n4)["total"]
    print(f"  reference: pyamg SA + CG, 5-point Poisson, {n4} unknowns: {ref:.3f} s (median of 3)")
    rows = []
    for name, f, x in (("2D mesh P1 (compiled kernel)", f2, x2), ("4D grid (numpy steps)", f4, x4)):
        runs = [timed(lambda: f.simulate(x, n_paths=a.paths, seed=0, max_steps=a.steps))
                for _ in range(a.repeats)]
        wall, cpu = np.median([w for _, w, _ in runs]), np.median([c for _, _, c in runs])
        rows.append(cpu)
        print(f"  {name:30s} wall {wall:7.2f} s  cpu {cpu:7.2f} s  (median of {a.repeats}; "
              f"{cpu / ref:.2f} x reference)  goal {np.mean(runs[0][0].outcome == 'goal'):.3f}")
    print(f"  4D / 2D (cpu): {rows[1] / rows[0]:.1f}   (goal ≤ 3)")


if __name__ == "__main__":
    main()
