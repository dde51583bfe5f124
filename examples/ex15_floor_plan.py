"""Example 15: a ROS floor-plan map, both routes, against the geodesic distance.

Problem. The sample office map ``meshes/floor_plan.yaml`` (a map_server trinary
PGM, 0.05 m cells, 240 × 160: five rooms off a corridor, 0.9 m doors, a pillar,
a table, a diagonal partition, an unscanned patch and everything outside the
building unknown, one stray pixel) with its places file. The robot goes to the
``dock`` from every other place in the minimum-time regime: running cost α = 1,
Σ = 0.05 I, λ = 0.005 (κ = √(2α/(λΣ)) ≈ 89 per metre), walls and obstacles
cost 50. Then V ≈ √(2αλ/Σ) · d with d the geodesic distance, and the descent
paths are the shortest paths rounded at the corners by about 1/κ.

``fn.load_map`` builds the world in the map's frame (marching-squares outlines,
the speck dropped with a warning, the unknown cells as the part ``"unknown"``);
``route="mesh"`` meshes those outlines (P1, h = 0.025), ``route="grid"`` solves
on the map's own cells with signed distances to the same outlines (h = the map's
0.05). The reference d is scikit-fmm's fast marching on a raster 4× finer than
the map (not femnav).

Named results: ``RESULTS["mesh"]`` and ``RESULTS["grid"]``, each with, per place,
``ratio`` (descent length / d), ``v_ratio`` (V / (√(2αλ/Σ) d)) and ``clearance``
(the path's smallest distance to an obstacle or the wall, metres), and the
route's ``seconds`` (world → field); ``RESULTS["geodesic"]`` (d per place) and
``RESULTS["kappa"]``.

Measured (full mode, a loaded machine): mesh route 7.0 s, descents 1.0002–1.014× d,
V/(√(2αλ/Σ) d) 1.005–1.034, clearance ≥ 0.019 m; grid route 1.2 s, descents
1.02–1.06× d, V/(…) 0.71–0.82: at κh ≈ 4.5 on the map's cells the grid's V is low.

Coarse mode (``FEMNAV_EXAMPLES_COARSE=1``, used by the tests): λ = 0.02,
Σ = 0.2 (κ ≈ 22), mesh h = 0.05, fast marching on a 2× finer raster.

Run ``python examples/ex15_floor_plan.py`` to print the numbers and write
``FIGURES/ex15_floor_plan.png`` (``FIGURES`` is ``--figures DIR``, default
``./femnav_figures``; ``--figures examples/figures`` regenerates the gallery).
"""

import os
import time
import warnings
from pathlib import Path

import numpy as np

import femnav as fn

COARSE = os.environ.get("FEMNAV_EXAMPLES_COARSE", "") not in ("", "0")
ROOT = Path(__file__).resolve().parents[1]
MAP = ROOT / "meshes" / "floor_plan.yaml"
PLACES = fn.read_places(ROOT / "meshes" / "floor_plan.places.yaml")
ALPHA = 1.0
LAM, SIGMA, H = (0.02, 0.2, 0.05) if COARSE else (0.005, 0.05, 0.025)
COSTS = {"obstacle": 50.0, "wall": 50.0, "goal": 0.0}
STARTS = [n for n in PLACES if n != "dock"]
C = np.sqrt(2 * ALPHA * LAM / SIGMA)  # V ≈ C · d


def _geodesic(world, dx):
    """Fast-marching distance to the dock's edge on a raster of cell size ``dx``."""
    import skfmm
    from scipy.interpolate import RegularGridInterpolator

    lo, hi = np.array(world.domain.bounds()[:2]), np.array(world.domain.bounds()[2:])
    n = np.round((hi - lo) / dx).astype(int)
    cx, cy = (lo[k] + (np.arange(n[k]) + 0.5) * dx for k in range(2))
    X, Y = np.meshgrid(cx, cy, indexing="ij")
    part = world.part_at(np.c_[X.ravel(), Y.ravel()]).reshape(X.shape)
    blocked = (part >= 0) & (part != world.part_names.index("dock"))
    (gx, gy, gr) = PLACES["dock"][:3]
    phi0 = np.hypot(X - gx, Y - gy) - gr
    D = np.ma.filled(skfmm.distance(np.ma.MaskedArray(phi0, blocked), dx=dx).astype(float),
                     np.nan)
    return RegularGridInterpolator((cx, cy), D, bounds_error=False)


def _clearance(grid_world, path):
    """Smallest signed distance of the path's points to the obstacles and the map's edge."""
    b = np.asarray(grid_world.bounds)
    edge = np.min(np.c_[path - b[:, 0], b[:, 1] - path])
    return float(min([edge] + [grid_world.evaluate(n, path).min() for n in grid_world.obstacles
                               if n != "unknown"] + [grid_world.evaluate("unknown", path).min()]))


def run():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fn.FemnavWarning)  # the stray pixel, reported
        t = time.perf_counter()
        mesh_world = fn.load_map(MAP, goals="dock", places=PLACES)
        f_mesh = fn.solve(fn.NavigationProblem(mesh_world, sigma=SIGMA, lam=LAM, alpha=ALPHA,
                                               costs=COSTS), h=H)
        t_mesh = time.perf_counter() - t
        t = time.perf_counter()
        grid_world = fn.load_map(MAP, goals="dock", places=PLACES, route="grid")
        f_grid = fn.solve(fn.NavigationProblem(grid_world, sigma=SIGMA, lam=LAM, alpha=ALPHA,
                                               costs=COSTS), h=mesh_world.frame.resolution)
        t_grid = time.perf_counter() - t
    d_at = _geodesic(mesh_world, mesh_world.frame.resolution / (2 if COARSE else 4))
    x0 = np.array([PLACES[n][:2] for n in STARTS])
    d = d_at(x0)
    results = {"kappa": float(np.sqrt(2 * ALPHA / (LAM * SIGMA))),
               "geodesic": dict(zip(STARTS, d.tolist()))}
    paths = {}
    for route, f, secs in (("mesh", f_mesh, t_mesh), ("grid", f_grid, t_grid)):
        out = {"seconds": secs, "ratio": {}, "v_ratio": {}, "clearance": {}, "reached": {}}
        V = f.value(x0)
        paths[route] = []
        for k, name in enumerate(STARTS):
            p = f.descend(x0[k])
            paths[route].append(p)
            out["ratio"][name] = float(p.length / d[k])
            out["v_ratio"][name] = float(V[k] / (C * d[k]))
            out["clearance"][name] = _clearance(grid_world, np.asarray(p.path))
            out["reached"][name] = p.part == "dock"
        results[route] = out
    return results, (f_mesh, f_grid, paths)


RESULTS, _FIELDS = run()


def plot(path):
    import matplotlib.pyplot as plt

    from femnav.io import plot_map_field, plot_paths, save_figure

    f_mesh, f_grid, paths = _FIELDS
    data, frame, _ = fn.read_map(MAP)
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8))
    for ax, f, route in zip(axes, (f_mesh, f_grid), ("mesh", "grid")):
        plot_map_field(f, data, frame, ax, colorbar=route == "grid")
        plot_paths(paths[route], ax, color="w", lw=1.3)
        for name, p in PLACES.items():
            ax.annotate(name, p[:2], color="w", fontsize=7, xytext=(3, 3),
                        textcoords="offset points")
        worst = max(RESULTS[route]["ratio"].values())
        ax.set_title(f"{route} route: descent ≤ {worst:.3f}× geodesic "
                     f"({RESULTS[route]['seconds']:.1f} s)")
    save_figure(fig, path, dpi=130, bbox_inches="tight")
    plt.close(fig)


if __name__ == "__main__":
    from femnav.io import figure_dir

    out = figure_dir()  # --figures DIR; the gallery: --figures examples/figures
    plot(out / "ex15_floor_plan.png")
    print(f"kappa {RESULTS['kappa']:.1f} per metre")
    for route in ("mesh", "grid"):
        r = RESULTS[route]
        print(f"{route}: {r['seconds']:.1f} s")
        for name in STARTS:
            print(f"  {name:9s} d {RESULTS['geodesic'][name]:6.3f}  path/d {r['ratio'][name]:.4f}"
                  f"  V/(c d) {r['v_ratio'][name]:.3f}  clearance {r['clearance'][name]:.3f}")
