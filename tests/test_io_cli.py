"""VTK round trip, atomic writes and the command line."""

import os
import subprocess
import sys
from pathlib import Path

import meshio
import numpy as np
import pytest

import femnav as fn
from femnav.cli import EXIT_BAD_INPUT, main

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def field():
    problem = fn.NavigationProblem(fn.corridor_world(1.5), sigma=2.0, lam=1.0)
    return fn.solve(problem, h=0.4)


def test_vtu_round_trip(field, tmp_path):
    path = tmp_path / "out.vtu"
    field.save(path)
    m = meshio.read(path)
    assert np.allclose(m.points[:, :2], field.mesh.p.T)
    tri = [c.data for c in m.cells if c.type == "triangle"][0]
    assert np.array_equal(tri, field.mesh.t.T)
    assert np.allclose(m.point_data["V"], field.V[: field.mesh.nvertices])
    assert np.allclose(m.point_data["Psi"], np.exp(-m.point_data["V"] / field.lam))
    assert m.point_data["grad_V"].shape == (field.mesh.nvertices, 3)
    lines = [c.data for c in m.cells if c.type == "line"][0]
    assert len(lines) == len(field.mesh.boundary_facets())
    names = {k.split(":", 1)[1] for k in m.cell_data if k.startswith("part:")}
    assert names == set(field.mesh.boundaries)
    assert m.cell_data["part:dock"][1].sum() == len(field.mesh.boundaries["dock"])
    assert not [f for f in os.listdir(tmp_path) if f.startswith(".")]  # no temporary left


def test_failed_write_keeps_old_file(field, tmp_path, monkeypatch):
    path = tmp_path / "out.vtu"
    path.write_text("earlier result")

    def broken(filename, mesh, *a, **k):
        with open(filename, "w") as f:
            f.write("<VTKFile half")
        raise OSError("disk full")

    monkeypatch.setattr(meshio, "write", broken)
    with pytest.raises(fn.FemnavError, match="disk full"):
        field.save(path)
    assert path.read_text() == "earlier result"
    assert os.listdir(tmp_path) == ["out.vtu"]


def test_demo_command(tmp_path):
    r = subprocess.run([sys.executable, "-m", "femnav.cli", "demo", "--h", "0.3"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "demo.vtu").stat().st_size > 1000
    assert (tmp_path / "demo.png").read_bytes()[:4] == b"\x89PNG"
    assert "triangles" in r.stdout and "seconds" in r.stdout
    m = meshio.read(tmp_path / "demo.vtu")
    assert np.all(np.isfinite(m.point_data["V"]))


def test_solve_command(tmp_path):
    out = tmp_path / "c.vtu"
    code = main(["solve", str(ROOT / "examples" / "corridor.toml"), "-o", str(out),
                 "--plot", str(tmp_path / "c.png"), "--h", "0.4"])
    assert code == 0
    assert out.exists() and (tmp_path / "c.png").exists()


def test_scene_matches_builtin_demo_world():
    scene = fn.load_scene(ROOT / "examples" / "corridor.toml")
    w, b = scene.problem.world, fn.corridor_world(1.5)
    assert set(w.obstacles) == set(b.obstacles) and set(w.goals) == set(b.goals)
    for name in w.obstacles:
        assert np.isclose((w.obstacles[name].section(0.1) ^ b.obstacles[name].section(0.1)).area(),
                          b.obstacles[name].area(0.1))
    assert np.isclose(w.free_space(0.05).area(), b.free_space(0.05).area())
    assert np.allclose(scene.problem.sigma, 2 * np.eye(2)) and scene.problem.lam == 1.0


def test_bad_scene_exit_code(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('[domain]\nbox = { lower = [0, 0], upper = [1, 1] }\n'
                   '[goals.g]\ndisc = { center = [0.5, 0.5], radius = 0.1 }\n'
                   '[problem]\nlam = 1.0\nsgima = 2.0\n')
    out = tmp_path / "x.vtu"
    assert main(["solve", str(bad), "-o", str(out)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "sgima" in err and "line 7" in err
    assert not out.exists()


def test_readme_python_example_runs(tmp_path, monkeypatch):
    """The README's example matches the real API (run at a coarser h; every block of the
    README and docs/ also runs as is in tests/test_docs_snippets.py)."""
    import re

    text = (ROOT / "README.md").read_text()
    code = re.search(r"## Example\n.*?```python\n(.*?)```", text, re.S).group(1)
    monkeypatch.chdir(tmp_path)
    exec(code.replace("h=0.1", "h=0.5"), {})
    assert (tmp_path / "room.vtu").exists()


def test_docs_scene_example_parses():
    import re

    text = (ROOT / "docs" / "reference" / "scene_files.md").read_text()
    toml = re.search(r"this one shows every feature:\n\n```toml\n(.*?)```", text, re.S).group(1)
    scene = fn.parse_scene(toml, "scene_files.md")
    assert set(scene.problem.world.obstacles) == {"west", "post", "ring"}
    assert scene.goal_h == 0.05 and scene.order == 1


@pytest.mark.parametrize("command", [[], ["demo"], ["solve"], ["compare"], ["sweep"],
                                     ["export"], ["info"]])
def test_help_is_plain_text_with_each_default_once(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main(command + ["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "``" not in out and ":func:" not in out and ":class:" not in out  # no reST markup
    assert "(default: None)" not in out
    flat = " ".join(out.split())
    for line in flat.split(" -"):  # one option's text: its default said at most once
        assert line.count("(default") <= 1, line


def test_mesher_from_the_scene_and_the_command_line(tmp_path, capsys):
    scene = tmp_path / "s.toml"
    base = ('[domain]\nbox = { lower = [0, 0], upper = [4, 4] }\n[goals.g]\n'
            'disc = { center = [3, 3], radius = 0.3 }\n[mesh]\nh = 0.3\n')
    scene.write_text(base + 'mesher = "cdt"\n')
    assert fn.load_scene(scene).mesher == "cdt"
    assert main(["solve", str(scene), "-o", str(tmp_path / "a.npz")]) == 0
    assert fn.load_field(tmp_path / "a.npz").info  # solved and saved
    assert main(["solve", str(scene), "-o", str(tmp_path / "b.npz"), "--mesher", "triangle"]) == 0
    a, b = (fn.load_field(tmp_path / f"{k}.npz") for k in "ab")
    assert a.mesh.nvertices != b.mesh.nvertices or not np.array_equal(a.mesh.p, b.mesh.p)
    scene.write_text(base + 'mesher = "tetgen"\n')
    assert main(["solve", str(scene), "-o", str(tmp_path / "c.npz")]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "line 7" in err and "'tetgen' is not a 2D mesher" in err and "cdt" in err
