"""``femnav warm``: compile femnav's numba kernels once and write numba's cache.

femnav's kernels are compiled with ``cache=True`` (:func:`femnav._compat.jit`): the
first call on a machine compiles them (about 20 s for ``femnav demo`` on a 2-core
machine) and writes the machine code beside the sources (``__pycache__``, or
``NUMBA_CACHE_DIR``); later processes load it. ``femnav warm`` makes that first call
at install time: the demo's solve on its own mesh size (the same kernels and
signatures as ``femnav demo``), writing its VTU and PNG in a temporary folder, then
the field's queries and closed-loop rollouts, and a small n-D grid solve with its
queries and rollouts. ``femnav info`` reports whether the cache is warm.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["cmd_warm", "cmd_info", "cache_state"]

_STAMP = "femnav_warm.json"


def _package_dir() -> Path:
    return Path(__file__).resolve().parents[1]


def _cache_dirs() -> list[Path]:
    """Where numba keeps femnav's cache: ``NUMBA_CACHE_DIR`` (mirroring the source
    tree), else ``__pycache__`` beside the sources."""
    import os

    root = os.environ.get("NUMBA_CACHE_DIR")
    if root:
        return [Path(root)]
    return [p for p in _package_dir().rglob("__pycache__") if p.is_dir()]


def _stamp_path() -> Path:
    """The record of the last ``femnav warm``: in ``NUMBA_CACHE_DIR`` when set, else in
    the package's ``__pycache__``."""
    import os

    root = os.environ.get("NUMBA_CACHE_DIR")
    return Path(root) / _STAMP if root else _package_dir() / "__pycache__" / _STAMP


def _index_files() -> list[Path]:
    return [f for d in _cache_dirs() for f in d.rglob("*.nbi")]


def cache_state() -> tuple[str, int]:
    """``("warm" | "cold" | "partial", n)``: n cached kernel signatures' index files
    found; warm when ``femnav warm`` ran for this version, its files are all there and
    no source file changed after it (numba recompiles a changed module's kernels)."""
    from .._version import __version__

    files = {f.name for f in _index_files()}
    stamp = _stamp_path()
    try:
        rec = json.loads(stamp.read_text())
    except (OSError, ValueError):
        return ("cold" if not files else "partial"), len(files)
    newest = max((f.stat().st_mtime for f in _package_dir().rglob("*.py")), default=0.0)
    if (rec.get("version") == __version__ and set(rec.get("index", ())) <= files
            and newest <= stamp.stat().st_mtime):  # no source changed since (recompiles)
        return "warm", len(files)
    return ("cold" if not files else "partial"), len(files)


def cmd_info(args) -> int:
    """``femnav info``: the versions and licences, then the state of the kernel cache."""
    from ._commands import cmd_info as versions

    code = versions(args)
    state, n = cache_state()
    note = {"warm": "the first solve loads the compiled kernels",
            "partial": "some kernels compile on first use; run `femnav warm`",
            "cold": "the first solve compiles its kernels (~20 s); run `femnav warm`"}[state]
    print(f"kernel cache: {state} ({n} cached signatures; {note})")
    return code


def _work(tmp: Path, out) -> None:
    import numpy as np

    from ..facade import solve
    from ..geometry import CORRIDOR_PARAMETERS, ImplicitWorld, corridor_world
    from ..problem import NavigationProblem
    from ._commands import _solve_and_write

    problem = NavigationProblem(corridor_world(1.5), **CORRIDOR_PARAMETERS)
    field = _solve_and_write(problem, 0.1, 1, None, tmp / "warm.vtu", tmp / "warm.png",
                             "femnav warm", mesher=None)
    X = np.random.default_rng(0).uniform(0, 10, (200, 2))
    field.value_and_gradient(X)
    field.value(X)
    field.control(X)
    field.control(X[0])
    field.value(X[0])
    field.simulate(np.array([1.0, 1.0]), n_paths=4, max_steps=20)
    world = ImplicitWorld(bounds=[(-1, 1)] * 3,
                          obstacles={"ball": lambda P: np.linalg.norm(P, axis=1) - 0.3},
                          goals={"goal": lambda P: np.linalg.norm(P - 0.6, axis=1) - 0.2})
    grid = solve(NavigationProblem(world, sigma=0.5, lam=0.5,
                                   costs={"goal": 0.0, "ball": 6.0, "wall": 6.0}), 0.25)
    Y = np.random.default_rng(0).uniform(-1, 1, (200, 3))
    grid.value_and_gradient(Y)
    grid.value(Y)
    grid.simulate(np.array([-0.6, -0.6, 0.0]), n_paths=4, max_steps=20)
    print("  warmed    the demo's solve, VTU and PNG; mesh-field queries and rollouts; "
          "a 3D grid field's solve, queries and rollouts", file=out)


def cmd_warm(args) -> int:
    """Run :func:`_work` and record the cache's index files (the stamp ``femnav info``
    reads)."""
    from .._compat import HAVE_NUMBA
    from .._version import __version__

    out = sys.stdout
    if not HAVE_NUMBA:
        print("femnav warm: numba is not installed; nothing to compile", file=out)
        return 0
    before = len(_index_files())
    t0 = time.perf_counter()
    print("femnav warm: compiling femnav's kernels into numba's cache (once per install)",
          file=out)
    with tempfile.TemporaryDirectory(prefix="femnav-warm-") as tmp:
        _work(Path(tmp), out)
    files = sorted({f.name for f in _index_files()})
    stamp = _stamp_path()
    try:
        stamp.parent.mkdir(parents=True, exist_ok=True)
        stamp.write_text(json.dumps({"version": __version__, "index": files}))
    except OSError as exc:  # a read-only install: numba compiles in each session
        print(f"  note      could not record the cache ({exc}); numba may not be able to "
              "write it either (a read-only install compiles in every session)", file=out)
    dirs = _cache_dirs()
    where = dirs[0] if len(dirs) == 1 else _package_dir()
    print(f"  cache     {len(files)} kernel index files ({len(files) - before} new) under "
          f"{where}; {time.perf_counter() - t0:.1f} s", file=out)
    return 0
