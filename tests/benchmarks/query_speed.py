"""Query-speed benchmark of femnav.field (PointLocator, recover_gradient) (not a pytest module).

Run from the repository root::

    python tests/benchmarks/query_speed.py

Mesh: the unit square refined 8 times (131 072 triangles), interior nodes
jittered by up to 30 % of the mesh size, with the cells inside a disc obstacle
removed (a non-convex free space, ~123 000 triangles).  Reported: build time,
median of 5 batches of 1e6 random points (locate; locate + value interpolation
+ recovered-gradient interpolation), median single-point latency over 1e4
calls, and the time of ``recover_gradient`` on ~1e6 nodes.
"""

import pathlib
import sys
import time

import numpy as np
import skfem

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[2]))

from femnav.fem import PointLocator, interpolate_p1, recover_gradient


def _median_time(fn, repeat):
    """Median wall-clock time of ``repeat`` calls (the process CPU time is
    printed too: on a loaded machine it is the better guide)."""
    times, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    print(f"    (median of {repeat}: wall {np.median(times):.3f} s, cpu {np.median(cpu):.3f} s)")
    return float(np.median(times))


def free_space_mesh(refine=8, seed=0):
    m = skfem.MeshTri().refined(refine)
    p, t = m.p.T.copy(), m.t.T
    inner = np.ones(len(p), bool)
    inner[m.boundary_nodes()] = False
    rng = np.random.default_rng(seed)
    p[inner] += 0.3 * 2.0 ** -refine * (rng.random((inner.sum(), 2)) - 0.5)
    keep = np.linalg.norm(p[t].mean(axis=1) - [0.6, 0.4], axis=1) > 0.15  # obstacle
    return p, t[keep]


def main():
    p, t = free_space_mesh()
    u = np.sin(3 * p[:, 0]) * np.cos(2 * p[:, 1])
    print(f"mesh: {len(p)} nodes, {len(t)} triangles")
    t_build = _median_time(lambda: PointLocator(p, t), 3)
    loc = PointLocator(p, t)
    grad = recover_gradient(p, t, u)
    print(f"locator build: {t_build * 1e3:.0f} ms")

    rng = np.random.default_rng(1)
    x = rng.random((1_000_000, 2))
    n_in = int(loc.contains(x).sum())
    print(f"batch: {len(x)} points, {n_in / len(x):.1%} inside the free space")
    t_loc = _median_time(lambda: loc.locate(x), 5)

    def full():
        cells, bary = loc.locate(x)
        interpolate_p1(t, cells, bary, u)
        interpolate_p1(t, cells, bary, grad)

    t_full = _median_time(full, 5)
    print(f"  locate + barycentrics:                {t_loc:.3f} s  "
          f"{len(x) / t_loc / 1e6:.2f} M points/s")
    print(f"  locate + value + gradient interp.:    {t_full:.3f} s  "
          f"{len(x) / t_full / 1e6:.2f} M points/s")

    pts = x[loc.contains(x)][:10_000]
    out = x[~loc.contains(x)][:10_000]
    for name, sample in (("inside", pts), ("outside (in the bbox)", out)):
        lat = []
        for xi in sample:
            t0 = time.perf_counter()
            loc.locate(xi)
            lat.append(time.perf_counter() - t0)
        print(f"single-point locate, {name}: median {np.median(lat) * 1e6:.1f} us, "
              f"p90 {np.percentile(lat, 90) * 1e6:.1f} us over {len(sample)} calls")
    lat = []
    for xi in pts:
        t0 = time.perf_counter()
        loc.interpolate(xi, u)
        lat.append(time.perf_counter() - t0)
    print(f"single-point locate + interpolate: median {np.median(lat) * 1e6:.1f} us")

    m = skfem.MeshTri().refined(10)
    pb, tb = m.p.T, m.t.T
    ub = np.sin(3 * pb[:, 0]) * np.cos(2 * pb[:, 1])
    t_rec = _median_time(lambda: recover_gradient(pb, tb, ub), 3)
    print(f"recover_gradient: {len(pb)} nodes, {len(tb)} triangles: {t_rec:.2f} s")


if __name__ == "__main__":
    main()
