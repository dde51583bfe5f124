"""Example 6: grasping a square nut — a navigation function in (x, y, θ).

Problem (the paper's "Grasping" example). A planar two-jaw gripper must be
placed so that a closing action can grasp a square nut. Its pose is
``(x, y, θ)``: the gripper frame (palm centre at the origin, jaws along +x) is
rotated by θ and put at (x, y); θ is periodic. The gripper is three
rectangles: a palm ``[−0.3, 0] × [−1.05, 1.05]`` and two jaws
``[0, 1.2] × ±[0.75, 1.05]`` (gap 1.5); the nut is the square of side 1.1
centred at the origin (it fits wholly between the jaws only within ±29.5° of
alignment, every 90°). Poses where the gripper overlaps the nut are the
C-obstacle (cost φ = 1), the palm centre leaving the box ``[−4, 4]²`` is the
wall (φ = 1), and the C-goal (φ = 0) is every collision-free pose whose grasp
region — the space between the jaws, ``[0, 1.2] × [−0.75, 0.75]`` — overlaps
the nut: the paper's definition ("intersection between the acceptable
locations and the nut a goal"), a large goal region. It includes a nut caught
only at the mouth, a corner between the jaw tips at any angle; ``aligned``
below counts the goal poses whose nut would also fit wholly between the jaws.

Dynamics ``dz = u dt + Σ^{1/2} dω`` with α = 0.02, R = 0.02 I₃, Σ = 5 I₃, so
λ = 0.1 (``λ R⁻¹ = Σ``): ``Ψ = exp(−V/0.1)`` solves
``½ Tr(Σ∇²Ψ) = (α/λ) Ψ`` in the free C-space. Units: Σ, R and the mesh live in
``z = (x, y, ℓ_θ θ)`` with ℓ_θ = 1 length unit per radian (the paper's
numbers are per radian; its grid, h = 0.25 and h_θ = 20° = 0.35 rad, is then
nearly isotropic). The gripper radius (farthest point from the palm centre)
is r = 1.594, so one layer moves a jaw tip by up to r h_θ.

A strict goal — the nut at least 0.75 deep between the jaws, out of reach of
a corner — must be threaded through a channel 0.4 wide; at λ = 0.1 its
harmonic measure is below e^{−φ/λ} = e^{−10}, so V ≈ 1 (failing is optimal)
almost everywhere: ``strict_goal`` below. The paper's large goal is what makes
its parameters work.

Grids: the paper's (h = 0.25, h_θ = 20°) and, unless
``FEMNAV_EXAMPLES_COARSE=1``, a finer one
(h = 0.125, h_θ = 10°); the checks below use the finest grid solved.

Named results in ``RESULTS``:

* ``grids``: per grid h, h_θ, DOFs, unknowns, tetrahedra, mesh/solve seconds,
  the resolution ρ = h_xy + r h_θ, V at the far pose;
* ``c_obstacle``: on 10⁴ random poses, the fraction whose mesh label (C-obstacle
  or not) differs from the exact polygon test, and the largest distance of
  such a pose from the exact C-obstacle boundary in the motion metric
  (largest displacement of a gripper point; ≤ ρ): for a pose wrongly labelled
  obstacle its clearance (``max_mismatch_distance_free``), for one wrongly
  labelled free the motion to the contact towards its labelling vertex;
* ``descent``: gradient-flow paths from 50 random collision-free poses —
  fraction ending in the C-goal, collisions (exact polygon checks along each
  step), the smallest clearance, the fraction of grasps aligned;
* ``noise``: closed-loop rollouts under the full noise Σ from random
  collision-free poses — fraction of successful grasps, the lower bound
  ``1 − mean V`` (V ≥ P(failure) when failure costs 1), mean cost against mean V;
* ``strict_goal``: mean V of the same poses with the strict goal (paper grid);
* ``far_path``: the path from the far pose (figure).

Run ``python examples/ex06_grasping.py`` for the figures
``FIGURES/ex06_grasping_slices.png`` and ``ex06_grasping_path.png``.
"""

import os
import time
from pathlib import Path

import numpy as np

import femnav as fn
from femnav.cspace import CSpace, RigidRobot

HERE = Path(__file__).resolve().parent
COARSE = os.environ.get("FEMNAV_EXAMPLES_COARSE", "") not in ("", "0")
GRIDS = [(0.25, 18)] if COARSE else [(0.25, 18), (0.125, 36)]
N_STARTS = 100 if COARSE else 400

GRIPPER = RigidRobot(
    parts=[fn.rectangle((-0.3, -1.05), (0.0, 1.05)),  # palm
           fn.rectangle((0.0, 0.75), (1.2, 1.05)),  # upper jaw
           fn.rectangle((0.0, -1.05), (1.2, -0.75))],  # lower jaw
    grasp=fn.rectangle((0.0, -0.75), (1.2, 0.75)))
NUT = fn.rectangle((-0.55, -0.55), (0.55, 0.55))
DOMAIN = ((-4.0, -4.0), (4.0, 4.0))
CSPACE = CSpace(GRIPPER, DOMAIN, obstacles={"nut": NUT}, target="nut", ell=1.0)
FIT_DEG = 29.5  # the nut fits wholly between the jaws within this misalignment
PARAMS = dict(sigma=5.0, lam=0.1, alpha=0.02, costs={"goal": 0.0, "obstacle": 1.0, "wall": 1.0})
FAR_POSE = np.array([3.2, 3.2, np.pi / 4])  # jaws pointing away from the nut


def random_free_poses(n, seed):
    """``n`` uniformly random collision-free poses outside the goal, ``(n, 3)``."""
    rng = np.random.default_rng(seed)
    P = np.column_stack([rng.uniform(-3.7, 3.7, (8 * n, 2)), rng.uniform(0, 2 * np.pi, 8 * n)])
    return P[CSPACE.classify(P) == -1][:n]


def aligned(poses):
    """Whether the nut would fit wholly between the jaws at each pose's θ."""
    err = np.mod(np.asarray(poses)[..., 2] + np.pi / 4, np.pi / 2) - np.pi / 4
    return np.abs(np.degrees(err)) <= FIT_DEG


def resolution_check(field, n=10_000, seed=0):
    """Mesh labels against the exact polygon test on ``n`` random poses."""
    rng = np.random.default_rng(seed)
    b = CSPACE.bounds
    P = np.column_stack([rng.uniform(b[0], b[2], n), rng.uniform(b[1], b[3], n),
                         rng.uniform(0, 2 * np.pi, n)])
    lab, node = field.label(P, return_node=True)
    exact = CSPACE.collides(P)
    wrong = np.flatnonzero(exact != (lab == CSPACE.part_names.index("nut")))
    Q, vtx = P[wrong], CSPACE.from_scaled(field.mesh.nodes[node[wrong]])
    free = ~exact[wrong]
    d = np.zeros(wrong.size)
    d[free] = CSPACE.clearance(Q[free])  # wrongly "obstacle": distance to the nut
    lo, hi = np.zeros((~free).sum()), np.ones((~free).sum())  # wrongly "free": bisect to
    a, b = Q[~free], vtx[~free]  # the contact on the way to the (free) labelling vertex
    dth = np.mod(b[:, 2] - a[:, 2] + np.pi, 2 * np.pi) - np.pi
    for _ in range(40):
        mid = (lo + hi) / 2
        c = CSPACE.collides(np.c_[a[:, :2] + mid[:, None] * (b[:, :2] - a[:, :2]),
                                  a[:, 2] + mid * dth])
        lo, hi = np.where(c, mid, lo), np.where(c, hi, mid)
    d[~free] = hi * CSPACE.motion_bound(a, b)
    return {"poses": n, "mismatch_fraction": wrong.size / n,
            "max_mismatch_distance": float(d.max(initial=0.0)),
            "max_mismatch_distance_free": float(d[free].max(initial=0.0)),
            "resolution": field.mesh.resolution}


GRID_RESULTS, FIELDS = [], []
for _h, _nt in GRIDS:
    _t0 = time.perf_counter()
    _f = fn.solve(fn.NavigationProblem(CSPACE, **PARAMS), _h, n_theta=_nt)
    _f.value(FAR_POSE), _f.gradient(FAR_POSE)  # build the locator and the recovered gradient
    FIELDS.append(_f)
    GRID_RESULTS.append({"h": _h, "h_theta_deg": 360 / _nt, "n_dofs": _f.mesh.stats["n_dofs"],
                         "n_unknowns": _f.info["unknowns"], "n_tets": _f.mesh.stats["n_elements"],
                         "mesh_seconds": _f.info["seconds"]["mesh"],
                         "solve_seconds": time.perf_counter() - _t0 - _f.info["seconds"]["mesh"],
                         "solver": _f.info["solver"], "resolution": _f.mesh.resolution,
                         "V_far": float(_f.value(FAR_POSE))})
FIELD = FIELDS[-1]

_starts = random_free_poses(50, seed=1)
_paths = FIELD.descend(_starts)
DESCENT = {"starts": len(_starts),
           "fraction_goal": float(np.mean([p.reason == "goal" for p in _paths])),
           "collisions": int(sum(p.reason == "collision" for p in _paths)),
           "min_clearance": float(min(p.min_clearance for p in _paths)),
           "aligned": float(np.mean(aligned(np.array([p.poses[-1] for p in _paths
                                                       if p.reason == "goal"])))),
           "mean_length": float(np.mean([p.length for p in _paths]))}
FAR_PATH = FIELD.descend(FAR_POSE)

_noisy = random_free_poses(N_STARTS, seed=2)
_t0 = time.perf_counter()
_roll = FIELD.simulate(_noisy, n_paths=1, dt=1e-3, t_max=20.0, seed=3, record=True)
_V0 = FIELD.value(_noisy)
_success = _roll.fraction("goal")  # pooled over the starts
NOISE = {"starts": len(_noisy), "dt": 1e-3,
         "success": _success,
         "success_se": float(np.sqrt(_success * (1 - _success) / len(_noisy))),
         "aligned": float(np.mean(aligned(np.array(
             [p[-1] for p, o in zip(_roll.paths, _roll.outcome) if o == "goal"])))),
         "success_lower_bound": float(1 - _V0.mean()),
         "collision": _roll.fraction("collision"),
         "wall": _roll.fraction("wall"),
         "timeout": _roll.fraction("timeout"),
         "mean_cost": float(np.mean(_roll.cost[_roll.outcome != "timeout"])),
         "mean_V": float(_V0.mean()),
         "seconds": time.perf_counter() - _t0}

_STRICT = CSpace(RigidRobot(GRIPPER.parts, grasp=fn.rectangle((0.0, -0.75), (0.45, 0.75))),
                 DOMAIN, obstacles={"nut": NUT}, target="nut", ell=1.0)
STRICT_GOAL = {"grasp_region": [[0.0, -0.75], [0.45, 0.75]],
               "mean_V": float(np.mean(
                   fn.solve(fn.NavigationProblem(_STRICT, **PARAMS), 0.25, n_theta=18).value(_noisy)))}

RESULTS = {
    "robot_radius": GRIPPER.radius,
    "ell_theta": CSPACE.ell,
    "grids": GRID_RESULTS,
    "c_obstacle": resolution_check(FIELD),
    "descent": DESCENT,
    "noise": NOISE,
    "strict_goal": STRICT_GOAL,
    "far_path": {"reason": FAR_PATH.reason, "steps": len(FAR_PATH.poses),
                 "rotation_deg": float(np.degrees(FAR_PATH.poses[-1, 2] - FAR_PATH.poses[0, 2])),
                 "V_start": float(FIELD.value(FAR_POSE))},
}


def _gripper_polys(pose):
    c, s = np.cos(pose[2]), np.sin(pose[2])
    R = np.array([[c, -s], [s, c]])
    return [np.vstack(r.contours) @ R.T + pose[:2] for r in GRIPPER.body]


def plot_slices(path, thetas_deg=(0, 20, 45, 90, 160, 270), n=161):
    """V on θ = const cross-sections, the exact C-goal (blue) and C-obstacle (white) outlined."""
    import matplotlib.pyplot as plt

    from femnav.io import save_figure

    b = CSPACE.bounds
    x, y = np.linspace(b[0], b[2], n), np.linspace(b[1], b[3], n)
    X, Y = np.meshgrid(x, y)
    fig, axes = plt.subplots(2, 3, figsize=(13, 8.4), sharex=True, sharey=True)
    for ax, td in zip(axes.ravel(), thetas_deg):
        th = np.radians(td)
        V = FIELD.value(np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, th)]))
        V = V.reshape(X.shape)
        im = ax.imshow(V, origin="lower", extent=b[:1] + b[2:3] + b[1:2] + b[3:], vmin=0, vmax=1,
                       cmap="viridis")
        ax.contour(X, Y, V, levels=np.linspace(0.1, 0.9, 9), colors="k", linewidths=0.4)
        sl = CSPACE.slice(th)
        for key, col, lw in (("obstacle", "w", 1.2), ("goal", "tab:blue", 2.0)):
            for poly in sl[key].to_polygons():
                q = np.vstack([poly, poly[:1]])
                ax.plot(q[:, 0], q[:, 1], color=col, lw=lw)
        ax.set_title(f"θ = {td}°")
        ax.set_aspect("equal")
    fig.colorbar(im, ax=axes, shrink=0.8, label="V (cost-to-go)")
    fig.suptitle("Nut grasping: V(x, y, θ) cross-sections; blue: C-goal, white: C-obstacle "
                 f"(h = {GRID_RESULTS[-1]['h']}, h_θ = {GRID_RESULTS[-1]['h_theta_deg']:.0f}°)")
    save_figure(fig, path, dpi=100, bbox_inches="tight")
    plt.close(fig)


def plot_path(path, frames=7):
    """The gripper along the gradient path from the far pose: overlay and a strip of frames."""
    import matplotlib.pyplot as plt

    from femnav.io import save_figure

    P = FAR_PATH.poses
    idx = np.unique(np.linspace(0, len(P) - 1, frames).round().astype(int))
    fig = plt.figure(figsize=(2.4 * len(idx), 9.0))
    grid = fig.add_gridspec(2, len(idx), height_ratios=(2.6, 1))
    top = fig.add_subplot(grid[0, :])
    strip = [fig.add_subplot(grid[1, k]) for k in range(len(idx))]
    nut = np.vstack(CSPACE._obs["nut"].contours)
    for ax in [top] + strip:
        ax.fill(nut[:, 0], nut[:, 1], color="tab:green", alpha=0.8)
        ax.set_aspect("equal")
    top.plot(P[:, 0], P[:, 1], "k-", lw=1)
    for a, k in zip(np.linspace(0.25, 1.0, len(idx)), idx):
        for poly in _gripper_polys(P[k]):
            top.fill(poly[:, 0], poly[:, 1], color="tab:red", alpha=a * 0.6, lw=0)
    b = CSPACE.bounds
    top.set_xlim(b[0] - 1, b[2] + 1), top.set_ylim(b[1] - 1, b[3] + 1)
    top.plot([b[0], b[2], b[2], b[0], b[0]], [b[1], b[1], b[3], b[3], b[1]], "k:", lw=0.8)
    top.set_title(f"gradient path from {np.round(FAR_POSE, 2).tolist()} "
                  f"({FAR_PATH.reason}, rotation {RESULTS['far_path']['rotation_deg']:.0f}°)")
    allp = np.vstack([nut] + [q for k in idx for q in _gripper_polys(P[k])])
    lo, hi = allp.min(axis=0) - 0.2, allp.max(axis=0) + 0.2
    for ax, k in zip(strip, idx):
        for poly in _gripper_polys(P[k]):
            ax.fill(poly[:, 0], poly[:, 1], color="tab:red", alpha=0.85, lw=0)
        c, s = np.cos(P[k, 2]), np.sin(P[k, 2])
        g = np.vstack(GRIPPER.grasp_region.contours) @ np.array([[c, s], [-s, c]]) + P[k, :2]
        ax.fill(g[:, 0], g[:, 1], color="tab:blue", alpha=0.3, lw=0)
        ax.plot(P[: k + 1, 0], P[: k + 1, 1], "k-", lw=0.8)
        ax.set_xlim(lo[0], hi[0]), ax.set_ylim(lo[1], hi[1])
        ax.set_title(f"step {k}: θ={np.degrees(P[k, 2]):.0f}°, V={FIELD.value(P[k]):.2f}",
                     fontsize=8)
        ax.set_xticks([]), ax.set_yticks([])
    strip[-1].set_title(strip[-1].get_title() + "\nC-goal: nut meets the grasp region",
                        fontsize=8)
    save_figure(fig, path, dpi=100, bbox_inches="tight")
    plt.close(fig)


if __name__ == "__main__":
    from femnav.io import figure_dir

    out = figure_dir()  # --figures DIR; the gallery: --figures examples/figures
    plot_slices(out / "ex06_grasping_slices.png")
    plot_path(out / "ex06_grasping_path.png")
    for g in GRID_RESULTS:
        print(f"grid h={g['h']}, h_θ={g['h_theta_deg']:.0f}°: {g['n_dofs']} DOFs, "
              f"{g['n_tets']} tets, "
              f"mesh {g['mesh_seconds']:.1f} s, solve {g['solve_seconds']:.1f} s ({g['solver']}), "
              f"ρ = {g['resolution']:.3f}, V(far) = {g['V_far']:.4f}")
    for key in ("c_obstacle", "descent", "noise", "strict_goal", "far_path"):
        print(key, {k: (round(v, 4) if isinstance(v, float) else v)
                    for k, v in RESULTS[key].items()})
