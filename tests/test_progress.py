"""Progress bars on stderr and stage times on the ``femnav`` logger."""

import logging
import subprocess
import sys

import numpy as np

import femnav as fn

WORLD = fn.World(fn.box((0, 0), (4, 4)), goals={"g": fn.disc((3, 3), 0.3)})


def test_progress_on_stderr_and_off_by_default(capsys):
    field = fn.solve(fn.NavigationProblem(WORLD), h=0.3)
    field.simulate((1, 1), n_paths=20, seed=0)
    assert "femnav" not in capsys.readouterr().err  # off by default in Python
    with fn.progress():
        field.simulate((1, 1), n_paths=20, seed=0)
    err = capsys.readouterr().err
    assert "femnav rollouts" in err and "path" in err


def test_stage_times_on_the_femnav_logger(caplog):
    field = fn.solve(fn.NavigationProblem(WORLD), h=0.3)
    with caplog.at_level(logging.INFO, logger="femnav"):
        field.simulate((1, 1), n_paths=5, seed=0)
    rec = [r for r in caplog.records if r.name == "femnav" and r.getMessage().startswith("rollouts")]
    assert rec and rec[0].levelno == logging.INFO
    seconds = float(rec[0].getMessage().split(":")[1].split()[0])
    assert np.isfinite(seconds) and seconds >= 0


def test_cli_forced_progress(tmp_path):
    """--progress shows stage lines on a captured (non-terminal) stderr; the default
    there is no progress output."""
    run = [sys.executable, "-m", "femnav"]
    out = subprocess.run(run + ["--progress", "demo", "--out", str(tmp_path), "--h", "0.3"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "femnav " in out.stderr and " s" in out.stderr
    quiet = subprocess.run(run + ["demo", "--out", str(tmp_path), "--h", "0.3"],
                           capture_output=True, text=True, timeout=300)
    assert quiet.returncode == 0 and "femnav solve: mesh" not in quiet.stderr
