"""3D end to end: TetGen throughput on the room example and a ~1e6-unknown P1 solve.

Run:  python tests/benchmarks/bench_3d.py [--quick] [--route refine|tetgen|both]
      [--h H] [--amg auto|rs|sa|air] [--profile] [--reference] [--breakdown]

1. Meshing throughput: the furnished room of ``examples/ex05_room.py``
   meshed by :func:`femnav.mesh.mesh_world3d` at a few h; prints tets,
   TetGen seconds and tets/s (TetGen alone, and the whole mesher).
2. A P1 problem on the same room (screened, α = 0.5) with about 1e6 unknowns,
   mesh + assemble + solve + V through ``femnav.solve`` (``solver="auto"``:
   AMG above ``DIRECT_LIMIT`` unknowns). Two routes to the mesh:
   ``auto`` (the default a user gets: ``mesh_world3d(world, h)``, which
   refines from ``AUTO_REFINE_TETS`` estimated tets), ``tetgen`` (TetGen
   straight at h) and ``refine`` (TetGen at 2h, then one 8× red refinement,
   ``mesh_world3d(..., refine=1)``). ``--reference`` adds the same-run
   reference (pyamg SA + CG on a 5-point Poisson matrix of as many unknowns,
   median of 3) and the ratio. Prints the seconds per
   stage (``field.info["seconds"]`` and the mesher's own split), the solver's
   iterations and sweeps, and peak memory. ``--amg`` picks the multigrid of
   the scaled solve (default ``"auto"``); ``--profile`` prints the top
   cProfile entries of the solve; ``--breakdown`` the seconds of the solve
   stage's parts (as ``solve_scaling.py --breakdown``).
Not collected by pytest.
"""

from __future__ import annotations

import argparse
import cProfile
import importlib.util
import os
import pstats
import resource
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the reference (see reference.py)

import numpy as np

import femnav as fn
from femnav.mesh import mesh_world3d

ROOT = Path(__file__).resolve().parents[2]


def room_example():
    os.environ.setdefault("FEMNAV_EXAMPLES_COARSE", "1")
    spec = importlib.util.spec_from_file_location("ex05_room", ROOT / "examples" / "ex05_room.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def peak_gb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2


def rss_gb() -> float:
    """The process's resident set now (GiB, as :func:`peak_gb`; from /proc, NaN without it)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024**2  # kB, as peak_gb: GiB
    except OSError:
        pass
    return float("nan")


def throughput(world, hs):
    print("TetGen throughput on the room (quality q2.0/10°, max volume from h):")
    print(f"{'h':>6} {'tets':>9} {'vertices':>9} {'tetgen s':>9} {'tets/s':>9} {'mesher s':>9}")
    for h in hs:
        t0 = time.perf_counter()
        wm = mesh_world3d(world, h, max_elements=20_000_000)
        total = time.perf_counter() - t0
        tg = wm.stats["seconds"]["tetgen"]
        print(f"{h:6.3f} {wm.stats['n_tetgen']:9d} {wm.mesh.nvertices:9d} {tg:9.2f} "
              f"{wm.stats['n_tetgen'] / tg:9.0f} {total:9.2f}", flush=True)


def big_solve(problem, h, route, profile, amg="auto", reference=False, parts=None):
    print(f"\n~1e6-unknown P1 solve, route {route!r}, h = {h}, amg {amg!r}:", flush=True)
    t0 = time.perf_counter()
    wm = mesh_world3d(problem.world, h, max_elements=20_000_000,
                      **({} if route == "auto" else {"refine": int(route == "refine")}))
    t_mesh = time.perf_counter() - t0
    print(f"  mesh: {wm.mesh.nelements} tets, {wm.mesh.nvertices} vertices, {t_mesh:.1f} s "
          f"{ {k: round(v, 2) for k, v in wm.stats['seconds'].items()} }", flush=True)
    prof = cProfile.Profile() if profile else None
    t0 = time.perf_counter()
    if prof:
        prof.enable()
    field = fn.solve(problem, mesh=wm, options=fn.SolverOptions(amg=amg))
    if prof:
        prof.disable()
    t_solve = time.perf_counter() - t0
    s = field.info["seconds"]
    print(f"  unknowns {field.info['unknowns']}, solver {field.info['solver']}, "
          f"iterations {field.info.get('iterations')}, sweeps {field.info.get('sweeps')}")
    print(f"  assemble {s['assemble']:.1f} s, solve {s['solve']:.1f} s "
          f"(solve() total {t_solve:.1f} s); end to end {t_mesh + t_solve:.1f} s; "
          f"peak RSS {peak_gb():.1f} GB", flush=True)
    if parts is not None:
        print("  solve stage: " + ", ".join(f"{k} {v:.2f}" for k, v in parts.items()), flush=True)
    x = np.array([[0.6, 0.4, 1.2], [2.4, 2.0, 1.6]])
    rss0 = rss_gb()
    t0 = time.perf_counter()
    v = field.value(x)  # the first query builds the field's evaluation tables
    print(f"  V at two points: {np.round(v, 4)}; first query {time.perf_counter() - t0:.1f} s, "
          f"RSS {rss0:.2f} -> {rss_gb():.2f} GB, peak RSS {peak_gb():.1f} GB", flush=True)
    if prof:
        pstats.Stats(prof).sort_stats("cumulative").print_stats(25)
    if reference:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from reference import reference_seconds

        ref = reference_seconds(field.info["unknowns"], repeats=3)["total"]
        print(f"  reference {ref:.2f} s, ratio {(t_mesh + t_solve) / ref:.1f}x, "
              f"load {os.getloadavg()[0]:.1f}", flush=True)
    return field


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes (smoke run)")
    ap.add_argument("--route", choices=["auto", "refine", "tetgen", "both"], default="auto")
    ap.add_argument("--reference", action="store_true")
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--breakdown", action="store_true")
    ap.add_argument("--h", type=float, default=None, help="mesh size of the big solve")
    ap.add_argument("--amg", default="auto", choices=["auto", "rs", "sa", "air"])
    ap.add_argument("--no-throughput", action="store_true")
    args = ap.parse_args(argv)
    ex = room_example()
    if not args.no_throughput:
        throughput(ex.WORLD, (0.3, 0.2) if args.quick else (0.2, 0.14, 0.1))
    h = args.h or (0.15 if args.quick else 0.05)
    routes = ["refine", "tetgen"] if args.route == "both" else [args.route]
    parts = None
    if args.breakdown:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from solve_scaling import _instrument

        parts = _instrument()
    for route in routes:
        big_solve(ex.PROBLEM, h, route, args.profile, args.amg, args.reference, parts)
        if parts is not None:
            parts.clear()


if __name__ == "__main__":
    sys.exit(main())
