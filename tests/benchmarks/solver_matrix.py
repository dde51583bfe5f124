"""The solver matrix: regime × order × dimension × size, against a same-run multigrid reference.

Run:  python tests/benchmarks/solver_matrix.py [--quick] [--sizes 1e4 1e5 1e6]
      [--regimes laplace screened_small ...] [--orders 1 2] [--dims 2 3]

Regimes (λ = 1, σ² = 1 unless said): ``laplace`` (α = 0); ``screened_small``,
``screened_one``, ``screened_large`` (κh = 0.1, 1, 10 with κ = √(2α/(λσ²)) and
h the target mesh size); ``drift`` (a rotation f = c(−y, x), Péclet
|f|·L/σ² = 100); ``aniso`` (Laplace, Σ eigenvalue ratio 1e6, costs 0 and 20).
2D on the annulus 0.5 < r < 2, 3D on the spherical shell: both have exact
solutions for Laplace and screened (radial Bessel / sinh), whose max |V − V_exact|
over the DOFs is printed; ``aniso`` prints the largest violation of
min φ ≤ V ≤ max φ instead. Each row: unknowns, the solver and method chosen,
iterations, sweeps, seconds of mesh / assemble / solve / total, the error, and
``ratio`` = total / the reference (:func:`reference.reference_seconds`: pyamg
SA + CG on a 5-point Poisson matrix of the same size, medians, measured in
this run). ``--quick``: sizes ≤ 1e5. Prints ``uptime`` before and after.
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
sys.path[:0] = [HERE, os.path.dirname(HERE)]

import femnav as fn  # noqa: E402
import femnav.geometry as g  # noqa: E402
from exact import annulus_log_psi  # noqa: E402
from reference import reference_seconds  # noqa: E402

A, B, PHI_B = 0.5, 2.0, 3.0
REGIMES = ("laplace", "screened_small", "screened_one", "screened_large", "drift", "aniso")
KAPPA_H = {"screened_small": 0.1, "screened_one": 1.0, "screened_large": 10.0}


def shell_log_psi(r, kappa, lam=1.0):
    """log Ψ on the 3D shell A < r < B, Ψ = 1 at A and e^{−PHI_B/λ} at B."""
    ga, gb = 1.0, np.exp(-PHI_B / lam)
    if kappa == 0:
        t = (1 / A - 1 / r) / (1 / A - 1 / B)
        return np.log(ga * (1 - t) + gb * t)
    k = kappa  # (rΨ)'' = κ²(rΨ); sinh ratios in a stable form
    def sh(x):  # log sinh(kx), x ≥ 0
        return k * x + np.log1p(-np.exp(-2 * k * np.maximum(x, 1e-300))) - np.log(2)
    with np.errstate(divide="ignore"):
        ta = np.log(ga * A) + sh(B - r) - sh(B - A)
        tb = np.log(gb * B) + sh(r - A) - sh(B - A)
    return np.logaddexp(ta, tb) - np.log(r)


def case(regime, order, dim, n):
    """Problem, h and the exact V (a function of the DOF coordinates, or None)."""
    if dim == 2:
        world = fn.World(fn.disc((0, 0), B), goals={"goal": fn.disc((0, 0), A)})
        area = np.pi * (B * B - A * A)
        h = np.sqrt(1.155 * area * order ** 2 / n)
    else:
        world = g.World3D(g.ball((0, 0, 0), B), goals={"goal": g.ball((0, 0, 0), A)})
        vol = 4 / 3 * np.pi * (B ** 3 - A ** 3)
        h = (vol * order ** 3 / (0.12 * n)) ** (1 / 3)
    kw = dict(sigma=1.0, lam=1.0, alpha=0.0, costs={"goal": 0.0, "wall": PHI_B})
    kappa = 0.0
    if regime in KAPPA_H:
        kappa = KAPPA_H[regime] / h
        kw["alpha"] = kappa ** 2 / 2
    elif regime == "drift":
        c = 100 / (B * B)
        kw["drift"] = (lambda x: c * np.c_[-x[:, 1], x[:, 0], np.zeros((len(x), dim - 2))])
    elif regime == "aniso":  # the demo corridor world, Σ = diag(2, 2e-6)
        world = g.corridor_world(1.5)
        kw["sigma"] = np.diag([2.0, 2e-6])
        kw["costs"] = {"goal": 0.0, "obstacle": 20.0, "wall": 20.0}
        h = np.sqrt(1.155 * world.free_space(0.05).area() / n) * 300
    exact = None
    if regime == "laplace" or regime in KAPPA_H:
        fun = annulus_log_psi if dim == 2 else None

        def exact(x, kappa=kappa, fun=fun):
            r = np.clip(np.linalg.norm(x, axis=1), A, B)
            if dim == 2:
                return -annulus_log_psi(r, A, B, 0.0, PHI_B, 1.0, kappa)
            return -shell_log_psi(r, kappa)
    return fn.NavigationProblem(world, **kw), h, exact


def run(regime, order, dim, n, ref_cache):
    problem, h, exact = case(regime, order, dim, n)
    t0 = time.perf_counter()
    try:
        f = fn.solve(problem, h=h, order=order)
    except fn.FemnavError as exc:
        return f"{regime:15s} P{order} {dim}D {'':>8}  FAILED after {time.perf_counter() - t0:.1f} s: {exc}"
    total = time.perf_counter() - t0
    N = f.basis.N
    if N not in ref_cache:
        ref_cache[N] = reference_seconds(N, repeats=3)
    ref = ref_cache[N]["total"]
    s, info = f.info["seconds"], f.info
    x = f.basis.doflocs.T
    if exact is not None:
        Ve = exact(x)
        err = f"{np.max(np.abs(f.V - Ve)):.2e} (rel {np.max(np.abs(f.V - Ve)) / np.ptp(Ve):.1e})"
    elif regime == "aniso":
        err = f"viol {max(0.0, f.V.max() - 20.0, -f.V.min()):.1e}"
    else:
        err = "-"
    method = info.get("method", "lu")
    return (f"{regime:15s} P{order} {dim}D {N:>8} {method:28s} {info.get('iterations', 0):>4} "
            f"{info.get('sweeps', 0):>2} {s['mesh']:7.2f} {s['assemble']:7.2f} {s['solve']:7.2f} "
            f"{total:7.2f} {ref:6.2f} {total / ref:6.1f}  {err}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--sizes", nargs="+", type=float)
    ap.add_argument("--regimes", nargs="+", default=list(REGIMES))
    ap.add_argument("--orders", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--dims", nargs="+", type=int, default=[2, 3])
    args = ap.parse_args()
    sizes = args.sizes or ([1e4, 1e5] if args.quick else [1e4, 1e5, 1e6])
    if args.quick:
        sizes = [s for s in sizes if s <= 1e5]
    print(subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    print(f"{'regime':15s} ord dim {'unknowns':>8} {'method':28s} {'it':>4} {'sw':>2} "
          f"{'mesh':>7} {'assem':>7} {'solve':>7} {'total':>7} {'ref':>6} {'ratio':>6}  max err")
    reference_seconds(1e4, repeats=1)  # warm-up: imports, caches
    ref_cache = {}
    for dim in args.dims:
        for order in args.orders:
            if dim == 3 and order == 2:
                continue  # 3D P2: not part of the matrix (P2 has no maximum principle there)
            for n in sizes:
                for regime in args.regimes:
                    if dim == 3 and regime == "aniso":
                        continue  # 2D only (the corridor world)
                    print(run(regime, order, dim, int(n), ref_cache), flush=True)
    print(subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())


if __name__ == "__main__":
    main()
