"""The backward time stepping of finite-horizon problems, in log space, shared by every route.

With ``τ = T − t`` a spatial discretisation gives ``M dΨ/dτ + (K + Q(t)) Ψ = 0``
on its free DOFs (M a lumped mass: the element masses on a mesh, 1 on a grid;
Q the state cost q(x, t)/λ), Ψ = e^{−φ/λ} on the parts as they are at time t
and Ψ(·, T) = e^{−φ_T/λ}.

* ``scheme="euler"`` (backward Euler): ``(M/Δt + K + Q) Ψᵏ⁺¹ = M/Δt Ψᵏ``, an
  M-matrix whenever K is one, so Ψ stays positive (first order in Δt).
* ``scheme="bdf2"``: ``(3M/2Δt + K + Q) Ψᵏ⁺¹ = M/Δt (2Ψᵏ − ½Ψᵏ⁻¹)`` (second
  order), row by row: a row whose right-hand side could lose positivity — where
  V rose by more than λ ln 2 in the last step, as at a moving part's front —
  takes the backward-Euler row (its right-hand side is then still ≥ Ψᵏ).

Each step is a stationary solve of the log-space driver :func:`~._sweeps.sweep_solve`
from V of the step before: the old levels enter as extra Dirichlet DOFs
("ghosts", one per time-carrying DOF and level) with the values Vᵏ, coupled by
−M/Δt, so the right-hand side lives in log space too and Ψ may span any number
of decades. The step matrix is built once and its LU or multigrid reused while it
stays the same (the set of Dirichlet DOFs, the BDF2 rows and q unchanged).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.sparse as sp

from .._progress import advance, stage
from ..errors import ProblemError
from ._options import SolverOptions
from ._sweeps import sweep_solve

__all__ = ["SCHEMES", "MAX_LEVEL_BYTES", "march", "time_levels"]

SCHEMES = ("euler", "bdf2")
MAX_LEVEL_BYTES = 4 * 2**30  # V at every level and time-carrying DOF, float64: refused above this


def time_levels(T: float, dt: float | None, default: float, n: int, max_bytes: int
                ) -> tuple[np.ndarray, float]:
    """The time levels ``(steps + 1,)`` from 0 to T and the step, checked.

    ``dt`` (default ``default``) is rounded down so that T is a whole number of steps;
    ``8 · (steps + 1) · n`` bytes of levels must fit ``max_bytes``.

    Raises
    ------
    ProblemError
        ``dt`` not a number with 0 < dt < T, or the levels over the budget.
    """
    if dt is not None:
        try:
            dt = float(dt)
        except (TypeError, ValueError):
            raise ProblemError(f"dt={dt!r} must be a number with 0 < dt < horizon={T:g}") from None
        if not (math.isfinite(dt) and 0 < dt < T):
            raise ProblemError(f"dt={dt!r} must be a number with 0 < dt < horizon={T:g}")
    else:
        dt = float(default)
    steps = int(math.ceil(T / dt - 1e-9))
    need = 8 * (steps + 1) * n
    if need > max_bytes:
        raise ProblemError(f"{steps} steps × {n} nodes need {need / 2**30:.2f} GiB for the "
                           f"levels of V, over the budget max_bytes={max_bytes / 2**30:.2f} GiB: "
                           "take a larger dt or h, or raise max_bytes")
    return np.linspace(0.0, T, steps + 1), T / steps


def _step_matrix(K, m, q_over_lam, dt, weights, rows_bdf2):
    """``[[K + Q + c₀M/Δt, −c₁M/Δt, …], [0, I]]`` of one step (ghost DOFs after the DOFs).

    ``K`` is ``(N0, N0)``, its first ``n = len(m)`` DOFs carry time (the others are
    fixed boundary values). ``weights`` are ``(c₀, c₁[, c₂])`` of the BDF2 rows; the
    other rows are backward Euler ``(1, 1)``."""
    n, N0 = len(m), K.shape[0]
    pad = sp.csr_matrix((N0 - n, n))
    c = np.where(rows_bdf2, weights[0], 1.0)
    top = K + sp.diags(np.r_[m * q_over_lam + c * m / dt, np.zeros(N0 - n)])
    blocks = [top, sp.vstack([sp.diags(-np.where(rows_bdf2, weights[1], 1.0) * m / dt), pad])]
    if len(weights) == 3:
        blocks.append(sp.vstack([sp.diags(np.where(rows_bdf2, weights[2], 0.0) * m / dt), pad]))
    levels = len(blocks) - 1
    upper = sp.hstack(blocks)
    lower = sp.hstack([sp.csr_matrix((n * levels, N0)), sp.identity(n * levels)])
    return sp.vstack([upper, lower]).tocsr()


def march(K, m: np.ndarray, times: np.ndarray, V_T: np.ndarray, lam: float, *,
          scheme: str, bd_static: np.ndarray, phi_static: np.ndarray,
          covered: Callable[[float], tuple[np.ndarray, np.ndarray]] | None = None,
          q_at: Callable[[float], np.ndarray] | None = None, q_const: np.ndarray | None = None,
          options: SolverOptions | None = None, dim3: bool = False, hint: str = ""
          ) -> tuple[np.ndarray, dict[str, Any]]:
    """V at every time level, backward from T (see the module notes).

    Parameters
    ----------
    K : (N0, N0) sparse
        The spatial operator without the state cost (diffusion and upwinded drift);
        rows of the DOFs ``n…N0−1`` are not used.
    m : (n,) float
        Lumped mass of the time-carrying DOFs ``0…n−1``.
    times : (L,) float
        0 = t₀ < … < t_{L−1} = T, evenly spaced.
    V_T : (N0,) float
        V at T (φ_T, the parts' costs on their DOFs).
    lam : float
    scheme : {"euler", "bdf2"}
    bd_static : (nb,) int
        The DOFs fixed at every level (all of ``n…N0−1`` among them), with values
        ``phi_static : (nb,)``.
    covered : callable, optional
        ``covered(t) -> (mask (n,) bool, cost (n,))``: the DOFs a moving part covers
        at time t and their cost.
    q_at : callable, optional
        ``q_at(t) -> (n,)``: q/λ at time t; else ``q_const`` (n,) (default 0).
    options : SolverOptions, optional
    dim3 : bool
        Multigrid settings of 3D and higher problems.
    hint : str
        Added to the message of a step that does not converge.

    Returns
    -------
    levels : (L, n) float
    info : dict
        ``scheme``, ``dt``, ``steps``, ``sweeps``, ``reused``, ``bdf2_rows_as_euler``,
        ``seconds``.
    """
    if scheme not in SCHEMES:
        raise ProblemError(f"scheme={scheme!r} must be one of {SCHEMES}")
    opts = SolverOptions() if options is None else options
    n, N0 = len(m), K.shape[0]
    steps = len(times) - 1
    dt = float(times[1] - times[0])
    levels = np.empty((steps + 1, n))
    V = np.asarray(V_T, float).copy()
    levels[-1] = V[:n]
    qv = np.zeros(n) if q_const is None else np.asarray(q_const, float)
    info: dict[str, Any] = {"scheme": scheme, "dt": dt, "steps": steps, "sweeps": 0,
                            "bdf2_rows_as_euler": 0, "reused": 0}
    per_step: list[float] = []
    fixed = np.zeros(N0, bool)  # the static Dirichlet DOFs
    fixed[bd_static] = True
    store: dict = {}  # factorization / multigrid kept across steps while the matrix is the same
    key = A = None
    t0 = time.perf_counter()
    with stage("solve: time steps", total=steps, unit="step"):
        prev = None  # V two levels up (BDF2)
        for k in range(steps, 0, -1):
            t_step = time.perf_counter()
            t = float(times[k - 1])
            if q_at is not None:
                qv = q_at(t)
            bd, phi = bd_static, phi_static
            if covered is not None:
                mask, cost = covered(t)
                if mask.any():
                    extra = np.flatnonzero(mask & ~fixed[:n])
                    bd = np.concatenate([bd_static, extra])
                    phi = np.concatenate([phi_static, cost[extra]])
            bdf2 = scheme == "bdf2" and prev is not None
            rows = np.zeros(n, bool)
            if bdf2:
                rows = V[:n] - prev <= lam * math.log(2.0)  # Ψᵏ⁻¹ ≤ 2Ψᵏ: the rhs stays ≥ Ψᵏ
                info["bdf2_rows_as_euler"] += int(n - rows.sum())
                ghosts = np.concatenate([V[:n], prev])
            else:
                ghosts = V[:n]
            free = ~fixed
            free[bd] = False
            interior = np.flatnonzero(free)
            # the same matrix as the last step: the same key (then its LU / multigrid is reused)
            now = (bdf2, rows.tobytes() if bdf2 and not rows.all() else rows.all(),
                   hash(free.tobytes()), None if q_at is None else k)
            if now != key:
                store.clear()
                key = now
                A = (_step_matrix(K, m, qv, dt, (1.5, 2.0, 0.5), rows) if bdf2 else
                     _step_matrix(K, m, qv, dt, (1.0, 1.0), rows))
            N = A.shape[0]
            bdofs = np.concatenate([bd, np.arange(N0, N)])
            phis = np.concatenate([phi, ghosts])
            W = np.concatenate([V, ghosts])
            W[bd] = phi
            Vn, sinfo = sweep_solve(A, interior, bdofs, phis, W, lam,
                                    max_sweeps=opts.max_sweeps, what="the time step",
                                    hint=hint, solver=opts.solver, tol=opts.tol,
                                    maxiter=opts.maxiter, amg=opts.amg, dim3=dim3, reuse=store)
            info["reused"] += int(bool(sinfo.get("reused")))
            info["sweeps"] += int(sinfo.get("sweeps", 1))
            prev, V = V[:n].copy(), Vn[:N0]
            levels[k - 1] = V[:n]
            per_step.append(time.perf_counter() - t_step)
            advance()
    info["seconds"] = {"steps": time.perf_counter() - t0, "per_step": per_step}
    return levels, info
