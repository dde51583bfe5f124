"""Example 1: a point-like goal in open space against the fundamental solutions.

Problem (paper, Sec. VI-A). A point robot ``dx = u dt + σ dω`` with Σ = σ²I =
2I, λ = 1 (so R = λΣ⁻¹ = ½I) must reach a goal at the origin in a plane with
no obstacles. The goal is a small disc of radius ε = 0.1 (cost 0) and "open
space" is a large disc of radius b = 10 whose edge costs φ = 20. Two PDEs:

* Navigation PDE (α = 0): ``Tr(Σ∇²Ψ) = 0``, whose point-source (fundamental)
  solution is ``−ln r / 2π``;
* Augmented (screened) Navigation PDE with α = 1: ``½σ²ΔΨ = (α/λ)Ψ``, whose
  fundamental solution is ``K₀(κr) / 2π`` with ``κ = √(2α/(λσ²)) = 1``.

Normalisation (the fundamental solutions are defined up to constants). The
Dirichlet data fix them: Ψ = 1 on r = ε and Ψ = e^{−20} on r = b.

* Laplace: the only radial solutions are ``c₀ + c₁(−ln r/2π)``, and the two
  boundary values give the exact annulus solution
  ``Ψ = 1 + (e^{−20} − 1) ln(r/ε)/ln(b/ε)``. V_h is compared with
  ``−λ log`` of it; separately, Ψ_h is fitted by least squares with
  ``c₀ + c₁(−ln r/2π)`` and c₁ is compared with its exact value
  ``2π(1 − e^{−20})/ln(b/ε)``.
* Screened: the free-space solution decaying at infinity is ``c₁K₀(κr)/2π``,
  normalised by Ψ(ε) = 1: ``Ψ = K₀(κr)/K₀(κε)``. V_h is compared with
  ``−λ log`` of it for r ≤ 6 (there the far wall changes Ψ by < 1e−3
  relative, reported as ``screened_wall_effect``) and with the exact annulus
  solution ``A I₀(κr) + B K₀(κr)`` for r ≤ 9; the fitted ``c₁`` (from
  ``V_h + λ log(K₀(κr)/2π) = −λ log c₁``) is compared with ``2π/K₀(κε)``.

Errors are measured "away from the goal", at 400 points with 5ε ≤ r ≤ 9
(radii spaced geometrically, angles by the golden angle), for P1 and P2.

Named results: the module-level ``RESULTS`` dict (floats) with
``kappa``, ``n_triangles``, and for ``{p} ∈ {p1, p2}``:
``laplace_max_rel_err_{p}`` (max |V_h − V|/V, 0.5 ≤ r ≤ 9),
``screened_max_rel_err_{p}`` (vs the free-space K₀ solution, 0.5 ≤ r ≤ 6),
``screened_annulus_max_rel_err_{p}`` (vs A I₀ + B K₀, 0.5 ≤ r ≤ 9); and, from
the P2 field, ``laplace_fit_c1_rel_err``, ``laplace_fit_max_resid`` (max
residual of the two-constant fit / max Ψ_h), ``screened_fit_c1_rel_err``,
``screened_fit_log_spread`` (max − min of the fitted ``log c₁`` over r: 0 for
exactly the shape of K₀) and ``screened_wall_effect``.

Coarse mode (``FEMNAV_EXAMPLES_COARSE=1``, used by
the tests): h = 0.5 and goal_h = 0.05 instead of h = 0.2 and goal_h = 0.01.

Run ``python examples/ex01_free_space.py`` to print the numbers and write
``FIGURES/ex01_free_space.png`` (``FIGURES`` is ``--figures DIR``, default
``./femnav_figures``; ``--figures examples/figures`` regenerates the gallery).
"""

import os
from pathlib import Path

import numpy as np
from scipy.special import i0, k0

import femnav as fn

HERE = Path(__file__).resolve().parent
COARSE = os.environ.get("FEMNAV_EXAMPLES_COARSE", "") not in ("", "0")
H, GOAL_H = (0.5, 0.05) if COARSE else (0.2, 0.01)

SIGMA2, LAM, ALPHA = 2.0, 1.0, 1.0
EPS, B, PHI_WALL = 0.1, 10.0, 20.0
KAPPA = np.sqrt(2 * ALPHA / (LAM * SIGMA2))
G_WALL = np.exp(-PHI_WALL / LAM)

WORLD = fn.World(domain=fn.disc((0, 0), B), goals={"goal": fn.disc((0, 0), EPS)})


def problem(alpha):
    return fn.NavigationProblem(WORLD, sigma=SIGMA2, lam=LAM, alpha=alpha,
                                costs={"goal": 0.0, "wall": PHI_WALL})


# sample points away from the goal: geometric radii, golden-angle directions
R_SAMPLES = np.geomspace(5 * EPS, 9.0, 400)
_theta = np.pi * (3 - np.sqrt(5)) * np.arange(R_SAMPLES.size)
POINTS = np.c_[R_SAMPLES * np.cos(_theta), R_SAMPLES * np.sin(_theta)]
R_FREE = 6.0  # screened free-space comparison up to here


def laplace_exact(r):
    """V of the exact annulus solution (the affinely normalised −ln r / 2π)."""
    return -LAM * np.log(1 + (G_WALL - 1) * np.log(r / EPS) / np.log(B / EPS))


def screened_free(r):
    """V of the free-space solution K₀(κr)/K₀(κε) (normalised at the goal)."""
    return -LAM * np.log(k0(KAPPA * r) / k0(KAPPA * EPS))


def screened_annulus(r):
    """V of the exact annulus solution A I₀(κr) + B K₀(κr)."""
    M = np.array([[i0(KAPPA * EPS), k0(KAPPA * EPS)], [i0(KAPPA * B), k0(KAPPA * B)]])
    A, Bc = np.linalg.solve(M, [1.0, G_WALL])
    return -LAM * np.log(A * i0(KAPPA * r) + Bc * k0(KAPPA * r))


def _max_rel(V, exact, sel=slice(None)):
    return float(np.max(np.abs(V[sel] - exact[sel]) / exact[sel]))


FIELDS = {(alpha, order): fn.solve(problem(alpha), h=H, goal_h=GOAL_H, order=order)
          for alpha in (0.0, ALPHA) for order in (1, 2)}
V_SAMPLES = {key: f.value(POINTS) for key, f in FIELDS.items()}

_near = R_SAMPLES <= R_FREE
RESULTS = {"kappa": float(KAPPA), "h": H, "goal_h": GOAL_H,
           "n_triangles": float(FIELDS[0.0, 1].mesh.nelements)}
for order in (1, 2):
    p = f"p{order}"
    RESULTS[f"laplace_max_rel_err_{p}"] = _max_rel(V_SAMPLES[0.0, order], laplace_exact(R_SAMPLES))
    RESULTS[f"screened_max_rel_err_{p}"] = _max_rel(V_SAMPLES[ALPHA, order],
                                                   screened_free(R_SAMPLES), _near)
    RESULTS[f"screened_annulus_max_rel_err_{p}"] = _max_rel(V_SAMPLES[ALPHA, order],
                                                           screened_annulus(R_SAMPLES))

# shape comparisons (P2): two-constant fit of Ψ_h to c0 + c1 (−ln r / 2π) ...
_G = -np.log(R_SAMPLES) / (2 * np.pi)
_psi = np.exp(-V_SAMPLES[0.0, 2] / LAM)
(_c0, _c1), *_ = np.linalg.lstsq(np.c_[np.ones_like(_G), _G], _psi, rcond=None)
LAPLACE_FIT = {"c0": float(_c0), "c1": float(_c1),
               "c1_exact": 2 * np.pi * (1 - G_WALL) / np.log(B / EPS)}
RESULTS["laplace_fit_c1_rel_err"] = abs(_c1 / LAPLACE_FIT["c1_exact"] - 1)
RESULTS["laplace_fit_max_resid"] = float(np.max(np.abs(_psi - _c0 - _c1 * _G)) / _psi.max())
# ... and of V_h to −λ log(c1 K0(κr) / 2π) (one constant; r ≤ R_FREE)
_logc1 = -(V_SAMPLES[ALPHA, 2][_near] / LAM) - np.log(k0(KAPPA * R_SAMPLES[_near]) / (2 * np.pi))
SCREENED_FIT = {"c1": float(np.exp(_logc1.mean())), "c1_exact": float(2 * np.pi / k0(KAPPA * EPS))}
RESULTS["screened_fit_c1_rel_err"] = abs(SCREENED_FIT["c1"] / SCREENED_FIT["c1_exact"] - 1)
RESULTS["screened_fit_log_spread"] = float(np.ptp(_logc1))
RESULTS["screened_wall_effect"] = _max_rel(screened_annulus(R_SAMPLES), screened_free(R_SAMPLES),
                                           _near)


def plot(path):
    """V along r (FEM samples and the exact curves) and the error against r."""
    import matplotlib.pyplot as plt

    from femnav.io import save_figure

    r = np.geomspace(EPS, B, 400)
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2))
    ax.plot(r, laplace_exact(r), "k-", lw=1,
            label="exact, Navigation PDE (−ln r/2π, normalised)")
    ax.plot(r, screened_free(r), "k--", lw=1, label="exact, screened (K₀(κr)/2π, normalised)")
    ax.plot(R_SAMPLES[::8], V_SAMPLES[0.0, 2][::8], "o", ms=3, color="tab:blue",
            label="FEM P2, Navigation PDE")
    ax.plot(R_SAMPLES[::8], V_SAMPLES[ALPHA, 2][::8], "s", ms=3, color="tab:red",
            label=f"FEM P2, screened (α = {ALPHA:g}, κ = {KAPPA:g})")
    ax.set_xscale("log")
    ax.set_xlabel("distance r from the goal centre")
    ax.set_ylabel("V (cost-to-go)")
    ax.set_title(f"point goal (ε = {EPS}) in a disc of radius {B:g}, Σ = 2I, λ = 1")
    ax.legend(fontsize=8)
    for (alpha, order), V in V_SAMPLES.items():
        ex = laplace_exact(R_SAMPLES) if alpha == 0 else screened_annulus(R_SAMPLES)
        bx.semilogy(R_SAMPLES, np.abs(V - ex) / ex, lw=1, ls="-" if order == 2 else ":",
                    color="tab:blue" if alpha == 0 else "tab:red",
                    label=f"{'Navigation PDE' if alpha == 0 else 'screened'}, P{order}")
    bx.set_xscale("log")
    bx.set_xlabel("r")
    bx.set_ylabel("|V_h − V| / V")
    bx.set_title(f"relative error away from the goal (h = {H}, goal h = {GOAL_H})")
    bx.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    from femnav.io import figure_dir

    out = figure_dir()  # --figures DIR; the gallery: --figures examples/figures
    plot(out / "ex01_free_space.png")
    for k, v in RESULTS.items():
        print(f"{k:36s} {v:.4g}")
