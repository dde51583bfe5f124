"""The command line's global options (``--progress``, ``--no-progress``, ``--verbose``) are
accepted before and after the subcommand, with the same meaning."""

from __future__ import annotations

from pathlib import Path

import pytest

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
