"""femnav.compare: the closed-loop comparison of femnav, grid_fdm and Rimon–Koditschek."""

import numpy as np
import pytest

import femnav as fn
from femnav.baselines import COLUMNS, compare, rk_world
from femnav.io import run_compare_cli

SCENE = """
[domain]
disc = { center = [0, 0], radius = 5 }

[obstacles.a]
disc = { center = [0.5, 0], radius = 1.2 }

[obstacles.b]
disc = { center = [-1.5, 2.2], radius = 0.8 }

[goals.dock]
disc = { center = [3, 0], radius = 0.4 }

[problem]
sigma = 0.5
lam = 0.5
alpha = 0.5

[costs]
goal = 0.0
obstacle = 10.0
wall = 10.0

[mesh]
h = 0.25
"""


@pytest.fixture(scope="module")
def sphere_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("compare")
    scene = folder / "spheres.toml"
    scene.write_text(SCENE)
    md, png = folder / "table.md", folder / "compare.png"
    res = run_compare_cli(scene, md, png, n_paths=150, seed=3, x0=[[-3.5, 0.0]])
    return res, md, png


@pytest.mark.slow
def test_femnav_cost_not_worse_than_rimon_koditschek(sphere_run):
    """femnav's u* is optimal: its mean cost J may not exceed φ_κ's beyond 3 SE."""
    res = sphere_run[0]
    f, rk = res["femnav"].row, res["rimon_koditschek"].row
    se = np.hypot(f["J stderr"], rk["J stderr"])
    assert f["mean J"] <= rk["mean J"] + 3 * se, (f, rk)
    # and the cost it predicts, V(x0), is close to what it pays
    assert abs(f["mean J"] - f["V(x0)"]) < 0.2 * f["V(x0)"], f


def test_table_columns_and_values(sphere_run):
    res, md, png = sphere_run
    text = md.read_text()
    header = next(line for line in text.splitlines() if line.startswith("| method"))
    assert [c.strip() for c in header.strip("|").split("|")] == list(COLUMNS)
    assert png.stat().st_size > 10_000
    assert [m.name for m in res.methods] == ["femnav", "grid_fdm", "rimon_koditschek"]
    for m in res.methods:
        r = m.row
        for k in ("success", "collision", "timeout"):
            assert 0.0 <= r[k] <= 1.0, (m.name, k, r[k])
        assert r["success"] + r["collision"] + r["timeout"] == pytest.approx(1.0)
        assert r["success"] > 0.8, (m.name, r)
        assert r["J stderr"] > 0 and np.isfinite(r["mean J"])
        assert 0 < r["clearance"] < 5 and r["time to goal"] > 0 and r["rollout s"] > 0
        # the noise-free path goes around obstacle a: longer than the straight line
        assert 6.5 < r["path length"] < 15, (m.name, r["path length"])
        assert f"| {m.name} |" in text
    assert np.isfinite(res["grid_fdm"].row["V(x0)"])
    assert np.isnan(res["rimon_koditschek"].row["V(x0)"])


def test_rk_world_mapping_and_not_applicable():
    star = fn.World(fn.disc((0, 0), 10),
                    obstacles={"e": fn.ellipse((-4, 2), (2.5, 1.2), 30.0),
                               "s": fn.star((3.5, -1), 2.8, 1.3, 5, 20.0),
                               "r": fn.rectangle((-2, -5), (0, -4))},
                    goals={"g": fn.disc((-1, -7), 0.5)})
    kind, w = rk_world(fn.NavigationProblem(star))
    assert kind == "star" and len(w.obstacles) == 3
    tip = np.array([[-4 + 2.5 * np.cos(np.radians(30)), 2 + 2.5 * np.sin(np.radians(30))]])
    assert w.obstacles[0].beta(tip)[0] == pytest.approx(0.0, abs=1e-12)  # degrees → radians
    assert np.allclose(w.goal, (-1, -7))
    with pytest.raises(fn.GeometryError, match=r"obstacles\['ring'\]"):
        rk_world(fn.NavigationProblem(fn.World(
            fn.disc((0, 0), 10), obstacles={"ring": fn.disc((0, 0), 2) - fn.disc((0, 0), 1)},
            goals={"g": fn.disc((5, 0), 0.5)})))
    # the corridor's east obstacle runs into the wall: no Rimon–Koditschek world
    with pytest.warns(fn.FemnavWarning, match="rimon_koditschek does not apply"):
        res = compare(fn.corridor_world(1.5), methods=("femnav", "rimon_koditschek"),
                      x0=[[1.5, 1.5]], n_paths=20, h=0.5, sigma=2.0, lam=1.0)
    assert res["femnav"].row["success"] > 0.5
    assert np.isnan(res["rimon_koditschek"].row["success"])
    assert "n/a" in res.table() and "not applicable" in res.table()


def test_bad_arguments_name_the_field():
    w = fn.corridor_world(1.5)
    with pytest.raises(fn.ProblemError, match="methods="):
        compare(w, methods=("femnav", "potential"))
    with pytest.raises(fn.ProblemError, match="world_or_problem"):
        compare("corridor")
    with pytest.raises(fn.ProblemError, match="only with a World"):
        compare(fn.NavigationProblem(w), sigma=2.0)


def test_compare_command(tmp_path):
    from femnav.cli import main

    scene = tmp_path / "spheres.toml"
    scene.write_text(SCENE)
    code = main(["compare", str(scene), "-o", str(tmp_path / "t.md"), "--paths", "20",
                 "--methods", "femnav,grid_fdm", "--h", "0.4"])
    assert code == 0
    table = (tmp_path / "t.md").read_text()
    assert "femnav" in table and "grid_fdm" in table and "rimon" not in table


def test_figure_has_a_colorbar_and_labels_per_panel(sphere_run):
    import matplotlib.pyplot as plt

    res = sphere_run[0]
    fig = res.figure()
    try:
        panels = [ax for ax in fig.axes if ax.get_title()]
        bars = [ax for ax in fig.axes if not ax.get_title()]
        assert len(panels) == len(res.methods) == len(bars)  # one colorbar each
        assert all(ax.get_xlabel() == "x" and ax.get_ylabel() == "y" for ax in panels)
        assert "φ_κ" in bars[-1].get_ylabel() and "V" in bars[0].get_ylabel()
        texts = [t.get_text() for t in panels[0].get_legend().get_texts()]
        assert {"goal", "obstacle", "start"} <= set(texts)
    finally:
        plt.close(fig)
