"""Benchmark: the sample floor plan, femnav (mesh and grid routes) against its peers.

Side by side on the same map, in the same run:

- femnav, ``fn.load_map(route="mesh")`` (P1) and ``route="grid"`` (the map's cells),
  descent paths of V and closed-loop rollouts under u* with the model's noise;
- scikit-fmm's geodesic distance on the occupancy cells upsampled 4×, a path by
  descending that distance, followed by a pure-pursuit tracker;
- the Robotics Toolbox for Python's ``DistanceTransformPlanner`` (8-connected
  wavefront on the cells), its path followed by the same tracker.

For each: time end to end (read the map → plan/solve → the paths from every
place), path length ÷ the geodesic (scikit-fmm on the femnav outlines rasterised
8× finer than the map: the reference), the smallest clearance of the paths to the
walls (signed distance to the same outlines), and the collision rate under noise
(Σ = the model's, the trackers at femnav's nominal speed κΣ). Then the speed target:
the plan at 0.02 m (600 × 400 cells) read → world → mesh → solve → field, against
the toolbox's plan() on the same map.

Run ``python tests/benchmarks/floor_plan_peers.py [--paths N]`` (needs
``pip install roboticstoolbox-python scikit-fmm``; the toolbox is not a femnav
dependency). The results go to stdout as Markdown.
"""

import argparse
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

import femnav as fn

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "meshes"))
import make_floor_plan  # noqa: E402

LAM, SIGMA, ALPHA = 0.005, 0.05, 1.0  # κ ≈ 89 per metre: the minimum-time regime
COSTS = {"obstacle": 50.0, "wall": 50.0, "goal": 0.0}


def _blocked(twin, X):
    out = np.zeros(len(X), bool)
    for name in twin.obstacles:
        out |= twin.obstacles[name].inside(X)
    b = np.asarray(twin.bounds)
    return out | np.any((X <= b[:, 0]) | (X >= b[:, 1]), axis=1)


def _clearance(twin, X):
    b = np.asarray(twin.bounds)
    d = np.min(np.c_[X - b[:, 0], b[:, 1] - X], axis=1)
    for name in twin.obstacles:
        d = np.minimum(d, twin.evaluate(name, X))
    return d


def _fmm_distance(blocked, dx, origin, goal):
    """skfmm distance to the goal disc's edge on a raster ``blocked (nx, ny)`` and an
    interpolator of it."""
    import skfmm
    from scipy.interpolate import RegularGridInterpolator

    nx, ny = blocked.shape
    cx, cy = origin[0] + (np.arange(nx) + 0.5) * dx, origin[1] + (np.arange(ny) + 0.5) * dx
    X, Y = np.meshgrid(cx, cy, indexing="ij")
    phi0 = np.hypot(X - goal[0], Y - goal[1]) - goal[2]
    D = np.ma.filled(skfmm.distance(np.ma.MaskedArray(phi0, blocked), dx=dx).astype(float),
                     np.nan)
    # blocked (and unreachable) cells far above every distance: descents turn away from them
    D = np.where(np.isfinite(D), D, 2 * np.nanmax(D) + 1.0)
    return D, RegularGridInterpolator((cx, cy), D, bounds_error=False, fill_value=np.nan)


def _descend_distance(D_at, x0, goal, step):
    """A path down an interpolated distance field (central differences, fixed step)."""
    x, path = np.array(x0, float), [np.array(x0, float)]
    e = step / 2
    for _ in range(20000):
        if np.hypot(*(x - goal[:2])) <= goal[2]:
            break
        g = np.array([(D_at([x + [e, 0]])[0] - D_at([x - [e, 0]])[0]),
                      (D_at([x + [0, e]])[0] - D_at([x - [0, e]])[0])])
        if not np.all(np.isfinite(g)) or np.hypot(*g) == 0:
            break
        x = x - step * g / np.hypot(*g)
        path.append(x.copy())
    return np.array(path)


def _track(twin, path, goal, speed, sigma, n, dt, rng, lookahead=0.1, t_max=30.0):
    """Pure pursuit along ``path`` at ``speed`` with noise Σ = sigma·I: collision rate."""
    from scipy.spatial import cKDTree

    tree = cKDTree(path)
    x = np.repeat(path[:1], n, axis=0)
    alive = np.ones(n, bool)
    hit = np.zeros(n, bool)
    steps_ahead = max(1, int(np.ceil(lookahead / np.median(np.linalg.norm(np.diff(path, axis=0),
                                                                          axis=1)))))
    for _ in range(int(t_max / dt)):
        if not alive.any():
            break
        xa = x[alive]
        k = np.minimum(tree.query(xa)[1] + steps_ahead, len(path) - 1)
        d = path[k] - xa
        u = speed * d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
        xa = xa + u * dt + np.sqrt(sigma * dt) * rng.standard_normal(xa.shape)
        x[alive] = xa
        idx = np.flatnonzero(alive)
        done = np.hypot(xa[:, 0] - goal[0], xa[:, 1] - goal[1]) <= goal[2]
        coll = _blocked(twin, xa) & ~done
        hit[idx[coll]] = True
        alive[idx[done | coll]] = False
    return float(hit.mean())


def sample_map(out, resolution):
    path = make_floor_plan.write(Path(out), resolution=resolution)
    return path, fn.read_places(Path(out) / "floor_plan.places.yaml")


def run(n_paths=200, seed=0):
    rng = np.random.default_rng(seed)
    tmp = tempfile.mkdtemp()
    MAP, PLACES = sample_map(tmp, 0.05)
    goal = PLACES["dock"]
    starts = [n for n in PLACES if n != "dock"]
    x0 = np.array([PLACES[n][:2] for n in starts])
    warnings.simplefilter("ignore", fn.FemnavWarning)
    twin = fn.load_map(MAP, goals="dock", places=PLACES, route="grid")
    r = twin.frame.resolution
    # the reference geodesic: the femnav outlines rasterised 8× finer than the map
    dx = r / 8
    nx, ny = int(round(12 / dx)), int(round(8 / dx))
    cx, cy = (np.arange(nx) + 0.5) * dx, (np.arange(ny) + 0.5) * dx
    X = np.stack(np.meshgrid(cx, cy, indexing="ij"), -1).reshape(-1, 2)
    blocked = _blocked(twin, X).reshape(nx, ny)
    _, ref = _fmm_distance(blocked, dx, (0, 0), goal)
    d_ref = ref(x0)
    rows = {}
    kappa = np.sqrt(2 * ALPHA / (LAM * SIGMA))
    speed = kappa * SIGMA
    for route, h, order in (("mesh", r / 2, 1), ("grid", r, 1)):
        t = time.perf_counter()
        w = fn.load_map(MAP, goals="dock", places=PLACES, route=route)
        f = fn.solve(fn.NavigationProblem(w, sigma=SIGMA, lam=LAM, alpha=ALPHA, costs=COSTS),
                     h=h, order=order)
        paths = [np.asarray(f.descend(x).path) for x in x0]
        secs = time.perf_counter() - t
        sim = f.simulate(x0, n_paths=n_paths, seed=seed)
        coll, _ = sim.per_start(sim.outcome == "collision")
        rows[f"femnav {route} (h = {h:g})"] = (secs, paths, float(np.mean(coll)))
    # scikit-fmm on the occupancy cells upsampled 4×, descended, then tracked
    t = time.perf_counter()
    data, frame, _ = fn.read_map(MAP)
    cells = np.kron((data != 0).T, np.ones((4, 4), bool))  # (x, y) order, 4× finer
    _, D_at = _fmm_distance(cells, r / 4, frame.origin[:2], goal)
    paths = [_descend_distance(D_at, x, np.array(goal), r / 4) for x in x0]
    rows["scikit-fmm, 4× upsampled"] = (time.perf_counter() - t, paths, None)
    # the Robotics Toolbox's distance transform on the cells
    from roboticstoolbox import DistanceTransformPlanner
    from roboticstoolbox.mobile.OccGrid import BinaryOccupancyGrid

    t = time.perf_counter()
    data, frame, _ = fn.read_map(MAP)
    og = BinaryOccupancyGrid(data != 0, cellsize=r, origin=(r / 2, r / 2))
    dtp = DistanceTransformPlanner(og)
    dtp.plan(goal=goal[:2])
    paths = [np.asarray(dtp.query(start=tuple(x)), float) for x in x0]
    rows["Robotics Toolbox DistanceTransformPlanner"] = (time.perf_counter() - t, paths, None)
    out = []
    for name, (secs, paths, coll) in rows.items():
        ratio = [float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)) / d) for p, d in
                 zip(paths, d_ref)]
        clear = min(float(_clearance(twin, p).min()) for p in paths)
        if coll is None:
            coll = float(np.mean([_track(twin, p, goal, speed, SIGMA, n_paths, 0.002, rng)
                                  for p in paths]))
        out.append((name, secs, min(ratio), max(ratio), clear, coll))
    return out, speed


def speed_target(repeat=3):
    """The plan at 0.02 m (600 × 400 cells): femnav read → field against RTB's plan().

    After one warm-up of each (numba's first compilation, the toolbox's imports), the
    femnav mesh route at h = 0.05 and the toolbox's plan run ``repeat`` times, in
    turn; their medians of wall and process CPU seconds (all threads) are returned
    with the ratios. The CPU ratio holds on a loaded machine, where the wall clock
    of each depends on what else runs (femnav's CPU counts the thread that orders the
    LU beside the first refit). The h = 0.02 mesh and the grid route run once, and the
    same-run reference (pyamg SA + CG on a 5-point Poisson matrix with as many unknowns
    as the h = 0.05 mesh, median of 3) last.
    """
    from roboticstoolbox import DistanceTransformPlanner
    from roboticstoolbox.mobile.OccGrid import BinaryOccupancyGrid

    tmp = tempfile.mkdtemp()
    MAP, PLACES = sample_map(tmp, 0.02)
    goal = PLACES["dock"]
    warnings.simplefilter("ignore", fn.FemnavWarning)

    def femnav_route(route, h):
        w = fn.load_map(MAP, goals="dock", places=PLACES, route=route)
        f = fn.solve(fn.NavigationProblem(w, sigma=0.2, lam=0.02, alpha=ALPHA, costs=COSTS), h=h)
        return len(f.V)

    def toolbox():
        data, frame, _ = fn.read_map(MAP)
        dtp = DistanceTransformPlanner(BinaryOccupancyGrid(data != 0, cellsize=0.02,
                                                           origin=(0.01, 0.01)))
        dtp.plan(goal=goal[:2])
        return data.shape

    def timed(f, *a):
        t, c = time.perf_counter(), time.process_time()
        out = f(*a)
        return time.perf_counter() - t, time.process_time() - c, out

    dofs = femnav_route("mesh", 0.05)
    shape = toolbox()
    runs = {"femnav mesh h = 0.05": [], "Robotics Toolbox plan()": []}
    for _ in range(repeat):
        runs["femnav mesh h = 0.05"].append(timed(femnav_route, "mesh", 0.05)[:2])
        runs["Robotics Toolbox plan()"].append(timed(toolbox)[:2])
    res = {k: tuple(np.median(np.array(v), axis=0)) for k, v in runs.items()}
    for route, h in (("mesh", 0.02), ("grid", 0.02)):
        res[f"femnav {route} h = {h:g}"] = timed(femnav_route, route, h)[:2]
    ref = res["Robotics Toolbox plan()"]
    ratio = tuple(a / b for a, b in zip(res["femnav mesh h = 0.05"], ref))
    from reference import reference_seconds

    amg = reference_seconds(dofs)["total"]
    res[f"pyamg SA + CG, 5-point Poisson, {dofs} unknowns (reference)"] = (amg, amg)
    return shape, res, ratio


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--paths", type=int, default=200)
    a = ap.parse_args()
    rows, speed = run(a.paths)
    print(f"κ = {np.sqrt(2 * ALPHA / (LAM * SIGMA)):.0f}/m, trackers at {speed:.2f} m/s, "
          f"{a.paths} noisy paths per place\n")
    print("| method | seconds | path / geodesic (min–max) | min clearance (m) | collisions |")
    print("|---|---|---|---|---|")
    for name, secs, lo, hi, clear, coll in rows:
        print(f"| {name} | {secs:.1f} | {lo:.3f}–{hi:.3f} | {clear:.3f} | {coll:.1%} |")
    shape, res, ratio = speed_target()
    print(f"\nspeed target, {shape[1]} × {shape[0]} cells (wall s, process CPU s; medians of "
          "3 for the first two):\n")
    for k, (wall, cpu) in res.items():
        print(f"- {k}: {wall:.2f} s wall, {cpu:.2f} s CPU")
    print(f"- femnav mesh h = 0.05 ÷ toolbox: {ratio[0]:.2f} (wall), {ratio[1]:.2f} (CPU)")
