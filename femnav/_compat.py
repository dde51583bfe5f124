"""The one place where femnav adapts to differences between dependency releases.

manifold3d 4.0 removed ``FillRule``: a non-zero-winding cross-section is
``CrossSection.non_zero(contours)`` there and ``CrossSection(contours,
FillRule.NonZero)`` in 3.x. Every other manifold3d call femnav makes has the
same signature in 3.x and 4.x. pyamg renamed gmres' ``restrt`` to ``restart``
after 5.0. :func:`jit` is femnav's one way of compiling a kernel with numba.
"""

from __future__ import annotations

__all__ = ["nonzero_section", "gmres_restart_keyword", "jit", "HAVE_NUMBA"]

try:  # a dependency; without it (an install with --no-deps) kernels run as Python
    import numba
except ImportError:  # pragma: no cover - exercised where numba is missing
    numba = None

HAVE_NUMBA = numba is not None


def jit(f):
    """``numba.njit(f)``: cached on disk, ``nogil``, numpy's error model (1/0 = inf).

    Without numba, ``f`` itself (correct, but slow: the callers that have a
    vectorised path check :data:`HAVE_NUMBA`). Where the package directory is not
    writable the kernel is compiled in every session instead of cached.
    """
    if numba is None:
        return f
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
