"""The command line's global options (``--progress``, ``--no-progress``, ``--verbose``) are
accepted before and after the subcommand, with the same meaning."""

from __future__ import annotations

from pathlib import Path

import pytest

import femnav as fn
from femnav.cli import main
from femnav.cli._main import build_parser

SCENE = Path(__file__).resolve().parents[1] / "examples" / "corridor.toml"


@pytest.mark.parametrize("argv, progress, verbose", [
    (["solve", "s.toml", "-o", "o.vtu"], None, False),
    (["--progress", "solve", "s.toml", "-o", "o.vtu"], True, False),
    (["solve", "s.toml", "-o", "o.vtu", "--progress"], True, False),
    (["solve", "s.toml", "--no-progress", "-o", "o.vtu"], False, False),
    (["--no-progress", "solve", "s.toml", "-o", "o.vtu"], False, False),
    (["--verbose", "solve", "s.toml", "-o", "o.vtu"], None, True),
    (["solve", "s.toml", "-o", "o.vtu", "--verbose"], None, True),
    (["--progress", "demo"], True, False),
    (["demo", "--no-progress", "--verbose"], False, True),
    (["info", "--progress"], True, False),
])
def test_global_options_before_and_after_the_subcommand(argv, progress, verbose):
    args = build_parser().parse_args(argv)
    assert args.progress is progress
    assert args.verbose is verbose


def test_an_option_before_the_subcommand_is_not_reset_by_the_subparser():
    args = build_parser().parse_args(["--progress", "--verbose", "info"])
    assert args.progress is True and args.verbose is True


@pytest.mark.parametrize("where", ["after", "before"])
def test_solve_with_progress_after_the_scene_shows_the_stages(tmp_path, capsys, where):
    opt = ["--progress"]
    core = ["solve", str(SCENE), "-o", str(tmp_path / "out.vtu"), "--h", "0.4"]
    assert main(core + opt if where == "after" else opt + core) == 0
    err = capsys.readouterr().err
    assert "solve: mesh" in err and "solve: linear solves" in err
    assert (tmp_path / "out.vtu").exists()


def test_no_progress_after_the_scene_hides_the_stages(tmp_path, capsys):
    assert main(["solve", str(SCENE), "-o", str(tmp_path / "out.vtu"), "--h", "0.4",
                 "--no-progress"]) == 0
    assert "solve: mesh" not in capsys.readouterr().err


def test_seed_below_zero_is_bad_input_not_an_internal_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:  # argparse's own exit for a bad argument
        main(["compare", str(SCENE), "-o", str(tmp_path / "c.md"), "--seed", "-1"])
    assert info.value.code == 2
    assert "--seed: -1 must be >= 0" in capsys.readouterr().err


def test_monotone_option_and_one_line_warnings(tmp_path, capsys):
    """A 3D scene: the M-matrix warning comes once, on one line, and --monotone on
    enforces the maximum principle (no warning at all)."""
    room = SCENE.parents[1] / "meshes" / "room.toml"
    out = str(tmp_path / "r.vtu")
    assert main(["solve", str(room), "-o", out, "--no-progress"]) == 0
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if "warning" in ln]
    assert len(lines) <= 1 and all(ln.startswith("femnav: warning: ") for ln in lines), err
    assert "warnings.warn" not in err and ".py:" not in err
    assert main(["solve", str(room), "-o", out, "--no-progress", "--monotone", "on"]) == 0
    assert "warning" not in capsys.readouterr().err


def test_export_of_a_cspace_field(tmp_path, capsys):
    from gripper import gripper_problem

    f = fn.solve(gripper_problem(1.0), 0.4, n_theta=8)
    f.save(tmp_path / "cs.npz")
    assert main(["export", str(tmp_path / "cs.npz"), "-o", str(tmp_path / "g.npz"),
                 "--grid", "0.6"]) == 0
    import numpy as np

    g = np.load(tmp_path / "g.npz")
    assert g["V"].ndim == 3 and np.isfinite(g["V"]).any()
    assert main(["export", str(tmp_path / "cs.npz"), "--costmap", str(tmp_path / "c.yaml"),
                 "--grid", "0.6"]) == 2
    assert "2D" in capsys.readouterr().err
