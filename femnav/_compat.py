"""The one place where femnav adapts to differences between dependency releases.

manifold3d 4.0 removed ``FillRule``: a non-zero-winding cross-section is
``CrossSection.non_zero(contours)`` there and ``CrossSection(contours,
FillRule.NonZero)`` in 3.x. Every other manifold3d call femnav makes has the
same signature in 3.x and 4.x. pyamg renamed gmres' ``restrt`` to ``restart``
after 5.0. :func:`jit` is femnav's one way of compiling a kernel with numba.

numba's disk cache checks only the source file of the kernel it compiled: a kernel that
calls (and so inlines) a kernel of another module keeps its old machine code when only
that other module changed (an edit, ``git pull`` in a checkout, an upgrade over old
``__pycache__``), and answers with the old arithmetic. :func:`drop_stale_caches` runs
before the first kernel is made: when a source file that makes kernels differs from the
stamp of the last run, every femnav cache file goes (the kernels compile again once).
"""

from __future__ import annotations

__all__ = ["nonzero_section", "gmres_restart_keyword", "jit", "HAVE_NUMBA", "drop_stale_caches"]

import hashlib
import os
from pathlib import Path

try:  # a dependency; without it (an install with --no-deps) kernels run as Python
    import numba
except ImportError:  # pragma: no cover - exercised where numba is missing
    numba = None

HAVE_NUMBA = numba is not None

_STAMP = "femnav-sources.stamp"
_checked = False


def _source_stamp(package: Path) -> str:
    """A digest of the path, size and modification time of every ``.py`` file under
    ``package`` that makes kernels (mentions ``jit``): only those change compiled code."""
    h = hashlib.sha1()
    for f in sorted(package.rglob("*.py")):
        if b"jit" not in f.read_bytes():
            continue
        st = f.stat()
        h.update(f"{f.relative_to(package)}:{st.st_size}:{st.st_mtime_ns};".encode())
    return h.hexdigest()


def drop_stale_caches(package: Path | None = None, cache_root: Path | None = None) -> int:
    """Delete femnav's numba cache files if any source changed since the last check.

    Parameters
    ----------
    package : Path, optional
        The source tree (default: femnav's own).
    cache_root : Path, optional
        Where the caches live: ``NUMBA_CACHE_DIR`` if set, else ``package`` (its
        ``__pycache__`` folders).

    Returns
    -------
    int
        The number of cache files deleted (0 also where nothing is writable).
    """
    package = Path(__file__).resolve().parent if package is None else Path(package)
    if cache_root is None:
        env = os.environ.get("NUMBA_CACHE_DIR")
        cache_root = Path(env) if env else package
    stamp_file = Path(cache_root) / "__pycache__" / _STAMP if cache_root == package \
        else Path(cache_root) / _STAMP
    try:
        now = _source_stamp(package)
        if stamp_file.is_file() and stamp_file.read_text() == now:
            return 0
        gone = 0
        mine = cache_root == package  # else NUMBA_CACHE_DIR mirrors every package's tree
        for pattern in ("*.nbi", "*.nbc"):
            for f in Path(cache_root).rglob(pattern):
                if mine or package.name in f.relative_to(cache_root).parts:
                    f.unlink(missing_ok=True)
                    gone += 1
        stamp_file.parent.mkdir(parents=True, exist_ok=True)
        stamp_file.write_text(now)
        return gone
    except OSError:  # a read-only install: numba then compiles per session anyway
        return 0


def jit(f):
    """``numba.njit(f)``: cached on disk, ``nogil``, numpy's error model (1/0 = inf).

    Without numba, ``f`` itself (correct, but slow: the callers that have a
    vectorised path check :data:`HAVE_NUMBA`). Where the package directory is not
    writable the kernel is compiled in every session instead of cached.
    """
    global _checked
    if numba is None:
        return f
    if not _checked:
        _checked = True
        drop_stale_caches()
    try:
        return numba.njit(cache=True, nogil=True, error_model="numpy")(f)
    except RuntimeError:  # no writable cache directory
        return numba.njit(nogil=True, error_model="numpy")(f)


def nonzero_section(contours):
    """A ``manifold3d.CrossSection`` filled by the non-zero winding rule.

    Parameters
    ----------
    contours : list of (M, 2) float
        Closed polygonal contours (either orientation).
    """
    import manifold3d as m3d

    cs = m3d.CrossSection
    if hasattr(cs, "non_zero"):  # manifold3d >= 4
        return cs.non_zero(contours)
    return cs(contours, m3d.FillRule.NonZero)  # manifold3d 3.x


def gmres_restart_keyword() -> str:
    """The name of ``pyamg.krylov.gmres``'s restart argument: ``restart`` or (pyamg 5.0)
    ``restrt``."""
    import inspect

    from pyamg.krylov import gmres

    return "restart" if "restart" in inspect.signature(gmres).parameters else "restrt"
