"""Example 9: femnav's V as the terminal cost of a sampling MPC (MPPI).

Problem. The paper's two-corridor world (σ² = 2, λ = 1, a time cost α = 0.5,
walls and obstacles φ = 20, the dock φ = 0) and a sphere world (a disc of
radius 5 with two disc obstacles). The robot starts where the goal is behind
an obstacle. Three controllers drive the same noisy robot
``dx = u dt + σ dω`` at the same control rate (u held for ``DT`` seconds):

* **u\\*** — femnav's optimal feedback ``−R⁻¹∇V`` (no planning);
* **MPPI + V** — :func:`femnav.baselines.mppi_rollouts` with V as the terminal
  cost of its sampled sequences;
* **MPPI + line** — the same MPPI with the usual straight-line cost-to-go
  ``w·|x − goal|`` (w = V(x0)/|x0 − goal|, so both guesses agree at the start).

Each MPPI runs with a short and a long horizon. What the numbers show (see the
table in docs/validation/mppi.md): with V as its terminal cost MPPI reaches the goal at every
horizon more often than with the straight-line guess, which makes MPPI press
into the obstacle between robot and goal (the case MPPI users report for goals
behind the robot in a corridor); u* needs ~30–500× less compute per step. Held
at a fixed control rate, u* (and MPPI) also hit walls far more often than V
predicts: next to a costly wall u* grows like λ/d and needs the short steps
that ``simulate`` takes there.

Named results (``FEMNAV_EXAMPLES_COARSE=1``: corridor world only, fewer
episodes and samples): ``TABLE`` (rows: world, controller, horizon, success,
collision, timeout, mean cost, SE, milliseconds per control step), ``V0``.
"""

import os

import numpy as np

import femnav as fn
from femnav.baselines import mppi_rollouts, straight_line_cost

COARSE = os.environ.get("FEMNAV_EXAMPLES_COARSE", "") not in ("", "0")
DT = 0.005  # control step (s); the robot's noise over a step is √(σ² DT) = 0.1
EPISODES, SAMPLES = (6, 96) if COARSE else (24, 256)
HORIZONS = (4, 20)  # 0.02 s and 0.1 s
T_MAX = 10.0 if COARSE else 30.0
COSTS = {"goal": 0.0, "obstacle": 20.0, "wall": 20.0}

WORLDS = {
    "corridor": (fn.World(fn.box((0, 0), (10, 10)),
                          obstacles={"west": fn.rectangle((3, 4), (6.5, 6)),
                                     "east": fn.rectangle((8, 4), (11, 6))},
                          goals={"dock": fn.disc((9, 9), 0.5)}),
                 (5.0, 2.5), (9.0, 9.0)),
    "sphere": (fn.World(fn.disc((0, 0), 5.0),
                        obstacles={"o1": fn.disc((0.0, 0.0), 1.5), "o2": fn.disc((2.5, -2.0), 0.8)},
                        goals={"goal": fn.disc((3.5, 0.0), 0.4)}),
               (-3.0, 0.0), (3.5, 0.0)),
}
if COARSE:
    WORLDS = {"corridor": WORLDS["corridor"]}


def run_world(world, x0, goal):
    problem = fn.NavigationProblem(world, sigma=2.0, lam=1.0, alpha=0.5, costs=COSTS)
    field = fn.solve(problem, h=0.2)
    V0 = float(field.value(x0))
    line = straight_line_cost(goal, V0 / np.linalg.norm(np.subtract(x0, goal)))
    rows = []
    kw = dict(n_episodes=EPISODES, control_dt=DT, t_max=T_MAX, seed=1)
    runs = [("u*", 0, dict(policy="optimal", n_episodes=4 * EPISODES))]
    for H in HORIZONS:
        runs += [("MPPI + V", H, dict(terminal="value")), ("MPPI + line", H, dict(terminal=line))]
    r = field.simulate(x0, n_paths=4 * EPISODES, seed=1, t_max=T_MAX)  # u* as a continuous feedback
    rows.append({"controller": "u* (simulate)", "horizon": 0, "success": float(r.success),
                 "collision": float(r.collision), "timeout": float(r.timeout),
                 "mean_cost": float(r.mean_cost), "stderr": float(r.cost_stderr),
                 "ms_per_step": float("nan"), "episodes": len(r.outcome)})
    for name, H, extra in runs:
        m = mppi_rollouts(field, x0, horizon=max(H, 1), n_samples=SAMPLES, **(kw | extra))
        r = m.rollouts
        rows.append({"controller": name, "horizon": H, "success": float(r.success),
                     "collision": float(r.collision), "timeout": float(r.timeout),
                     "mean_cost": float(r.mean_cost), "stderr": float(r.cost_stderr),
                     "ms_per_step": 1e3 * m.seconds_per_step, "episodes": len(r.outcome)})
    return V0, rows


V0, TABLE = {}, {}
for _name, (_world, _x0, _goal) in WORLDS.items():
    V0[_name], TABLE[_name] = run_world(_world, _x0, _goal)

RESULTS = {"V0": V0, "TABLE": TABLE}


if __name__ == "__main__":
    for name, rows in TABLE.items():
        print(f"\n{name} world, V(x0) = {V0[name]:.2f}")
        print("| controller | horizon | success | collision | timeout | mean cost ± SE | ms / step |")
        print("|---|---|---|---|---|---|---|")
        for r in rows:
            print(f"| {r['controller']} | {r['horizon'] or '–'} | {r['success']:.2f} | "
                  f"{r['collision']:.2f} | {r['timeout']:.2f} | {r['mean_cost']:.2f} ± "
                  f"{r['stderr']:.2f} | {r['ms_per_step']:.3f} |")
