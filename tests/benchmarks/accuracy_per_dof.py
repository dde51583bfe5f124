"""Accuracy per unknown: the paper's grid method against femnav P1 and P2.

Run:  python tests/benchmarks/accuracy_per_dof.py [--quick] [--out table.md]

Cases (exact solutions from REFERENCES.md, goal cost 0, wall cost 2, λ = 1):

* ``annulus laplace`` / ``annulus screened (α=2)``: goal disc r = 0.5, wall
  circle r = 2, Σ = I;
* ``elliptic laplace`` / ``elliptic screened (α=2)``: the image under Σ^{1/2}
  of that annulus, Σ = R diag(5, 1) Rᵀ with R a 30° rotation (eigenvalue
  ratio 5), built with ``femnav.ellipse``; exact solution at r = |Σ^{−1/2}x|.

Error: max over 4000 seeded random points with 0.6 ≤ r ≤ 1.95 (away from the
goal; r the annulus radius) of |V_h − V| / max V.  For each method the
unknowns needed for a relative error of 1e-3 are read off the log–log curve
(linear interpolation between the bracketing runs; if no run reaches it,
extrapolated with the slope of the last two runs and marked ``~``).
Not collected by pytest.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

import femnav as fn
from femnav.baselines import solve_grid

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from exact import annulus_log_psi  # noqa: E402

A, B, PHI_B, LAM, TARGET = 0.5, 2.0, 2.0, 1.0, 1e-3
RATIO, ANGLE = 5.0, 30.0


def sigma_half():
    t = np.radians(ANGLE)
    R = np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
    return R @ np.diag([np.sqrt(RATIO), 1.0]) @ R.T


def case(elliptic, alpha):
    """(problem, points (N, 2), exact V (N,)) of one test case."""
    if elliptic:
        S12 = sigma_half()
        ax = np.array([np.sqrt(RATIO), 1.0])
        world = fn.World(fn.ellipse((0, 0), B * ax, ANGLE),
                         goals={"goal": fn.ellipse((0, 0), A * ax, ANGLE)})
        sigma = S12 @ S12
    else:
        S12 = np.eye(2)
        world = fn.World(fn.disc((0, 0), B), goals={"goal": fn.disc((0, 0), A)})
        sigma = 1.0
    problem = fn.NavigationProblem(world, sigma=sigma, lam=LAM, alpha=alpha,
                                   costs={"goal": 0.0, "wall": PHI_B})
    rng = np.random.default_rng(0)
    r = np.sqrt(rng.uniform(0.6 ** 2, 1.95 ** 2, 4000))
    th = rng.uniform(0, 2 * np.pi, 4000)
    y = np.c_[r * np.cos(th), r * np.sin(th)]
    kappa = np.sqrt(2 * alpha / LAM)
    V = -LAM * annulus_log_psi(r, A, B, 0.0, PHI_B, LAM, kappa)
    return problem, y @ S12.T, V


def run(method, problem, h):
    t0 = time.perf_counter()
    if method == "grid_fdm":
        f = solve_grid(problem, h)
    else:
        f = fn.solve(problem, h=h, order=1 if method == "femnav P1" else 2)
    return f, f.info["unknowns"], time.perf_counter() - t0


def unknowns_at(target, n, err):
    """Unknowns for ``err == target`` on the log–log curve; (value, extrapolated)."""
    n, err = np.log(np.asarray(n, float)), np.log(np.asarray(err, float))
    lt = np.log(target)
    for k in range(len(n) - 1):
        if (err[k] - lt) * (err[k + 1] - lt) <= 0 and err[k] != err[k + 1]:
            s = (lt - err[k]) / (err[k + 1] - err[k])
            return float(np.exp(n[k] + s * (n[k + 1] - n[k]))), False
    if err[-1] > lt and err[-1] < err[-2]:
        slope = (err[-1] - err[-2]) / (n[-1] - n[-2])
        return float(np.exp(n[-1] + (lt - err[-1]) / slope)), True
    if err[0] <= lt:
        return float(np.exp(n[0])), True
    return float("nan"), True


HS = {"grid_fdm": (0.1, 0.05, 0.025, 0.0125, 0.00625, 0.004),
      "femnav P1": (0.2, 0.1, 0.05, 0.025, 0.0125),
      "femnav P2": (0.4, 0.2, 0.1, 0.05, 0.025)}


def sizes(method, elliptic):
    """Grid spacings / mesh sizes of a method.  femnav meshes an anisotropic
    problem in the Σ⁻¹ metric, so its h is scaled by √5 to give about the same
    unknowns as the circular case; the grid's 1.7M-unknown run is skipped there."""
    if not elliptic:
        return HS[method]
    if method == "grid_fdm":
        return HS[method][:-1]
    return tuple(h * np.sqrt(RATIO) for h in HS[method])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="drop the finest run of each method")
    ap.add_argument("--out", help="also write the Markdown tables here")
    args = ap.parse_args()
    cases = [("annulus laplace", False, 0.0), ("annulus screened (α=2)", False, 2.0),
             ("elliptic laplace", True, 0.0), ("elliptic screened (α=2)", True, 2.0)]
    runs = ["| case | method | h | unknowns | rel. max error of V | seconds |",
            "|---|---|---:|---:|---:|---:|"]
    need = ["| case | " + " | ".join(HS) + " |", "|---|" + "---:|" * len(HS)]
    for name, elliptic, alpha in cases:
        problem, x, Vex = case(elliptic, alpha)
        scale = np.max(np.abs(Vex))
        row = []
        for method in HS:
            hs = sizes(method, elliptic)
            ns, errs = [], []
            for h in (hs[:-1] if args.quick else hs):
                f, n, sec = run(method, problem, h)
                v = f.value(x)
                err = float(np.nanmax(np.abs(v - Vex)) / scale)
                if np.any(np.isnan(v)):
                    print(f"  warning: {np.isnan(v).sum()} NaN values ({method}, h={h})")
                ns.append(n)
                errs.append(err)
                line = f"| {name} | {method} | {h:.4g} | {n} | {err:.2e} | {sec:.2f} |"
                runs.append(line)
                print(line, flush=True)
            slope = np.polyfit(np.log(ns[-3:]), np.log(errs[-3:]), 1)[0]
            print(f"  {name}, {method}: error ~ unknowns^{slope:.2f} (last 3 runs)")
            val, extra = unknowns_at(TARGET, ns, errs)
            row.append(f"{'~' if extra else ''}{val:.3g}")
        need.append(f"| {name} | " + " | ".join(row) + " |")
    text = ("### Runs\n\n" + "\n".join(runs) + "\n\n### Unknowns for a relative max error "
            f"of V of {TARGET:g} (~ = extrapolated)\n\n" + "\n".join(need) + "\n")
    print()
    print(text)
    if args.out:
        Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
