"""field_api_speed.py for two source trees in one run, beside the pyamg reference (not a
pytest module).

Run from the repository root::

    git archive <old-commit> femnav | tar -x -C /tmp/old
    python tests/benchmarks/field_api_compare.py /tmp/old .

Each tree runs ``field_api_speed.py`` in its own process (``PYTHONPATH`` = the tree,
warm numba caches: run it twice), then the reference (pyamg SA + CG, 5-point
Poisson, 1e6 unknowns, median of 3: tests/benchmarks/reference.py).
"""

import os
import pathlib
import subprocess
import sys

HERE = pathlib.Path(__file__).resolve().parent


def main(argv=None):
    trees = (argv or sys.argv[1:]) or ["."]
    for tree in trees:
        env = dict(os.environ, PYTHONPATH=str(pathlib.Path(tree).resolve()))
        print(f"== {tree}", flush=True)
        subprocess.run([sys.executable, str(HERE / "field_api_speed.py")], env=env, check=True,
                       cwd=pathlib.Path(tree).resolve())
    sys.path.insert(0, str(HERE))
    from reference import reference_seconds

    ref = reference_seconds(1e6, repeats=3)
    print(f"== reference: pyamg SA + CG, 5-point Poisson, {ref['unknowns']} unknowns: "
          f"{ref['total']:.2f} s (median of 3; setup {ref['setup']:.2f}, solve {ref['solve']:.2f})")


if __name__ == "__main__":
    main()
