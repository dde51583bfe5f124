"""Every ``examples/ex*.py`` runs in coarse mode and shows the facts it illustrates.

Each example is run with ``FEMNAV_EXAMPLES_COARSE=1`` as a module (not as ``__main__``, so it writes no
figure) and must bind its named numbers in a module-level ``RESULTS`` dict
(str keys; numbers, or nested dicts and lists of them). Examples with an entry
in :data:`CHECKS` have those numbers checked against analytic or physical
facts (never against snapshot values); a new example is picked up
automatically and at least has to run and define ``RESULTS``. The examples in
:data:`LEGACY` were written before this convention: they only have to run (and
their ``RESULTS``, once they define one, is checked like the others').
"""

import runpy
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
FILES = sorted(p.name for p in EXAMPLES.glob("ex*.py"))


def check_ex01(r, ns):
    """Point goal in open space: V matches the (normalised) fundamental solutions."""
    assert r["kappa"] == pytest.approx(1.0)  # κ = √(2α/(λσ²)) with α = 1, λ = 1, σ² = 2
    for pde in ("laplace", "screened", "screened_annulus"):
        p1, p2 = r[f"{pde}_max_rel_err_p1"], r[f"{pde}_max_rel_err_p2"]
        assert p1 < 0.03 and p2 < 2e-3, (pde, p1, p2)
        assert p2 < p1 / 5, (pde, p1, p2)  # P2 converges faster than P1
    # the shapes: Ψ_h is c0 + c1 (−ln r/2π) with the exact c1, and V_h is
    # −λ log(c1 K0(κr)/2π) with one constant equal to its exact value
    assert r["laplace_fit_max_resid"] < 1e-3 and r["laplace_fit_c1_rel_err"] < 1e-3
    assert r["screened_fit_log_spread"] < 1e-2 and r["screened_fit_c1_rel_err"] < 1e-3
    assert r["screened_wall_effect"] < 1e-3  # the far wall does not matter for r ≤ 6


def check_ex02(r, ns):
    """Corridors: width 1.5 is avoided, width 2 is taken from starts near it."""
    assert r["frac_narrow_1.5"] <= 0.1
    assert r["frac_narrow_2.0"] >= 0.2 and r["frac_narrow_2.0"] >= r["frac_narrow_1.5"] + 0.15
    assert r["reached_1.5"] == 1.0 and r["reached_2.0"] == 1.0  # no local minima
    for w in ("1.5", "2.0"):
        assert r[f"V_narrow_{w}"] > r[f"V_wide_{w}"]
    assert r["V_narrow_1.5"] > r["V_narrow_2.0"]
    # the wide corridor's V hardly depends on the other corridor's width
    assert r["V_wide_1.5"] == pytest.approx(r["V_wide_2.0"], rel=0.02)
    # at width 1.5 only starts near or in the corridor use it, not the start row (y = 2)
    assert 2.0 < r["narrow_from_y_1.5"] <= 6.4
    assert r["narrow_from_y_2.0"] <= r["narrow_from_y_1.5"]
    for w in ("1.5", "2.0"):
        for below in ("wide", "narrow"):
            # u* conditions the diffusion on success: collisions are rare ...
            assert r[f"rollout_success_{w}_{below}"] >= 0.95
            # ... and no policy beats the optimal cost V (up to Monte-Carlo error)
            assert r[f"rollout_cost_{w}_{below}"] >= 0.95 * r[f"V_start_{w}_{below}"]
        assert r[f"rollout_narrow_{w}_wide"] <= 0.05
    assert r["rollout_narrow_2.0_narrow"] > r["rollout_narrow_1.5_narrow"] + 0.2
    # each corridor alone: narrower costs more, and a speed-limited robot fails more
    assert r["V_only_narrow1.5"] > r["V_only_narrow2.0"] > r["V_only_wide"]
    for c in ("wide", "narrow1.5", "narrow2.0"):
        assert r[f"p_success_{c}"] >= 0.95
    assert r["p_success_capped_wide"] > r["p_success_capped_narrow2.0"] \
        > r["p_success_capped_narrow1.5"]


def check_ex03(r, ns):
    """Maze: runs 1, 3, 4 share the harmonic measure; V scales with λ where it is not flat."""
    assert r["logP_spread_34"] < 1e-6 and r["logP_spread_13"] < 1e-6
    assert r["scale_43"] == pytest.approx(0.46 / 0.4, rel=1e-3)
    assert r["corr_34"] > 0.9999 and r["ratio_dev_43"] < 0.01
    # with λ = 1 the wall value e^{-20} is reached after one corridor: V plateaus at 20
    assert r["plateau_navigation"] > r["plateau_sigma4"] + 0.1
    assert r["plateau_sigma4"] < 0.02 and r["ratio_dev_13"] > 0.1
    for run in ("navigation", "sigma4", "sigma4.6"):
        assert r[f"reached_{run}"] == 1.0  # Navigation PDE: no local minima
        assert r[f"V_max_{run}"] == pytest.approx(20.0)
    # minimum-time run: far from the goal crashing into a wall is cheaper
    assert r["V_max_min_time"] > 20.0 and r["crash_area_min_time"] > 0.2
    assert r["reached_min_time"] < 1.0


def check_ex04(r, ns):
    """Minimum time: V/√(2αR) is the geodesic distance within a few percent."""
    lams = sorted(float(k.rsplit("_", 1)[1]) for k in r if k.startswith("rel_err_mean_"))
    assert len(lams) >= 3
    assert r["eikonal_los_err"] < 2 * r["dx"]
    for lam in lams:
        assert r[f"rel_err_mean_{lam}"] < 0.03 and r[f"rel_err_max_{lam}"] < 0.1, lam
        assert r[f"composite_rel_err_mean_{lam}"] < 0.03, lam
        assert r[f"n_points_{lam}"] > 500
    # the noise makes the way longer, and less noise brings V/c closer to d
    assert r[f"rel_bias_{lams[-1]}"] > 0
    assert r[f"common_rel_err_mean_{lams[-2]}"] < r[f"common_rel_err_mean_{lams[-1]}"]


def check_ex07(r, ns):
    """River: the optimal heading turns upstream by about the current's angle."""
    assert abs(r["heading_deg_calm"]) < 2
    assert r["heading_deg_current"] > 10
    assert r["heading_deg_current"] == pytest.approx(r["predicted_heading_deg"], abs=5)
    assert r["upstream_shift_current"] > 0.1 > abs(r["upstream_shift_calm"])
    for v, m, se in zip(r["cert_value"], r["cert_mean_cost"], r["cert_stderr"]):
        assert abs(m - v) <= 3 * se + 0.1 * v  # certificate, with a coarse-mesh allowance


def check_ex08(r, ns):
    """Double integrator: the certificate holds and beats the navigation function + PD."""
    assert all(r["cert_holds"])
    assert all(o < p for o, p in zip(r["opt_cost"], r["pd_cost"]))
    assert r["tracks_reaching_goal"] == 1.0


def check_ex05(r, ns):
    """3D room: every gradient path from a free start reaches the door, V decreasing."""
    assert r["n_starts"] >= 6 and r["paths_reached"] == 1.0
    assert r["v_along_monotone"] == 1.0
    assert r["min_clearance"] > 0
    assert {"wall", "door"} <= set(r["boundary_names"]) and len(r["boundary_names"]) >= 5


def check_ex05_paths(r, ns):
    """3D room, from the module: V decreases along every path, which stays in free space;
    0 < V < φ_wall at the starts, and a start further from the door costs more."""
    check_ex05(r, ns)
    world, field = ns["WORLD"], ns["FIELD"]
    assert set(ns["BOUNDARY_NAMES"]) == set(world.part_names)
    for p in ns["PATHS"]:
        v = field.value(p[:-1])
        assert np.all(np.diff(v) < 0) and np.all(world.part_at(p[:-1]) == -1)
    v0 = ns["V_AT_STARTS"]
    assert np.all((v0 > 0) & (v0 < 20.0))
    d = np.linalg.norm(ns["STARTS"] - ns["GOAL_CENTER"], axis=1)
    rank = lambda a: np.argsort(np.argsort(a))  # noqa: E731
    assert np.corrcoef(rank(d), rank(v0))[0, 1] > 0.7


def check_ex06(r, ns):
    """SE(2) grasping (paper grid): paths grasp, noise success above 1 − V."""
    assert r["grids"][0]["h_theta_deg"] == 20 and r["grids"][0]["h"] == 0.25
    assert r["descent"]["fraction_goal"] == 1.0 and r["descent"]["collisions"] == 0
    assert r["c_obstacle"]["max_mismatch_distance"] <= r["c_obstacle"]["resolution"]
    n = r["noise"]
    # V ≥ P(failure) when failing costs 1 and succeeding 0 (plus running costs ≥ 0)
    assert n["success"] >= n["success_lower_bound"] - 3 * n["success_se"]
    assert n["timeout"] == 0 and 0 < r["far_path"]["V_start"] < 1
    assert r["far_path"]["reason"] == "goal"


def check_ex07_module(r, ns):
    """River, from the module: heading, upstream shift, tracks, certificate, Feynman–Kac."""
    check_ex07(r, ns)
    calm, river = ns["HEADING_DEG"]
    assert abs(calm) < 1.0 and river > 10.0
    assert abs(river - ns["PREDICTED_HEADING_DEG"]) < 5.0
    assert ns["UPSTREAM_SHIFT"][0] < 0.02 and ns["UPSTREAM_SHIFT"][1] > 0.1
    assert ns["TRACK_PARTS"] == ("dock", "dock")
    (m0, s0), (m1, s1) = ns["UY_TRACK"]
    assert abs(m0) < 0.01 and m1 < -0.3 and s1 < 0.2 * abs(m1)  # u_y ≈ const (y is cyclic)
    assert ns["V_START"][1] > ns["V_START"][0]  # the current costs
    c = ns["CERTIFICATE"]
    assert np.all(c.mean_cost >= c.value - 3 * c.cost_stderr)  # no policy beats V
    near = 2  # the start next to the dock: Ψ is not tiny
    assert abs(c.psi_mc[near] - c.psi[near]) <= 3 * c.psi_stderr[near] + 0.01


def check_ex09(r, ns):
    # u* and MPPI + V reach the goal; the straight-line MPPI with the short horizon
    # presses into the block between start and goal (the case the example is about)
    rows = {(x["controller"], x["horizon"]): x for x in r["TABLE"]["corridor"]}
    assert rows[("u* (simulate)", 0)]["success"] >= 0.9
    short = min(h for c, h in rows if c == "MPPI + V")
    assert rows[("MPPI + V", short)]["success"] > rows[("MPPI + line", short)]["success"]
    assert rows[("MPPI + line", short)]["success"] <= 0.5
    for x in rows.values():  # no controller beats V(x0) (beyond 3 SE; runs without timeouts)
        if x["timeout"] == 0:
            assert x["mean_cost"] >= r["V0"]["corridor"] - 3 * x["stderr"], x


def check_ex10(r, ns):
    ns["check"](r)  # the example's own checks against fn.solve and Monte Carlo


def check_ex11(r, ns):
    # no controller beats V (optimality). The certificate holds at the example's grid
    # (h_p = 0.05, 2.0M unknowns, 18 min), not at the coarse-mode grid run here, so it
    # is not asserted
    V = np.asarray(r["V_starts"])
    for cost, se in ((r["opt_cost"], r["opt_stderr"]), (r["pd_cost"], r["pd_stderr"])):
        assert np.all(np.asarray(cost) >= V - 3 * np.asarray(se))
    assert np.all(np.abs(V - np.asarray(r["V_coarse"])) < 1.0)  # h vs 2h


def check_ex12(r, ns):
    assert r["descent_reaches_target"] == 1.0
    assert abs(r["V_start"] - r["V_coarse"]) < 0.1
    assert r["cert_mean_cost"] >= r["V_start"] - 3 * r["cert_stderr"]


def check_ex13(r, ns):
    assert r["descent_reaches_goal"] == 1.0
    assert 0 < r["V_start"] < 6 and abs(r["V_start"] - r["V_coarse"]) < 0.2
    assert r["cert_mean_cost"] >= r["V_start"] - 3 * r["cert_stderr"]


def check_ex14(r, ns):
    """Adaptive vs uniform against the exact annulus: less true error with fewer unknowns."""
    a, u = r["adaptive"], r["uniform"]
    assert a["error"][-1] < u["error"][-1] and a["unknowns"][-1] < u["unknowns"][-1]
    assert r["fewer_unknowns"] >= 2  # coarse mode measured 3.3
    assert all(0.5 <= e / t <= 8 for e, t in zip(a["estimate"][1:], a["error"][1:]))


def check_ex16(r, ns):
    """A person crossing: the time-varying field's collisions within the Markov bound
    V/φ (+ 3 SE) and below both stationary guesses (frozen, ignored)."""
    tv = r["time-varying"]
    n = 200  # coarse mode's paths
    se = lambda p: (p * (1 - p) / n) ** 0.5 + 1 / n  # noqa: E731
    assert tv["collisions"] <= r["bound"] + 3 * se(r["bound"])
    for other in ("frozen", "ignored"):
        assert tv["collisions"] + 3 * se(tv["collisions"]) < r[other]["collisions"], (other, r)
        assert tv["cost"] < r[other]["cost"]
    assert tv["docked"] >= 0.9


def check_ex17(r, ns):
    """A deadline: V rises as the horizon falls, tends to the stationary V, the passive
    docking probability is what Ψ says (within 3 SE + 0.01), and the controlled success
    is at least 1 − V/φ (within 3 SE)."""
    V = r["V"]
    assert all(a > b for a, b in zip(V, V[1:])), V  # horizons increase along the list
    assert V[-1] >= r["V_inf"] - 0.05 and V[-1] - r["V_inf"] < 0.5 * (V[0] - r["V_inf"])
    for i in range(len(V)):
        assert abs(r["p_passive"][i] - r["p_from_psi"][i]) <= 3 * r["p_passive_se"][i] + 0.01
        assert r["success"][i] >= r["success_bound"][i] - 3 * r["success_se"][i] - 0.01


#: Examples not yet binding RESULTS; remove a name once its example does.
def check_ex15(r, ns):
    """Floor-plan map, both routes: descents follow the fast-marching geodesic (rounded at
    corners by about 1/κ), V ≈ √(2αλ/Σ)·d, and no path touches an obstacle."""
    for route in ("mesh", "grid"):
        q = r[route]
        assert all(q["reached"].values()), q["reached"]
        for name, ratio in q["ratio"].items():
            # never shorter than the geodesic (up to the raster's error), at most
            # a few corner roundings of 1/κ ≈ 4.5 cm longer (coarse mode: κ ≈ 22)
            assert 0.98 <= ratio <= 1.06, (route, name, ratio)
            assert 0.97 <= q["v_ratio"][name] <= 1.15, (route, name, q["v_ratio"][name])
            assert q["clearance"][name] > 0.0, (route, name)
    # the longest trips are the closest to the geodesic (the corners matter less)
    m = r["mesh"]["ratio"]
    assert m["store"] < m["office_a"] and m["lab"] < m["office_a"]


LEGACY = set()

CHECKS = {"ex01_free_space.py": check_ex01, "ex02_corridors.py": check_ex02,
          "ex03_maze.py": check_ex03, "ex04_minimum_time.py": check_ex04,
          "ex05_room.py": check_ex05_paths, "ex06_grasping.py": check_ex06,
          "ex07_river.py": check_ex07_module, "ex08_double_integrator.py": check_ex08,
          "ex09_mppi_terminal_cost.py": check_ex09, "ex10_superposition.py": check_ex10,
          "ex11_double_integrator_4d.py": check_ex11, "ex12_arm.py": check_ex12,
          "ex13_five_d.py": check_ex13, "ex14_adaptive.py": check_ex14,
          "ex15_floor_plan.py": check_ex15,
          "ex16_crossing.py": check_ex16, "ex17_deadline.py": check_ex17}
#: the slowest examples (seconds in coarse mode, measured): marked ``slow``
SLOW = {"ex02_corridors.py", "ex06_grasping.py", "ex08_double_integrator.py",
        "ex09_mppi_terminal_cost.py"}


def _figures(name):
    """The example's own figures (``examples/figures/exNN_*``) and their times."""
    prefix = name.split("_")[0]
    return {p.name: p.stat().st_mtime_ns for p in (EXAMPLES / "figures").glob(f"{prefix}_*")}


@pytest.mark.parametrize("name", [pytest.param(f, marks=pytest.mark.slow) if f in SLOW else f
                                  for f in FILES])
def test_example(name, monkeypatch):
    monkeypatch.setenv("FEMNAV_EXAMPLES_COARSE", "1")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    before = _figures(name)
    ns = runpy.run_path(str(EXAMPLES / name), run_name=f"femnav_examples_{name[:-3]}")
    assert _figures(name) == before, f"{name} wrote figures outside `if __name__ == '__main__':`"
    results = ns.get("RESULTS")
    if results is None and name in LEGACY:
        return
    assert isinstance(results, dict) and results, (
        f"{name} must bind its named numbers in a module-level RESULTS dict")
    assert all(isinstance(key, str) for key in results), list(results)
    if name in CHECKS:
        CHECKS[name](results, ns)


def test_every_checked_example_exists():
    assert set(CHECKS) <= set(FILES)
    assert not set(CHECKS) & LEGACY
