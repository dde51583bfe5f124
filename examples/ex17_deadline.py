"""Example 17: a deadline shorter than the trip — V rises, and success is what Ψ says it is.

Problem. A corridor 4 × 2, the dock a disc of radius 0.4 at (3.4, 1), the robot
starting at (0.6, 1). Σ = I, λ = 1, no state cost; walls cost φ = 6, and so
does not being docked by the deadline T (terminal cost φ_T = φ). Without a
deadline (the stationary problem) the closed loop docks after a mean time τ∞.
With a deadline T < τ∞ the robot must hurry: V(x0, 0) rises as T falls.

Because every failure costs the same φ and nothing else is charged, the
desirability is a probability in disguise: under the passive process
(no control), Ψ(x0, 0) = p + e^{−φ/λ}(1 − p) with p the probability of docking
before T and before a wall, so p = (Ψ − e^{−φ/λ}) / (1 − e^{−φ/λ}) ≈ e^{−V/λ}.
Under the optimal control E[cost] = V ≥ φ · P(fail): the controlled success is at
least 1 − V/φ.

Named results: ``tau_inf`` (mean docking time of the stationary closed loop),
``V_inf``; per horizon ``RESULTS["T"][i]``: ``V`` (V(x0, 0)), ``p_from_psi``
(p from the solve), ``p_passive`` and ``p_passive_se`` (Monte Carlo of the passive
process), ``success`` and ``success_se`` (controlled closed loop) and
``success_bound`` (1 − V/φ).

Coarse mode (``FEMNAV_EXAMPLES_COARSE=1``, used by the tests): h = 0.1, 40 steps
per horizon, 400 paths; full: h = 0.05, 100 steps, 2000 paths.

Run ``python examples/ex17_deadline.py`` to print the table and write
``FIGURES/ex17_deadline.png`` (``--figures DIR``, default ``./femnav_figures``).
"""

import math
import os

import numpy as np

import femnav as fn

COARSE = os.environ.get("FEMNAV_EXAMPLES_COARSE", "") not in ("", "0")
H, STEPS, PATHS = (0.1, 40, 400) if COARSE else (0.05, 100, 2000)
LAM, SIG, PHI = 1.0, 1.0, 6.0
START = (0.6, 1.0)

WORLD = fn.World(fn.box((0, 0), (4, 2)), {}, {"dock": fn.disc((3.4, 1.0), 0.4)})
STATIONARY = fn.NavigationProblem(WORLD, sigma=SIG, lam=LAM, costs={"dock": 0.0, "wall": PHI})
MESH = fn.mesh_world(WORLD, H)
_stat = fn.solve(STATIONARY, mesh=MESH)
_loop = _stat.simulate(START, n_paths=PATHS // 4, seed=0)
FIELDS = dict.fromkeys((0.25, 0.5, 1.0, 2.0))  # horizons as fractions of τ∞

RESULTS = {"V_inf": float(_stat.value(START)), "tau_inf": float(np.nanmean(_loop.exit_time)),
           "T": [], "V": [], "p_from_psi": [], "p_passive": [], "p_passive_se": [],
           "success": [], "success_se": [], "success_bound": []}
for frac in FIELDS:
    T = frac * RESULTS["tau_inf"]
    prob = STATIONARY.with_costs(horizon=T, terminal_cost=PHI)
    f = fn.solve(prob, mesh=MESH, dt=T / STEPS)
    FIELDS[frac] = f
    V = float(f.value(START, 0.0))
    w = math.exp(-PHI / LAM)
    passive = f.simulate(START, 0.0, 4 * PATHS, seed=1, control=False)
    closed = f.simulate(START, 0.0, PATHS, seed=2)
    p_pass = passive.outcome == "goal"
    ok = closed.outcome == "goal"
    RESULTS["T"].append(T)
    RESULTS["V"].append(V)
    RESULTS["p_from_psi"].append((math.exp(-V / LAM) - w) / (1 - w))
    RESULTS["p_passive"].append(float(p_pass.mean()))
    RESULTS["p_passive_se"].append(float(p_pass.std(ddof=1) / math.sqrt(len(p_pass))))
    RESULTS["success"].append(float(ok.mean()))
    RESULTS["success_se"].append(float(ok.std(ddof=1) / math.sqrt(PATHS)))
    RESULTS["success_bound"].append(1 - V / PHI)


def plot(path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
    T = np.array(RESULTS["T"]) / RESULTS["tau_inf"]
    ax[0].plot(T, RESULTS["V"], "o-", label="V(x0, 0) with deadline T")
    ax[0].axhline(RESULTS["V_inf"], color="k", ls="--", label="no deadline")
    ax[0].set_xscale("log")
    ax[0].set_xlabel("T / τ∞")
    ax[0].legend()
    ax[1].errorbar(T, RESULTS["p_passive"], yerr=3 * np.array(RESULTS["p_passive_se"]), fmt="o",
                   label="passive docking, Monte Carlo ± 3 SE")
    ax[1].plot(T, RESULTS["p_from_psi"], "x-", label="(Ψ − e^{−φ/λ})/(1 − e^{−φ/λ})")
    ax[1].plot(T, RESULTS["success"], "s-", label="controlled success")
    ax[1].plot(T, RESULTS["success_bound"], ":", label="bound 1 − V/φ")
    ax[1].set_xscale("log")
    ax[1].set_xlabel("T / τ∞")
    ax[1].legend(fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    from femnav.io import figure_dir

    plot(figure_dir() / "ex17_deadline.png")
    print(f"no deadline: V = {RESULTS['V_inf']:.3f}, mean docking time τ∞ = {RESULTS['tau_inf']:.2f}")
    print(f"{'T':>6s} {'V':>7s} {'p(Ψ)':>7s} {'p passive MC':>16s} {'success':>14s} {'bound':>6s}")
    for i, T in enumerate(RESULTS["T"]):
        print(f"{T:6.2f} {RESULTS['V'][i]:7.3f} {RESULTS['p_from_psi'][i]:7.4f} "
              f"{RESULTS['p_passive'][i]:8.4f} ± {RESULTS['p_passive_se'][i]:.4f} "
              f"{RESULTS['success'][i]:6.3f} ± {RESULTS['success_se'][i]:.3f} "
              f"{RESULTS['success_bound'][i]:6.3f}")
