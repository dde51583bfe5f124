"""First ``femnav demo`` against the second, on a copy of the sources without numba's cache
(not a pytest module).

Run from the repository root::

    python tests/benchmarks/first_use.py            # a copy of femnav/ in a temp dir
    python tests/benchmarks/first_use.py --venv     # a fresh venv (pip install ., needs PyPI)
    python tests/benchmarks/first_use.py --warm     # ``femnav warm`` first, then the demos

Each ``femnav demo`` runs in its own process with numba's compile events recorded
(``numba.core.event``): the wall and CPU seconds of the first and second run, their
ratio (the goal: ≤ 2), and the kernels whose compilation took longest (inclusive
times: a kernel's time holds the kernels it calls). numba writes its cache next to
the sources (``__pycache__``), so the second run loads what the first compiled; an
editable install beside an already-compiled tree hides the first-use wait.
"""

import argparse
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[2]

RUNNER = r'''
import json, resource, sys, time
from numba.core import event as ev
rec, t0 = [], {}
class L(ev.Listener):
    def on_start(self, e):
        t0[id(e.data["dispatcher"]), str(e.data["args"])] = time.perf_counter()
    def on_end(self, e):
        d = e.data["dispatcher"].py_func
        key = id(e.data["dispatcher"]), str(e.data["args"])
        rec.append((time.perf_counter() - t0.pop(key, time.perf_counter()),
                    f"{d.__module__}.{d.__qualname__}"))
ev.register("numba:compile", L())
w0, c0 = time.perf_counter(), time.process_time()
from femnav.cli._main import main
code = main(["demo", "--out", sys.argv[1]] if sys.argv[3] == "demo" else ["warm"])
out = {"wall": time.perf_counter() - w0, "cpu": time.process_time() - c0, "code": code,
       "compiles": sorted(rec, reverse=True)}
json.dump(out, open(sys.argv[2], "w"))
'''


def run(python, env, out, tag, command="demo"):
    res = out / f"{tag}.json"
    # cwd outside the repository: ``python -c`` puts the cwd first on sys.path
    subprocess.run([python, "-c", RUNNER + "\nprint(__import__('femnav').__file__)", str(out), str(res),
                    command], env=env, check=True, cwd=out)
    import json
    return json.loads(res.read_text())


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--venv", action="store_true", help="pip install the repository into a fresh venv")
    ap.add_argument("--keep", action="store_true", help="keep the temporary directory")
    ap.add_argument("--warm", action="store_true", help="run `femnav warm` before the first demo")
    a = ap.parse_args(argv)
    tmp = pathlib.Path(tempfile.mkdtemp(prefix="femnav-first-use-"))
    env = dict(os.environ)
    env.pop("NUMBA_CACHE_DIR", None)
    if a.venv:
        subprocess.run([sys.executable, "-m", "venv", str(tmp / "venv")], check=True)
        python = str(tmp / "venv" / "bin" / "python")
        subprocess.run([python, "-m", "pip", "install", "-q", str(ROOT)], check=True)
        env.pop("PYTHONPATH", None)
    else:
        shutil.copytree(ROOT / "femnav", tmp / "src" / "femnav",
                        ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
        python, env["PYTHONPATH"] = sys.executable, str(tmp / "src")
    out = tmp / "out"
    out.mkdir()
    if a.warm:
        w = run(python, env, out, "warm", "warm")
        print(f"femnav warm: wall {w['wall']:6.1f} s, cpu {w['cpu']:6.1f} s "
              f"({len(w['compiles'])} compiled signatures)")
    first = run(python, env, out, "first")
    second = run(python, env, out, "second")
    femnav_only = [(t, n) for t, n in first["compiles"] if n.startswith("femnav.")]
    print(f"first  demo: wall {first['wall']:6.1f} s, cpu {first['cpu']:6.1f} s "
          f"({len(first['compiles'])} compiled signatures)")
    print(f"second demo: wall {second['wall']:6.1f} s, cpu {second['cpu']:6.1f} s "
          f"({len(second['compiles'])} compiled signatures)")
    print(f"ratio first / second: wall {first['wall'] / second['wall']:.2f}, "
          f"cpu {first['cpu'] / second['cpu']:.2f}   (goal ≤ 2)")
    print(f"slowest femnav kernels of the first run ({len(femnav_only)} signatures; "
          "inclusive: a kernel's time holds the kernels it calls):")
    for t, name in femnav_only[:15]:
        print(f"  {t:6.2f} s  {name}")
    if a.keep:
        print(f"kept {tmp}")
    else:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
