"""The command line under hostile conditions: bad outputs before any work, signals, huge scenes."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import femnav as fn
from femnav.cli import EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_TERMINATED, main

SCENE = Path(__file__).resolve().parents[1] / "examples" / "corridor.toml"


@pytest.mark.parametrize("argv, message", [
    (["-o", "{tmp}"], "existing directory"),
    (["-o", "{tmp}/out.msh"], "unknown file ending"),
    (["-o", "{tmp}/missing/out.vtu"], "does not exist"),
    (["-o", "/proc/out.vtu"], "cannot write"),
    (["-o", "{tmp}/out.vtu", "--plot", "{tmp}/fig.bmpx"], "unknown file ending"),
    (["-o", "{tmp}/out.vtu", "--plot", "{tmp}/missing/fig.png"], "does not exist"),
])
def test_outputs_checked_before_any_work(tmp_path, capsys, monkeypatch, argv, message):
    import femnav.facade as pde

    def no_solve(*a, **k):  # the check must come first: solving would be a failure here
        raise AssertionError("solved before checking the outputs")

    monkeypatch.setattr(pde, "solve", no_solve)
    args = ["solve", str(SCENE)] + [a.format(tmp=tmp_path) for a in argv]
    assert main(args) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not any(p.name.startswith(".") for p in tmp_path.iterdir())


def test_scene_limits(tmp_path):
    big = tmp_path / "big.toml"
    big.write_text("[domain]\nbox = { lower = [0, 0], upper = [1, 1] }\n" + "#" * (2 << 20))
    with pytest.raises(fn.SceneError, match="larger than"):
        fn.load_scene(big)
    with pytest.raises(fn.SceneError, match="not a regular file"):
        fn.load_scene("/dev/zero")
    with pytest.raises(fn.SceneError, match="not a regular file"):
        fn.load_scene(tmp_path)
    with pytest.raises(fn.SceneError, match="must be a file name"):
        fn.load_scene(None)
    deep = "{ disc = { center = [0.5, 0.5], radius = 0.1 } }"
    for _ in range(200):
        deep = f"{{ union = [ {deep}, {{ disc = {{ center = [0.2, 0.2], radius = 0.05 }} }} ] }}"
    text = f"[domain]\nbox = {{ lower = [0, 0], upper = [1, 1] }}\n[obstacles]\nx = {deep}\n"
    with pytest.raises(fn.SceneError, match="nest too deep"):
        fn.parse_scene(text)  # deeper than TOML's own parser recurses
    shallow = "{ disc = { center = [0.5, 0.5], radius = 0.1 } }"
    for _ in range(40):
        shallow = (f"{{ union = [ {shallow}, "
                   "{ disc = { center = [0.2, 0.2], radius = 0.05 } } ] }")
    text = f"[domain]\nbox = {{ lower = [0, 0], upper = [1, 1] }}\n[obstacles]\nx = {shallow}\n"
    with pytest.raises(fn.SceneError, match="nest more than"):
        fn.parse_scene(text)


def test_scene_errors_name_the_right_key_and_line():
    text = """[domain]
box = { lower = [0, 0], upper = [10, 10] }

[obstacles.a]
disc = { center = [2, 2], radius = 1 }

[obstacles.b]
disc = { center = [5, 5], radius = 1 }
translate = [1, "x"]

[obstacles.c]
disc = { center = [true, false], radius = 1 }

[obstacles.d]
disc = { center = [7, 7] }

[goals.g]
disc = { center = [9, 9], radius = 0.3 }
"""
    def err(t):
        with pytest.raises(fn.SceneError) as e:
            fn.parse_scene(t)
        return str(e.value)

    msg = err(text)
    assert "line 9" in msg and "obstacles.b.translate" in msg, msg
    fixed = text.replace('translate = [1, "x"]', "translate = [1, 0]")
    msg = err(fixed)
    assert "line 12" in msg and "boolean" in msg, msg
    fixed = fixed.replace("center = [true, false]", "center = [1, 8]")
    msg = err(fixed)
    assert "line 15" in msg and "obstacles.d.disc" in msg and "radius" in msg, msg


def _wait_for(proc, pattern, timeout=60):
    t0 = time.time()
    seen = ""
    while time.time() - t0 < timeout:
        line = proc.stdout.readline()
        seen += line
        if pattern in line:
            return seen
    raise AssertionError(f"no {pattern!r} in {seen!r}")


@pytest.mark.parametrize("sig, code, word", [(signal.SIGINT, EXIT_INTERRUPTED, "interrupted"),
                                              (signal.SIGTERM, EXIT_TERMINATED, "terminated")])
def test_signals_one_line_and_no_temporary_files(tmp_path, sig, code, word):
    """A signal during a long solve: one line on stderr, the shell's exit code, no temp files."""
    # a background job of a non-interactive shell (e.g. a CI step run with `&`) starts with
    # SIGINT ignored, and Python then installs no KeyboardInterrupt handler: restore the
    # default disposition in the child, as an interactive shell would
    proc = subprocess.Popen([sys.executable, "-m", "femnav", "demo", "--out", str(tmp_path),
                             "--h", "0.012"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env={**os.environ, "MPLBACKEND": "Agg"},
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        _wait_for(proc, "femnav demo")
        time.sleep(1.0)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == code, (proc.returncode, err)
    lines = err.strip().splitlines()
    assert lines == [f"femnav: {word}"], err
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_start_points_may_begin_with_a_minus_sign():
    """``--starts -7,0;-2,6`` (no '=') is read as the value, not as an option."""
    from femnav.cli._main import _attach_negative_values, build_parser

    for argv, want in ((["--starts", "-7,0;-2,6"], "-7,0;-2,6"),
                       (["--starts=-7,0;-2,6"], "-7,0;-2,6"),
                       (["--starts", "-.5,1", "--paths", "20"], "-.5,1")):
        args = build_parser().parse_args(_attach_negative_values(
            ["compare", "s.toml", "-o", "t.md", *argv]))
        assert args.starts == want
    # other options are untouched: a bad one is still an error
    with pytest.raises(SystemExit):
        build_parser().parse_args(_attach_negative_values(["compare", "s.toml", "-o", "t.md",
                                                           "-7"]))
