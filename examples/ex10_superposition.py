"""Example 10: a warehouse dispatcher re-plans at zero cost by superposition of goals.

Problem (paper, Sec. IV: "the boundary conditions of a linear PDE … obey the
principle of superposition"). A robot ``dx = u dt + σ dω`` (Σ = 0.5 I, λ = 1,
a small state cost α = 0.1) drives in a 12 × 8 warehouse with three rows of
shelves (cost 20, like the outer wall) to one of four docks set into the wall.
A dispatcher changes, hundreds of times per second, which docks are open and
what each costs (queue length, priority): an open dock costs 0–3, a closed one
25 (more than the wall, so a robot would rather not be sent there).

Ψ = exp(−V/λ) solves a PDE that is linear in its boundary data exp(−φ/λ). With
:func:`femnav.solve_basis` the problem is solved once per dock (and once for
the dock/wall corners, whose DOFs take the smaller of two costs, and for the
fixed walls and shelves); every dispatcher state is then the field

    V = −λ log Σ_g exp(−(c_g + V_g)/λ)

composed in log space with no linear solve. ``basis.probabilities(x)`` is
the probability that the optimally controlled robot from x ends at each dock.

Checked (``RESULTS``): the composed V equals :func:`femnav.solve` with the
same costs on the same mesh (``max_dV_rel``: max |ΔV| / range of V over five
dispatcher states); the probabilities sum to 1 (``prob_sum_err``) and agree
with the exit frequencies of 2000 closed-loop rollouts from one start
(``mc_freq``, ``mc_prob``, ``mc_se``); with one dock open the robot goes
there (``p_open_dock``); and the time per dispatcher state against a full
solve (``compose_ms``, ``solve_ms``, ``speedup``; the compose time includes
building the field object, not its first gradient query, ``first_query_ms``).
Not checked: ``p_collision`` (the probability of ending at a wall or shelf)
against ``mc_collisions``, which also counts the Euler steps' discretisation
error next to the walls.

Figures. ``FIGURES/ex10_superposition.png``: V for two dispatcher states and
the probability of ending at dock A in the second. Run
``python examples/ex10_superposition.py`` to print the numbers and write it
(``FIGURES`` is ``--figures DIR``, default ``./femnav_figures``). Coarse mode
(``FEMNAV_EXAMPLES_COARSE=1``, the tests): h = 0.25 instead of 0.1.
"""

import os
import time

import numpy as np

import femnav as fn

COARSE = os.environ.get("FEMNAV_EXAMPLES_COARSE", "") not in ("", "0")
H = 0.25 if COARSE else 0.1
LAM, SIGMA, ALPHA = 1.0, 0.5, 0.1
OPEN_MAX, CLOSED, WALL = 3.0, 25.0, 20.0

DOCKS = {"dock_a": fn.rectangle((1.0, 0.0), (2.0, 0.3)),
         "dock_b": fn.rectangle((10.0, 0.0), (11.0, 0.3)),
         "dock_c": fn.rectangle((11.7, 3.5), (12.0, 4.5)),
         "dock_d": fn.rectangle((5.5, 7.7), (6.5, 8.0))}
SHELVES = {f"shelf_{i}": fn.rectangle((2.5, y), (9.5, y + 0.8))
           for i, y in enumerate((1.8, 3.6, 5.4))}
WORLD = fn.World(domain=fn.rectangle((0, 0), (12, 8)), obstacles=SHELVES, goals=DOCKS)
PROBLEM = fn.NavigationProblem(WORLD, sigma=SIGMA, lam=LAM, alpha=ALPHA,
                               costs={"wall": WALL, "obstacle": WALL})
START = np.array([6.0, 3.0])  # between two shelf rows

t0 = time.perf_counter()
BASIS = fn.solve_basis(PROBLEM, h=H, parts=list(DOCKS))
SETUP_S = time.perf_counter() - t0
MESH = BASIS.reference.wmesh


def dispatcher_states(n, seed=0):
    """``n`` random dispatcher states: each dock open (cost U(0, 3)) with probability ½,
    at least one open."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        open_ = rng.random(len(DOCKS)) < 0.5
        if open_.any():
            out.append({d: float(rng.uniform(0, OPEN_MAX)) if o else CLOSED
                        for d, o in zip(DOCKS, open_)})
    return out


STATES = dispatcher_states(200)

# one full solve per state, for five states: the reference the composition must equal
errs, solve_s = [], []
for costs in STATES[:5]:
    t0 = time.perf_counter()
    g = fn.solve(fn.NavigationProblem(WORLD, sigma=SIGMA, lam=LAM, alpha=ALPHA,
                                      costs={"wall": WALL, "obstacle": WALL, **costs}),
                 mesh=MESH)
    solve_s.append(time.perf_counter() - t0)
    errs.append(np.max(np.abs(BASIS.field(costs).V - g.V)) / np.ptp(g.V))

t0 = time.perf_counter()
FIELDS = [BASIS.field(c) for c in STATES]
compose_s = (time.perf_counter() - t0) / len(STATES)
t0 = time.perf_counter()
FIELDS[1].control(START)
first_query_s = time.perf_counter() - t0

# exit probabilities: sum to 1, the open dock wins, Monte Carlo agrees
rng = np.random.default_rng(1)
pts = rng.uniform((0, 0), (12, 8), size=(500, 2))
pts = pts[BASIS.reference.contains(pts)]
prob_sum_err = max(float(np.max(np.abs(sum(BASIS.probabilities(pts, c).values()) - 1)))
                   for c in STATES[:20])
ONLY_B = {"dock_a": CLOSED, "dock_b": 0.0, "dock_c": CLOSED, "dock_d": CLOSED}
MC_COSTS = {"dock_a": 0.0, "dock_b": 1.0, "dock_c": 0.5, "dock_d": CLOSED}
P = BASIS.probabilities(START, MC_COSTS)
ROLL = BASIS.field(MC_COSTS).simulate(START, n_paths=2000)
names = list(ROLL.part_names)
mc_freq = {d: float(np.mean(ROLL.part == names.index(d))) for d in DOCKS}

RESULTS = {
    "h": H, "fitted": float(BASIS.info["fitted"]), "n_dofs": len(BASIS.reference.V),
    "basis_functions": len(BASIS.groups),
    "setup_s": SETUP_S, "solve_ms": 1e3 * float(np.median(solve_s)),
    "compose_ms": 1e3 * compose_s, "first_query_ms": 1e3 * first_query_s,
    "speedup": float(np.median(solve_s)) / compose_s,
    "max_dV_rel": float(max(errs)), "prob_sum_err": prob_sum_err,
    "p_open_dock": BASIS.probabilities(START, ONLY_B)["dock_b"],
    "mc_prob": {d: P[d] for d in DOCKS}, "mc_freq": mc_freq,
    "mc_se": {d: float(np.sqrt(P[d] * (1 - P[d]) / len(ROLL.part))) for d in DOCKS},
    "mc_timeouts": float(np.mean(ROLL.part < 0)),
    # ending at a wall or shelf (cost 20): P vs the rollouts' collisions, which also
    # count the Euler steps' discretisation near the walls (not checked)
    "p_collision": P["fixed"], "mc_collisions": float(np.mean(
        np.isin(ROLL.part, [names.index(p) for p in names if p not in DOCKS]))),
}


def check(r):
    """The facts the numbers must show (run by ``tests/test_examples.py``)."""
    assert r["basis_functions"] == 9  # 4 docks, 4 dock/wall corners, the fixed parts
    assert r["max_dV_rel"] < 1e-8  # the composition is the re-solve, to solver accuracy
    assert r["prob_sum_err"] < 1e-10
    assert r["p_open_dock"] > 0.9  # one dock open: the robot goes there
    for d, p in r["mc_prob"].items():  # the exit frequencies of the optimally controlled robot
        assert abs(r["mc_freq"][d] - p) <= 3 * r["mc_se"][d], (d, r["mc_freq"][d], p)
    assert r["mc_timeouts"] == 0
    assert r["compose_ms"] < r["solve_ms"]  # measured: 50× (coarse, 2.5e3 DOFs), 500× (h = 0.1)


def plot(path):
    """V for two dispatcher states and, for the second, the probability of ending at dock A."""
    import matplotlib.pyplot as plt
    import matplotlib.tri as mtri

    from femnav.io import plot_field, save_figure

    fig, axes = plt.subplots(1, 3, figsize=(16, 4.2))
    for ax, costs in zip(axes, (STATES[0], STATES[1])):
        plot_field(BASIS.field(costs), ax, levels=np.linspace(0, CLOSED + 1, 27))
        ax.set_title(", ".join(f"{d[-1].upper()}: {'closed' if c == CLOSED else f'{c:.1f}'}"
                               for d, c in costs.items()), fontsize=9)
    m = BASIS.reference.mesh
    pa = BASIS.probabilities(m.p.T, STATES[1])["dock_a"]
    tri = mtri.Triangulation(m.p[0], m.p[1], m.t.T)
    cs = axes[2].tricontourf(tri, pa, levels=np.linspace(0, 1, 21), cmap="magma")
    fig.colorbar(cs, ax=axes[2], label="P(end at dock A)")
    axes[2].set_title("middle state: probability of ending at dock A", fontsize=9)
    for ax in axes:
        ax.set_aspect("equal")
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    from femnav.io import figure_dir

    out = figure_dir()  # --figures DIR; the gallery: --figures examples/figures
    plot(out / "ex10_superposition.png")
    for k, v in RESULTS.items():
        print(f"{k:18s} {v if isinstance(v, dict) else f'{v:.4g}'}")
