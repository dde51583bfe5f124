"""Example 16: a corridor crossed by a person — a time-varying field against two stationary guesses.

Problem. A corridor 6 × 2 with a dock (a disc of radius 0.3 at (5.5, 1), cost 0) and walls of
cost 15. A person (a disc of radius 0.35, cost 15 on contact) walks across the
corridor at x = 3, up and down: ``y(t) = 1 + 0.75 sin(2πt / 3)``. Σ = 0.2 I,
λ = 0.5, a state cost q = 0.5 (time is money), horizon T = 10 with terminal cost
15 (not docked in time is as bad as a collision).

Three fields on the same mesh of the corridor, each driven in the true world
(the person walks, whatever the field assumed):

* **time-varying**: the finite-horizon solve that knows the person's path;
* **frozen**: the person standing still where it is at t = 0;
* **ignored**: no person at all.

Named results: for each field (``RESULTS["time-varying"]``, ``["frozen"]``,
``["ignored"]``) the closed-loop ``collisions`` (share of paths that hit the
person), ``cost`` (mean) and ``se``, ``docked`` and ``time_to_dock`` (mean exit
time of the docked paths); and ``V`` (the time-varying field's V at the start) with
``bound`` = V/φ_person, the Markov bound on the optimal loop's collision rate
(every cost is ≥ 0, so E[cost] = V ≥ φ_person · P(collision)).

Coarse mode (``FEMNAV_EXAMPLES_COARSE=1``, used by the tests): h = 0.1, Δt = 0.05,
200 paths; full: h = 0.05, Δt = 0.025, 1000 paths.

Run ``python examples/ex16_crossing.py`` to print the table and write
``FIGURES/ex16_crossing.png`` (``--figures DIR``, default ``./femnav_figures``).
"""

import math
import os

import numpy as np

import femnav as fn
from femnav.fem import TimeField

COARSE = os.environ.get("FEMNAV_EXAMPLES_COARSE", "") not in ("", "0")
H, DT, PATHS = (0.1, 0.05, 200) if COARSE else (0.05, 0.025, 1000)
T, LAM, SIG, Q, COST, R_P = 10.0, 0.5, 0.2, 0.5, 15.0, 0.35
START = (0.6, 1.0)

WORLD = fn.World(fn.box((0, 0), (6, 2)), {}, {"dock": fn.disc((5.5, 1.0), 0.3)})


def person_path(t):
    return (3.0, 1.0 + 0.75 * math.sin(2 * math.pi * t / 3.0))


def problem(path):
    moving = {} if path is None else {"person": fn.moving(fn.disc((0, 0), R_P), path=path)}
    costs = {"dock": 0.0, "wall": COST, **({"person": COST} if moving else {})}
    return fn.NavigationProblem(WORLD, sigma=SIG, lam=LAM, alpha=Q, costs=costs, moving=moving,
                                horizon=T, terminal_cost=COST)


TRUE = problem(person_path)
MESH = fn.mesh_world(WORLD, H)
FIELDS = {
    "time-varying": fn.solve(TRUE, mesh=MESH, dt=DT),
    "frozen": fn.solve(problem(lambda t: person_path(0.0)), mesh=MESH, dt=DT),
    "ignored": fn.solve(problem(None), mesh=MESH, dt=DT),
}


def drive(field):
    """The field's controls, driven in the true world (the person walks)."""
    real = TimeField(problem=TRUE, wmesh=field.wmesh, basis=field.basis, times=field.times,
                     levels=field.levels, info=field.info)
    r = real.simulate(START, 0.0, PATHS, seed=1)
    docked = r.outcome == "goal"
    return {"collisions": r.share("person"), "cost": r.mean_cost, "se": r.se,
            "docked": float(docked.mean()),
            "time_to_dock": float(r.exit_time[docked].mean()) if docked.any() else math.nan}


RESULTS = {name: drive(f) for name, f in FIELDS.items()}
RESULTS["V"] = float(FIELDS["time-varying"].value(START, 0.0))
RESULTS["bound"] = RESULTS["V"] / COST


def plot(path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    f = FIELDS["time-varying"]
    xs, ys = np.meshgrid(np.linspace(0.02, 5.98, 240), np.linspace(0.02, 1.98, 80))
    P = np.c_[xs.ravel(), ys.ravel()]
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), constrained_layout=True)
    for ax, t in zip(axes, (0.0, 0.75, 2.25)):
        V = f.value(P, t).reshape(xs.shape)
        im = ax.contourf(xs, ys, np.minimum(V, COST), 30, cmap="viridis")
        c = person_path(t)
        ax.add_patch(plt.Circle(c, R_P, color="w", fill=False, lw=2))
        ax.set_aspect("equal")
        ax.set_title(f"V(x, t = {t:g}); the person's disc in white")
    fig.colorbar(im, ax=axes, shrink=0.8, label="V")
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    from femnav.io import figure_dir

    out = figure_dir()
    plot(out / "ex16_crossing.png")
    print(f"V(start, 0) = {RESULTS['V']:.3f}; collision bound V/φ = {RESULTS['bound']:.3f}")
    print(f"{'field':14s} {'collisions':>10s} {'cost':>14s} {'docked':>7s} {'time':>6s}")
    for name in FIELDS:
        r = RESULTS[name]
        print(f"{name:14s} {r['collisions']:10.3f} {r['cost']:7.3f} ± {r['se']:.3f} "
              f"{r['docked']:7.3f} {r['time_to_dock']:6.2f}")
