"""``femnav solve meshes/room.toml --plot room.png`` draws the slice through the goal with
gradient paths on it (the legend lists "goal": the goal must be in the picture)."""

from pathlib import Path

import numpy as np
from matplotlib.colors import to_rgb

ROOT = Path(__file__).resolve().parents[1]


def _share(img, colour, tol=0.02):
    """The share of pixels of ``colour`` (RGB within ``tol``)."""
    return float(np.mean(np.all(np.abs(img[..., :3] - np.array(to_rgb(colour))) < tol, axis=2)))


def test_room_figure_shows_the_goal_and_paths(tmp_path):
    import matplotlib.image as mpimg

    from femnav.cli import main

    png = tmp_path / "room.png"
    code = main(["solve", str(ROOT / "meshes" / "room.toml"), "-o", str(tmp_path / "room.vtu"),
                 "--plot", str(png), "--h", "0.5"])
    assert code == 0
    img = mpimg.imread(png)
    # the goal (a ball of radius 0.25 at z = 1) is cut through its centre: its disc is
    # about π·0.25² / (5·4) ≈ 1 % of the map; a slice 0.3 off the centre would miss it
    assert _share(img, "tab:green") > 0.002
    assert _share(img, "tab:red", tol=0.08) > 0.0005  # the paths' points
