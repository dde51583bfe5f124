"""Example 11: a planar double integrator among discs (4D, noise on the velocity only).

Problem. A point mass at position p = (x, y) ∈ (0, 4)² with velocity
v = (v_x, v_y) ∈ (−1.5, 1.5)², ``dp = v dt``, ``dv = u dt + σ dω`` (σ² = 0.25:
noise on the acceleration only), pays ``q + ½|u|²`` per second (q = 1, R = I)
and must come to rest in the goal ``|p − (3.3, 3.4)| < 0.3, |v| < 0.3``
(φ = 0). The three disc obstacles (cylinders ``|p − c| < r`` in the state
space) and the box faces (walls of the arena and speed limits) cost φ = 10.
The state is 4D, ``f = (v, 0)``, ``G = B = (0, I)ᵀ``, so ``Σ = diag(0, 0, σ², σ²)``
is singular and λ = σ²R = 0.25 (:meth:`~femnav.NavigationProblem.from_dynamics`).
The world is an :class:`~femnav.ImplicitWorld` whose parts are exact signed
distances; :func:`femnav.solve` solves on a 4D grid
(:func:`~femnav.grid.solve_implicit`) with ``scheme="semi-lagrangian"``: each
node takes one step of a fixed length Δt (p moves by vΔt, interpolated
multilinearly; v moves by a noise of whole cells with the exact variance),
and a step that crosses a disc or a wall ends there at its cost. The
finite-difference rows (``scheme="upwind"``) hop at random times, which lets
the discrete model's optimal control "wait" and slide across the drift; their
closed loop hit the discs from start 0 in 27 % of the paths (h_p = 0.1) where
V promised at most 4·10⁻⁶. The feedback is ``u* = −∂_v V``.

Baseline. The position-only Navigation PDE ``½σ²ΔΨ = 0`` in the plane with the
same discs, goal disc and walls (φ = 10), solved on a 2D grid, gives V_pos(p);
a PD controller ``u = −k_p ∇V_pos(p) − k_d v`` tracks it. Gains from a small
grid search (lowest mean cost over the starts, no timeouts); both controllers
run with the same noise and the same rollout code (:func:`femnav.simulate`).

Named results (``FEMNAV_EXAMPLES_COARSE=1``: grid (0.2, 0.3) and fewer paths,
else (0.05, 0.15), h_p and h_v: 2.0M unknowns, about 11 GB): ``LAM``, ``UNKNOWNS``, ``SOLVE_SECONDS``,
``V_STARTS`` (V at ``STARTS``), ``V_COARSE`` (on the grid twice as coarse,
1.5× in coarse mode; ``DISC_TOL = |V − V_COARSE|``), ``CERTIFICATE`` (closed-loop cost against V,
Feynman–Kac Ψ), ``COLLISIONS`` and ``COLLISION_BOUND`` = e^{−(φ−V)/λ} per
start, ``PD_GAINS``, ``PD_COST``, ``PD_STDERR``, ``PD_SUCCESS``, ``OPT_COST``,
``OPT_STDERR``, ``OPT_SUCCESS``. All of them as plain numbers in ``RESULTS``.

Run ``python examples/ex11_double_integrator_4d.py`` for
``FIGURES/ex11_double_integrator_4d.png``. (``FIGURES``: ``--figures DIR``,
default ``./femnav_figures``)
"""

import os
import time

import numpy as np

import femnav as fn
from femnav.paths import certify

COARSE = os.environ.get("FEMNAV_EXAMPLES_COARSE", "") not in ("", "0")
H_P, H_V = (0.2, 0.3) if COARSE else (0.05, 0.15)
# the grid of V_COARSE: 1.5× in coarse mode (2× would close the gaps between the discs)
COARSEN = 1.5 if COARSE else 2.0
SCHEME = "semi-lagrangian"
N_PATHS, N_SWEEP = (200, 50) if COARSE else (1000, 100)
T_MAX = 30.0

P_MAX, V_MAX = 4.0, 1.5
DISCS = (((1.5, 1.6), 0.5), ((2.7, 2.7), 0.4), ((2.9, 1.1), 0.35))
GOAL, GOAL_P, GOAL_V = (3.3, 3.4), 0.3, 0.3
SIGMA2, R_COST, Q, WALL = 0.25, 1.0, 1.0, 10.0
STARTS = np.array([[0.6, 0.6, 0.0, 0.0], [0.5, 3.0, 0.5, 0.0], [3.4, 0.5, 0.0, 0.5]])


def _disc(c, r):
    return lambda X: np.hypot(X[:, 0] - c[0], X[:, 1] - c[1]) - r


def goal_distance(X):
    """Signed distance to {|p − p_g| ≤ a} × {|v| ≤ b} (a product of two discs)."""
    dp = np.hypot(X[:, 0] - GOAL[0], X[:, 1] - GOAL[1]) - GOAL_P
    dv = np.hypot(X[:, 2], X[:, 3]) - GOAL_V
    return np.hypot(np.maximum(dp, 0), np.maximum(dv, 0)) + np.minimum(np.maximum(dp, dv), 0)


OBSTACLES = {f"disc{i}": _disc(c, r) for i, (c, r) in enumerate(DISCS)}
WORLD = fn.ImplicitWorld(bounds=[(0, P_MAX), (0, P_MAX), (-V_MAX, V_MAX), (-V_MAX, V_MAX)],
                         obstacles=OBSTACLES, goals={"goal": goal_distance})
_G = np.r_[np.zeros((2, 2)), np.eye(2)]
PROBLEM = fn.NavigationProblem.from_dynamics(
    WORLD, f=lambda X: np.c_[X[:, 2:], np.zeros((len(X), 2))], G=_G, B=_G,
    noise_cov=SIGMA2, R=R_COST, q=Q, costs={"goal": 0.0, "obstacle": WALL, "wall": WALL})
LAM = PROBLEM.lam

_t = time.perf_counter()
FIELD = fn.solve(PROBLEM, (H_P, H_P, H_V, H_V), scheme=SCHEME)
SOLVE_SECONDS = time.perf_counter() - _t
UNKNOWNS = FIELD.info["unknowns"]
V_STARTS = FIELD.value(STARTS)
V_COARSE = fn.solve(PROBLEM, COARSEN * np.array([H_P, H_P, H_V, H_V]),
                    scheme=SCHEME).value(STARTS)
DISC_TOL = np.abs(V_STARTS - V_COARSE)
CERTIFICATE = certify(FIELD, STARTS, n_paths=N_PATHS, seed=0, t_max=T_MAX)

# the position-only navigation function and a PD controller tracking it
POS_WORLD = fn.ImplicitWorld(bounds=[(0, P_MAX), (0, P_MAX)], obstacles=OBSTACLES,
                             goals={"goal": lambda X: np.hypot(X[:, 0] - GOAL[0],
                                                               X[:, 1] - GOAL[1]) - GOAL_P})
POS_FIELD = fn.solve(fn.NavigationProblem(POS_WORLD, sigma=SIGMA2, lam=LAM,
                                          costs={"goal": 0.0, "obstacle": WALL, "wall": WALL}),
                     0.02)


def pd_policy(kp, kd):
    """``u = −k_p ∇V_pos(p) − k_d v`` as a policy ``(N, 4) -> (N, 2)``."""
    def u(x):
        g = POS_FIELD.gradient(x[:, :2])
        return -kp * np.nan_to_num(g) - kd * x[:, 2:]
    return u


def _score(r):
    mean = r.per_start(r.cost, r.outcome != "timeout")[0]
    return (bool(np.mean(r.outcome == "timeout") > 0), float(np.mean(mean)))


_gains = [(kp, kd) for kp in ((2, 4) if COARSE else (1, 2, 4, 8)) for kd in (1, 2, 4)]
_sweep = {k: _score(fn.simulate(FIELD, STARTS, N_SWEEP, seed=10, t_max=T_MAX,
                             policy=pd_policy(*k))) for k in _gains}
PD_GAINS = min(_sweep, key=_sweep.get)
_pd = fn.simulate(FIELD, STARTS, N_PATHS, seed=1, t_max=T_MAX, policy=pd_policy(*PD_GAINS))
_opt = fn.simulate(FIELD, STARTS, N_PATHS, seed=1, t_max=T_MAX)
PD_COST, PD_STDERR = _pd.per_start(_pd.cost, _pd.outcome != "timeout")
OPT_COST, OPT_STDERR = _opt.per_start(_opt.cost, _opt.outcome != "timeout")
PD_SUCCESS = _pd.per_start((_pd.outcome == "goal").astype(float))[0]
OPT_SUCCESS = _opt.per_start((_opt.outcome == "goal").astype(float))[0]
COLLISIONS = _opt.per_start((_opt.outcome == "collision").astype(float))[0]
COLLISION_BOUND = np.exp(-(WALL - V_STARTS) / LAM)

RESULTS = {
    "lam": LAM, "unknowns": int(UNKNOWNS), "solve_seconds": SOLVE_SECONDS,
    "V_starts": V_STARTS.tolist(), "V_coarse": V_COARSE.tolist(), "disc_tol": DISC_TOL.tolist(),
    "cert_mean_cost": CERTIFICATE.mean_cost.tolist(),
    "cert_stderr": CERTIFICATE.cost_stderr.tolist(),
    "cert_holds": CERTIFICATE.holds(DISC_TOL).astype(float).tolist(),
    "cert_psi": CERTIFICATE.psi.tolist(), "cert_psi_mc": CERTIFICATE.psi_mc.tolist(),
    "cert_psi_stderr": CERTIFICATE.psi_stderr.tolist(),
    "collisions": COLLISIONS.tolist(), "collision_bound": COLLISION_BOUND.tolist(),
    "pd_kp": float(PD_GAINS[0]), "pd_kd": float(PD_GAINS[1]),
    "pd_cost": PD_COST.tolist(), "pd_stderr": PD_STDERR.tolist(),
    "pd_success": PD_SUCCESS.tolist(),
    "opt_cost": OPT_COST.tolist(), "opt_stderr": OPT_STDERR.tolist(),
    "opt_success": OPT_SUCCESS.tolist(),
}


def plot(path):
    """Sample paths in the plane (optimal u* and PD), V over p at rest, and the costs."""
    import matplotlib.pyplot as plt

    from femnav.io import save_figure

    fig, (a1, a2, a3) = plt.subplots(1, 3, figsize=(16, 5))
    xs = np.linspace(0, P_MAX, 121)
    X, Y = np.meshgrid(xs, xs)
    rest = np.c_[X.ravel(), Y.ravel(), np.zeros((X.size, 2))]
    levels = np.linspace(0, WALL, 31)
    im = a1.contourf(X, Y, np.clip(FIELD.value(rest), 0, WALL).reshape(X.shape), levels=levels,
                     cmap="viridis")
    fig.colorbar(im, ax=a1, label="V(p, v = 0)")
    a1.set_title("V at rest and sample paths of u*")
    for a in (a1, a2):
        a.set_xlabel("x")
        a.set_ylabel("y")
    a2.contourf(X, Y, np.clip(POS_FIELD.value(np.c_[X.ravel(), Y.ravel()]), 0, WALL).reshape(
        X.shape), levels=levels, cmap="viridis")
    a2.set_title(f"position-only V_pos and PD paths (k_p={PD_GAINS[0]}, k_d={PD_GAINS[1]})",
                 fontsize=10)
    shown = {a1: fn.simulate(FIELD, STARTS, 4, seed=3, t_max=T_MAX, record=True),
             a2: fn.simulate(FIELD, STARTS, 4, seed=3, t_max=T_MAX, record=True,
                          policy=pd_policy(*PD_GAINS))}
    for ax, r in shown.items():
        for c, rad in DISCS:
            ax.add_patch(plt.Circle(c, rad, color="0.3"))
        ax.add_patch(plt.Circle(GOAL, GOAL_P, color="lime"))
        for p in r.paths:
            ax.plot(p[:, 0], p[:, 1], "w-", lw=0.7)
        ax.plot(STARTS[:, 0], STARTS[:, 1], "wo", mec="k")
        ax.set_aspect("equal")
        ax.set_xlim(0, P_MAX)
        ax.set_ylim(0, P_MAX)
    k = np.arange(len(STARTS))
    a3.bar(k - 0.2, OPT_COST, 0.4, yerr=3 * OPT_STDERR, label="optimal u* (4D V)")
    a3.bar(k + 0.2, PD_COST, 0.4, yerr=3 * PD_STDERR, label="position NF + PD")
    a3.plot(k - 0.2, V_STARTS, "k_", ms=20, label="V(x0)")
    a3.set_xticks(k, ["(" + ", ".join(f"{c:g}" for c in s) + ")" for s in STARTS], fontsize=7)
    a3.set_ylabel("mean total cost (±3 SE)")
    a3.legend(fontsize=8)
    save_figure(fig, path, dpi=110, bbox_inches="tight")
    plt.close(fig)


if __name__ == "__main__":
    from femnav.io import figure_dir

    out = figure_dir()  # --figures DIR; the gallery: --figures examples/figures
    plot(out / "ex11_double_integrator_4d.png")
    print(f"λ = {LAM:g}, grid h_p = {H_P}, h_v = {H_V}: {UNKNOWNS} unknowns, "
          f"solved in {SOLVE_SECONDS:.1f} s ({FIELD.info['seconds']})")
    print(f"V at the starts {np.round(V_STARTS, 4)}; {COARSEN:g}× coarser {np.round(V_COARSE, 4)}")
    print(CERTIFICATE)
    print(f"certificate holds (3 SE + |V_h − V_2h|): {CERTIFICATE.holds(DISC_TOL)}")
    print(f"collisions under u* {COLLISIONS} against e^(−(φ−V)/λ) = {COLLISION_BOUND}")
    print(f"PD gains {PD_GAINS} (sweep: {_sweep})")
    for i, s in enumerate(STARTS):
        print(f"start {s}: optimal {OPT_COST[i]:.3f} ± {OPT_STDERR[i]:.3f} (success "
              f"{OPT_SUCCESS[i]:.3f}); PD {PD_COST[i]:.3f} ± {PD_STDERR[i]:.3f} (success "
              f"{PD_SUCCESS[i]:.3f})")
