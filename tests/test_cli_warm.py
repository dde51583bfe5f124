"""``femnav warm``: after it, a fresh process's ``femnav demo`` compiles nothing (it loads
numba's cache), and ``femnav info`` reports the cache cold before and warm after.

Run on a copy of the package without ``__pycache__`` (numba's cache lives beside the
sources), in child processes, with numba's compile events counted in the demo's."""

import os
import pathlib
import shutil
import subprocess
import sys

import pytest

from femnav.cli import main

ROOT = pathlib.Path(__file__).resolve().parents[1]

DEMO = r'''
import sys
from numba.core import event as ev
n = []
class L(ev.Listener):
    def on_start(self, e):
        pass
    def on_end(self, e):
        n.append(e.data["dispatcher"].py_func.__qualname__)
ev.register("numba:compile", L())
from femnav.cli._main import main
code = main(["demo", "--out", sys.argv[1]])
print("COMPILED", len(n), sorted(set(n))[:10])
sys.exit(code)
'''


def _run(env, *args, cwd):
    return subprocess.run([sys.executable, *args], env=env, cwd=cwd, capture_output=True,
                          text=True, timeout=900)


def test_warm_help_is_plain(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["warm", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "numba" in out and "``" not in out


def test_warm_then_demo_compiles_nothing(tmp_path):
    src = tmp_path / "src"
    shutil.copytree(ROOT / "femnav", src / "femnav",
                    ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
    env = dict(os.environ, PYTHONPATH=str(src))
    env.pop("NUMBA_CACHE_DIR", None)
    out = tmp_path / "out"
    out.mkdir()
    info = _run(env, "-m", "femnav", "info", cwd=out)
    assert info.returncode == 0, info.stderr
    assert "kernel cache: cold" in info.stdout, info.stdout
    warm = _run(env, "-m", "femnav", "warm", cwd=out)
    assert warm.returncode == 0, warm.stderr
    assert "kernel index files" in warm.stdout, warm.stdout
    info = _run(env, "-m", "femnav", "info", cwd=out)
    assert "kernel cache: warm" in info.stdout, info.stdout
    demo = _run(env, "-c", DEMO, str(out), cwd=out)
    assert demo.returncode == 0, demo.stderr
    line = [s for s in demo.stdout.splitlines() if s.startswith("COMPILED")][0]
    assert line.split()[1] == "0", line  # every kernel of the demo came from the cache
