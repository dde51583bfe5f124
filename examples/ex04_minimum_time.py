"""Example 4: the minimum-time limit in the maze against an eikonal solver.

Problem (paper, Sec. IV-B and Fig. 2, top right). In the maze of
:func:`femnav.geometry.maze_world` (goal: quarter disc of radius 0.6 at the
origin, cost 0; obstacles and wall cost 20) a point robot ``dx = u dt + σ dω``
(G = I, Σ = σ²I = 2I) pays a time cost α = 100 and ½uᵀRu with the matched
R = λ/σ² (scalar). For small noise the screened PDE's value approaches

    V ≈ √(2αR) · d(x),    √(2αR) = √(2αλ/σ²) =: c,

with d the geodesic (obstacle-avoiding) distance from the goal's boundary,
where V = 0. Here d comes from the fast-marching eikonal solver of
scikit-fmm (``skfmm.distance`` of ``|x| − 0.6`` on a cell-centred grid of the
square, spacing 0.01, obstacle cells masked), and V from ``femnav.solve`` (P1,
h = 0.1, fitted reaction; κh = √(2α/(λσ²)) h runs from 2.5 to 20).

The noise goes down along λ = 0.16, 0.04 (the paper's run), 0.01, 0.0025
with α fixed (R = λ/σ² → 0 with it, so c shrinks and the relative error of
V/c is the measure). Comparison points: a 0.1-grid of the free space at
distance ≥ 0.3 (3h) from every obstacle and the wall, d ≥ 0.5 (relative errors
are meaningless at the goal), and c·d ≤ 18: with a wall cost of 20 the optimal
robot far from the goal crashes into the nearest wall instead (V ≈ 20 + c·d_wall,
the paper's remark), so only where reaching the goal costs less than 18 is
V ≈ c·d expected. ``common`` restricts all λ to the points with c_max·d ≤ 18
(d ≤ 4.5). The whole-domain statement ``V ≈ min(c·d, 20 + c·d_wall)`` is
checked too (``composite``).

Named results: ``RESULTS`` (floats), per ``λ`` in ``LAMS``:
``rel_err_max_{λ}``, ``rel_err_mean_{λ}`` (|V/c − d|/d over the points with
c·d ≤ 18), ``rel_bias_{λ}`` (mean of (V/c − d)/d: positive, the noise makes
the way longer), ``common_rel_err_max_{λ}``, ``common_rel_err_mean_{λ}``,
``composite_rel_err_mean_{λ}`` (|V − min(c d, 20 + c d_wall)| relative, all
points away from walls and goal), ``n_points_{λ}``; and
``eikonal_los_err`` (max |d − (|x| − 0.6)| where the goal is in line of sight:
the eikonal grid error), ``d_max`` (the largest geodesic distance).

Coarse mode (``FEMNAV_EXAMPLES_COARSE=1``, used by
the tests): h = 0.15, grid spacing 0.02, λ = 0.16, 0.04, 0.01.

Run ``python examples/ex04_minimum_time.py`` to print the numbers and write
``FIGURES/ex04_minimum_time.png`` (``FIGURES`` is ``--figures DIR``, default
``./femnav_figures``; ``--figures examples/figures`` regenerates the gallery).
"""

import os
from pathlib import Path

import numpy as np
import skfmm
from scipy.interpolate import RegularGridInterpolator

import femnav as fn
from femnav.geometry import MAZE_COSTS, maze_world

HERE = Path(__file__).resolve().parent
COARSE = os.environ.get("FEMNAV_EXAMPLES_COARSE", "") not in ("", "0")
H, DX = (0.15, 0.02) if COARSE else (0.1, 0.01)
LAMS = (0.16, 0.04, 0.01) if COARSE else (0.16, 0.04, 0.01, 0.0025)

ALPHA, SIGMA2, GOAL_R = 100.0, 2.0, 0.6
PHI = MAZE_COSTS["wall"]
WALL_GAP, GOAL_GAP, MARGIN = 0.3, 0.5, 0.9  # region: d_wall ≥ 0.3, d ≥ 0.5, c·d ≤ 0.9 φ

WORLD = maze_world()


def speed(lam):
    """c = √(2αR) with the matched R = λ/σ²."""
    return np.sqrt(2 * ALPHA * lam / SIGMA2)


def geodesic_distance(world, dx):
    """Fast-marching distance from the goal's edge on a cell-centred grid of [0, 10]².

    Returns
    -------
    centers : (n,) float
    D : (n, n) float
        ``D[i, j]`` at ``(centers[i], centers[j])``; NaN in obstacle cells.
    """
    n = int(round(10 / dx))
    c = (np.arange(n) + 0.5) * dx
    X, Y = np.meshgrid(c, c, indexing="ij")
    part = world.part_at(np.c_[X.ravel(), Y.ravel()]).reshape(n, n)
    blocked = (part >= 0) & (part != world.part_names.index("home"))
    D = skfmm.distance(np.ma.MaskedArray(np.hypot(X, Y) - GOAL_R, blocked), dx=dx)
    return c, np.ma.filled(D.astype(float), np.nan)


CENTERS, DIST = geodesic_distance(WORLD, DX)
_d_at = RegularGridInterpolator((CENTERS, CENTERS), DIST, bounds_error=False)
MESH = fn.mesh_world(WORLD, H)
FIELDS = {lam: fn.solve(fn.NavigationProblem(WORLD, sigma=SIGMA2, lam=lam, alpha=ALPHA,
                                             costs=MAZE_COSTS), mesh=MESH) for lam in LAMS}

# comparison points: a 0.1-grid in the free space, away from walls and goal
_g = np.arange(0.05, 10, 0.1)
_P = np.stack(np.meshgrid(_g, _g), -1).reshape(-1, 2)
_dom = FIELDS[LAMS[0]].rollout_domain
_cells, _bary = _dom.locator.locate(_P)
_P, _cells, _bary = _P[_cells >= 0], _cells[_cells >= 0], _bary[_cells >= 0]
D_WALL = _dom.interpolate(_dom.table, _cells, _bary)[:, 1]  # to obstacles and the wall
D_GEO = _d_at(_P)
_keep = (D_WALL >= WALL_GAP) & (D_GEO >= GOAL_GAP) & np.isfinite(D_GEO)
POINTS, D_WALL, D_GEO = _P[_keep], D_WALL[_keep], D_GEO[_keep]
V_POINTS = {lam: f.value(POINTS) for lam, f in FIELDS.items()}

RESULTS = {"h": H, "dx": DX, "d_max": float(np.nanmax(DIST))}
_common = D_GEO <= MARGIN * PHI / speed(max(LAMS))
for lam in LAMS:
    c, V = speed(lam), V_POINTS[lam]
    rel = (V / c - D_GEO) / D_GEO
    sel = c * D_GEO <= MARGIN * PHI
    RESULTS[f"rel_err_max_{lam}"] = float(np.max(np.abs(rel[sel])))
    RESULTS[f"rel_err_mean_{lam}"] = float(np.mean(np.abs(rel[sel])))
    RESULTS[f"rel_bias_{lam}"] = float(np.mean(rel[sel]))
    RESULTS[f"n_points_{lam}"] = float(sel.sum())
    RESULTS[f"common_rel_err_max_{lam}"] = float(np.max(np.abs(rel[_common])))
    RESULTS[f"common_rel_err_mean_{lam}"] = float(np.mean(np.abs(rel[_common])))
    target = np.minimum(c * D_GEO, PHI + c * D_WALL)
    RESULTS[f"composite_rel_err_mean_{lam}"] = float(np.mean(np.abs(V - target) / target))
# the eikonal grid's own error where the goal is in line of sight (x ≤ 5, y ≤ 2.9)
_los = (POINTS[:, 0] <= 5) & (POINTS[:, 1] <= 2.9)
RESULTS["eikonal_los_err"] = float(np.max(np.abs(D_GEO[_los] - (np.hypot(*POINTS[_los].T)
                                                                 - GOAL_R))))


def plot(path):
    """Level sets of V/c (λ = 0.04) over the geodesic distance, and the error against d."""
    import matplotlib.pyplot as plt

    from femnav.io import plot_world, save_figure

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(13, 5.6))
    lam = 0.04
    c = speed(lam)
    # V/c on a grid, blanked within 0.1 of the walls (where V jumps to the wall cost)
    g = np.arange(0.025, 10, 0.05)
    X, Y = np.meshgrid(g, g)
    P = np.c_[X.ravel(), Y.ravel()]
    cells, bary = _dom.locator.locate(P)
    U = np.full(len(P), np.nan)
    ok = cells >= 0
    near = _dom.interpolate(_dom.table, cells[ok], bary[ok])[:, 1] < 0.1
    U[np.flatnonzero(ok)[~near]] = FIELDS[lam].value(P[ok][~near]) / c
    U = U.reshape(X.shape)
    levels = np.arange(1, 10)
    cs = ax.contourf(X, Y, U, levels=np.linspace(0, np.nanmax(U), 41), cmap="viridis")
    ax.contour(X, Y, U, levels=levels, colors="w", linewidths=1.0)
    ax.contour(CENTERS, CENTERS, DIST.T, levels=levels, colors="r", linewidths=0.9,
               linestyles="--")
    plot_world(WORLD, ax)
    fig.colorbar(cs, ax=ax, label="V / √(2αR)")
    ax.set_title(f"α = {ALPHA:g}, λ = {lam}: V/√(2αR) (white) vs geodesic distance d\n"
                 "(red dashed), levels 1…9; beyond d ≈ 10 hitting a wall (V ≈ 20) is cheaper",
                 fontsize=9.5)
    ax.set_xlim(0, 10)
    ax.set_ylim(0, 10)
    edges = np.linspace(GOAL_GAP, MARGIN * PHI / speed(min(LAMS)), 30)
    for lam in LAMS:
        c = speed(lam)
        sel = c * D_GEO <= MARGIN * PHI
        rel = np.abs(V_POINTS[lam][sel] / c - D_GEO[sel]) / D_GEO[sel]
        k = np.digitize(D_GEO[sel], edges)
        mid, med = [], []
        for i in range(1, len(edges)):
            if np.any(k == i):
                mid.append(0.5 * (edges[i - 1] + edges[i]))
                med.append(np.median(rel[k == i]))
        bx.semilogy(mid, med, "o-", ms=3,
                    label=f"λ = {lam}: mean {RESULTS[f'rel_err_mean_{lam}']:.2%}, "
                          f"max {RESULTS[f'rel_err_max_{lam}']:.1%}")
    bx.set_xlabel("geodesic distance d from the goal")
    bx.set_ylabel("median |V/√(2αR) − d| / d")
    bx.set_title(f"relative error against the eikonal solution (h = {H}, grid {DX}),\n"
                 f"points ≥ {WALL_GAP} from walls, √(2αR)·d ≤ {MARGIN * PHI:g}",
                 fontsize=9.5)
    bx.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    from femnav.io import figure_dir

    out = figure_dir()  # --figures DIR; the gallery: --figures examples/figures
    plot(out / "ex04_minimum_time.png")
    for k, v in RESULTS.items():
        print(f"{k:32s} {v:.4g}")
