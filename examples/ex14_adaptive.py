"""Example 14: adaptive meshes for V, against uniform meshes and the exact solution.

Problem. An annulus with a small goal: the goal disc of radius a = 0.05 (cost 0)
inside the disc of radius b = 3 whose wall costs 20; σ² = 1.5, λ = 0.7,
Laplace (α = 0). The exact V is radial (Ψ linear in log r), so the true error
is known. V is hard in two places a uniform mesh does not know about: at the
goal (V″ ~ λ/(r² log(b/a))) and in the wall's log layer (φ/λ ≈ 29, Ψ → 4e−13
at the wall, where V's error λ|Ψ − Ψ_h|/Ψ falls only like h).

:func:`femnav.fem.solve_adaptive` starts from a uniform h0 = 0.2 mesh and
repeats estimate (:meth:`~femnav.NavigationField.error_estimate`, max norm)
→ target size per cell → re-mesh with a size field → solve, until the
estimate is below ``tol``. Each mesh is Delaunay in the Σ⁻¹ metric, so the
P1 matrix stays an M-matrix.

Error measure: max |V − V_exact| over 400k random points (area-uniform, and
geometric bands at both circles), at least ε = 0.01 from the outer wall.
Closer to it P1's straight chords leave a gap h_b²/(8b) that puts V off by
λ·gap/d at distance d (unbounded as d → gap, for every mesh); no estimator of
the discrete solution sees it (``curvature_tol`` grades the wall against it).

Named results: ``RESULTS["adaptive"]`` and ``RESULTS["uniform"]``, each a dict
of lists per mesh: ``unknowns``, ``estimate``, ``error``; and
``fewer_unknowns`` (unknowns of the finest uniform mesh / those of the first
adaptive mesh whose error is at most the uniform one's; 0 when none is).

Coarse mode (``FEMNAV_EXAMPLES_COARSE=1``, used by the tests): tol = 0.01,
uniform h = 0.1, 0.05.

Run ``python examples/ex14_adaptive.py`` to print the numbers and write
``FIGURES/ex14_adaptive.png`` (``FIGURES`` is ``--figures DIR``, default
``./femnav_figures``; ``--figures examples/figures`` regenerates the gallery).
"""

import os

import numpy as np

import femnav as fn
from femnav.fem import solve_adaptive

COARSE = os.environ.get("FEMNAV_EXAMPLES_COARSE", "") not in ("", "0")
TOL = 0.01 if COARSE else 0.002
HS = (0.1, 0.05) if COARSE else (0.1, 0.05, 0.025, 0.0125)
A, B, LAM, S2, PHI, EPS = 0.05, 3.0, 0.7, 1.5, 20.0, 0.01

WORLD = fn.World(fn.disc((0, 0), B), goals={"goal": fn.disc((0, 0), A)})
PROBLEM = fn.NavigationProblem(WORLD, sigma=S2, lam=LAM, costs={"goal": 0.0, "wall": PHI})

_rng = np.random.default_rng(0)
_n = 50_000 if COARSE else 200_000
_R = np.r_[np.sqrt(_rng.uniform(A**2, (B - EPS) ** 2, _n)), B - EPS - np.geomspace(1e-5, 0.3, _n // 2),
           A + np.geomspace(1e-5, 0.3, _n // 2)]
_t = _rng.uniform(0, 2 * np.pi, _R.size)
_X = np.c_[_R * np.cos(_t), _R * np.sin(_t)]
# exact: Ψ = (1 − s) + e^{−φ/λ} s with s = log(r/a)/log(b/a), V = −λ log Ψ in log form
_s = np.log(_R / A) / np.log(B / A)
with np.errstate(divide="ignore"):
    _VEX = -LAM * np.logaddexp(np.log1p(-_s), -PHI / LAM + np.log(_s))


def true_error(field):
    """Max |V − V_exact| over the sample points (≥ EPS from the wall)."""
    v = field.value(_X)
    return float(np.nanmax(np.abs(v - _VEX)))


FIELDS = []
# margin=0: the target is the max error up to the walls (the exact solution is smooth there)
final = solve_adaptive(PROBLEM, 0.2, tol=TOL, margin=0.0, callback=lambda f, e: FIELDS.append(f))
UNIFORM = [fn.solve(PROBLEM, h=h) for h in HS]


def _table(fields):
    return {"unknowns": [int(f.mesh.nvertices) for f in fields],
            "estimate": [float(f.error_estimate()["estimate"]) for f in fields],
            "error": [true_error(f) for f in fields]}


RESULTS = {"adaptive": _table(FIELDS), "uniform": _table(UNIFORM), "tol": TOL, "eps": EPS}
_fine_n, _fine_e = RESULTS["uniform"]["unknowns"][-1], RESULTS["uniform"]["error"][-1]
_match = [n for n, e in zip(RESULTS["adaptive"]["unknowns"], RESULTS["adaptive"]["error"])
          if e <= _fine_e]
RESULTS["fewer_unknowns"] = float(_fine_n / _match[0]) if _match else 0.0


def plot(path):
    """Three meshes of the sequence, V on the last, its goal region, and the convergence."""
    import matplotlib.pyplot as plt

    from femnav.io import plot_field, plot_world, save_figure

    fig, axes = plt.subplots(2, 3, figsize=(15, 9.6))
    picks = sorted({0, len(FIELDS) // 2, len(FIELDS) - 1})
    for ax in axes[0, len(picks):]:
        ax.axis("off")
    for ax, k in zip(axes[0], picks):
        m = FIELDS[k].mesh
        ax.triplot(m.p[0], m.p[1], m.t.T, lw=0.08, color="k")
        ax.set_aspect("equal")
        ax.set_title(f"step {k}: {m.nvertices} unknowns, estimate "
                     f"{RESULTS['adaptive']['estimate'][k]:.2g}", fontsize=10)
    ax = axes[1, 0]
    plot_field(final, ax)
    plot_world(WORLD, ax)
    ax.set_title("V on the last adapted mesh", fontsize=10)
    ax = axes[1, 1]
    m = final.mesh
    ax.triplot(m.p[0], m.p[1], m.t.T, lw=0.2, color="k")
    ax.set_xlim(-0.4, 0.4)
    ax.set_ylim(-0.4, 0.4)
    ax.set_aspect("equal")
    ax.set_title("last mesh near the goal (radius 0.05)", fontsize=10)
    ax = axes[1, 2]
    for name, style in (("adaptive", "o-"), ("uniform", "s--")):
        r = RESULTS[name]
        ax.loglog(r["unknowns"], r["error"], style, label=f"{name}: true error")
        ax.loglog(r["unknowns"], r["estimate"], style, mfc="none", alpha=0.6,
                  label=f"{name}: estimate")
    ax.set_xlabel("unknowns")
    ax.set_ylabel(f"max |V − V_exact| (≥ {EPS:g} from the wall)")
    ax.set_title(f"adaptive (tol = {TOL:g}) vs uniform: {RESULTS['fewer_unknowns']:.1f}× "
                 "fewer unknowns\nfor the finest uniform mesh's error", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    from femnav.io import figure_dir

    out = figure_dir()  # --figures DIR; the gallery: --figures examples/figures
    plot(out / "ex14_adaptive.png")
    for name in ("adaptive", "uniform"):
        r = RESULTS[name]
        for n, est, err in zip(r["unknowns"], r["estimate"], r["error"]):
            print(f"{name:9s} N={n:>7} estimate {est:.3g} error {err:.3g} "
                  f"effectivity {est / err:.2f}")
    print(f"fewer_unknowns {RESULTS['fewer_unknowns']:.2f}")
