"""Regenerate the tracked gallery ``examples/figures/`` on purpose (never as a side effect).

Run:  python examples/make_gallery.py [--only ex05 demo compare ...] [--out examples/figures]

Runs ``femnav demo``, every ``examples/ex*.py`` (full size, not the tests' coarse
mode) with ``--figures OUT``, and ``femnav compare`` on the corridor, sphere and star
scenes, each in its own process; prints the seconds each took. Look at every figure
before committing it.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
COMPARE = {  # figure name: (scene, starts)
    "compare_corridor.png": ("corridor.toml", "1,1;5,2;1,8"),
    "compare_sphere.png": ("spheres.toml", "-3.5,0;0,-3.5"),
    "compare_star.png": ("stars.toml", "-7,0;-2,6"),
}


def _run(cmd, cwd):
    t0 = time.perf_counter()
    print("$", " ".join(map(str, cmd)), flush=True)
    subprocess.run(cmd, cwd=cwd, check=True)
    print(f"  {time.perf_counter() - t0:.1f} s", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(HERE / "figures"))
    ap.add_argument("--only", nargs="*", default=None,
                    help="names to run: demo, compare, or example prefixes such as ex05")
    args = ap.parse_args(argv)
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)

    def wanted(name):
        return args.only is None or any(name.startswith(k) for k in args.only)

    femnav = [sys.executable, "-m", "femnav"]
    with tempfile.TemporaryDirectory() as tmp:
        if wanted("demo"):
            _run(femnav + ["demo", "--out", tmp], tmp)
            shutil.copy(Path(tmp) / "demo.png", out / "demo.png")
        for script in sorted(HERE.glob("ex*.py")):
            if wanted(script.stem):
                _run([sys.executable, str(script), "--figures", str(out)], tmp)
        if wanted("compare"):
            for png, (scene, starts) in COMPARE.items():
                _run(femnav + ["compare", str(HERE / scene), "-o", str(Path(tmp) / "t.md"),
                               "--plot", str(out / png), f"--starts={starts}",
                               "--paths", "100"], tmp)


if __name__ == "__main__":
    main()
