"""V and u* next to costly walls: P1's layer rule against V linear across wall cells.

Two tables, each for the default evaluation (``wall_layer_eval`` on) and with the
rule off (``field.with_wall_layer_eval(False)``, femnav 0.2):

1. The annulus 0.5 < r < 3 (goal inside, Σ = 1.5 I, λ = 0.7, h = 0.16): max |V − V_exact|
   at 4000 random points (1000 within one cell of the wall) ÷ the max nodal error, for
   wall costs 5, 30, 100 and α = 0, 2 (the issue's test: ≤ 20).
2. The sample floor plan (meshes/floor_plan.yaml; Σ = 0.2, λ = 0.2, α = 1, walls 30;
   κh = 0.7 at h = 0.1): V and the closed-loop mean cost ± SE of 400 paths from each
   place to the dock, P1 at h = 0.1 and 0.05 and P2 at h = 0.1.

Run: ``python tests/benchmarks/wall_layer_closed_loop.py`` (about 2 min).
"""

import sys
import time
import warnings
from pathlib import Path

import numpy as np

import femnav as fn

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from exact import annulus_log_psi  # noqa: E402

MAPS = HERE.parents[1] / "meshes"


def annulus():
    A, B, LAM, S2, H = 0.5, 3.0, 0.7, 1.5, 0.16
    world = fn.World(fn.disc((0, 0), B), goals={"goal": fn.disc((0, 0), A)})
    rng = np.random.default_rng(0)
    r = np.r_[np.sqrt(rng.uniform(A ** 2, B ** 2, 3000)), rng.uniform(B - H, B, 1000)]
    t = rng.uniform(0, 2 * np.pi, r.size)
    x = np.c_[r * np.cos(t), r * np.sin(t)]
    print("| wall cost | α | order | max error ÷ nodal (rule on) | (rule off) |")
    print("|---|---|---|---|---|")
    for phi in (5.0, 30.0, 100.0):
        for alpha in (0.0, 2.0):
            kappa = np.sqrt(2 * alpha / (LAM * S2))

            def exact(rr):
                return -LAM * annulus_log_psi(np.clip(rr, A, B), A, B, 0.0, phi, LAM, kappa)

            pr = fn.NavigationProblem(world, sigma=S2 * np.eye(2), lam=LAM, alpha=alpha,
                                      costs={"goal": 0.0, "wall": phi})
            for order in (1, 2):
                f = fn.solve(pr, h=H, order=order)
                X = f.basis.doflocs
                rn = np.hypot(*X)
                inner = (rn > A + 1e-9) & (rn < B - 1e-9)
                nodal = np.max(np.abs(f.V[inner] - exact(rn[inner])))
                ratios = []
                for g in (f, f.with_wall_layer_eval(False)):
                    v = g.value(x)
                    ok = np.isfinite(v)
                    ratios.append(np.max(np.abs(v - exact(r))[ok]) / nodal)
                off = f"{ratios[1]:.0f}" if order == 1 else "(same)"
                print(f"| {phi:.0f} | {alpha:.0f} | P{order} | {ratios[0]:.1f} | {off} |")


def floor_plan():
    places = fn.read_places(MAPS / "floor_plan.places.yaml")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fn.FemnavWarning)  # the sample's speck
        world = fn.load_map(MAPS / "floor_plan.yaml", goals="dock", places=places)
    starts = [n for n in places if n != "dock"]
    x0 = np.array([places[n][:2] for n in starts])
    pr = fn.NavigationProblem(world, sigma=0.2, lam=0.2, alpha=1.0,
                              costs={"obstacle": 30.0, "wall": 30.0, "goal": 0.0})
    print("\n| field | evaluation | " + " | ".join(starts) + " | seconds (400 paths each) |")
    print("|---|---|" + "---|" * (len(starts) + 1))
    for order, h in ((1, 0.1), (1, 0.05), (2, 0.1)):
        f = fn.solve(pr, h=h, order=order)
        V = f.value(x0)
        print(f"| P{order} h = {h} | V | " + " | ".join(f"{v:.2f}" for v in V) + " | |")
        for label, g in (("rule on", f), ("rule off", f.with_wall_layer_eval(False))):
            if order == 2 and label == "rule off":
                continue
            t0 = time.perf_counter()
            r = g.simulate(x0, n_paths=400, seed=1)
            dt = time.perf_counter() - t0
            m, se = r.per_start(r.cost)
            print(f"| | closed loop, {label} | " + " | ".join(
                f"{a:.2f} ± {b:.2f}" for a, b in zip(m, se)) + f" | {dt:.1f} |")


if __name__ == "__main__":
    annulus()
    floor_plan()
