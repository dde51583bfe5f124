"""The minimum-time regime on the AMG route, against an independent eikonal solver.

For G = I and scalar R = λ/σ² the screened value approaches ``√(2αR)·d`` with
d the geodesic distance to the goal (paper, Sec. IV-B). d comes from
scikit-fmm's fast marching on a grid (not from femnav); the solve is forced
onto the iterative route (``solver="amg"``: the scaled nonsymmetric system,
multigrid + BiCGStab, whose hierarchy is reused across the fitted sweeps).
"""

import os
import sys

import numpy as np
import pytest

import femnav as fn
from femnav.geometry import MAZE_COSTS, maze_world

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "benchmarks"))
from min_time import geodesic, node_wall_distance  # noqa: E402
from conftest import require

require("skfmm")

ALPHA, SIGMA2, LAM = 100.0, 2.0, 0.04  # the paper's maze run: κ = 50


@pytest.fixture(scope="module")
def maze_amg():
    world = maze_world()
    problem = fn.NavigationProblem(world, sigma=SIGMA2, lam=LAM, alpha=ALPHA, costs=MAZE_COSTS)
    return world, fn.solve(problem, h=0.1, solver="amg")


def test_maze_amg_route_matches_geodesic_distance(maze_amg):
    """V/√(2αR) within 5 % of the fast-marching distance, away from the goal and the walls.

    Region (as examples/ex04_minimum_time.py): nodes with d ≥ 0.5, at least
    0.3 from every wall and obstacle, and √(2αR)·d ≤ 18 (beyond, crashing into
    a wall of cost 20 is cheaper than reaching the goal)."""
    world, f = maze_amg
    assert f.info["solver"] == "amg" and "direct" not in f.info["method"]
    assert f.info["sweeps"] > 1  # fitted sweeps: the later ones reuse the hierarchy
    c = np.sqrt(2 * ALPHA * LAM / SIGMA2)
    x = f.basis.doflocs.T
    d = geodesic(world, (0.0, 0.0), 0.6, 0.02)(x)
    keep = (np.isfinite(d) & (d >= 0.5) & (node_wall_distance(f.wmesh) >= 0.3)
            & (c * d <= 0.9 * MAZE_COSTS["wall"]))
    assert keep.sum() > 1000
    rel = np.abs(f.V[keep] / c - d[keep]) / d[keep]
    assert rel.max() <= 0.05
    assert np.mean(rel) <= 0.02


def test_reused_preconditioner_matches_fresh_lu(maze_amg):
    """The sweeps' reused multigrid gives the same V as a fresh LU on every sweep."""
    world, f = maze_amg
    problem = fn.NavigationProblem(world, sigma=SIGMA2, lam=LAM, alpha=ALPHA, costs=MAZE_COSTS)
    V_lu = fn.solve(problem, mesh=f.wmesh, solver="direct").V
    assert np.max(np.abs(f.V - V_lu)) <= 1e-5 * np.ptp(V_lu)


def test_auto_above_the_direct_limit_factors_once_and_reuses(monkeypatch):
    """Above DIRECT_LIMIT (lowered here) the scaled minimum-time system still goes to
    LU (DIRECT_LIMIT_SCALED), factored once: the later sweeps reuse the factors as a
    preconditioner, and V equals fresh LU solves on every sweep."""
    import femnav.linalg._linear as lin

    world = maze_world()
    problem = fn.NavigationProblem(world, sigma=SIGMA2, lam=LAM, alpha=ALPHA, costs=MAZE_COSTS)
    mesh = fn.mesh_world(world, 0.15)
    V_lu = fn.solve(problem, mesh=mesh, solver="direct").V
    monkeypatch.setattr(lin, "DIRECT_LIMIT", 1000)
    calls = []
    real = lin._direct
    monkeypatch.setattr(lin, "_direct", lambda *a, **k: calls.append(1) or real(*a, **k))
    f = fn.solve(problem, mesh=mesh)
    assert f.info["solver"] == "direct" and f.info["sweeps"] > 2
    assert len(calls) < f.info["sweeps"] and f.info.get("reused")
    assert np.max(np.abs(f.V - V_lu)) <= 1e-5 * np.ptp(V_lu)
