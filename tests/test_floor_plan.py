"""The sample floor plan (meshes/floor_plan.yaml): minimum-time accuracy against fast
marching, the closed loop against its certificate, and the command line."""

import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import femnav as fn

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "benchmarks"))
from min_time import geodesic  # noqa: E402
from conftest import require  # noqa: E402

MAPS = Path(__file__).resolve().parents[1] / "meshes"
MAP = MAPS / "floor_plan.yaml"
PLACES = fn.read_places(MAPS / "floor_plan.places.yaml")
COSTS = {"obstacle": 50.0, "wall": 50.0, "goal": 0.0}
STARTS = [n for n in PLACES if n != "dock"]


def _world():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fn.FemnavWarning)  # the speck
        return fn.load_map(MAP, goals="dock", places=PLACES)


def test_the_sample_has_rooms_unknown_space_and_a_reported_speck():
    with pytest.warns(fn.FemnavWarning, match=r"1 speck\(s\).*cell \(row 47, col 100\)"):
        w = fn.load_map(MAP, goals="dock", places=PLACES)
    assert w.frame == fn.MapFrame(0.05, (160, 240), (0.0, 0.0, 0.0))
    assert "unknown" in w.obstacles and len(w.obstacles) >= 5
    names = w.part_names
    part = w.part_at(np.array([[10.35, 6.8], [0.2, 0.2], [6.2, 1.8], [5.025, 2.375]]))
    assert [names[i] if i >= 0 else None for i in part[:2]] == ["unknown", "unknown"]
    assert names[part[2]].startswith("obstacle_")  # the pillar
    assert part[3] == -1  # the speck was dropped
    assert fn.read_places(MAPS / "floor_plan.places.yaml")["kitchen"][3] == pytest.approx(1.5708)


def test_descent_from_every_place_is_within_two_percent_of_the_geodesic():
    """Minimum-time regime (α = 1, Σ = 0.05, λ = 0.005: κ = √(2α/(λΣ)) ≈ 89 per metre),
    mesh route P1 at h = 0.025: each descent path to the dock is at most 1.02× the
    fast-marching geodesic distance (scikit-fmm on a 4× finer raster of the same
    world, not femnav). Measured: 1.0002 (meeting) … 1.014 (office_a: a hairpin
    round a door jamb)."""
    require("skfmm")
    w = _world()
    f = fn.solve(fn.NavigationProblem(w, sigma=0.05, lam=0.005, alpha=1.0, costs=COSTS),
                 h=0.025)
    d = geodesic(w, PLACES["dock"][:2], PLACES["dock"][2], 0.0125)
    for name in STARTS:
        x0 = np.array(PLACES[name][:2])
        path = f.descend(x0)
        g = float(d(x0[None])[0])
        assert path.part == "dock" and path.length <= 1.02 * g, (name, path.length / g)


def test_closed_loop_cost_within_the_certificate_and_no_collision():
    """Screened regime with the wall layers resolved (Σ = 0.2, λ = 0.1: κ = 10, P2
    h = 0.05): the closed-loop mean cost from every place is V within 3 SE
    (certify), and collisions stay within their bound e^{−(φ − V)/λ} + 3 SE, which
    is 0 here (φ = 50, V ≤ 12): no path may collide. Measured: |cost − V| ≤ 0.07
    with SE 0.03–0.07, 0 collisions in 1800 paths. (P1 at this h fails the
    certificate on this map and on a plain rectangle world alike: cost ≈ 2–3 V.)"""
    w = _world()
    f = fn.solve(fn.NavigationProblem(w, sigma=0.2, lam=0.1, alpha=1.0, costs=COSTS), h=0.05,
                 order=2)
    x0 = np.array([PLACES[n][:2] for n in STARTS])
    c = fn.certify(f, x0, n_paths=300, seed=0, feynman_kac=False)
    assert list(c.verdict()) == ["holds"] * len(STARTS), (c.value, c.mean_cost, c.cost_stderr)
    r = f.simulate(x0, n_paths=300, seed=1)
    coll, _ = r.per_start(r.outcome == "collision")
    V = f.value(x0)
    bound = np.exp(-(50.0 - V) / 0.1)
    assert np.all(coll <= bound + 3 * np.sqrt(bound * (1 - bound) / 300)), coll


def test_p1_closed_loop_next_to_costly_walls_holds_the_certificate():
    """P1 at κh = 0.7 (Σ = 0.2, λ = 0.2, α = 1, walls 30, h = 0.1): V between the nodes
    and u* in the cells on walls by the layer rule, the nodal ∇V recovered without
    those cells. The closed-loop mean cost from every place is V within 3 SE + the
    discretisation term |V_h − V_2h| (certify). Measured: office_b 11.63 ± 0.13
    against V = 11.46. With V linear across the wall cells (the rule off) the robot
    paid (φ − V)/h ≈ 200 in |∇V| there: 15.7 ± 0.3, which fails (checked below)."""
    w = _world()
    costs = {"obstacle": 30.0, "wall": 30.0, "goal": 0.0}
    f = fn.solve(fn.NavigationProblem(w, sigma=0.2, lam=0.2, alpha=1.0, costs=costs), h=0.1)
    x0 = np.array([PLACES[n][:2] for n in STARTS])
    c = fn.certify(f, x0, n_paths=300, seed=0, feynman_kac=False)
    assert list(c.verdict()) == ["holds"] * len(STARTS), (c.value, c.mean_cost, c.cost_stderr)
    off = fn.certify(f.with_wall_layer_eval(False), x0, n_paths=300, seed=0, feynman_kac=False)
    assert "holds" not in off.verdict(), (off.value, off.mean_cost)


def test_cli_solves_the_sample_and_plots_the_map_under_v(tmp_path):
    out, png = tmp_path / "f.npz", tmp_path / "f.png"
    res = subprocess.run([sys.executable, "-m", "femnav", "solve", str(MAP), "--place", "lab",
                          "--inflate", "0.1", "-o", str(out), "--plot", str(png)],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    assert "speck" in res.stderr and "goal 'lab'" in res.stdout
    g = fn.load_field(out)
    assert g.problem.world.frame == fn.MapFrame(0.05, (160, 240), (0.0, 0.0, 0.0))
    assert png.stat().st_size > 10_000
    # a goal, a wrong place and a scene option on a map
    res = subprocess.run([sys.executable, "-m", "femnav", "solve", str(MAP), "--goal",
                          "0.95,3.95,0.2", "--unknown", "free", "-o", str(out)],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 2 and "cut off" in res.stderr  # outside the building is free
    res = subprocess.run([sys.executable, "-m", "femnav", "solve", str(MAP), "--place",
                          "attic"], capture_output=True, text=True, timeout=600)
    assert res.returncode == 2 and "'attic' is not a place" in res.stderr


def test_the_plot_draws_the_map_cells_under_v():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import QuadMesh

    from femnav.io import plot_map_field

    w = _world()
    f = fn.solve(fn.NavigationProblem(w, sigma=0.2, lam=0.1, alpha=1.0, costs=COSTS), h=0.1)
    data, frame, _ = fn.read_map(MAP)
    fig, ax = plt.subplots()
    plot_map_field(f, data, frame, ax, starts=[PLACES["lab"][:2]])
    meshes = [a for a in ax.collections if isinstance(a, QuadMesh)]
    assert len(meshes) == 2  # the map image, then V over it
    image, values = meshes
    assert image.zorder <= values.zorder
    grey = np.asarray(image.get_array()).reshape(frame.shape)
    assert grey[47, 100] == pytest.approx(1 / 255)  # the speck is in the image (black)
    corners = image.get_coordinates()
    assert np.allclose(corners[0, 0], [0, 0]) and np.allclose(corners[-1, -1], [12, 8])
    plt.close(fig)
