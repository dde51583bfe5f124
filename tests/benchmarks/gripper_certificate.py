"""The gripper C-space case of issue 32: does the mesh resolve the collision cost, and
does the closed loop hold its certificate?

The U-shaped gripper and the nut of ``tests/gripper.py`` with a post (a disc of radius
0.35 at (1.9, −1.9)), Σ = 5, λ = 0.1, α = 0.02, collision (and wall) costs 1, 10 and
100, ``n_theta = 18``, h = 0.25 and 0.1. For each: the solve's wall-layer check
(``field.info["wall_layer"]``: width ÷ ρ, the h and n_theta it needs, the collision cost
this mesh resolves) and ``fn.certify`` from (−2, −2, 0) with 100 paths.

Run: ``python tests/benchmarks/gripper_certificate.py`` (about 8 min on 2 cores).
"""

import sys
import time
import warnings
from pathlib import Path

import numpy as np

import femnav as fn
from femnav.cspace import CSpace

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from gripper import gripper_space  # noqa: E402


def main(hs=(0.25, 0.1), costs=(1.0, 10.0, 100.0), n_paths=100):
    base = gripper_space()
    cs = CSpace(base.robot, ((-3.1, -3.03), (3.07, 3.1)),
                obstacles={"nut": base.obstacles["nut"], "post": fn.disc((1.9, -1.9), 0.35)},
                target="nut", ell=base.ell)
    x0 = np.array([[-2.0, -2.0, 0.0]])
    print(f"{'h':>5} {'cost':>6} {'warned':>6} {'width/rho':>9} {'h needed':>9} {'n_theta':>8} "
          f"{'cost ok':>8} {'V(x0)':>7} {'E[cost] ± SE':>18} {'success':>7} {'verdict':>8} {'s':>6}")
    for h in hs:
        for cost in costs:
            pr = fn.NavigationProblem(cs, sigma=5.0, lam=0.1, alpha=0.02,
                                      costs={"goal": 0.0, "obstacle": cost, "wall": cost})
            t = time.perf_counter()
            with warnings.catch_warnings(record=True) as w:
                warnings.simplefilter("always")
                f = fn.solve(pr, h, n_theta=18)
                warned = any("cannot resolve" in str(x.message) for x in w)
                c = fn.certify(f, x0, n_paths=n_paths, seed=0, feynman_kac=False)
            L = f.info["wall_layer"]
            print(f"{h:5.2f} {cost:6.0f} {str(warned):>6} {L['ratio']:9.3g} {L['h_needed']:9.2g} "
                  f"{L['n_theta_needed']:8d} {L['cost_resolved']:8.3g} {c.value[0]:7.3f} "
                  f"{c.mean_cost[0]:9.3f} ± {c.cost_stderr[0]:6.3f} {c.success[0]:7.2f} "
                  f"{c.verdict()[0]:>8} {time.perf_counter() - t:6.1f}", flush=True)


if __name__ == "__main__":
    sys.exit(main())
