"""3D scenes: solids and STL files in TOML scene files, through `femnav solve`."""

import subprocess
import sys
from pathlib import Path

import meshio
import numpy as np
import pytest

import femnav as fn
from femnav.io import load_scene, parse_scene

ROOT = Path(__file__).resolve().parents[1]
ROOM = ROOT / "examples" / "room.toml"


def test_room_scene_builds_a_3d_world_from_solids_and_an_stl():
    scene = load_scene(ROOM)
    world = scene.problem.world
    assert world.dim == 3
    assert set(world.part_names) == {"wall", "table", "pillar", "block", "door"}
    inside = world.part_at(np.array([[4.7, 0.5, 1.0], [3.5, 3.0, 1.0], [0.2, 0.2, 0.2]]))
    names = [world.part_names[i] if i >= 0 else None for i in inside]
    assert names == ["door", "pillar", None]


def test_femnav_solve_runs_a_3d_scene(tmp_path):
    out = tmp_path / "room.vtu"
    run = subprocess.run([sys.executable, "-m", "femnav", "solve", str(ROOM), "-o", str(out),
                          "--h", "0.5", "--plot", str(tmp_path / "room.png")],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    m = meshio.read(out)
    assert "tetra" in m.cells_dict and "V" in m.point_data
    V = m.point_data["V"]
    # costs 0 … 20; tetrahedra give no maximum principle (measured up to 20.03 with the
    # oldest supported TetGen at h = 0.5): within 1 % of the cost range
    assert V.min() >= -0.2 and V.max() <= 20.2, (V.min(), V.max())
    assert (tmp_path / "room.png").stat().st_size > 0


def test_3d_scene_errors_name_the_key():
    base = "[domain]\nbox3 = { lower = [0, 0, 0], upper = [2, 2, 2] }\n"
    goal = "[goals.g]\nball = { center = [1, 1, 1], radius = 0.2 }\n"
    with pytest.raises(fn.SceneError, match=r"obstacles\.o\.ball\.radus: unknown key"):
        parse_scene(base + goal + "[obstacles.o]\nball = { center = [1, 1, 0.2], radus = 0.1 }\n")
    with pytest.raises(fn.SceneError, match="mesh"):
        parse_scene(base + goal + '[obstacles.o]\nmesh = { file = "no_such.stl" }\n')
    with pytest.raises(fn.SceneError):  # a 2D obstacle in a 3D domain
        parse_scene(base + goal + "[obstacles.o]\ndisc = { center = [1, 1], radius = 0.1 }\n")
