"""The 2D mesh stage of two source trees, interleaved, beside the pyamg reference (not a
pytest module).

Run from the repository root::

    git archive <old-commit> femnav | tar -x -C /tmp/old
    python tests/benchmarks/mesh_stage_compare.py /tmp/old . [--n 1e6] [--runs 5]

The demo's corridor world (as ``solve_scaling.py``) is meshed by
:func:`femnav.mesh.mesh_world` at about ``--n`` vertices, each run in a new process
with ``PYTHONPATH`` = the tree (after a small warm-up mesh, so numba compiles outside
the timing), the trees taking turns ``--runs`` times: this machine's speed drifts
between runs, so a tree's median is only compared with the other tree's from the same
sequence. Printed per run: wall and CPU seconds, the mesher's stages
(``stats["seconds"]``: outline, triangle, facets) and an MD5 of the vertices and cells
(equal hashes: the same mesh). At the end: the medians, the facets stage ÷ Triangle
(a ratio that the machine's drift moves less), and the same-run reference (pyamg SA +
CG on a 5-point Poisson matrix of as many unknowns, median of 3:
tests/benchmarks/reference.py).
"""

from __future__ import annotations

import argparse
import os
import pathlib
import re
import subprocess
import sys

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent

_ONE = r"""
import hashlib, os, sys, time
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
import numpy as np
import femnav
from femnav.geometry import corridor_world
from femnav.mesh import mesh_world
assert femnav.__file__.startswith(sys.argv[1]), femnav.__file__
world = corridor_world(1.5)
area = world.free_space(0.05).area()
h = 0.81 * np.sqrt(area / (float(sys.argv[2]) * 0.5 * 0.433 * 1.6))
sigma = 2.0 * np.eye(2)
mesh_world(world, 4 * h, sigma=sigma)
t0, c0 = time.perf_counter(), time.process_time()
wm = mesh_world(world, h, sigma=sigma)
w, c = time.perf_counter() - t0, time.process_time() - c0
s = wm.stats["seconds"]
md5 = hashlib.md5(wm.mesh.p.tobytes() + wm.mesh.t.tobytes()).hexdigest()[:12]
print(f"vertices {wm.mesh.nvertices} wall {w:.3f} cpu {c:.3f} "
      + " ".join(f"{k} {v:.3f}" for k, v in s.items()) + f" md5 {md5}")
"""


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("trees", nargs="+")
    ap.add_argument("--n", type=float, default=1e6)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--no-reference", action="store_true")
    a = ap.parse_args(argv)
    trees = [str(pathlib.Path(t).resolve()) for t in a.trees]
    rows: dict[str, list[dict]] = {t: [] for t in trees}
    for _ in range(a.runs):
        for tree in trees:
            env = dict(os.environ, PYTHONPATH=tree)
            out = subprocess.run([sys.executable, "-c", _ONE, tree, str(a.n)], env=env,
                                 check=True, capture_output=True, text=True, cwd=tree).stdout
            line = out.strip().splitlines()[-1]
            print(f"{tree}: {line}", flush=True)
            vals = {k: float(v) for k, v in re.findall(r"(\w+) ([\d.]+)(?=\s|$)", line)}
            vals["md5"] = line.split("md5 ")[1]
            rows[tree].append(vals)
    print("\nmedians (seconds)")
    for tree, r in rows.items():
        med = {k: np.median([x[k] for x in r]) for k in ("wall", "cpu", "triangle", "facets")}
        ratio = np.median([x["facets"] / x["triangle"] for x in r])
        print(f"  {tree}: " + ", ".join(f"{k} {v:.3f}" for k, v in med.items())
              + f", facets / triangle {ratio:.2f}, meshes {sorted({x['md5'] for x in r})}")
    if not a.no_reference:
        sys.path.insert(0, str(HERE))
        from reference import reference_seconds

        n = int(rows[trees[0]][0]["vertices"])
        ref = reference_seconds(n, repeats=3)
        print(f"reference: pyamg SA + CG, 5-point Poisson, {ref['unknowns']} unknowns: "
              f"{ref['total']:.2f} s (median of 3), load {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
