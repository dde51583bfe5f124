"""Example 5: a navigation function for a flying robot in a furnished room.

Problem. A small drone moves in a 5 m × 4 m × 2.6 m room with dynamics
``dx = u dt + σ dω`` (σ² = 0.5 per axis), pays ``q + ½ uᵀRu`` per second
(time cost q = α = 0.5, control cost R = λΣ⁻¹ = I) and must reach a ball of
radius 0.25 m in front of the door (cost 0); touching a wall or a piece of
furniture costs φ = 20. With λ = 0.5 the matched-noise condition holds and the
desirability Ψ = exp(−V/λ) solves the screened Poisson equation

    ½ σ² ΔΨ − (α/λ) Ψ = 0  in the free space,   Ψ = exp(−φ/λ) on its boundary.

The furniture (table, chair, sofa, bookcase, floor lamp) is read from the STL
files in ``meshes/`` (made by ``meshes/make_room.py``), placed by rigid
motions and subtracted from the room with manifold3d; TetGen meshes the free
space with every boundary facet named after its part. Paths follow −∇V from
several starts (normalised explicit Euler, step halved whenever V would not
decrease) until they enter the goal ball.

Named results (``FEMNAV_EXAMPLES_COARSE=1``: h = 0.35, else h = 0.2):
``N_TETS``, ``N_VERTICES``, ``MESH_SECONDS``, ``TETGEN_TETS_PER_SECOND``,
``SOLVE_SECONDS``, ``BOUNDARY_NAMES``, ``STARTS``, ``PATHS``,
``PATHS_REACHED`` (fraction of starts whose path reached the goal),
``PATH_LENGTHS``, ``V_AT_STARTS``, ``MIN_CLEARANCE`` (smallest distance of a
path point from the room walls).

Run ``python examples/ex05_room.py`` for figures ``FIGURES/ex05_room_*.png`` (``FIGURES`` is ``--figures DIR``, default
``./femnav_figures``; ``--figures examples/figures`` regenerates the gallery).
"""

import os
import time
from pathlib import Path

import numpy as np

import femnav as fn
import femnav.geometry as g3
from femnav.mesh import mesh_world3d

HERE = Path(__file__).resolve().parent
MESHES = HERE.parent / "meshes"
COARSE = os.environ.get("FEMNAV_EXAMPLES_COARSE", "") not in ("", "0")
H = 0.35 if COARSE else 0.2

ROOM = (5.0, 4.0, 2.6)
GOAL_CENTER, GOAL_RADIUS = np.array([4.7, 0.5, 1.0]), 0.25


def furniture():
    """The STL pieces placed in the room: ``{name: Solid}``."""
    f = lambda name: g3.mesh_from_file(MESHES / f"{name}.stl")  # noqa: E731
    return {
        "table": f("table").translate((1.8, 1.6, 0)),
        "chair": f("chair").rotate(180, about=(0.225, 0.225, 0)).translate((2.2, 0.9, 0)),
        "sofa": f("sofa").translate((1.5, 3.1, 0)),
        "shelf": f("shelf").rotate(-90).translate((0, 2.4, 0)),  # open bay faces the room
        "lamp": f("lamp").translate((4.2, 3.2, 0)),
    }


WORLD = g3.World3D(g3.box3((0, 0, 0), ROOM), obstacles=furniture(),
                   goals={"door": g3.ball(GOAL_CENTER, GOAL_RADIUS)})
PROBLEM = fn.NavigationProblem(WORLD, sigma=0.5, lam=0.5, alpha=0.5,
                               costs={"goal": 0.0, "obstacle": 20.0, "wall": 20.0})


_K = np.arange(200) + 0.5  # 200 near-uniform directions (Fibonacci sphere)
_Z, _PHI = 1 - 2 * _K / 200, np.pi * (1 + 5**0.5) * _K
_DIRS = np.c_[np.sqrt(1 - _Z**2) * np.cos(_PHI), np.sqrt(1 - _Z**2) * np.sin(_PHI), _Z]


def _probe_gradient(field, x, v, s):
    """Minus the best of 200 directions at distance ``s`` (a pattern-search step)."""
    vals = field.value(x + s * _DIRS)
    vals = np.where(np.isfinite(vals), vals, np.inf)
    return -_DIRS[np.argmin(vals)]


def descend(field, x0, world, goal, step=0.05, max_steps=3000):
    """Gradient descent on V from ``x0 : (3,)`` until the path enters part ``goal``.

    Explicit Euler steps of length ``step`` along −∇V: the recovered
    (continuous) gradient, or where that does not decrease V — next to a
    boundary on a coarse mesh, or on a kink of the piecewise-linear V — the
    element gradient, then the best of 200 probe directions; the step is
    halved while no direction decreases V and regrown after each success.

    Returns
    -------
    path : (n, 3) float
    reached : bool
    """
    x, path = np.asarray(x0, float), [np.asarray(x0, float)]
    v, step0 = field.value(x), step
    gi = world.part_names.index(goal)
    for _ in range(max_steps):
        for way in ("smooth", "element", "probe"):
            g = (_probe_gradient(field, x, v, step) if way == "probe"
                 else field.gradient(x, smooth=way == "smooth"))
            y = x - step * g / max(np.linalg.norm(g), 1e-300)
            if world.part_at(y[None])[0] == gi:
                return np.array(path + [y]), True
            vy = field.value(y)
            if np.isfinite(vy) and vy < v:
                break
        else:
            step /= 2
            if step < 1e-5:
                break
            continue
        x, v, step = y, vy, min(2 * step, step0)
        path.append(x)
    return np.array(path), False


_t0 = time.perf_counter()
WMESH = mesh_world3d(WORLD, H)
MESH_SECONDS = time.perf_counter() - _t0
N_TETS, N_VERTICES = WMESH.mesh.nelements, WMESH.mesh.nvertices
TETGEN_TETS_PER_SECOND = WMESH.stats["n_tetgen"] / WMESH.stats["seconds"]["tetgen"]
BOUNDARY_NAMES = tuple(WMESH.mesh.boundaries)
_t0 = time.perf_counter()
FIELD = fn.solve(PROBLEM, mesh=WMESH)
SOLVE_SECONDS = time.perf_counter() - _t0

STARTS = np.array([[0.6, 0.4, 1.2], [0.8, 3.5, 2.2], [2.4, 2.0, 1.6], [2.5, 2.0, 0.3],
                   [3.8, 3.6, 0.5], [0.7, 2.8, 0.4], [3.0, 0.4, 2.3], [4.5, 2.2, 1.9]])
STARTS = STARTS[WORLD.part_at(STARTS) == -1]
PATHS, _reached = zip(*(descend(FIELD, x0, WORLD, "door") for x0 in STARTS))
PATHS_REACHED = float(np.mean(_reached))
PATH_LENGTHS = np.array([np.linalg.norm(np.diff(p, axis=0), axis=1).sum() for p in PATHS])
V_AT_STARTS = FIELD.value(STARTS)
_all = np.vstack(PATHS)
MIN_CLEARANCE = float(np.min(np.minimum(_all, np.array(ROOM) - _all)))
# distance of each path's end from the door's goal region and the path's V profile
V_ALONG_MONOTONE = float(np.mean([np.all(np.diff(FIELD.value(p)[FIELD.contains(p)]) <= 1e-9)
                                  for p in PATHS]))

RESULTS = {"n_tets": int(WMESH.mesh.nelements), "mesh_seconds": MESH_SECONDS,
           "solve_seconds": SOLVE_SECONDS, "tetgen_tets_per_second": TETGEN_TETS_PER_SECOND,
           "n_starts": int(len(STARTS)), "paths_reached": PATHS_REACHED,
           "v_along_monotone": V_ALONG_MONOTONE, "min_clearance": MIN_CLEARANCE,
           "boundary_names": list(BOUNDARY_NAMES)}


def plot_slices(path, heights=(0.3, 1.0, 1.8), n=160):
    """V on horizontal slices z = const (femnav.io.plot_slices: furniture grey, door green),
    with the gradient paths' points within 0.15 m of each slice."""
    import matplotlib.pyplot as plt

    from femnav.io import plot_slices as slices
    from femnav.io import save_figure

    fig = slices(FIELD, z=list(heights), n=n, paths=PATHS, band=0.15)
    for ax, z in zip(fig.axes, heights):
        ax.set_title(f"V on z = {z} m", fontsize=9)
        ax.set_xlabel("x [m]")
    fig.axes[0].set_ylabel("y [m]")
    save_figure(fig, path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def plot_paths(path):
    """The furniture, the goal and the gradient paths in 3D."""
    import matplotlib.pyplot as plt
    import trimesh

    from femnav.io import save_figure

    fig = plt.figure(figsize=(8, 6.5))
    ax = fig.add_subplot(projection="3d")
    for name, solid in WORLD.obstacles.items():
        g = solid.manifold(0.1).to_mesh64()
        v, f = np.asarray(g.vert_properties)[:, :3], np.asarray(g.tri_verts)
        ax.plot_trisurf(v[:, 0], v[:, 1], f, v[:, 2], color="0.6", alpha=0.35, linewidth=0)
    s = trimesh.creation.icosphere(2, GOAL_RADIUS)
    v = s.vertices + GOAL_CENTER
    ax.plot_trisurf(v[:, 0], v[:, 1], s.faces, v[:, 2], color="g", alpha=0.6, linewidth=0)
    for p, ok in zip(PATHS, _reached):
        ax.plot(*p.T, "r-" if ok else "k--", lw=1.5)
        ax.plot(*p[0], "ko", ms=4)
    ax.set_xlim(0, ROOM[0])
    ax.set_ylim(0, ROOM[1])
    ax.set_zlim(0, ROOM[2])
    ax.set_box_aspect(ROOM)
    ax.set_title(f"gradient paths: {PATHS_REACHED:.0%} reach the door ({N_TETS} tets)")
    save_figure(fig, path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    from femnav.io import figure_dir

    out = figure_dir()  # --figures DIR; the gallery: --figures examples/figures
    plot_slices(out / "ex05_room_slices.png")
    plot_paths(out / "ex05_room_paths.png")
    print(f"h={H}: {N_TETS} tets, {N_VERTICES} vertices, mesh {MESH_SECONDS:.1f} s "
          f"(TetGen {TETGEN_TETS_PER_SECOND:.0f} tets/s), solve {SOLVE_SECONDS:.1f} s")
    print(f"boundary parts: {BOUNDARY_NAMES}")
    print(f"paths reaching the door: {PATHS_REACHED:.0%}; lengths {np.round(PATH_LENGTHS, 2)}")
    print(f"V at the starts: {np.round(V_AT_STARTS, 3)}")
