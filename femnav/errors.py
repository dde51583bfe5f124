"""The femnav exception family.

Every error femnav raises on purpose derives from :class:`FemnavError`; its
message names the offending field, the value received and what is accepted.
"""

import warnings
from typing import Any

__all__ = [
    "FemnavDeprecationWarning",
    "warn_deprecated",
    "install_hint",
    "FemnavError",
    "GeometryError",
    "MeshError",
    "MeshOptionError",
    "InputError",
    "ProblemError",
    "SolverError",
    "SceneError",
    "FemnavWarning",
    "positive_number",
]


class FemnavError(Exception):
    """Base class of all errors raised by femnav on bad input or failure."""


class InputError(FemnavError, ValueError):
    """Bad input: an argument, a file or a value that femnav cannot take (every bad-input
    error is a ``ValueError``; the narrower classes below say which kind)."""


class GeometryError(InputError):
    """A shape or world is empty, degenerate or inconsistent."""


class MeshError(FemnavError, RuntimeError):
    """The mesher failed or the mesh would exceed its budget."""


class MeshOptionError(MeshError, InputError):
    """A bad argument of a mesher (``h``, ``goal_h``, ``mesher``, a budget): bad input,
    so a ``ValueError``, and a :class:`MeshError` as the mesh functions always raised."""


class ProblemError(InputError):
    """A parameter of a navigation problem is invalid."""


class SolverError(FemnavError, RuntimeError):
    """A linear solve failed, did not converge or lost the solution."""


class SceneError(InputError):
    """A scene file cannot be read or has unknown keys / wrong types."""


class FemnavWarning(UserWarning):
    """Warnings about questionable but solvable input."""


class FemnavDeprecationWarning(DeprecationWarning):
    """A name or keyword that keeps working for one more release; the message names
    its new spelling."""


def warn_deprecated(old: str, new: str, stacklevel: int = 3) -> None:
    """Warn that ``old`` is deprecated in favour of ``new`` (attributed to the caller of
    the function that calls this, by default)."""
    warnings.warn(f"{old} is deprecated and will be removed in femnav 0.4; use {new}",
                  FemnavDeprecationWarning, stacklevel=stacklevel)


def install_hint(extra: str) -> str:
    """How to install femnav's optional ``extra``, in both spellings: from an index
    (``pip install 'femnav[X]'``) and in a checkout of the source (``pip install -e ".[X]"``,
    where the first spelling fails)."""
    return f"pip install 'femnav[{extra}]' (in a checkout of femnav: pip install -e \".[{extra}]\")"


def positive_number(name: str, value: Any, error: type[Exception] = FemnavError) -> float:
    """``float(value)`` if it is a finite number > 0, else raise ``error`` naming ``name``."""
    # strings, booleans and complex numbers are not numbers here (the CLI converts its
    # text arguments with float() first)
    if isinstance(value, (str, bytes, bool, complex)) or type(value).__name__ in (
            "bool_", "complex64", "complex128", "complex256"):
        raise error(f"{name}={value!r} is not a number")
    try:
        v = float(value)
    except (TypeError, ValueError, OverflowError):
        raise error(f"{name}={value!r} is not a number") from None
    if not (v > 0 and v < float("inf")):
        raise error(f"{name}={value!r} must be a finite number > 0")
    return v
