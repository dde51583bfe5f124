"""Example 2: the effect of noise on the choice between a wide and a narrow corridor.

Problem (paper, Sec. VI-B). A point robot ``dx = u dt + σ dω`` with Σ = 2I and
λ = 1 (R = λΣ⁻¹ = ½I) solves the Navigation PDE ``Tr(Σ∇²Ψ) = 0`` in a 10 × 10
square; the goal costs 0, the obstacles and the wall 20. A band of obstacles
at 3.5 ≤ y ≤ 6.5 leaves two corridors, 3 long: a wide one (width 3, centred at
x = 2.5) and a narrow one (width 1.5 or 2.0, centred at x = 7.5); the goal is a
disc of radius 0.5 at (5, 9). The world (:func:`femnav.geometry.two_corridor_world`)
is mirror-symmetric about x = 5 except for the corridor widths, so a start
below the band sees both corridors at the same path length from its mirror
image: which corridor V prefers is decided by the widths, i.e. by the noise
(a corridor is narrow or wide relative to Σ). (The demo world
:func:`femnav.geometry.corridor_world` puts the narrow corridor on the straight
route to a goal in the corner; there nearly every start takes it, whatever the
width, because path length dominates.)

Quantities.

* Gradient-flow paths (``field.descend``) from a row of starts at y = 2,
  0.25 ≤ x ≤ 9.75: the fraction ``frac_narrow_{w}`` whose path crosses y = 5
  in the narrow corridor. The paper: almost none at width 1.5, a choice that
  depends on the start at width 2.
* ``narrow_from_y_{w}``: the lowest start on the corridor's axis x = 7.5 whose
  path uses the narrow corridor (the paper: "unless the robot starts well into
  it"; all starts above it on the axis use it too).
* Closed-loop rollouts under u* = −R⁻¹∇V (``femnav.simulate``, Euler–Maruyama
  with Σ = 2I) from (2.5, 2) below the wide and (7.5, 2) below the narrow
  corridor: success (goal before collision), the fraction of successful paths
  that went through the narrow corridor, mean cost against V(x0).
* The risk of each corridor on its own: the other corridor is plugged, V is
  solved again, and rollouts start below the open corridor, once under u*
  (``p_success_{c}``) and once with the speed capped at |u| ≤ 4
  (``p_success_capped_{c}``; u* unchanged where it is slower). Under the
  uncapped u* collisions are rare in any corridor: with matched noise u* is
  the control that conditions the diffusion on reaching the goal, and its
  collision probability is of order e^{(V−φ)/λ}; it pays for a narrow corridor
  with control effort, which is what V counts. With bounded speed the noise
  wins more often in a narrow corridor.

Named results: ``RESULTS`` (floats; ``{w}`` is ``1.5`` or ``2.0``, ``{c}`` is
``wide``, ``narrow1.5`` or ``narrow2.0``): ``frac_narrow_{w}``,
``reached_{w}`` (fraction of the row whose path reaches the goal),
``narrow_from_y_{w}``, ``V_wide_{w}`` and ``V_narrow_{w}`` (V at the corridor
centres, y = 5), ``rollout_success_{w}_{below}`` and
``rollout_narrow_{w}_{below}`` (``below`` ∈ {wide, narrow}: the start),
``rollout_cost_{w}_{below}``, ``V_start_{w}_{below}``, ``p_success_{c}``,
``p_success_capped_{c}``, ``cost_{c}``, ``V_only_{c}``.

Coarse mode (``FEMNAV_EXAMPLES_COARSE=1``, used by
the tests): h = 0.25, 19 starts (step 0.5), 100 rollouts per start, instead
of h = 0.1, 39 starts and 400 rollouts.

Run ``python examples/ex02_corridors.py`` to print the numbers and write
``FIGURES/ex02_corridors.png`` (``FIGURES`` is ``--figures DIR``, default
``./femnav_figures``; ``--figures examples/figures`` regenerates the gallery).
"""

import os
from pathlib import Path

import numpy as np

import femnav as fn
from femnav.geometry import CORRIDOR_PARAMETERS, two_corridor_world

HERE = Path(__file__).resolve().parent
COARSE = os.environ.get("FEMNAV_EXAMPLES_COARSE", "") not in ("", "0")
H, STEP, N_PATHS = (0.25, 0.5, 100) if COARSE else (0.1, 0.25, 400)

WIDTHS, WIDE = (1.5, 2.0), 3.0
X_WIDE, X_NARROW, Y_BAND, Y_MID = 2.5, 7.5, (3.5, 6.5), 5.0
U_MAX = 4.0
_xs = np.arange(STEP, 10 - STEP / 2, STEP) if COARSE else np.arange(0.25, 9.8, 0.25)
START_ROW = np.c_[_xs, np.full(_xs.size, 2.0)]
START_AXIS = np.c_[np.full(45, X_NARROW), np.linspace(2.0, 6.4, 45)]  # y step 0.1
BELOW = {"wide": np.array([X_WIDE, 2.0]), "narrow": np.array([X_NARROW, 2.0])}


def problem(world):
    return fn.NavigationProblem(world, **CORRIDOR_PARAMETERS)


def plugged(world, corridor, narrow):
    """``world`` with the ``corridor`` ("wide" or "narrow") closed by an obstacle."""
    x, w = (X_WIDE, WIDE) if corridor == "wide" else (X_NARROW, narrow)
    obstacles = dict(world.obstacles, plug=fn.rectangle((x - w / 2 - 0.1, Y_BAND[0]),
                                                        (x + w / 2 + 0.1, Y_BAND[1])))
    return fn.World(world.domain, obstacles=obstacles, goals=world.goals)


def crossing_x(path, y=Y_MID):
    """x where a path first reaches height ``y`` (NaN if it never does)."""
    k = np.flatnonzero(path[:, 1] >= y)
    return path[k[0], 0] if k.size else np.nan


def capped(field, umax):
    """The policy u* with its speed capped at ``umax``."""
    def policy(x):
        u = field.control(x)
        n = np.linalg.norm(u, axis=1, keepdims=True)
        return u * np.minimum(1.0, umax / np.maximum(n, 1e-300))
    return policy


WORLDS = {w: two_corridor_world(w, WIDE) for w in WIDTHS}
FIELDS = {w: fn.solve(problem(WORLDS[w]), h=H) for w in WIDTHS}
DESCENTS = {w: FIELDS[w].descend(START_ROW) for w in WIDTHS}
ROLLOUTS = {w: FIELDS[w].simulate(np.array([BELOW["wide"], BELOW["narrow"]]), n_paths=N_PATHS,
                                  seed=1, record=True) for w in WIDTHS}

RESULTS = {"h": H, "n_starts": float(len(START_ROW))}
for w in WIDTHS:
    xc = np.array([crossing_x(d.path) for d in DESCENTS[w]])
    RESULTS[f"frac_narrow_{w}"] = float(np.mean(xc > 5))
    RESULTS[f"reached_{w}"] = float(np.mean([d.reason == "goal" for d in DESCENTS[w]]))
    axis = FIELDS[w].descend(START_AXIS)
    narrow = np.array([crossing_x(d.path) > 5 for d in axis])
    RESULTS[f"narrow_from_y_{w}"] = float(START_AXIS[np.argmax(narrow), 1]) if narrow.any() \
        else np.inf
    Vc = FIELDS[w].value(np.array([[X_WIDE, Y_MID], [X_NARROW, Y_MID]]))
    RESULTS[f"V_wide_{w}"], RESULTS[f"V_narrow_{w}"] = map(float, Vc)
    r = ROLLOUTS[w]
    for i, below in enumerate(("wide", "narrow")):
        sel = (r.start == i) & (r.outcome == "goal")
        xs = np.array([crossing_x(r.paths[j]) for j in np.flatnonzero(sel)])
        RESULTS[f"rollout_success_{w}_{below}"] = float(r.success[i])
        RESULTS[f"rollout_narrow_{w}_{below}"] = float(np.mean(xs > 5))
        RESULTS[f"rollout_cost_{w}_{below}"] = float(r.mean_cost[i])
        RESULTS[f"V_start_{w}_{below}"] = float(FIELDS[w].value(BELOW[below]))

# each corridor alone: plug the other one, solve again, roll out from below the open one
ONLY = {"wide": plugged(WORLDS[WIDTHS[0]], "narrow", WIDTHS[0])}
ONLY.update({f"narrow{w}": plugged(WORLDS[w], "wide", w) for w in WIDTHS})
for c, world in ONLY.items():
    f = fn.solve(problem(world), h=H)
    x0 = BELOW["wide" if c == "wide" else "narrow"][None]
    r = f.simulate(x0, n_paths=N_PATHS, seed=2)
    rc = f.simulate(x0, n_paths=N_PATHS, seed=3, policy=capped(f, U_MAX))
    RESULTS[f"p_success_{c}"] = float(r.success[0])
    RESULTS[f"cost_{c}"] = float(r.mean_cost[0])
    RESULTS[f"V_only_{c}"] = float(f.value(x0)[0])
    RESULTS[f"p_success_capped_{c}"] = float(rc.success[0])


def plot(path):
    """The two V fields side by side with the gradient paths from the start row."""
    import matplotlib.pyplot as plt

    from femnav.io import plot_field, plot_paths, save_figure

    fig, axes = plt.subplots(1, 2, figsize=(12.5, 5.6))
    vmax = max(float(np.max(f.V)) for f in FIELDS.values())
    for ax, w in zip(axes, WIDTHS):
        plot_field(FIELDS[w], ax, levels=np.linspace(0, vmax, 41), colorbar=ax is axes[-1])
        for d in DESCENTS[w]:
            narrow = crossing_x(d.path) > 5
            plot_paths(d, ax, color="tab:red" if narrow else "w", lw=0.9)
        ax.set_title(f"narrow corridor {w}: {RESULTS[f'frac_narrow_{w}']:.0%} of the "
                     f"gradient paths (red) use it", fontsize=10)
        ax.set_xlim(0, 10)
        ax.set_ylim(0, 10)
    fig.suptitle("Navigation PDE, Σ = 2I, λ = 1, costs goal 0 / obstacle 20 / wall 20 "
                 f"(h = {H})", fontsize=11)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    from femnav.io import figure_dir

    out = figure_dir()  # --figures DIR; the gallery: --figures examples/figures
    plot(out / "ex02_corridors.png")
    for k, v in RESULTS.items():
        print(f"{k:32s} {v:.4g}")
