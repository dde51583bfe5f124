"""One validator per kind of input; each raises the exception class its caller names.

Every public function of femnav checks its arguments through these, so the same
bad input gives the same message everywhere. No femnav imports but :mod:`errors`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import GeometryError, ProblemError, positive_number

__all__ = ["MATCHED_NOISE_TOL", "real_array", "finite", "spd", "psd", "points", "positive_number", "count", "seed_sequence",
           "matched_noise_residual", "vector", "real"]


def real(name: str, value: Any, error: type[Exception] = ProblemError) -> float:
    """``float(value)`` for a real number (Python or numpy; not str, bool or complex)."""
    if isinstance(value, (str, bytes, bool, np.bool_, complex, np.complexfloating)) \
            or (isinstance(value, np.ndarray) and value.ndim > 0):
        raise error(f"{name}={value!r} is not a number")
    try:
        return float(value)
    except (TypeError, ValueError, OverflowError):
        raise error(f"{name}={value!r} is not a number") from None


def real_array(value: Any, message: str, error: type[Exception] = ProblemError
               ) -> NDArray[np.float64]:
    """``value`` as a float array of real numbers (no strings, ragged lists, complex or
    objects), else ``error(message)``."""
    try:
        arr = np.asarray(value) if not isinstance(value, (str, bytes)) else None
    except (TypeError, ValueError):  # ragged
        arr = None
    if arr is None or arr.dtype.kind not in "iuf":
        raise error(message)
    return arr.astype(float)


def vector(name: str, value: Any, size: int, error: type[Exception] = ProblemError
           ) -> NDArray[np.float64]:
    """``value`` as a finite real float ``(size,)`` array, else ``error`` naming ``name``."""
    arr = real_array(value, f"{name}={value!r} is not a {size}-vector of real numbers",
                     error).reshape(-1)
    if arr.size != size:
        raise error(f"{name}={value!r} must have {size} entries, got {arr.size}")
    if not np.all(np.isfinite(arr)):  # the whole vector in the message
        raise error(f"{name}={value!r} must be finite")
    return arr


def finite(name: str, value: Any, minimum: float | None = None, strict: bool = False,
           error: type[Exception] = ProblemError) -> float:
    """``float(value)``, finite (and ≥ / > ``minimum``), else ``error`` naming ``name``."""
    v = real(name, value, error)
    if not math.isfinite(v):
        raise error(f"{name}={value!r} must be finite")
    if minimum is not None and (v <= minimum if strict else v < minimum):
        raise error(f"{name}={value!r} must be {'>' if strict else '>='} {minimum}")
    return v


def spd(name: str, value: Any, d: int, semidefinite: bool = False,
        error: type[Exception] = ProblemError) -> NDArray[np.float64]:
    """A symmetric (d, d) matrix from a scalar or matrix: positive definite, or with
    ``semidefinite`` positive semi-definite and nonzero."""
    S = real_array(value, f"{name}={value!r} is not a real number or matrix", error)
    if S.ndim == 0:
        if not math.isfinite(float(S)):
            raise error(f"{name}={value!r} must be finite")
        S = float(S) * np.eye(d)
    if S.shape != (d, d):
        raise error(f"{name} must be a scalar or a ({d}, {d}) matrix, got shape {S.shape}")
    if not np.all(np.isfinite(S)):
        raise error(f"{name}={S.tolist()} must be finite")
    if not np.allclose(S, S.T, rtol=1e-12, atol=1e-14 * max(np.abs(S).max(), 1e-300)):
        raise error(f"{name}={S.tolist()} is not symmetric")
    ev = np.linalg.eigvalsh(S)
    if semidefinite:
        if ev[-1] <= 0 or ev[0] < -1e-12 * ev[-1]:
            raise error(f"{name}={S.tolist()} is not positive semi-definite and nonzero "
                               f"(eigenvalues {ev.tolist()})")
    elif ev[0] <= 0 or ev[-1] <= 0:
        raise error(f"{name}={S.tolist()} is not positive definite "
                           f"(eigenvalues {ev.tolist()})")
    elif ev[0] <= 1e-12 * ev[-1]:
        raise error(f"{name}={S.tolist()} is too ill-conditioned (eigenvalues {ev.tolist()}, "
                    f"ratio {ev[-1] / ev[0]:.3g} > 1e12); rescale the coordinates")
    return S


def psd(name: str, value: Any, d: int, error: type[Exception] = ProblemError
        ) -> NDArray[np.float64]:
    """:func:`spd` accepting a singular (positive semi-definite) matrix ≠ 0."""
    return spd(name, value, d, semidefinite=True, error=error)


def points(x: Any, d: int, name: str = "x", error: type[Exception] = GeometryError
           ) -> tuple[NDArray[np.float64], bool]:
    """``x`` as a float ``(N, d)`` array and whether it was one ``(d,)`` point."""
    try:
        x = np.asarray(x)
    except (TypeError, ValueError):  # ragged
        raise error(f"{name}: expected points of shape (N, {d}) or ({d},), got a ragged "
                    "sequence") from None
    if x.dtype.kind not in "iufb":
        raise error(f"{name}: expected real numbers, got dtype {x.dtype}")
    x = x.astype(float)
    if x.ndim == 1 and x.shape[0] == d:
        return x[None], True
    if x.ndim != 2 or x.shape[1] != d:
        raise error(f"{name}: expected points of shape (N, {d}) or ({d},), got {x.shape}")
    return x, False


def count(name: str, value: Any, minimum: int = 1, error: type[Exception] = ProblemError) -> int:
    """``int(value)`` for a whole number ≥ ``minimum`` (numpy integers too; not bool)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise error(f"{name}={value!r} must be a whole number >= {minimum}")
    if value < minimum:
        raise error(f"{name}={value!r} must be >= {minimum}")
    return int(value)


def seed_sequence(seed: Any, name: str = "seed", error: type[Exception] = ProblemError
                  ) -> np.random.SeedSequence:
    """``np.random.SeedSequence`` from ``None``, a whole number ≥ 0 or a SeedSequence.

    femnav's convention everywhere: ``seed=0`` by default (reproducible), ``None``
    for fresh entropy.
    """
    if seed is None or isinstance(seed, np.random.SeedSequence):
        return np.random.SeedSequence(seed) if seed is None else seed
    return np.random.SeedSequence(count(name, seed, 0, error))


#: relative mismatch ``‖λGR⁻¹Gᵀ − Σ‖_F / ‖Σ‖_F`` above which the matched-noise condition
#: counts as broken (a warning): rounding in a G and R written by hand stays far below
#: (~1e-15), a real mismatch (another noise or control cost) is far above
MATCHED_NOISE_TOL = 1e-6


def matched_noise_residual(G: ArrayLike, R: ArrayLike, lam: float, sigma: ArrayLike) -> float:
    """Relative mismatch ``‖λ G R⁻¹ Gᵀ − Σ‖_F / ‖Σ‖_F`` of the matched-noise condition.

    Parameters
    ----------
    G : (d, m) float
    R : (m, m) float, SPD
    lam : float
    sigma : (d, d) float

    Returns
    -------
    float
        0 when the noise is matched exactly; the one measure every check uses
        (each caller keeps its own threshold and action).
    """
    G = np.asarray(G, float)
    A = lam * G @ np.linalg.solve(np.asarray(R, float), G.T)
    S = np.asarray(sigma, float)
    return float(np.linalg.norm(A - S) / max(np.linalg.norm(S), 1e-300))
