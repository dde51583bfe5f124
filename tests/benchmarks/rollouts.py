"""Rollout speed: closed-loop (u*) paths on the README world, 10 / 100 / 2000 paths.

Plain script: ``python tests/benchmarks/rollouts.py [--orders 1 2] [--paths 10 100 2000]
[--repeats 3] [--numpy] [--head]``.

Solves the README world (Σ = 2I, λ = 1, wall cost 20, h = 0.1), then times
``field.simulate((1, 1), n_paths, seed=0)`` (median of ``repeats`` runs, wall clock and
process CPU time, after one warm-up call, so the numba JIT / cache load is excluded and reported on
its own). Prints beside it the same-run pyamg reference of
``tests/benchmarks/reference.py`` (1e5 unknowns) and ``os.getloadavg()``.

* ``--numpy``: also time the numpy steps of the same tree (the compiled steps
  switched off), the code path of callables / other domains.
* ``--head``: also time the committed code (``git archive HEAD`` into a temporary
  directory, run in a subprocess), i.e. "before".
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]


def measure(orders, paths, repeats, numpy_steps=False) -> dict:
    """Seconds (median) per (order, n_paths), the JIT times and the mean costs."""
    import numpy as np

    import femnav as fn

    world = fn.World(fn.box((0, 0), (10, 10)),
                     obstacles={"pillar": fn.disc((3, 4), 1.0),
                                "wall_a": fn.rectangle((5, 0), (6, 6))},
                     goals={"dock": fn.disc((9, 9), 0.3)})
    problem = fn.NavigationProblem(world, sigma=2.0, lam=1.0,
                                   costs={"dock": 0.0, "obstacle": 20.0, "wall": 20.0})
    out = {"times": {}, "first_call": {}, "cost": {}}
    try:
        import femnav.fem._compiled as compiled
    except ImportError:  # the committed code before the compiled steps
        compiled = None
    if numpy_steps and compiled is not None:
        compiled.tables = lambda *args: None
    for order in orders:
        field = fn.solve(problem, h=0.1, order=order)
        field.rollout_domain, field.nodal_gradient  # built once, cached
        t0 = time.perf_counter()
        field.simulate((1.0, 1.0), n_paths=1, seed=0, max_steps=2)
        out["first_call"][order] = time.perf_counter() - t0
        for n in paths:
            ts, cpu = [], []
            for _ in range(repeats):
                t0, c0 = time.perf_counter(), time.process_time()
                r = field.simulate((1.0, 1.0), n_paths=n, seed=0)
                ts.append(time.perf_counter() - t0)
                cpu.append(time.process_time() - c0)
            out["times"][f"{order},{n}"] = (statistics.median(ts), statistics.median(cpu))
            out["cost"][f"{order},{n}"] = (float(r.mean_cost), float(r.cost_stderr),
                                           float(r.collision))
        out["V"] = float(field.value(np.array([[1.0, 1.0]]))[0])
    return out


def head_copy(tmp: str) -> str:
    """The committed ``femnav`` package (``git archive HEAD``) unpacked into ``tmp``."""
    arch = subprocess.run(["git", "-C", str(ROOT), "archive", "HEAD", "femnav"],
                          check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", tmp], input=arch, check=True)
    return tmp


def _child(cmd, **kw) -> dict:
    """:func:`measure` in a subprocess (its JSON); its stderr is shown when it fails."""
    res = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if res.returncode:
        sys.exit(f"{' '.join(cmd)} failed:\n{res.stderr}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--orders", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--paths", nargs="+", type=int, default=[10, 100, 2000])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--numpy", action="store_true", help="also the numpy steps of this tree")
    ap.add_argument("--head", action="store_true", help="also the committed code (before)")
    ap.add_argument("--json", action="store_true", help=argparse.SUPPRESS)  # subprocess mode
    args = ap.parse_args()
    if args.json:
        print(json.dumps(measure(args.orders, args.paths, args.repeats, args.numpy)))
        return
    sys.path.insert(0, str(HERE))
    from reference import reference_seconds

    ref = reference_seconds(1e5)["total"]
    runs = {"compiled": measure(args.orders, args.paths, args.repeats)}
    cmd = [sys.executable, __file__, "--json", "--repeats", str(args.repeats),
           "--orders", *map(str, args.orders), "--paths", *map(str, args.paths)]
    if args.numpy:
        runs["numpy steps"] = _child(cmd + ["--numpy"])
    if args.head:
        with tempfile.TemporaryDirectory() as tmp:
            runs["HEAD"] = _child(cmd, env=dict(os.environ, PYTHONPATH=head_copy(tmp)), cwd=tmp)
    ref_after = reference_seconds(1e5)["total"]
    print(f"pyamg reference (1e5 unknowns): {ref:.3f} s before, {ref_after:.3f} s after; "
          f"load {os.getloadavg()[0]:.2f}")
    for name, r in runs.items():
        print(f"{name}: first call (JIT/cache load) "
              + ", ".join(f"P{o} {t:.2f} s" for o, t in r["first_call"].items()))
    names = list(runs)
    print("| order | paths | " + " | ".join(f"{n}: wall (CPU) s" for n in names)
          + " | mean cost ± SE, "
          "collisions |")
    print("|---|---|" + "---|" * len(names) + "---|")
    for key in runs["compiled"]["times"]:
        o, n = key.split(",")
        c = runs["compiled"]["cost"][key]
        print(f"| P{o} | {n} | " + " | ".join("{:.3f} ({:.3f})".format(*runs[k]["times"][key])
                                             for k in names)
              + f" | {c[0]:.3f} ± {c[1]:.3f}, {c[2]:.4f} |")


if __name__ == "__main__":
    main()
