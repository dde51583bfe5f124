"""The meshers side by side: licence, speed, quality and the V they give.

Run:  nice python tests/benchmarks/meshers.py [--quick] [--no-3d]

1. 2D, the README world (box, pillar disc, wall_a rectangle, dock goal) at h
   down to ~1M triangles: mesher seconds (``mesh_world`` alone), triangles,
   smallest angle and fraction of triangles below 30° — for ``triangle``,
   ``cdt`` and ``gmsh``.
2. 2D values: the README problem (σ² = 2, λ = 1, costs 20) solved with each
   mesher at h = 0.2, 0.1, 0.05: max |V_mesher − V_triangle| on common points
   (mesh vertices at least 0.3 from every boundary), next to Triangle's own
   change from h to h/2 (its discretisation error scale); and the exact
   annulus (Laplace, ``tests/exact.py``): L2 error of Ψ and max |V − V_exact|.
3. 3D: TetGen against gmsh on the furnished room of ``examples/ex05_room.py``
   (seconds, tets, smallest dihedral angle, fraction below 10°) and on the
   exact spherical shell (L2 error of Ψ, as in ``tests/test_3d.py``).

Each timing table starts with a reference (a 10⁷-element numpy sort) and the
load average, since the machine is shared. Not collected by pytest.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree
from skfem import Functional

import femnav as fn
import femnav.geometry as g3
from femnav.mesh import MESHERS_2D, mesh_world, mesh_world3d
from femnav.mesh._backends import LICENCES

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests"))
from exact import annulus_log_psi  # noqa: E402
from test_meshers import _angles_in_metric  # noqa: E402

WORLD = fn.World(domain=fn.box((0, 0), (10, 10)),
                 obstacles={"pillar": fn.disc((3, 4), 1.0), "wall_a": fn.rectangle((5, 0), (6, 6))},
                 goals={"dock": fn.disc((9, 9), 0.3)})
PROBLEM = fn.NavigationProblem(WORLD, sigma=2.0, lam=1.0,
                               costs={"dock": 0.0, "obstacle": 20.0, "wall": 20.0})
A, B = 0.5, 2.0
ANNULUS = fn.World(fn.disc((0, 0), B), goals={"goal": fn.disc((0, 0), A)})


def reference() -> str:
    x = np.random.default_rng(0).random(10**7)
    t0 = time.perf_counter()
    np.sort(x)
    return f"reference sort 1e7: {time.perf_counter() - t0:.2f} s, load {os.getloadavg()[0]:.2f}"


def min_angles(p, t):
    """Smallest angle (degrees) of each triangle: the test's own measure, Σ = I."""
    return _angles_in_metric(p, t, np.eye(2))


def min_dihedrals(p, t):
    P = p[t]
    faces = ((1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2))
    n = []
    for f in faces:
        a, b, c = P[:, f[0]], P[:, f[1]], P[:, f[2]]
        nn = np.cross(b - a, c - a)
        n.append(nn / np.linalg.norm(nn, axis=1, keepdims=True))
    out = []
    for i in range(4):
        for j in range(i + 1, 4):  # outward normals (up to sign); dihedral = π − angle
            c = np.abs(np.einsum("ij,ij->i", n[i], n[j]))
            out.append(np.degrees(np.arccos(np.clip(c, -1, 1))))
    return np.min(out, axis=0)


def table_2d(hs):
    print("\n2D README world: mesh_world alone")
    print(reference())
    print(f"{'mesher':9} {'h':>6} {'triangles':>10} {'seconds':>8} {'min angle':>9} "
          f"{'<30°':>8}")
    for h in hs:
        for m in MESHERS_2D:
            t0 = time.perf_counter()
            wm = mesh_world(WORLD, h, mesher=m, max_elements=20_000_000)
            dt = time.perf_counter() - t0
            ang = min_angles(wm.mesh.p.T, wm.mesh.t.T)
            print(f"{m:9} {h:6.3f} {wm.mesh.nelements:10d} {dt:8.2f} {ang.min():9.2f} "
                  f"{np.mean(ang < 30):8.2e}", flush=True)
            del wm


def values_2d(hs):
    print("\n2D README problem: V of each mesher against Triangle's")
    coarse = mesh_world(WORLD, 0.5).mesh
    bv = coarse.p[:, np.unique(coarse.facets[:, coarse.boundary_facets()])].T
    x = coarse.p.T[cKDTree(bv).query(coarse.p.T)[0] > 0.3]
    V = {}
    for h in hs:
        for m in MESHERS_2D:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                t0 = time.perf_counter()
                V[m, h] = fn.solve(PROBLEM, h=h, mesher=m).value(x)
            print(f"  solved {m} h={h} in {time.perf_counter() - t0:.1f} s", flush=True)
    print(f"{'h':>6} {'|V_tri(h)-V_tri(h/2)|':>22} " + " ".join(f"{m + ' vs tri':>14}"
                                                               for m in MESHERS_2D[1:]))
    for h in hs[:-1]:
        scale = np.max(np.abs(V["triangle", h] - V["triangle", h / 2]))
        print(f"{h:6.3f} {scale:22.4f} " + " ".join(
            f"{np.max(np.abs(V[m, h] - V['triangle', h])):14.4f}" for m in MESHERS_2D[1:]))
    print(f"(V ranges over {V['triangle', hs[-1]].min():.2f} .. {V['triangle', hs[-1]].max():.2f})")

    print("\n2D exact annulus (Laplace, Ψ = 1 on r = 0.5, e^-1 on r = 2)")
    pb = fn.NavigationProblem(ANNULUS, sigma=1.0, lam=1.0, costs={"goal": 0.0, "wall": 1.0})
    print(f"{'mesher':9} {'h':>6} {'triangles':>10} {'L2(Ψ)':>10} {'max|V-Vex|':>11}")
    for m in MESHERS_2D:
        for h in hs:
            f = fn.solve(pb, h=h, mesher=m)
            b = f.basis
            X = np.asarray(b.global_coordinates())
            r = np.clip(np.sqrt(X[0] ** 2 + X[1] ** 2), A, B)
            ex = np.exp(annulus_log_psi(r, A, B, 0.0, 1.0, 1.0, 0.0))
            l2 = np.sqrt(Functional(lambda w: (w.u - w.ex) ** 2).assemble(
                b, u=b.interpolate(f.psi), ex=ex))
            p = f.wmesh.mesh.p
            rn = np.clip(np.hypot(p[0], p[1]), A, B)
            vex = -annulus_log_psi(rn, A, B, 0.0, 1.0, 1.0, 0.0)
            print(f"{m:9} {h:6.3f} {f.wmesh.mesh.nelements:10d} {l2:10.3e} "
                  f"{np.max(np.abs(f.V[:p.shape[1]] - vex)):11.3e}", flush=True)


def room_world():
    meshes = ROOT / "meshes"
    f = lambda name: g3.mesh_from_file(meshes / f"{name}.stl")  # noqa: E731
    furniture = {
        "table": f("table").translate((1.8, 1.6, 0)),
        "chair": f("chair").rotate(180, about=(0.225, 0.225, 0)).translate((2.2, 0.9, 0)),
        "sofa": f("sofa").translate((1.5, 3.1, 0)),
        "shelf": f("shelf").rotate(-90).translate((0, 2.4, 0)),
        "lamp": f("lamp").translate((4.2, 3.2, 0)),
    }
    return g3.World3D(g3.box3((0, 0, 0), (5.0, 4.0, 2.6)), obstacles=furniture,
                      goals={"door": g3.ball((4.7, 0.5, 1.0), 0.25)})


def table_3d(hs_room, hs_shell):
    print("\n3D furnished room (examples/ex05_room.py): mesh_world3d alone")
    print(reference())
    world = room_world()
    print(f"{'mesher':7} {'h':>6} {'tets':>9} {'seconds':>8} {'min dihedral':>12} {'<10°':>8} "
          f"{'parts':>5}")
    for h in hs_room:
        for m in ("tetgen", "gmsh"):
            t0 = time.perf_counter()
            wm = mesh_world3d(world, h, mesher=m, max_elements=20_000_000)
            dt = time.perf_counter() - t0
            d = min_dihedrals(wm.mesh.p.T, wm.mesh.t.T)
            print(f"{m:7} {h:6.3f} {wm.mesh.nelements:9d} {dt:8.2f} {d.min():12.2f} "
                  f"{np.mean(d < 10):8.2e} {len(wm.mesh.boundaries):5d}", flush=True)
    from test_3d import l2_error, shell_problem

    shell = g3.World3D(g3.ball((0, 0, 0), 1.0), goals={"goal": g3.ball((0, 0, 0), 0.5)})
    print("\n3D exact spherical shell (Laplace): L2 error of Ψ")
    print(f"{'mesher':7} {'h':>6} {'tets':>9} {'L2(Ψ)':>10}")
    for m in ("tetgen", "gmsh"):
        for h in hs_shell:
            wm = mesh_world3d(shell, h, mesher=m)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                f = fn.solve(shell_problem(0.0), mesh=wm)
            print(f"{m:7} {h:6.3f} {wm.mesh.nelements:9d} {l2_error(f.basis, f.psi, 0.0):10.3e}",
                  flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--no-3d", action="store_true")
    a = ap.parse_args()
    print("licences: " + "; ".join(f"{m}: {LICENCES[m][2]}" for m in LICENCES))
    table_2d((0.2, 0.1) if a.quick else (0.2, 0.1, 0.05, 0.025, 0.018))
    values_2d((0.2, 0.1) if a.quick else (0.2, 0.1, 0.05))
    if not a.no_3d:
        table_3d((0.35,) if a.quick else (0.35, 0.25, 0.18),
                 (0.2, 0.14) if a.quick else (0.2, 0.14, 0.1))


if __name__ == "__main__":
    main()
