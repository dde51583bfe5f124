"""Example 8: a noisy double integrator on a rail (degenerate noise, phase-plane V).

Problem. A cart at position p ∈ (0, 4) with velocity v, ``dp = v dt``,
``dv = u dt + σ dω`` (σ² = 0.25: the noise acts on the acceleration only), pays
``q + ½u²`` per second (q = 1, R = 1) and must come to rest in the goal box
``|p − 3| < 0.1, |v| < 0.1`` (φ = 0). Hitting the end walls p = 0, p = 4
(obstacles ``left``, ``right``) or exceeding the speed limit ``|v| = 2`` (the
domain edge ``wall``) costs φ = 10. State x = (p, v): ``f = (v, 0)``,
``G = B = (0, 1)ᵀ``, so ``Σ = diag(0, σ²)`` is singular and λ = σ²R = 0.25
(:meth:`~femnav.NavigationProblem.from_dynamics`). Ψ = exp(−V/λ) solves

    0 = −(q/λ) Ψ + v ∂_p Ψ + ½ σ² ∂²_v Ψ,

elliptic in v and a transport in p. Boundary data where the process can exit
(see :func:`femnav.from_dynamics`): on ``v = ±2`` everywhere; on ``p = 0`` where
v ≤ 0 and on ``p = 4`` where v ≥ 0; on the goal box's v-faces, its left face
where v ≥ 0 and its right face where v ≤ 0; no condition elsewhere. The mesh
is the structured right-triangle grid of :func:`femnav.mesh.grid_mesh`
(the P1 matrix is then an M-matrix; a generic triangulation loses positivity).
The optimal feedback is ``u* = −R⁻¹Gᵀ∇V = −∂_v V``.

Baseline. The position-only Navigation PDE ``½σ²Ψ'' = 0`` on (0, 4) with the
goal interval (2.9, 3.1) and the walls (φ = 10), solved exactly (Ψ piecewise
linear), gives V_pos(p); a PD controller ``u = −k_p V_pos'(p) − k_d v`` tracks
it (the classical navigation function with damping). Gains from a grid search
(lowest mean cost over the starts, no timeouts); both controllers run with the
same noise and the same rollout code (:func:`femnav.simulate`).

Named results (``FEMNAV_EXAMPLES_COARSE=1``: grid (0.025, 0.05) and fewer
paths, else (0.0125, 0.025)): ``LAM``, ``N_TRIANGLES``, ``V_STARTS`` (V at
``STARTS``), ``V_COARSE`` (on the grid twice as coarse; ``DISC_TOL = 2|V −
V_COARSE|`` is the stated discretisation tolerance), ``CERTIFICATE``,
``TRACK_PARTS`` (where the noise-free closed-loop tracks end), ``PD_GAINS``,
``PD_COST``, ``PD_STDERR``, ``PD_SUCCESS``, ``PD_TIME`` (mean time to the goal),
``OPT_COST``, ``OPT_STDERR``, ``OPT_SUCCESS``, ``OPT_TIME`` (per start). The last
start, (3.3, 1.2), races toward the right wall: u* there accepts a small risk
of hitting it for a much cheaper stop. All of them as plain numbers in ``RESULTS``.

Run ``python examples/ex08_double_integrator.py`` for
``FIGURES/ex08_phase.png`` and ``FIGURES/ex08_compare.png``. (``FIGURES``: ``--figures DIR``,
default ``./femnav_figures``)
"""

import os
from pathlib import Path

import numpy as np

import femnav as fn
from femnav.mesh import grid_mesh
from femnav.paths import certify, trajectory

HERE = Path(__file__).resolve().parent
COARSE = os.environ.get("FEMNAV_EXAMPLES_COARSE", "") not in ("", "0")
GRID = (0.025, 0.05) if COARSE else (0.0125, 0.025)
N_PATHS, N_SWEEP = (500, 100) if COARSE else (4000, 200)
DT = 0.004

P_MAX, V_MAX, P_GOAL, GOAL_HALF = 4.0, 2.0, 3.0, 0.1
SIGMA2, R_COST, Q, WALL = 0.25, 1.0, 1.0, 10.0
STARTS = np.array([[1.0, 0.0], [2.0, 1.0], [3.5, -1.0], [2.7, 0.3], [3.3, 1.2]])

WORLD = fn.World(
    fn.box((-1, -V_MAX), (P_MAX + 1, V_MAX)),
    obstacles={"left": fn.rectangle((-1, -V_MAX - 1), (0, V_MAX + 1)),
               "right": fn.rectangle((P_MAX, -V_MAX - 1), (P_MAX + 1, V_MAX + 1))},
    goals={"goal": fn.rectangle((P_GOAL - GOAL_HALF, -GOAL_HALF),
                                (P_GOAL + GOAL_HALF, GOAL_HALF))})
PROBLEM = fn.NavigationProblem.from_dynamics(
    WORLD, f=lambda x: np.c_[x[:, 1], np.zeros(len(x))], G=[[0.0], [1.0]], B=[[0.0], [1.0]],
    noise_cov=SIGMA2, R=R_COST, q=Q, costs={"goal": 0.0, "obstacle": WALL, "wall": WALL})
LAM = PROBLEM.lam

FIELD = fn.solve(PROBLEM, mesh=grid_mesh(WORLD, GRID))
N_TRIANGLES = FIELD.mesh.nelements
V_STARTS = FIELD.value(STARTS)
V_COARSE = fn.solve(PROBLEM, mesh=grid_mesh(WORLD, tuple(2 * g for g in GRID))).value(STARTS)
DISC_TOL = 2 * np.abs(V_STARTS - V_COARSE)
CERTIFICATE = certify(FIELD, STARTS, n_paths=N_PATHS, seed=0, dt=DT)
TRACKS = trajectory(FIELD, STARTS)
TRACK_PARTS = tuple(t.part for t in TRACKS)


def position_value_gradient(p):
    """V_pos'(p) ``(N,)`` of the exact 1D Navigation PDE (Ψ linear, 0 in the goal)."""
    g = np.exp(-WALL / LAM)
    a, b = P_GOAL - GOAL_HALF, P_GOAL + GOAL_HALF
    out = np.zeros_like(p)
    lo, hi = p < a, p > b
    out[lo] = -LAM * (1 - g) / a / (g + (1 - g) * p[lo] / a)
    out[hi] = LAM * (1 - g) / (P_MAX - b) / (g + (1 - g) * (P_MAX - p[hi]) / (P_MAX - b))
    return out


def pd_policy(kp, kd):
    """``u = −k_p V_pos'(p) − k_d v`` as a policy ``(N, 2) -> (N, 1)``."""
    return lambda x: (-kp * position_value_gradient(x[:, 0]) - kd * x[:, 1])[:, None]


def _score(r):
    mean = r.per_start(r.cost, r.outcome != "timeout")[0]
    late = np.mean(r.outcome == "timeout")
    return (late > 0, float(np.mean(mean)))


_gains = [(kp, kd) for kp in ((8, 16) if COARSE else (4, 8, 16, 32, 64))
          for kd in ((2, 4) if COARSE else (2, 4, 8))]
_sweep = {k: _score(fn.simulate(FIELD, STARTS, N_SWEEP, dt=DT, seed=10, t_max=20,
                             policy=pd_policy(*k))) for k in _gains}
PD_GAINS = min(_sweep, key=_sweep.get)
_pd = fn.simulate(FIELD, STARTS, N_PATHS, dt=DT, seed=1, t_max=20, policy=pd_policy(*PD_GAINS))
_opt = fn.simulate(FIELD, STARTS, N_PATHS, dt=DT, seed=1, t_max=20)
PD_COST, PD_STDERR = _pd.per_start(_pd.cost, _pd.outcome != "timeout")
OPT_COST, OPT_STDERR = _opt.per_start(_opt.cost, _opt.outcome != "timeout")
PD_SUCCESS = _pd.per_start((_pd.outcome == "goal").astype(float))[0]
OPT_SUCCESS = _opt.per_start((_opt.outcome == "goal").astype(float))[0]
PD_TIME = _pd.per_start(_pd.exit_time, _pd.outcome == "goal")[0]
OPT_TIME = _opt.per_start(_opt.exit_time, _opt.outcome == "goal")[0]

RESULTS = {
    "lam": LAM, "n_triangles": int(N_TRIANGLES), "V_starts": V_STARTS.tolist(),
    "V_coarse": V_COARSE.tolist(), "disc_tol": DISC_TOL.tolist(),
    "cert_mean_cost": CERTIFICATE.mean_cost.tolist(),
    "cert_stderr": CERTIFICATE.cost_stderr.tolist(),
    "cert_holds": CERTIFICATE.holds(DISC_TOL).astype(float).tolist(),
    "cert_psi": CERTIFICATE.psi.tolist(), "cert_psi_mc": CERTIFICATE.psi_mc.tolist(),
    "cert_psi_stderr": CERTIFICATE.psi_stderr.tolist(),
    "tracks_reaching_goal": float(np.mean([p == "goal" for p in TRACK_PARTS])),
    "pd_kp": float(PD_GAINS[0]), "pd_kd": float(PD_GAINS[1]),
    "pd_cost": PD_COST.tolist(), "pd_stderr": PD_STDERR.tolist(),
    "pd_success": PD_SUCCESS.tolist(), "pd_time": PD_TIME.tolist(),
    "opt_cost": OPT_COST.tolist(), "opt_stderr": OPT_STDERR.tolist(),
    "opt_success": OPT_SUCCESS.tolist(), "opt_time": OPT_TIME.tolist(),
}


def plot_phase(path):
    """V in the phase plane, the exit-rule boundary and noise-free closed-loop tracks."""
    import matplotlib.pyplot as plt

    from femnav.io import save_figure
    from femnav.fem import dirichlet_data

    p, v = np.linspace(0, P_MAX, 321), np.linspace(-V_MAX, V_MAX, 161)
    P, Vv = np.meshgrid(p, v)
    Val = FIELD.value(np.c_[P.ravel(), Vv.ravel()]).reshape(P.shape)
    fig, ax = plt.subplots(figsize=(10, 5.5))
    im = ax.contourf(P, Vv, Val, levels=30, cmap="viridis")
    ax.contour(P, Vv, Val, levels=np.arange(0.5, 10, 0.5), colors="w", linewidths=0.4)
    dofs = dirichlet_data(PROBLEM, FIELD.wmesh, FIELD.basis)[0]
    bnd = np.unique(FIELD.mesh.facets[:, FIELD.mesh.boundary_facets()])
    free = np.setdiff1d(bnd, dofs)
    xb = FIELD.mesh.p.T
    ax.plot(*xb[dofs].T, "r.", ms=5, label="φ imposed (exit possible)")
    ax.plot(*xb[free].T, "c.", ms=5, label="no condition (inflow)")
    for t in TRACKS:
        ax.plot(*t.path.T, "k-", lw=1.6)
        ax.plot(*t.path[0], "wo", mec="k")
    ax.add_patch(plt.Rectangle((P_GOAL - GOAL_HALF, -GOAL_HALF), 2 * GOAL_HALF,
                               2 * GOAL_HALF, color="lime"))
    ax.set_xlabel("position p")
    ax.set_ylabel("velocity v")
    ax.set_title(f"double integrator: V(p, v), λ = {LAM:g}, Σ = diag(0, {SIGMA2:g}); "
                 "noise-free closed-loop tracks")
    ax.legend(loc="lower left", fontsize=8)
    fig.colorbar(im, ax=ax, label="V")
    save_figure(fig, path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def plot_compare(path):
    """Mean cost ± SE and success per start: optimal u* against navigation PDE + PD."""
    import matplotlib.pyplot as plt

    from femnav.io import save_figure

    k = np.arange(len(STARTS))
    fig, (a1, a2, a3) = plt.subplots(1, 3, figsize=(15, 4))
    a1.bar(k - 0.2, OPT_COST, 0.4, yerr=3 * OPT_STDERR, label="optimal u* (phase-plane V)")
    a1.bar(k + 0.2, PD_COST, 0.4, yerr=3 * PD_STDERR,
           label=f"position NF + PD (k_p={PD_GAINS[0]}, k_d={PD_GAINS[1]})")
    a1.plot(k - 0.2, V_STARTS, "k_", ms=20, label="V(x0)")
    a1.set_ylabel("mean total cost (±3 SE)")
    a2.bar(k - 0.2, OPT_SUCCESS, 0.4)
    a2.bar(k + 0.2, PD_SUCCESS, 0.4)
    a2.set_ylabel("P(reach goal)")
    a2.set_ylim(0.9, 1.0)
    a3.bar(k - 0.2, OPT_TIME, 0.4)
    a3.bar(k + 0.2, PD_TIME, 0.4)
    a3.set_ylabel("mean time to the goal")
    for a in (a1, a2, a3):
        a.set_xticks(k, [f"({s[0]:g}, {s[1]:g})" for s in STARTS], fontsize=8)
        a.set_xlabel("start (p, v)")
    a1.legend(fontsize=8)
    save_figure(fig, path, dpi=110, bbox_inches="tight")
    plt.close(fig)


if __name__ == "__main__":
    from femnav.io import figure_dir

    out = figure_dir()  # --figures DIR; the gallery: --figures examples/figures
    plot_phase(out / "ex08_phase.png")
    plot_compare(out / "ex08_compare.png")
    print(f"λ = {LAM:g}, grid {GRID}: {N_TRIANGLES} triangles")
    print(f"V at the starts {np.round(V_STARTS, 4)}; twice coarser {np.round(V_COARSE, 4)}")
    print(f"stated discretisation tolerance 2|V_h − V_2h| = {np.round(DISC_TOL, 4)}")
    print(CERTIFICATE)
    print(f"certificate holds (3 SE + tol): {CERTIFICATE.holds(DISC_TOL)}")
    print(f"noise-free tracks end at {TRACK_PARTS}")
    print(f"PD gains {PD_GAINS} (sweep: {_sweep})")
    for i, s in enumerate(STARTS):
        print(f"start {s}: optimal {OPT_COST[i]:.3f} ± {OPT_STDERR[i]:.3f} "
              f"(success {OPT_SUCCESS[i]:.3f}, time {OPT_TIME[i]:.2f}); PD {PD_COST[i]:.3f} ± "
              f"{PD_STDERR[i]:.3f} (success {PD_SUCCESS[i]:.3f}, time {PD_TIME[i]:.2f})")
