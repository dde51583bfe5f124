"""Example 3: navigation functions in a maze for four noise and cost settings.

Problem (paper, Sec. VI-C, Fig. 2). A point robot ``dx = u dt + σ dω`` with
R = λΣ⁻¹ moves in the maze of :func:`femnav.geometry.maze_world` (a 10 × 10
square, two partitions leaving the left and the right wall in turn, a stub, a
square block and a round pillar); the goal is the quarter disc of radius 0.6
at the origin corner, cost 0; obstacles and the wall cost 20. Four runs on one
mesh (h = 0.1, as in the paper):

1. ``navigation``: Navigation PDE (α = 0), Σ = 2I, λ = 1;
2. ``min_time``: screened, α = 100, λ = 0.04, Σ = 2I (the minimum-time
   approximation, κ = √(2α/(λσ²)) = 50; compared with the geodesic distance in
   ``ex04_minimum_time.py``);
3. ``sigma4``: Navigation PDE, Σ = 4I, λ = 0.4;
4. ``sigma4.6``: Navigation PDE, Σ = 4.6I, λ = 0.46.

(The paper gives no α for runs 3 and 4; it says they differ from run 1 only in
the size of V, which is what α = 0 gives, so α = 0 here.)

What exactly holds. With α = 0 the PDE ``Tr(Σ∇²Ψ) = 0`` does not see the size
of Σ, and for isotropic Σ the discrete system is the same matrix up to a
factor. Only the boundary data change, ``g = e^{−20/λ}`` on obstacles and
wall. By linearity ``Ψ_k = P + g_k (1 − P)`` with the same P (the discrete
harmonic measure of the goal: the probability that the noise-driven robot
reaches the goal before any obstacle), so

    V_k / λ_k = −log(P + e^{−20/λ_k}(1 − P)).

Hence ``−log P`` recovered from each run must agree (``logP_spread_*``), and
V_k = λ_k (−log P) — "the same function up to its size" — wherever P ≫
e^{−20/λ_k}, while V_k flattens to the wall cost 20 where P ≲ e^{−20/λ_k}.
That plateau covers a third of this maze for λ = 1 (P falls below e^{−20} in
the top corridor and the far end of the middle one) but none of it for
λ = 0.4 and 0.46 (e^{−50} and e^{−43.5}; here −log P ≤ ``logP_max`` ≈ 36), so
V₄ = (λ₄/λ₃) V₃ = 1.15 V₃ at every interior node, while V₁ = (λ₁/λ₃) V₃ only
where −log P ≪ 20.

Named results: ``RESULTS`` (floats). Per run ``{r}``: ``V_max_{r}``,
``plateau_{r}`` (area fraction where V > 19.8, within 1% of the wall cost),
``reached_{r}`` (fraction of the gradient-flow paths that reach the goal, from
the 26 free points of the grid x = 1.5, 2.5, …, 9.5 × y = 1.2, 5, 8.6);
``crash_area_min_time`` (area fraction where V > 20: hitting a wall is cheaper
than travelling to the goal). Scaling checks: ``logP_spread_34`` and
``logP_spread_13`` (max |Δ(−log P)| between runs 3 and 4, and 1 and 3, at the
interior nodes where both V < 19), ``logP_max`` (largest −log P, run 3),
``scale_43`` (least-squares s in V₄ ≈ s V₃; λ₄/λ₃ = 1.15), ``corr_34``
(correlation of V₃ and V₄), ``ratio_dev_43`` (area fraction where
|V₄/V₃ − λ₄/λ₃| > 1% of λ₄/λ₃), ``ratio_dev_13`` and ``corr_13`` (the same for
V₁ against λ₁/λ₃ = 2.5). Area fractions and correlations are over the interior
mesh nodes weighted by their lumped areas (boundary nodes carry V = φ).

Coarse mode (``FEMNAV_EXAMPLES_COARSE=1``, used by
the tests): h = 0.2.

Run ``python examples/ex03_maze.py`` to print the numbers and write
``FIGURES/ex03_maze.png`` (``FIGURES`` is ``--figures DIR``, default
``./femnav_figures``; ``--figures examples/figures`` regenerates the gallery).
"""

import os
from pathlib import Path

import numpy as np

import femnav as fn
from femnav.geometry import MAZE_COSTS, maze_world

HERE = Path(__file__).resolve().parent
COARSE = os.environ.get("FEMNAV_EXAMPLES_COARSE", "") not in ("", "0")
H = 0.2 if COARSE else 0.1

PHI = MAZE_COSTS["wall"]
RUNS = {"navigation": {"sigma": 2.0, "lam": 1.0, "alpha": 0.0},
        "min_time": {"sigma": 2.0, "lam": 0.04, "alpha": 100.0},
        "sigma4": {"sigma": 4.0, "lam": 0.4, "alpha": 0.0},
        "sigma4.6": {"sigma": 4.6, "lam": 0.46, "alpha": 0.0}}
TITLES = {"navigation": "Navigation PDE, Σ = 2I, λ = 1",
          "min_time": "α = 100, λ = 0.04, Σ = 2I (minimum time)",
          "sigma4": "Navigation PDE, Σ = 4I, λ = 0.4",
          "sigma4.6": "Navigation PDE, Σ = 4.6I, λ = 0.46"}

WORLD = maze_world()
MESH = fn.mesh_world(WORLD, H)
FIELDS = {name: fn.solve(fn.NavigationProblem(WORLD, costs=MAZE_COSTS, **p), mesh=MESH)
          for name, p in RUNS.items()}

# area fractions over the interior mesh nodes, each weighted by its lumped area
# (a third of its triangles'); boundary nodes carry V = φ by definition
_m = MESH.mesh
_p, _t = _m.p.T, _m.t.T
_e1, _e2 = _p[_t[:, 1]] - _p[_t[:, 0]], _p[_t[:, 2]] - _p[_t[:, 0]]
_area = np.abs(_e1[:, 0] * _e2[:, 1] - _e1[:, 1] * _e2[:, 0]) / 2
_w = np.bincount(_t.ravel(), np.repeat(_area / 3, 3), minlength=_m.nvertices)
INTERIOR = np.setdiff1d(np.arange(_m.nvertices), _m.boundary_nodes())
WEIGHTS = _w[INTERIOR] / _w[INTERIOR].sum()
V_NODES = {name: f.V[INTERIOR] for name, f in FIELDS.items()}

_s = np.array([[x, y] for y in (1.2, 5.0, 8.6) for x in np.arange(1.5, 10, 1.0)])
STARTS = _s[FIELDS["navigation"].contains(_s)]
DESCENTS = {name: f.descend(STARTS) for name, f in FIELDS.items()}


def fraction(mask):
    """Area fraction of the free space (interior nodes, lumped weights) where ``mask``."""
    return float(WEIGHTS @ mask)


RESULTS = {"h": H, "n_triangles": float(_m.nelements)}
for name in RUNS:
    V = V_NODES[name]
    RESULTS[f"V_max_{name}"] = float(FIELDS[name].V.max())
    RESULTS[f"plateau_{name}"] = fraction(V > 0.99 * PHI)
    RESULTS[f"reached_{name}"] = float(np.mean([d.reason == "goal" for d in DESCENTS[name]]))
RESULTS["crash_area_min_time"] = fraction(V_NODES["min_time"] > PHI)


def minus_log_p(name):
    """−log P from run ``name`` at the interior nodes (NaN where V ≥ 19: there
    ``1 − e^{(V−φ)/λ}`` cancels and P cannot be recovered)."""
    V, lam = V_NODES[name], RUNS[name]["lam"]
    with np.errstate(invalid="ignore", divide="ignore"):
        out = V / lam - np.log1p(-np.exp((V - PHI) / lam)) + np.log1p(-np.exp(-PHI / lam))
    return np.where(V < 19.0, out, np.nan)


LOGP = {name: minus_log_p(name) for name in ("navigation", "sigma4", "sigma4.6")}
RESULTS["logP_spread_34"] = float(np.nanmax(np.abs(LOGP["sigma4"] - LOGP["sigma4.6"])))
RESULTS["logP_spread_13"] = float(np.nanmax(np.abs(LOGP["navigation"] - LOGP["sigma4"])))
RESULTS["logP_max"] = float(np.nanmax(LOGP["sigma4"]))


def _corr(a, b):
    """Area-weighted Pearson correlation."""
    c = np.cov(a, b, aweights=WEIGHTS)
    return c[0, 1] / np.sqrt(c[0, 0] * c[1, 1])


_V1, _V3, _V4 = (V_NODES[n] for n in ("navigation", "sigma4", "sigma4.6"))
_l1, _l3, _l4 = (RUNS[n]["lam"] for n in ("navigation", "sigma4", "sigma4.6"))
RESULTS["scale_43"] = float((WEIGHTS * _V3) @ _V4 / ((WEIGHTS * _V3) @ _V3))
RESULTS["corr_34"] = float(_corr(_V3, _V4))
RESULTS["ratio_dev_43"] = fraction(np.abs(_V4 / _V3 / (_l4 / _l3) - 1) > 0.01)
RESULTS["corr_13"] = float(_corr(_V1, _V3))
RESULTS["ratio_dev_13"] = fraction(np.abs(_V1 / _V3 / (_l1 / _l3) - 1) > 0.01)


def plot(path):
    """The four V fields of the paper's Fig. 2 with gradient-flow paths."""
    import matplotlib.pyplot as plt

    from femnav.io import plot_field, plot_paths, save_figure

    fig, axes = plt.subplots(2, 2, figsize=(11.5, 10.5))
    for ax, name in zip(axes.ravel(), RUNS):
        top = RESULTS[f"V_max_{name}"]
        plot_field(FIELDS[name], ax, levels=np.linspace(0, top, 41))
        for d in DESCENTS[name]:
            plot_paths(d, ax, color="w" if d.reason == "goal" else "tab:red", lw=0.8)
        ax.set_title(f"{TITLES[name]}\n{RESULTS[f'reached_{name}']:.0%} of the paths reach "
                     f"the goal; V within 1% of 20 on {RESULTS[f'plateau_{name}']:.0%}",
                     fontsize=9.5)
        ax.set_xlim(0, 10)
        ax.set_ylim(0, 10)
    fig.suptitle(f"maze, goal at the origin (cost 0), obstacles and wall cost 20, h = {H}",
                 fontsize=11)
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    from femnav.io import figure_dir

    out = figure_dir()  # --figures DIR; the gallery: --figures examples/figures
    plot(out / "ex03_maze.png")
    for k, v in RESULTS.items():
        print(f"{k:28s} {v:.4g}")
