"""Preconditioned Krylov solves that stop early on breakdown, and the chain of fall-backs.

:func:`guarded_krylov` runs pyamg's BiCGStab or GMRES and stops as soon as the
residual is not finite (BiCGStab's ``ρ/ρ_old`` breakdown), has stagnated (no
halving over :data:`STALL_WINDOW` iterations), or the time budget is spent —
instead of iterating on NaN. :func:`krylov_chain` tries preconditioner/method
pairs in turn, each refined on the true residual, and keeps the best iterate; an
attempt whose refinement stops reducing the true residual has reached the
rounding floor of the system, and the chain stops there (the other
preconditioners cannot beat rounding: measured on the α = 100 maze at 418k
unknowns, four attempts in a row ended at 1.2e−8 and cost 59 s).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import numpy as np
import scipy.sparse.linalg as spla

__all__ = ["guarded_krylov", "krylov_chain", "conjugated_solve", "pointwise_cg", "STALL_WINDOW",
           "GMRES_RESTART", "POINTWISE_ERROR"]

STALL_WINDOW = 40  # iterations without halving the best residual count as stagnation
GMRES_RESTART = 40
POINTWISE_ERROR = 1e-5  # pointwise_cg's default relative error bound of every unknown
_TINY = 1e-200  # preconditioned corrections below this are set to 0 (Φ = O(1))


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
                 refinements: int = 4, x0: np.ndarray | None = None,
                 floor: float = 0.0) -> tuple[np.ndarray, dict]:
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
    refinements : int
        Refinements on the true residual per attempt.
    x0 : (n,) float, optional
        Initial iterate (default 0); used only where its residual is below ‖b‖.
    floor : float
        True relative residual at or below which an attempt whose Krylov solve
        converged but whose refinement no longer halves the true residual ends
        the chain (status ``"floor"``): the rounding floor of the system.

    Returns
    -------
    x : (n,) float
        The best iterate found.
    info : dict
        ``method``, ``iterations`` (all attempts), ``residual`` (true, relative),
        ``levels``, ``attempts`` (list of ``"name-method: status (k it, s)"``),
        ``converged`` (bool), ``floor`` (bool: stopped at the rounding floor),
        ``preconditioner`` (the best attempt's, or None).
    """
    nb = max(float(np.linalg.norm(b)), 1e-300)
    deadline = time.perf_counter() + budget
    x, best_rel, total, log, levels, method = np.zeros_like(b), 1.0, 0, [], 0, ""
    if x0 is not None and np.all(np.isfinite(x0)):
        r0 = float(np.linalg.norm(b - A @ x0)) / nb
        if r0 < best_rel:
            x, best_rel = np.array(x0, dtype=float), r0
    best_M, at_floor = None, False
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
        nr = float(np.linalg.norm(b - A @ xa))
        for _ in range(refinements + 1):
            if nr <= accept * nb:
                break
            dx, res, status = guarded_krylov(A, b - A @ xa, M, method=kind,
                                             tol=min(0.1, tol * nb / nr), maxiter=maxiter,
                                             deadline=deadline)
            its += max(len(res) - 1, 0)
            xn = xa + dx
            nn = float(np.linalg.norm(b - A @ xn))
            if nn < nr:
                xa, gain, nr = xn, nn / nr, nn
            else:
                gain = 1.0
            if status != "converged":
                break
            if gain > 0.5 and nr <= floor * nb:
                status = "floor"  # converged, but the true residual no longer falls
                break
        rel = nr / nb
        total += its
        log.append(f"{name}-{kind}: {status}, residual {rel:.1e} ({its} it, "
                   f"{time.perf_counter() - t0:.1f} s)")
        if rel < best_rel or best_M is None and rel <= best_rel:
            x, best_rel, levels, method, best_M = xa, rel, lev, f"{name}-{kind} (scaled)", M
        if best_rel <= accept or status == "floor":
            at_floor = status == "floor" and best_rel > accept
            break
    return x, {"method": method or "none", "iterations": total, "residual": best_rel,
               "levels": levels, "attempts": log, "converged": best_rel <= accept,
               "floor": at_floor, "preconditioner": best_M}


def conjugated_solve(A, b: np.ndarray, M0, d: np.ndarray, *, name: str, levels: int,
                     tol: float, maxiter: int, budget: float,
                     floor: float) -> tuple[np.ndarray, dict]:
    """BiCGStab from x = 1 preconditioned by ``Δ⁻¹ M₀ Δ``, ``Δ = diag(d)``.

    With an LU (``M₀.solve``) iterative refinement ``x ← x + Δ⁻¹M₀Δ(b − Ax)`` comes
    first, while each step cuts the residual 4× or more; it stops at ``tol`` (no
    BiCGStab then) or hands its iterate to BiCGStab. Measured on the floor plan's
    second sweep (46k unknowns): 7 steps to 1e−10 where BiCGStab took 4 iterations
    (9 LU solves and the vector products).

    A scaled system in new scales is the old one conjugated by Δ (``Ã' = Δ⁻¹ÃΔ``,
    see :func:`~._linear.scaled_solve`), so the old factorization or multigrid
    ``M₀`` (an object with ``solve`` or ``matvec``) conjugated the same way
    preconditions it as well as it did the old one. Corrections below 1e−200
    are cut: they decay like ``e^{−κ·distance}`` away from their source and
    would turn subnormal, which slows every later vector operation.

    Parameters
    ----------
    A : (n, n) sparse
    b : (n,) float
    M0 : SuperLU or LinearOperator
    d : (n,) float
    name : str
    levels : int
    tol, maxiter, budget, floor
        As in :func:`krylov_chain` (``accept = 10·tol``).

    Returns
    -------
    x : (n,) float
    info : dict
        As :func:`krylov_chain`'s.
    """
    apply = M0.solve if hasattr(M0, "solve") else M0.matvec

    def precondition(v):
        z = apply(d * np.ravel(v)) / d
        z[np.abs(z) < _TINY] = 0.0
        return z

    M = spla.LinearOperator(A.shape, matvec=precondition, dtype=float)
    x, its = np.ones_like(b), 0
    if hasattr(M0, "solve"):  # an LU: iterative refinement while it gains 4× a step
        nb = _norm2(b)
        r = b - A @ x
        nr = _norm2(r)
        while its < maxiter and nr > tol * nb:
            xn = x + precondition(r)
            rn = b - A @ xn
            nn = _norm2(rn)
            its += 1
            if nn < nr:
                x, r, nr, gain = xn, rn, nn, nn / nr
            else:
                gain = 1.0
            if gain > 0.25:
                break
        if nr <= tol * nb:
            return x, {"method": f"{name}-refinement (scaled)", "iterations": its,
                       "residual": nr / nb, "levels": levels, "converged": True,
                       "attempts": [f"{name}-refinement: converged ({its} it)"],
                       "floor": False, "preconditioner": M}
    x, info = krylov_chain(A, b, [(name, lambda: (M, levels), "bicgstab")], tol=tol,
                           maxiter=maxiter, accept=10 * tol, budget=budget, x0=x, floor=floor)
    info["iterations"] += its
    return x, info


def _norm2(v) -> float:
    """2-norm by a plain sum (no threaded BLAS call for one vector), without overflow."""
    m = float(np.max(np.abs(v), initial=0.0))
    if not (m > 0 and np.isfinite(m)):
        return m
    w = v / m
    return m * float(np.sqrt(np.einsum("i,i->", w, w)))


def pointwise_cg(A, b: np.ndarray, M, *, x0: np.ndarray | None = None, tol: float = 1e-10,
                 rel_error: float = POINTWISE_ERROR, floor: float = 0.0,
                 maxiter: int = 500) -> tuple[np.ndarray, list, float]:
    """Preconditioned CG that stops when every unknown has ``rel_error`` relative accuracy.

    A residual stop measures the large entries of x: where x spans many orders of
    magnitude (Ψ = e^{−V/λ} over a range of V of 20λ) the small ones are
    accurate only at a much smaller residual, which a fixed tightening
    (e^{−spread}) over-shoots. Here the error of each entry is estimated from the
    iteration's own steps: with ``δ_k = max_i |Δx_i| / |x_i|`` and the
    contraction ``ρ = δ_k / δ_{k−1}`` (the larger of the last two ratios), the
    error left is about ``δ_k ρ / (1 − ρ)``. CG stops when that is at most
    ``rel_error`` *and* the relative residual is at most ``tol``. Measured on the
    1e6-unknown screened corridor (x from 1 down to 2e−9): the estimate is
    2.4–3.7× the true max |ΔV|/λ at iterations 15–21, and the stop comes after 21
    iterations (true max |ΔV|/λ = 2.8e−6) where the e^{−spread} rule took 25
    (4.7e−8).

    Parameters
    ----------
    A : (n, n) sparse
        Symmetric positive definite.
    b : (n,) float
    M : LinearOperator
        Symmetric positive definite preconditioner (≈ A⁻¹).
    x0 : (n,) float, optional
        Start (default 0).
    tol : float
        Relative residual ``‖b − Ax‖ / ‖b‖`` also required.
    rel_error : float
        Relative error bound of every entry.
    floor : float
        Entries below it in magnitude (a P2 undershoot, a Ψ the caller expects
        far below its range) need only ``rel_error · floor`` absolute accuracy.
    maxiter : int

    Returns
    -------
    x : (n,) float
    residuals : list of float
        ``‖r_k‖`` from the start (``len − 1`` iterations).
    estimate : float
        The last error estimate (``inf`` before three finite steps).
    """
    b = np.asarray(b, dtype=float)
    x = np.zeros_like(b) if x0 is None else np.array(x0, dtype=float)
    r = b - A @ x if x0 is not None else b.copy()
    nb = max(float(np.linalg.norm(b)), 1e-300)
    res = [float(np.linalg.norm(r))]
    if res[0] <= tol * nb and x0 is not None and np.all(x > 0):
        return x, res, 0.0  # (an exact start: nothing to estimate)
    z = M @ r
    p = z.copy()
    rz = float(r @ z)
    deltas, estimate = [], np.inf
    for _ in range(maxiter):
        Ap = A @ p
        pAp = float(p @ Ap)
        if not (np.isfinite(pAp) and pAp > 0):
            break  # breakdown (A or M not SPD, or converged to rounding)
        a = rz / pAp
        step = a * p
        x += step
        r -= a * Ap
        res.append(float(np.linalg.norm(r)))
        with np.errstate(divide="ignore", invalid="ignore"):
            delta = float(np.max(np.abs(step) / np.maximum(np.abs(x), floor), initial=0.0))
        deltas.append(delta)
        last = deltas[-3:]
        if len(last) == 3 and np.all(np.isfinite(last)) and last[0] > 0 and last[1] > 0:
            rho = min(max(last[2] / last[1], last[1] / last[0]), 0.999)
            estimate = delta * rho / (1.0 - rho)
        if res[-1] <= tol * nb and estimate <= rel_error:
            break
        z = M @ r
        rz_new = float(r @ z)
        p *= rz_new / rz
        p += z
        rz = rz_new
    return x, res, estimate
