"""The one solve driver: scaled solves in sweeps from an estimate of V.

Every solve of femnav — :func:`~femnav.fem.solve` (finite elements, 2D and
3D), the C-space solve and the grid baseline — runs :func:`sweep_solve` on its
assembled matrix: the scaled solve (:func:`~._linear.scaled_solve`) is repeated
with the last V as the new scaling until Φ spans less than e³⁰, with one
positivity check, an optional local repair of the maximum principle, and
optional re-assembly from the last V (solve's fitted reaction).
"""

from __future__ import annotations

from collections.abc import Callable

import warnings

import numpy as np

from .._validate import count
from .._progress import advance, logger
from ..errors import FemnavWarning, ProblemError, SolverError
from ._mmatrix import enforce_m_matrix
from ._estimate import max_plus_bound
from ._dissect import order_in_background
from ._linear import DIRECT_LIMIT, ND_MIN_UNKNOWNS, SYMMETRIC_SPREAD, scaled_solve

__all__ = ["sweep_solve", "REPAIR_LIMIT", "LOG_SPREAD"]

REPAIR_LIMIT = 0.05  # largest share of DOFs a local repair may make first-order
LOG_SPREAD = 30.0  # a sweep is final when log Φ spans less than this
_ATTEMPTS = 6  # solves per sweep with a local repair
_NOISE = 1e-6  # Φ ≤ 0 above −NOISE·max Φ: below the solve's resolution, re-solved
_ANDERSON = 3  # depth of the Anderson mixing of the refitted sweeps
_STALL = 4  # refitted sweeps without progress before they stop


def _anderson(hist, W, r, interior, depth=_ANDERSON):
    """Anderson mixing of the refitted sweeps ``W ← F(W)`` (type II, ``depth`` last steps).

    ``W`` is ``F(x)`` for the last input ``x``; ``r = F(x) − x`` on ``interior``;
    ``hist`` holds ``(x, r)`` of the previous sweeps. Returns the mixed next input
    (the plain ``W`` when the least-squares step is ill-conditioned)."""
    x = W[interior] - r
    hist.append((x, r))
    del hist[:-(depth + 1)]
    if len(hist) < 2:
        return W
    dX = np.column_stack([hist[k + 1][0] - hist[k][0] for k in range(len(hist) - 1)])
    dR = np.column_stack([hist[k + 1][1] - hist[k][1] for k in range(len(hist) - 1)])
    gamma, *_ = np.linalg.lstsq(dR, r, rcond=1e-8)
    if not np.all(np.isfinite(gamma)) or np.abs(gamma).max() > 10:
        return W
    out = W.copy()
    out[interior] = x + r - (dX + dR) @ gamma
    return out


def _stalled(history, window=_STALL):
    """Whether the fitted sweeps stopped converging: the best change of the last
    ``window`` sweeps is no smaller than half the best change before them."""
    if len(history) <= window + 1:
        return False
    return min(history[-window:]) > 0.5 * min(history[1:-window])


def sweep_solve(A, interior: np.ndarray, bdofs: np.ndarray, phi: np.ndarray, W: np.ndarray,
                lam: float, *, max_sweeps: int = 3,
                refit: Callable[[np.ndarray], object] | None = None, fit_rtol: float = 1e-4,
                repair: bool = False, repair_limit: float = REPAIR_LIMIT,
                what: str = "the solve", unit: str = "DOFs", hint: str = "",
                solver: str = "auto", tol: float = 1e-10, maxiter: int = 500, amg: str = "auto",
                dim3: bool = False, coarse=None, warm: bool = False,
                reuse: dict | None = None, coords: np.ndarray | None = None
                ) -> tuple[np.ndarray, dict]:
    """V from ``A Ψ = 0``, ``Ψ = exp(−φ/λ)`` on ``bdofs``, by scaled solves in sweeps.

    Each sweep solves in the unknowns ``Ψ = exp(−W/λ) Φ`` and sets
    ``W ← W − λ log Φ``; the sweeps stop when log Φ spans less than
    :data:`LOG_SPREAD` (the scaling was good enough for full relative accuracy)
    and, with ``refit``, the last sweep changed V by at most
    ``fit_rtol · max(ptp V, λ)`` (after at least two sweeps).

    With ``refit`` the sweeps are the fixed point ``x = F(x)``: re-assemble from
    ``x``, solve, ``F(x)`` = the new V. Their change is ``max |F(x) − x|`` (the
    scaling of the solve — ``x`` capped by the new matrix's max-plus bound —
    does not enter: it moves W, not the solution, and counting it made the
    change stall at the size of the cap). From the second sweep on the input
    is Anderson-mixed (depth 3). They stop early when the best change of the
    last 4 sweeps is not below half the best before them (the change stopped
    falling); then, or at ``max_sweeps``, a :class:`FemnavWarning` gives the
    last change and the tolerance.

    Parameters
    ----------
    A : (n, n) sparse
        The assembled matrix (all DOFs).
    interior : (ni,) int
        The unknowns.
    bdofs : (nb,) int
        The Dirichlet DOFs.
    phi : (nb,) float
        Boundary values (V) at ``bdofs``.
    W : (n,) float
        Estimate of V (:func:`~._estimate.estimate_value`); set to ``phi`` at ``bdofs``.
    lam : float
    max_sweeps : int
        At most this many sweeps (≥ 1).
    refit : callable, optional
        ``refit(W : (n,)) -> (n, n) sparse``: a matrix re-assembled from the
        current V, called before every sweep (solve's fitted reaction along ∇V).
        W is then capped by the new matrix's :func:`~._estimate.max_plus_bound`
        (the graph estimate or the last V with the old matrix can be far from
        the new matrix's solution where κh ≫ 1; the max-plus bound is not).
    fit_rtol : float
        Relative change of V at which refitted sweeps stop.
    repair : bool
        Local repair of the maximum principle: where a solve loses positivity,
        the 1-ring of the offending DOFs is made an M-matrix
        (:func:`~._assemble.enforce_m_matrix` there) and the solve repeated
        (up to 6 solves per sweep); the repair is kept for later sweeps.
    repair_limit : float
        Largest share of the DOFs the repair may touch; past it, the loss of
        positivity is raised.
    what, unit, hint : str
        Words of the positivity error: ``"{what} lost positivity at k of n
        {unit} (min Φ = …); {hint}"``.
    solver, tol, maxiter, amg, dim3, coarse
        Passed to :func:`~._linear.scaled_solve`, with one ``reuse`` store for
        all sweeps (its LU or multigrid, conjugated to the new scaling,
        preconditions the later sweeps).
    reuse : dict, optional
        The store of the last fresh factorization / multigrid (see
        :func:`~._linear.scaled_solve`); pass the same dict to later calls on the
        same matrix in other scales (the time steps of a horizon solve) to reuse it
        across calls. Default: a new store for this call's sweeps.
    coords : (n, d) float, optional
        The DOFs' points; a sparse LU is made in their nested-dissection order
        (``scaled_solve(coords=)`` of the interior DOFs). Where the LU is likely
        (2D, :data:`~._linear.ND_MIN_UNKNOWNS` to :data:`~._linear.DIRECT_LIMIT`
        unknowns) the order of ``A``'s pattern is made in a thread while the first
        sweep refits (:func:`~._dissect.order_in_background`), and every LU of the
        sweeps takes it.
    warm : bool
        ``W`` is a good estimate of V (a previous field's V, solve's
        ``initial=``): passed to every :func:`~._linear.scaled_solve`, whose
        symmetric SA + CG path then starts from ``Ψ = e^{(w₀−W)/λ}`` instead of 0
        (the scaled paths start from Φ = 1 either way).

    Returns
    -------
    V : (n,) float
        ``phi`` at ``bdofs``.
    info : dict
        The last :func:`~._linear.scaled_solve` info, with ``sweeps`` (the number
        of sweeps), ``sweep_change`` (max |ΔV| of each sweep) and, when the repair
        acted, ``monotone_repaired`` (the number of repaired DOFs).

    Raises
    ------
    ProblemError
        For ``max_sweeps < 1``.
    SolverError
        When a solve loses positivity (Φ ≤ 0 or not finite somewhere): V = −λ log Ψ
        is undefined there. The message contains "lost positivity".
    """
    max_sweeps = count("max_sweeps", max_sweeps, 1, ProblemError)
    n = A.shape[0]
    x = np.array(W, dtype=float)  # the input of the sweep (refit's V)
    x[bdofs] = phi
    mask = np.zeros(n, bool) if repair else None
    info, history, anderson = {}, [], []
    if reuse is None:
        reuse = {}  # the last fresh factorization / multigrid, reused across sweeps
    stalled = False
    order = None
    if (coords is not None and solver in ("auto", "direct") and not dim3
            and ND_MIN_UNKNOWNS <= len(interior) <= DIRECT_LIMIT
            and (solver == "direct" or np.ptp(x[interior]) > SYMMETRIC_SPREAD * lam)):
        # the LU's order (pattern and points only) in a thread, behind the first refit
        # (not where the unscaled symmetric multigrid path is likely to take the solve)
        order = order_in_background(A, interior, coords[interior])
    try:
        for sweep in range(max_sweeps):
            scale = x
            if refit is not None:
                A = refit(x)
                if mask is not None and mask.any():
                    A = enforce_m_matrix(A, where=mask)
                # the scaling only (the solution does not depend on it): the max-plus
                # bound of the new matrix where x is far above the new solution
                scale = np.minimum(x, max_plus_bound(A, bdofs, phi, lam))
            for _attempt in range(_ATTEMPTS):
                Phi, info = scaled_solve(A, interior, bdofs, phi, scale, lam, solver=solver, tol=tol,
                                         maxiter=maxiter, amg=amg, dim3=dim3, reuse=reuse,
                                         coarse=coarse, warm=warm, order=order,
                                         coords=None if coords is None else coords[interior])
                bad = ~(np.isfinite(Phi) & (Phi > 0))
                if mask is None or not np.any(bad) or not np.all(np.isfinite(Phi)):
                    break
                ring = np.zeros(n, bool)
                ring[interior[bad]] = True
                ring |= (abs(A) @ ring.astype(float)) > 0
                if not np.any(ring & ~mask) or (mask | ring).sum() > repair_limit * n:
                    break  # nothing left to repair, or too much for a local repair: raise
                mask |= ring
                A = enforce_m_matrix(A, where=mask)
            floored, under = False, np.zeros(0, np.intp)
            if np.any(bad) and sweep + 1 < max_sweeps and np.all(np.isfinite(Phi)):
                # Φ ≤ 0 within the solver's noise (|Φ| ≤ NOISE·max Φ: the scale W was far
                # below V there, Φ = e^{−(V−W)/λ} tiny) is unresolved, not lost: floored, and
                # the next sweep solves again at the new scale, where a true loss of
                # positivity is O(1). A 30° transport front (φ jumps by 10 across it, the
                # graph estimate took the cheaper side): min Φ −1.3e−13 on the first sweep.
                top = float(np.max(Phi))
                if top > 0 and np.all(Phi[bad] > -_NOISE * top):
                    # every Φ below the floor is as unresolved (a scale for the next sweep
                    # only; flooring just the Φ ≤ 0 took one sweep more on the 30° front)
                    under = interior[bad & (Phi == 0)]  # underflow: V − scale > 745 λ there
                    Phi = np.maximum(Phi, _NOISE * top)
                    floored = True
                    bad[:] = False
            if np.any(bad):
                raise SolverError(f"{what} lost positivity at {bad.sum()} of {len(Phi)} {unit} "
                                  f"(min Φ = {np.nanmin(Phi):.3g})" + (f"; {hint}" if hint else ""))
            logphi = np.log(Phi)
            V = scale.copy()
            V[interior] -= lam * logphi
            if floored and under.size:  # the floor moves V up by only λ·log(1/NOISE) a sweep;
                # where Φ underflowed V is above the scale by more than 745 λ: the next scale
                # goes up 700 λ there (still below V), at most to the matrix's own upper bound
                # (a node fenced in by C-obstacles at cost 100, λ = 0.1, was 100 above the
                # graph estimate: 20 sweeps and "lost positivity" before)
                ub = max_plus_bound(A, bdofs, phi, lam)[under]
                V[under] = np.maximum(V[under], np.minimum(ub, scale[under] + 700.0 * lam))
            scaled = not floored and (logphi.size == 0 or np.ptp(logphi) < LOG_SPREAD)
            if "spread" in info and interior.size and np.ptp(V[interior]) / lam > info["spread"]:
                # the unscaled symmetric solve had relative accuracy for a range of V/λ of
                # info["spread"] (that of W and of φ, and 3 decades); V spans more (e.g. a
                # superposition basis function, which no graph estimate foresees), so its
                # smallest Ψ may have lost accuracy: one more sweep, scaled by this V
                scaled = False
            if refit is None:  # the same matrix: a sweep only re-scales
                history.append(lam * np.max(np.abs(logphi), initial=0.0))
                x = V
                if scaled:
                    break
                continue
            # the fixed point x = F(x) of "re-assemble from x, solve": its residual
            r = V[interior] - x[interior]
            history.append(float(np.max(np.abs(r), initial=0.0)))
            logger.info("%s: sweep %d changed V by %.3g", what, sweep + 1, history[-1])
            advance(1, sweep=sweep + 1, change=f"{history[-1]:.3g}")
            tol_ = fit_rtol * max(np.ptp(V), lam)
            if scaled and sweep > 0 and history[-1] <= tol_:
                x = V
                break
            if _stalled(history):
                x, stalled = V, True
                break
            x = _anderson(anderson, V, r, interior) if sweep > 0 else V
            if sweep == 0:
                anderson.append((V[interior] - r, r))
        else:
            x = V
        W = x
        if refit is not None and (stalled or len(history) == max_sweeps) and not (
                scaled and len(history) > 1 and history[-1] <= tol_):
            why = (f"the change stopped falling after {len(history)} sweeps" if stalled else
                   f"stopped at max_sweeps={max_sweeps}")
            warnings.warn(f"{what} did not converge ({why}): the last sweep changed V by "
                          f"{history[-1]:.3g} (tolerance {tol_:.3g}); raise max_sweeps or refine "
                          "the mesh", FemnavWarning, stacklevel=3)
        elif refit is None and not scaled:
            warnings.warn(f"{what} stopped at max_sweeps={max_sweeps} without converging: the last "
                          f"sweep changed V by {history[-1]:.3g} (log Φ still spans "
                          f"{np.ptp(logphi):.3g} > {LOG_SPREAD:g}); raise max_sweeps or refine the "
                          "mesh", FemnavWarning, stacklevel=3)
        info["sweeps"] = len(history)
        info["sweep_change"] = history
        if mask is not None and mask.any():
            info["monotone_repaired"] = int(mask.sum())
        return W, info
    finally:
        if order is not None:  # never leave the thread running
            try:
                order()
            except Exception:  # noqa: S110 - an order nobody used; a used one raised already
                pass
