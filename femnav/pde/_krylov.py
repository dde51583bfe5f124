"""Preconditioned Krylov solves that stop early on breakdown, and the chain of fall-backs.

:func:`guarded_krylov` runs pyamg's BiCGStab or GMRES and stops as soon as the
residual is not finite (BiCGStab's ``ρ/ρ_old`` breakdown), has stagnated (no
halving over :data:`STALL_WINDOW` iterations), or the time budget is spent —
instead of iterating on NaN. :func:`krylov_chain` tries preconditioner/method
pairs in turn, each refined on the true residual, and keeps the best iterate.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import numpy as np

__all__ = ["guarded_krylov", "krylov_chain", "STALL_WINDOW", "GMRES_RESTART"]

STALL_WINDOW = 40  # iterations without halving the best residual count as stagnation
GMRES_RESTART = 40


class _Stop(Exception):
    def __init__(self, status):
        super().__init__(status)
        self.status = status




def guarded_krylov(A, b: np.ndarray, M, *, method: str = "bicgstab", tol: float = 1e-10,
                   maxiter: int = 500, x0: np.ndarray | None = None,
                   deadline: float | None = None) -> tuple[np.ndarray, list, str]:
    """One preconditioned Krylov solve with breakdown, stagnation and time checks.

    Parameters
    ----------
    A : (n, n) sparse
    b : (n,) float
    M : LinearOperator or None
        Preconditioner.
    method : {"bicgstab", "gmres"}
    tol : float
        Relative (recursive) residual at which the method stops.
    maxiter : int
    x0 : (n,) float, optional
    deadline : float, optional
        ``time.perf_counter()`` value past which the solve stops ("timeout").

    Returns
    -------
    x : (n,) float
        The iterate with the smallest recorded residual (finite).
    residuals : list of float
    status : {"converged", "nan", "stagnated", "maxiter", "timeout"}
    """
    from pyamg.krylov import bicgstab, gmres

    from .._compat import gmres_restart_keyword

    res: list = []
    best = {"r": np.inf, "x": np.zeros_like(b) if x0 is None else x0.copy()}

    def watch(xk):
        r = res[-1] if res else np.inf
        if not np.isfinite(r) or not np.all(np.isfinite(xk)):
            raise _Stop("nan")
        if r < best["r"]:
            best["r"], best["x"] = r, np.array(xk, copy=True)
        k = len(res)
        if k > STALL_WINDOW and min(res[-STALL_WINDOW:]) > 0.5 * min(res[:-STALL_WINDOW]):
            raise _Stop("stagnated")
        if deadline is not None and time.perf_counter() > deadline:
            raise _Stop("timeout")

    status = "converged"
    with np.errstate(all="ignore"):
        try:
            if method == "gmres":
                x, flag = gmres(A, b, x0=x0, tol=tol, **{gmres_restart_keyword(): GMRES_RESTART},
                                maxiter=max(1, maxiter // GMRES_RESTART), M=M, callback=watch,
                                residuals=res)
            else:
                x, flag = bicgstab(A, b, x0=x0, tol=tol, maxiter=maxiter, M=M, callback=watch,
                                   residuals=res)
            if flag != 0:
                status = "maxiter" if flag > 0 else "nan"
            if not np.all(np.isfinite(x)):
                status = "nan"
            else:
                best["x"] = x
        except _Stop as stop:
            status = stop.status
        except (ValueError, ZeroDivisionError, np.linalg.LinAlgError):
            status = "nan"  # NaN inside the method's own small dense algebra (GMRES)
    if not np.all(np.isfinite(best["x"])):
        best["x"] = np.zeros_like(b) if x0 is None else x0.copy()
    return best["x"], res, status


def krylov_chain(A, b: np.ndarray, attempts: Sequence[tuple[str, Callable, str]], *,
                 tol: float, maxiter: int, accept: float, budget: float = 300.0,
                 refinements: int = 4) -> tuple[np.ndarray, dict]:
    """Try ``(name, make_preconditioner, method)`` in turn until the true residual ≤ ``accept``.

    Each attempt builds its preconditioner (``make_preconditioner() ->
    (LinearOperator, levels)``), solves with :func:`guarded_krylov` and refines
    up to ``refinements`` times on the true residual ``b − A x`` (BiCGStab stops
    on its recursive one). An attempt that breaks down or stagnates hands its
    best iterate to the next one.

    Parameters
    ----------
    A : (n, n) sparse
    b : (n,) float
    attempts : sequence of (str, callable, str)
    tol, accept : float
        Krylov tolerance; true relative residual accepted as converged.
    maxiter : int
        Per Krylov solve.
    budget : float
        Seconds for the whole chain; an attempt still running then stops.

    Returns
    -------
    x : (n,) float
        The best iterate found.
    info : dict
        ``method``, ``iterations`` (all attempts), ``residual`` (true, relative),
        ``levels``, ``attempts`` (list of ``"name-method: status (k it, s)"``),
        ``converged`` (bool).
    """
    nb = max(float(np.linalg.norm(b)), 1e-300)
    deadline = time.perf_counter() + budget
    x, best_rel, total, log, levels, method = np.zeros_like(b), 1.0, 0, [], 0, ""
    for name, make, kind in attempts:
        if time.perf_counter() > deadline:
            log.append(f"{name}-{kind}: skipped (time budget {budget:g} s spent)")
            continue
        t0 = time.perf_counter()
        try:
            M, lev = make()
        except (ValueError, RuntimeError, MemoryError, np.linalg.LinAlgError) as exc:
            log.append(f"{name}: setup failed ({exc})")
            continue
        xa, its, status = x.copy(), 0, "converged"
        for _ in range(refinements + 1):
            r = b - A @ xa
            nr = float(np.linalg.norm(r))
            if nr <= accept * nb:
                break
            dx, res, status = guarded_krylov(A, r, M, method=kind,
                                             tol=min(0.1, tol * nb / nr), maxiter=maxiter,
                                             deadline=deadline)
            its += max(len(res) - 1, 0)
            xn = xa + dx
            if np.linalg.norm(b - A @ xn) < nr:
                xa = xn
            if status != "converged":
                break
        rel = float(np.linalg.norm(b - A @ xa) / nb)
        total += its
        log.append(f"{name}-{kind}: {status}, residual {rel:.1e} ({its} it, "
                   f"{time.perf_counter() - t0:.1f} s)")
        if rel < best_rel:
            x, best_rel, levels, method = xa, rel, lev, f"{name}-{kind} (scaled)"
        if best_rel <= accept:
            break
    return x, {"method": method or "none", "iterations": total, "residual": best_rel,
               "levels": levels, "attempts": log, "converged": best_rel <= accept}
