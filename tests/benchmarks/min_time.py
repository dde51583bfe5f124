"""The minimum-time regime above the direct limit, against scikit-fmm and a same-run reference.

Two cases (issue 16), each solved with the defaults (``solver="auto"``):

* ``corridor``: a U-shaped corridor of width 1 and centre-line length ≈ 20
  (the box [0, 10] × [0, 3] minus the wall [0, 9] × [1, 2]), goal a disc of
  radius 0.3 at (0.5, 0.5) (cost 0), walls cost 18; σ² = 1, λ = 0.02,
  α = 6.25, so κ = √(2α/(λσ²)) = 25 and Ψ = e^{−φ/λ} reaches e^{−900}.
* ``maze``: the paper's maze (:func:`femnav.geometry.maze_world`), σ² = 2,
  λ = 0.04, α = 100 (κ = 50), costs :data:`femnav.geometry.MAZE_COSTS`.

For G = I and scalar R = λ/σ² the value approaches ``√(2αR)·d`` with d the
geodesic distance to the goal; d comes from ``skfmm.distance`` on a
cell-centred grid (spacing ``--dx``, obstacle cells masked) and is compared
at the mesh nodes with d ≥ 0.5 (away from the goal), at least 0.1 from every
wall and obstacle, and ``√(2αR)·d ≤ 0.9 φ_wall`` (beyond, crashing into a wall
is cheaper than the goal). Printed per case: unknowns, the method, sweeps,
seconds per stage, the max and mean of ``|V/√(2αR) − d|/d``, the same-size
Laplace solve of the same world (α = 0, λ = 1: SA + CG), and the reference
(:func:`reference.reference_seconds`: pyamg SA + CG on a 5-point Poisson
matrix of the same size, median of 3). ``uptime`` before and after.

Run:  nice python tests/benchmarks/min_time.py [--cases corridor maze] [--n 250000]
Runs with one BLAS thread (``OPENBLAS_NUM_THREADS=1`` unless set). Not collected by pytest.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

# one BLAS thread: on a loaded 2-core machine OpenBLAS's threads spin against each
# other in the Krylov solves' vector operations (measured: a 17k-unknown BiCGStab
# 6× slower, numpy's norm 250× slower), which made the reference itself vary 3×
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:0] = [HERE]

import femnav as fn  # noqa: E402
from femnav.geometry import MAZE_COSTS, maze_world  # noqa: E402
from reference import reference_seconds  # noqa: E402

WALL_GAP, GOAL_GAP, MARGIN = 0.1, 0.5, 0.9


def corridor_world():
    """The U-shaped corridor: width 1, centre line ≈ 20 long, goal at its lower-left end."""
    return fn.World(domain=fn.box((0, 0), (10, 3)),
                    obstacles={"wall_in": fn.rectangle((0, 1), (9, 2))},
                    goals={"goal": fn.disc((0.5, 0.5), 0.3)})


def cases():
    """name → (world, problem parameters, goal centre, goal radius, wall cost)."""
    corr = corridor_world()
    return {
        "corridor": (corr, dict(sigma=1.0, lam=0.02, alpha=6.25,
                                costs={"goal": 0.0, "obstacle": 18.0, "wall": 18.0}),
                     (0.5, 0.5), 0.3, 18.0),
        "maze": (maze_world(), dict(sigma=2.0, lam=0.04, alpha=100.0, costs=MAZE_COSTS),
                 (0.0, 0.0), 0.6, MAZE_COSTS["wall"]),
    }


def geodesic(world, goal_c, goal_r, dx):
    """Fast-marching distance to the goal's edge on a cell-centred grid of the world's box.

    Returns an interpolator ``(N, 2) → (N,)`` (NaN in obstacle cells and outside)."""
    import skfmm
    from scipy.interpolate import RegularGridInterpolator

    b = world.domain.section(1e9).bounds()
    lo, hi = np.array(b[:2], float), np.array(b[2:], float)
    nx, ny = (np.round((hi - lo) / dx)).astype(int)
    cx, cy = lo[0] + (np.arange(nx) + 0.5) * dx, lo[1] + (np.arange(ny) + 0.5) * dx
    X, Y = np.meshgrid(cx, cy, indexing="ij")
    part = world.part_at(np.c_[X.ravel(), Y.ravel()]).reshape(nx, ny)
    goal = world.part_names.index(next(iter(world.goals)))
    blocked = (part >= 0) & (part != goal)
    phi0 = np.hypot(X - goal_c[0], Y - goal_c[1]) - goal_r
    D = np.ma.filled(skfmm.distance(np.ma.MaskedArray(phi0, blocked), dx=dx).astype(float),
                     np.nan)
    return RegularGridInterpolator((cx, cy), D, bounds_error=False)


def compare(field, problem_kw, d_at, wall_cost, wall_dist):
    """Relative error of V/√(2αR) against d at the mesh nodes of the comparison region."""
    c = np.sqrt(2 * problem_kw["alpha"] * problem_kw["lam"] / problem_kw["sigma"])
    x = field.basis.doflocs.T
    d = d_at(x)
    keep = np.isfinite(d) & (d >= GOAL_GAP) & (wall_dist >= WALL_GAP) & (c * d <= MARGIN * wall_cost)
    rel = np.abs(field.V[keep] / c - d[keep]) / d[keep]
    return float(rel.max()), float(rel.mean()), int(keep.sum())


def node_wall_distance(wmesh):
    """Distance of each mesh node to the nearest boundary node that is not a goal (KD-tree)."""
    from scipy.spatial import cKDTree

    m = wmesh.mesh
    walls = [f for name, f in m.boundaries.items() if wmesh.part_class[name] != "goal"]
    nodes = np.unique(m.facets[:, np.concatenate(walls)])
    return cKDTree(m.p.T[nodes]).query(m.p.T)[0]


def h_for(world, n):
    return float(np.sqrt(1.86 * world.free_space(0.05).area() / n))  # n ≈ nodes


def run(name, n, dx, repeats):
    world, kw, gc, gr, wall = cases()[name]
    h = h_for(world, n)
    d_at = geodesic(world, gc, gr, dx)
    problem = fn.NavigationProblem(world, **kw)
    t0 = time.perf_counter()
    f = fn.solve(problem, h=h)
    total = time.perf_counter() - t0
    N = f.basis.N
    wd = node_wall_distance(f.wmesh)
    emax, emean, npts = compare(f, kw, d_at, wall, wd)
    lap = fn.NavigationProblem(world, sigma=kw["sigma"], lam=1.0, alpha=0.0, costs=kw["costs"])
    t0 = time.perf_counter()
    fl = fn.solve(lap, mesh=f.wmesh)
    t_lap = time.perf_counter() - t0 + f.info["seconds"]["mesh"]
    ref = reference_seconds(N, repeats=repeats)["total"]
    s, info = f.info["seconds"], f.info
    kh = np.sqrt(2 * kw["alpha"] / (kw["lam"] * kw["sigma"])) * h
    return (f"{name:9s} {N:>8} κh={kh:4.2f} {info.get('method', info['solver'])[:34]:34s} "
            f"{info['sweeps']:>2} {s['mesh']:6.2f} {s['assemble']:6.2f} {s['solve']:7.2f} "
            f"{total:7.2f} | Laplace {t_lap:6.2f} ({fl.info.get('method', 'lu')[:12]}) | "
            f"ref {ref:5.2f} | ratio {total / ref:5.1f} (Laplace {t_lap / ref:4.1f}) | "
            f"rel err max {emax:.2%} mean {emean:.2%} ({npts} nodes)")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", nargs="+", default=["corridor", "maze"])
    ap.add_argument("--n", type=float, default=250_000)
    ap.add_argument("--dx", type=float, default=0.01)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    print(subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    reference_seconds(1e4, repeats=1)  # warm-up
    for name in args.cases:
        print(run(name, int(args.n), args.dx, args.repeats), flush=True)
    print(subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())


if __name__ == "__main__":
    main()
