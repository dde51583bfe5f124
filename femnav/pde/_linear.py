"""The scaled linear solve of ``A Ψ = 0``: direct (sparse LU) or AMG-Krylov.

Unknowns are scaled as ``Ψᵢ = exp(−Wᵢ/λ) Φᵢ`` with ``W`` an estimate of V
(:mod:`._estimate`, then the previous sweep's V; see :func:`sweep_solve`),
rows are scaled to unit diagonal, and ``V = W − λ log Φ``. Ψ itself may
underflow; V does not, and an iterative solve's residual is measured where
Φ = O(1), so it keeps relative accuracy in Ψ (a residual stop on Ψ itself
does not).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import SolverError
from ._krylov import krylov_chain
from ._ordered import TRIANGULAR_WEIGHT, ordered_gauss_seidel, upper_weight

__all__ = ["scaled_solve", "direct_is_cheaper", "DIRECT_LIMIT", "DIRECT_LIMIT_3D",
           "STAGNATION_RESIDUAL", "SYMMETRIC_SPREAD", "DIRECT_FALLBACK", "TIME_BUDGET"]

DIRECT_LIMIT = 200_000  # unknowns up to which solver="auto" uses a direct solve (2D)
DIRECT_LIMIT_3D = 20_000  # the same in 3D, where sparse LU fills in much more
STAGNATION_RESIDUAL = 1e-7  # accepted when iterative refinement stops improving above tol
SYMMETRIC_SPREAD = 20.0  # max (max W − min W)/λ for the unscaled symmetric AMG path
DIRECT_FALLBACK = 1_000_000  # 2D P1-equivalent unknowns up to which a failed AMG falls back to LU
TIME_BUDGET = 300.0  # seconds for all AMG-Krylov attempts of one scaled solve
_ROW_NNZ = {False: 7.0, True: 15.0}  # nonzeros per row of P1 (2D, 3D): the limits' reference


def direct_is_cheaper(n: int, nnz: int, dim3: bool = False, limit: float | None = None) -> bool:
    """Predicted cost: is sparse LU cheaper than AMG for ``n`` unknowns with ``nnz`` nonzeros?

    LU's fill grows with the square of the row density c = nnz/n (a P2 row has
    about twice the neighbours of a P1 row, 2D: 7 → 13–19), AMG's cost with c,
    so the direct limit (:data:`DIRECT_LIMIT`, :data:`DIRECT_LIMIT_3D` at the P1
    density) shrinks by ``(c/c_P1)``: a 2D P2 system goes to AMG above ≈ 100k
    unknowns instead of 200k.

    Parameters
    ----------
    n, nnz : int
    dim3 : bool
    limit : float, optional
        The P1 limit (default :data:`DIRECT_LIMIT_3D` or :data:`DIRECT_LIMIT`).

    Returns
    -------
    bool
    """
    ref = _ROW_NNZ[bool(dim3)]
    if limit is None:
        limit = DIRECT_LIMIT_3D if dim3 else DIRECT_LIMIT
    c = nnz / max(n, 1)
    return n * max(1.0, c / ref) <= limit


def _symmetric_amg(Aii, AIB, Wi, phi, lam, tol, maxiter, info):
    """Small dynamic range, no drift: SA + CG on the unscaled symmetric system.

    The tolerance is tightened by ``e^{-spread}``, the spread being the range of
    W *and of the boundary data* over λ (with q = 0 the estimate W is flat while
    Ψ spans the boundary data's range), so that the smallest Ψ keeps relative
    accuracy ≤ 1e-5. For an M-matrix the discrete maximum principle bounds Ψ by
    the boundary values (above always, below too where the rows sum to zero);
    the iterate is projected onto those bounds, which only moves it towards the
    discrete solution. Returns Φ like :func:`scaled_solve`.
    """
    import pyamg

    n = Aii.shape[0]
    spread = max(float(np.ptp(Wi)), float(np.ptp(phi))) / lam
    tol_eff = max(1e-13, min(tol, 1e-5 * np.exp(-spread)))
    w0 = Wi.min()
    rhs = -np.bincount(AIB.row, AIB.data * np.exp((w0 - phi[AIB.col]) / lam), minlength=n)
    ml = pyamg.smoothed_aggregation_solver(Aii, symmetry="symmetric", max_coarse=500)
    res = []
    psi = ml.solve(rhs, tol=tol_eff, maxiter=maxiter, accel="cg", residuals=res)
    rel = float(np.linalg.norm(rhs - Aii @ psi) / max(np.linalg.norm(rhs), 1e-300))
    info.update(method="sa-cg (unscaled, symmetric)", iterations=len(res) - 1, residual=rel,
                levels=len(ml.levels))
    if not rel <= 10 * tol_eff:
        raise SolverError(f"AMG-Krylov did not converge: relative residual {rel:.2e} after "
                          f"{len(res) - 1} iterations (tol={tol_eff:g}); try solver='direct' "
                          "or a finer/better-shaped mesh")
    off = Aii.copy()
    off.setdiag(0.0)
    if off.data.max(initial=0.0) <= 0 and AIB.data.max(initial=0.0) <= 0:  # an M-matrix
        bound = np.exp((w0 - phi) / lam)
        rowsum = np.asarray(Aii.sum(axis=1)).ravel() + np.bincount(AIB.row, AIB.data, minlength=n)
        # a minimum principle too when every row sums to zero (q = 0, no outflow)
        lo = bound.min() if np.all(np.abs(rowsum) <= 1e-10 * Aii.diagonal()) else 0.0
        clipped = np.clip(psi, lo, bound.max())
        info["clipped"] = int(np.sum(clipped != psi))
        psi = clipped
    return psi * np.exp((Wi - w0) / lam), info


def scaled_solve(A, interior: np.ndarray, bdofs: np.ndarray, phi: np.ndarray, W: np.ndarray,
                 lam: float, *, solver: str = "auto", tol: float = 1e-10, maxiter: int = 500,
                 amg: str = "auto", dim3: bool = False) -> tuple[np.ndarray, dict]:
    """Solve ``A Ψ = 0`` with ``Ψ = exp(−φ/λ)`` on ``bdofs`` in scaled unknowns.

    Parameters
    ----------
    A : (n, n) sparse
    interior : (ni,) int
        The unknowns.
    bdofs : (nb,) int
        The Dirichlet DOFs.
    phi : (nb,) float
    W : (n,) float
        Estimate of V; ``W[bdofs]`` must equal ``phi``.
    lam : float
    solver : {"auto", "direct", "amg"}
        ``"auto"``: sparse LU where :func:`direct_is_cheaper` predicts it
        (:data:`DIRECT_LIMIT` P1 unknowns in 2D, :data:`DIRECT_LIMIT_3D` in 3D,
        fewer for denser rows such as P2), else AMG.
    tol : float
        Relative residual of the iterative solve.
    maxiter : int
        Iteration limit of the AMG-Krylov solve.
    amg : {"auto", "air", "rs", "sa"}
        Multigrid for nonsymmetric scaled systems (drift, or a non-constant W),
        with BiCGStab, watched for breakdown and followed by fall-backs (see
        :func:`_amg_chain`; "auto" takes Gauss–Seidel in increasing-W order
        where the system is nearly triangular, κh ≫ 1): pyamg's AIR (built for advection-like, nearly triangular
        systems — the scaled system is one when κh ≫ 1), classical Ruge–Stüben
        (cheapest setup; "auto" takes it when the row-scaled system is nearly
        symmetric, max |ã_ij − ã_ji| ≤ 0.5) or smoothed aggregation. A symmetric problem whose W spans at most
        :data:`SYMMETRIC_SPREAD`·λ is solved unscaled with smoothed aggregation
        and CG to a tolerance tightened by ``exp(−spread)``.
    dim3 : bool
        A 3D problem: the direct limit is :data:`DIRECT_LIMIT_3D`, and "auto"
        multigrid is Ruge–Stüben (AIR's setup dominates in 3D).

    Returns
    -------
    phi_int : (ni,) float
        Φ at the interior DOFs, ``Ψ = exp(−W/λ) Φ``.
    info : dict
        ``solver``, ``unknowns``, ``residual``, ``iterations`` (and ``method``,
        ``levels``, ``attempts``, ``upper_weight``, ``stagnated`` for AMG;
        ``clipped`` on the symmetric path).

    Raises
    ------
    SolverError
        When every AMG-Krylov attempt failed (within :data:`TIME_BUDGET`
        seconds) and the system is too large for the direct fall-back; the
        message lists the attempts and what to change.
    """
    Wi = W[interior]
    Aint = sp.csr_matrix(A)[interior]
    Aii = Aint[:, interior].tocsr()
    AIB = Aint[:, bdofs].tocoo()
    n = len(interior)
    if solver == "auto":
        solver = "direct" if direct_is_cheaper(n, Aii.nnz, dim3) else "amg"
    info = {"solver": solver, "unknowns": n}
    if n == 0:
        return np.zeros(0), info
    if solver == "amg":
        spread = float(np.ptp(Wi)) / lam
        if spread <= SYMMETRIC_SPREAD and abs(Aii - Aii.T).max() <= 1e-12 * abs(Aii).max():
            return _symmetric_amg(Aii, AIB, Wi, phi, lam, tol, maxiter, info)
    AII = Aii.tocoo()
    data = AII.data * np.exp((Wi[AII.row] - Wi[AII.col]) / lam)
    At = sp.csr_matrix((data, (AII.row, AII.col)), shape=AII.shape)
    b = -np.bincount(AIB.row, AIB.data * np.exp((Wi[AIB.row] - phi[AIB.col]) / lam),
                     minlength=n)
    # rows scaled to unit diagonal (entries of a row then span at most e^{-2κh}..1)
    dinv = 1.0 / At.diagonal()
    At = (sp.diags(dinv) @ At).tocsr()
    b = dinv * b
    if solver == "direct":
        x = _direct(At, b, info)
    elif solver == "amg":
        x = _amg_chain(At, b, Wi, amg, dim3, tol, maxiter, info)
    else:
        raise SolverError(f"solver={solver!r} is not one of 'auto', 'direct', 'amg'")
    return x, info


def _direct(At, b, info):
    """Sparse LU of the row-scaled system (diagonal pivots preferred)."""
    # an M-matrix needs no pivoting, and row interchanges would mix rows of very
    # different scales
    try:
        lu = spla.splu(At.tocsc(), permc_spec="COLAMD", diag_pivot_thresh=0.0,
                       options={"SymmetricMode": False})
    except RuntimeError as exc:
        raise SolverError(f"the sparse LU failed ({exc}); the scaled system is out of "
                          "range: refine the mesh (κh too large) or keep fitted=True") from None
    x = lu.solve(b)
    info["residual"] = float(np.linalg.norm(b - At @ x) / max(np.linalg.norm(b), 1e-300))
    info["iterations"] = 1
    return x


def _amg_chain(At, b, Wi, amg, dim3, tol, maxiter, info):
    """The scaled nonsymmetric solve: preconditioned Krylov attempts, then LU, then an error.

    ``amg="auto"``: where the system is nearly triangular in increasing-W order
    (:func:`~._ordered.upper_weight` ≤ :data:`~._ordered.TRIANGULAR_WEIGHT`,
    κh ≫ 1), Gauss–Seidel in that order preconditions BiCGStab with no setup;
    otherwise AIR where the system is far from symmetric (2D), else
    Ruge–Stüben. Each attempt stops early on a non-finite or stagnating residual
    (:func:`~._krylov.guarded_krylov`) and hands over to the next: the same
    multigrid with GMRES, the other multigrid, ordered Gauss–Seidel with GMRES;
    past them a sparse LU when it is affordable (:data:`DIRECT_FALLBACK`).
    """
    import pyamg

    names = ("air", "rs", "sa")
    if amg not in names + ("auto",):
        raise SolverError(f"amg={amg!r} is not one of 'auto', 'air', 'rs', 'sa'")
    weight = upper_weight(At, Wi)
    info["upper_weight"] = weight
    cache = {}

    def multigrid(name):
        def make():
            if name not in cache:
                if name == "air":
                    cache[name] = pyamg.air_solver(At, max_coarse=500)
                elif name == "rs":
                    cache[name] = pyamg.ruge_stuben_solver(At, max_coarse=500)
                else:
                    cache[name] = pyamg.smoothed_aggregation_solver(
                        At, symmetry="nonsymmetric", max_coarse=500)
            return cache[name].aspreconditioner(), len(cache[name].levels)
        return make

    def ordered():
        return ordered_gauss_seidel(At, Wi), 1

    if amg == "auto":
        primary = "air" if not dim3 and abs(At - At.T).max() > 0.5 else "rs"
    else:
        primary = amg
    other = "rs" if primary == "air" else "air"
    attempts = [(primary, multigrid(primary), "bicgstab"), (primary, multigrid(primary), "gmres"),
                (other, multigrid(other), "bicgstab"), ("ordered-gs", ordered, "gmres")]
    if amg == "auto" and weight <= TRIANGULAR_WEIGHT:
        attempts.insert(0, ("ordered-gs", ordered, "bicgstab"))
    x, chain = krylov_chain(At, b, attempts, tol=tol, maxiter=maxiter, accept=10 * tol,
                            budget=TIME_BUDGET)
    info.update(method=chain["method"], iterations=chain["iterations"], residual=chain["residual"],
                levels=chain["levels"], attempts=chain["attempts"])
    if chain["converged"]:
        return x
    if chain["residual"] <= STAGNATION_RESIDUAL:
        # refinement stagnated at the rounding floor of the scaled system
        # (its entries span e^{±κh}); Φ is then accurate to about this residual
        info["stagnated"] = True
        return x
    n = At.shape[0]
    if direct_is_cheaper(n, At.nnz, dim3, limit=DIRECT_FALLBACK * (0.1 if dim3 else 1.0)):
        info["attempts"].append("direct: fall-back")
        info["method"] = "direct (after AMG-Krylov failed)"
        return _direct(At, b, info)
    raise SolverError(
        f"AMG-Krylov did not converge: best relative residual {chain['residual']:.2e} "
        f"(tol={tol:g}) after {'; '.join(chain['attempts'])}; the system is too large for "
        f"the direct fall-back ({n} unknowns): try a coarser mesh (smaller κh = "
        "√(2q/(λσ²))·h), a larger lam, amg='air'/'rs'/'sa', or solver='direct'")
