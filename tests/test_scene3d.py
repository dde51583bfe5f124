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
ROOM = ROOT / "meshes" / "room.toml"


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


def test_scene_mesh_files_stay_inside_the_scene_folder(tmp_path):
    """A scene handed to a service must not read the machine's files: ``..`` and absolute
    paths are refused unless the caller allows them."""
    import shutil

    stl = ROOT / "meshes" / "table.stl"
    inner = tmp_path / "scene"
    inner.mkdir()
    shutil.copy(stl, tmp_path / "outside.stl")
    shutil.copy(stl, inner / "inside.stl")
    head = "[domain]\nbox3 = { lower = [0, 0, 0], upper = [5, 4, 3] }\n[goals.g]\nball = { center = [4, 3, 2], radius = 0.3 }\n"
    for name, file in (("up", "../outside.stl"), ("abs", str(tmp_path / "outside.stl")),
                       ("passwd", "/etc/passwd")):
        scene = inner / f"{name}.toml"
        scene.write_text(head + f'[obstacles.t]\nmesh = {{ file = "{file}" }}\n')
        with pytest.raises(fn.SceneError, match="outside the scene's folder.*allow_outside"):
            fn.load_scene(scene)
    ok = inner / "ok.toml"
    ok.write_text(head + '[obstacles.t]\nmesh = { file = "inside.stl" }\ntranslate = [1, 1, 0]\n')
    assert fn.load_scene(ok).problem.world.part_names
    up = inner / "up.toml"
    up.write_text(head + '[obstacles.t]\nmesh = { file = "../outside.stl" }\ntranslate = [1, 1, 0]\n')
    assert fn.load_scene(up, allow_outside=True).problem.world.part_names


def test_mesh_from_file_says_how_to_pass_a_trimesh_and_why_it_is_not_watertight(tmp_path):
    import trimesh

    box = trimesh.creation.box((1, 1, 1))
    with pytest.raises(fn.GeometryError, match="manifold3d.Mesh"):
        fn.mesh_from_file(box)
    # two boxes that share a face, written as one STL: no open edge, yet not one surface
    two = trimesh.util.concatenate([box, box.copy().apply_translation((1.0, 0, 0))])
    path = tmp_path / "two.stl"
    two.export(path)
    with pytest.raises(fn.GeometryError) as info:
        fn.mesh_from_file(path)
    msg = str(info.value)
    assert "0 open edges" not in msg and "touch or overlap" in msg, msg


def test_a_huge_mesh_file_is_refused_unread(tmp_path):
    big = tmp_path / "sparse.stl"
    with open(big, "wb") as fh:
        fh.truncate(4 << 30)  # 4 GiB, sparse: no disk used
    with pytest.raises(fn.GeometryError, match="refused unread"):
        fn.mesh_from_file(big)
