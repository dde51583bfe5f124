"""Example 13: a 5D navigation function at 20+ nodes per axis (the paper's "up to 5").

Problem. A point x ∈ (−1, 1)⁵ with ``dx = u dt + σ dω`` (σ² = 0.5, λ = 0.5,
R = λΣ⁻¹ = I) and a small state cost α = 0.25 must reach the ball of radius
0.3 around ``GOAL`` (φ = 0) while avoiding three 5-balls ``BALLS`` and the box
faces (φ = 6). The parts are exact signed distances, so the grid's boundary
nodes are Shortley–Weller's. :func:`femnav.solve` solves on the 5D grid
(:func:`~femnav.grid.solve_implicit`, multigrid), ``N_AXIS`` nodes per axis.

Checks. The closed-loop cost from ``START`` against V within 3 SE plus the
grid difference |V_h − V_{1.5h}|; collisions against e^{−(φ−V)/λ}; and a
gradient path from ``START`` (V must not rise along it).

Named results (``FEMNAV_EXAMPLES_COARSE=1``: 12 nodes per axis and fewer
paths; else 21): ``N_NODES``, ``UNKNOWNS``, ``SECONDS`` (classify, assemble,
solve), ``V_START``, ``V_COARSE``, ``CERTIFICATE``, ``COLLISIONS``,
``COLLISION_BOUND``, ``COLLISIONS_OK`` (within the bound + 3 of its binomial SE),
``DESCENT_REASON``. All as plain numbers in ``RESULTS``.

Run ``python examples/ex13_five_d.py`` for ``FIGURES/ex13_five_d.png``
(``FIGURES``: ``--figures DIR``, default ``./femnav_figures``).
"""

import os
import time

import numpy as np

import femnav as fn
from femnav.paths import certify

COARSE = os.environ.get("FEMNAV_EXAMPLES_COARSE", "") not in ("", "0")
N_AXIS = 12 if COARSE else 21
N_PATHS = 300 if COARSE else 1000

D = 5
BALLS = ((np.array([0.1, 0.1, 0.0, 0.0, 0.0]), 0.35),
         (np.array([-0.4, 0.5, 0.2, -0.2, 0.1]), 0.3),
         (np.array([0.5, -0.4, -0.3, 0.3, 0.0]), 0.3))
GOAL, GOAL_R = np.array([0.55, 0.55, 0.3, 0.0, 0.0]), 0.3
START = np.array([-0.5, -0.5, -0.3, 0.0, 0.0])
SIGMA2, LAM, ALPHA, HIT = 0.5, 0.5, 0.25, 6.0


def _ball(c, r):
    return lambda X: np.linalg.norm(X - c, axis=1) - r


WORLD = fn.ImplicitWorld(bounds=[(-1, 1)] * D,
                         obstacles={f"ball{i}": _ball(c, r) for i, (c, r) in enumerate(BALLS)},
                         goals={"goal": _ball(GOAL, GOAL_R)})
PROBLEM = fn.NavigationProblem(WORLD, sigma=SIGMA2, lam=LAM, alpha=ALPHA,
                               costs={"goal": 0.0, "obstacle": HIT, "wall": HIT})
H = 2.0 / (N_AXIS - 1)

_t = time.perf_counter()
FIELD = fn.solve(PROBLEM, H)
WALL_SECONDS = time.perf_counter() - _t
SECONDS = dict(FIELD.info["seconds"])
N_NODES = int(np.prod(FIELD.V.shape))
UNKNOWNS = int(FIELD.info["unknowns"])
V_START = float(FIELD.value(START))
V_COARSE = float(fn.solve(PROBLEM, 1.5 * H).value(START))
DISC_TOL = abs(V_START - V_COARSE)
CERTIFICATE = certify(FIELD, START, n_paths=N_PATHS, seed=0, feynman_kac=False)
_r = FIELD.simulate(START, n_paths=N_PATHS, seed=1)
COLLISIONS = float(np.mean(_r.outcome == "collision"))
COLLISION_BOUND = float(np.exp(-(HIT - V_START) / LAM))
COLLISIONS_OK = bool(COLLISIONS <= COLLISION_BOUND + 3 * np.sqrt(COLLISION_BOUND / N_PATHS))
DESCENT = FIELD.descend(START)
DESCENT_REASON = DESCENT.reason

RESULTS = {
    "n_nodes": N_NODES, "unknowns": UNKNOWNS, "wall_seconds": WALL_SECONDS,
    **{f"seconds_{k}": float(v) for k, v in SECONDS.items()},
    "V_start": V_START, "V_coarse": V_COARSE, "disc_tol": DISC_TOL,
    "cert_mean_cost": float(CERTIFICATE.mean_cost[0]),
    "cert_stderr": float(CERTIFICATE.cost_stderr[0]),
    "cert_holds": float(CERTIFICATE.holds(DISC_TOL)[0]),
    "collisions": COLLISIONS, "collision_bound": COLLISION_BOUND,
    "collisions_ok": float(COLLISIONS_OK),
    "descent_reaches_goal": float(DESCENT_REASON == "goal"),
}


def plot(path):
    """V on the (x₁, x₂) plane through GOAL, with the gradient path projected onto it."""
    import matplotlib.pyplot as plt

    from femnav.io import save_figure

    g = np.linspace(-1, 1, 161)
    A, B = np.meshgrid(g, g)
    X = np.zeros((A.size, D))
    X[:, 0], X[:, 1] = A.ravel(), B.ravel()
    X[:, 2:] = GOAL[2:]
    inside = np.any([WORLD.evaluate(n, X) <= 0 for n in WORLD.obstacles], axis=0)
    val = np.where(inside, np.nan, np.clip(FIELD.value(X), 0, HIT))
    fig, ax = plt.subplots(figsize=(7, 6))
    im = ax.contourf(A, B, val.reshape(A.shape), levels=np.linspace(0, HIT, 31), cmap="viridis")
    for name in WORLD.obstacles:
        ax.contour(A, B, WORLD.evaluate(name, X).reshape(A.shape), levels=[0], colors="r")
    ax.contour(A, B, WORLD.evaluate("goal", X).reshape(A.shape), levels=[0], colors="lime")
    ax.plot(DESCENT.path[:, 0], DESCENT.path[:, 1], "w-", lw=1.5, label="gradient path (projected)")
    ax.plot(*START[:2], "wo", mec="k")
    fig.colorbar(im, ax=ax, label="V")
    ax.set_aspect("equal")
    ax.set_title(f"5D: V on a 2D slice ({N_AXIS}⁵ grid; red: obstacles, green: goal)")
    ax.set_xlabel("x₁")
    ax.set_ylabel("x₂ (x₃ … x₅ at the goal's centre)")
    ax.legend(loc="lower right", fontsize=8)
    save_figure(fig, path, dpi=110, bbox_inches="tight")
    plt.close(fig)


if __name__ == "__main__":
    from femnav.io import figure_dir

    out = figure_dir()  # --figures DIR; the gallery: --figures examples/figures
    plot(out / "ex13_five_d.png")
    print(f"{N_AXIS}⁵ = {N_NODES} nodes, {UNKNOWNS} unknowns, solved in {WALL_SECONDS:.1f} s "
          f"({SECONDS})")
    print(f"V(START) = {V_START:.4f}; at 1.5h {V_COARSE:.4f}")
    print(CERTIFICATE)
    print(f"certificate holds (3 SE + |V_h − V_1.5h|): {CERTIFICATE.holds(DISC_TOL)}")
    print(f"collisions {COLLISIONS:.4f} against e^(−(φ−V)/λ) = {COLLISION_BOUND:.2e}: within "
          f"the bound + 3 SE: {COLLISIONS_OK}")
    print(f"gradient path: {DESCENT_REASON}")
