"""Closed-loop rollouts of a 4D grid field beside the 2D mesh kernel (not a pytest module).

Run from the repository root::

    python tests/benchmarks/grid_rollout_speed.py [--paths 1000] [--steps 1000]

4D: the box (−1, 1)⁴ with a costly ball and a goal ball, h = 1/6
(tests/test_implicit_closed_loop.py's ``ball_field_4d``), the numpy steps with the
user's functions called per step; 2D: the disc world of tests/test_wall_noise.py,
P1 h = 0.07, the compiled kernel. Both ``paths`` paths, at most ``steps`` steps
(``max_steps``), the same start distance class; reported: CPU seconds, total steps
taken, and the ratio (the goal: 4D within 3× the 2D time for the same count).
"""

import argparse
import pathlib
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
if "PYTHONPATH" not in __import__("os").environ:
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
    a = ap.parse_args(argv)
    f4 = ball_field_4d()
    world = fn.World(fn.box((-1, -1), (1, 1)), obstacles={"ball": fn.disc((0.1, 0.1), 0.3)},
                     goals={"goal": fn.disc((0.6, 0.6), 0.25)})
    f2 = fn.solve(fn.NavigationProblem(world, sigma=0.5, lam=0.5,
                                       costs={"goal": 0.0, "obstacle": 6.0, "wall": 6.0}), h=0.07)
    x4, x2 = np.array([-0.4, -0.4, -0.1, 0.0]), np.array([-0.4, -0.4])
    f4.simulate(x4, n_paths=4, seed=0, max_steps=10)
    f2.simulate(x2, n_paths=4, seed=0, max_steps=10)
    rows = []
    for name, f, x in (("2D mesh P1 (compiled kernel)", f2, x2), ("4D grid (numpy steps)", f4, x4)):
        r, wall, cpu = timed(lambda: f.simulate(x, n_paths=a.paths, seed=0, max_steps=a.steps))
        rows.append(cpu)
        print(f"  {name:30s} wall {wall:7.2f} s  cpu {cpu:7.2f} s  goal {np.mean(r.outcome == 'goal'):.3f}")
    print(f"  4D / 2D (cpu): {rows[1] / rows[0]:.1f}   (goal ≤ 3)")


if __name__ == "__main__":
    main()
