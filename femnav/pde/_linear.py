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

__all__ = ["scaled_solve", "DIRECT_LIMIT", "DIRECT_LIMIT_3D", "STAGNATION_RESIDUAL",
           "SYMMETRIC_SPREAD"]

DIRECT_LIMIT = 200_000  # unknowns up to which solver="auto" uses a direct solve (2D)
DIRECT_LIMIT_3D = 20_000  # the same in 3D, where sparse LU fills in much more
STAGNATION_RESIDUAL = 1e-7  # accepted when iterative refinement stops improving above tol
SYMMETRIC_SPREAD = 20.0  # max (max W − min W)/λ for the unscaled symmetric AMG path


def _symmetric_amg(Aii, AIB, Wi, phi, lam, spread, tol, maxiter, info):
    """Small dynamic range, no drift: SA + CG on the unscaled symmetric system.

    Its tolerance is tightened by e^{-spread} so that the smallest Ψ still has
    relative accuracy ≤ 1e-5; returns Φ like :func:`scaled_solve`.
    """
    import pyamg

    n = Aii.shape[0]
    tol_eff = max(1e-14, min(tol, 1e-5 * np.exp(-spread)))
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
        ``"auto"``: sparse LU up to :data:`DIRECT_LIMIT` unknowns
        (:data:`DIRECT_LIMIT_3D` with ``dim3``), else AMG.
    tol : float
        Relative residual of the iterative solve.
    maxiter : int
        Iteration limit of the AMG-Krylov solve.
    amg : {"auto", "air", "rs", "sa"}
        Multigrid for nonsymmetric scaled systems (drift, or a non-constant W),
        with BiCGStab: pyamg's AIR (built for advection-like, nearly triangular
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
        ``levels``, ``stagnated`` for AMG).
    """
    Wi = W[interior]
    Aint = sp.csr_matrix(A)[interior]
    Aii = Aint[:, interior].tocsr()
    AIB = Aint[:, bdofs].tocoo()
    n = len(interior)
    if solver == "auto":
        solver = "direct" if n <= (DIRECT_LIMIT_3D if dim3 else DIRECT_LIMIT) else "amg"
    info = {"solver": solver, "unknowns": n}
    if n == 0:
        return np.zeros(0), info
    if solver == "amg":
        spread = float(np.ptp(Wi)) / lam
        if spread <= SYMMETRIC_SPREAD and abs(Aii - Aii.T).max() <= 1e-12 * abs(Aii).max():
            return _symmetric_amg(Aii, AIB, Wi, phi, lam, spread, tol, maxiter, info)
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
        # diagonal pivots preferred: an M-matrix needs no pivoting, and row
        # interchanges would mix rows of very different scales
        try:
            lu = spla.splu(At.tocsc(), permc_spec="COLAMD", diag_pivot_thresh=0.0,
                           options={"SymmetricMode": False})
        except RuntimeError as exc:
            raise SolverError(f"the sparse LU failed ({exc}); the scaled system is out of "
                              "range: refine the mesh (κh too large) or keep fitted=True") from None
        x = lu.solve(b)
        info["residual"] = float(np.linalg.norm(b - At @ x) / max(np.linalg.norm(b), 1e-300))
        info["iterations"] = 1
    elif solver == "amg":
        import pyamg

        res = []
        if amg == "auto":  # AIR where the scaled system is far from symmetric (κh ≳ 1);
            # in 3D AIR's setup dominates (342 of 406 s at 149k unknowns): Ruge–Stüben
            amg = "air" if not dim3 and abs(At - At.T).max() > 0.5 else "rs"
        if amg == "air":
            ml = pyamg.air_solver(At, max_coarse=500)
        elif amg == "rs":
            ml = pyamg.ruge_stuben_solver(At, max_coarse=500)
        elif amg == "sa":
            ml = pyamg.smoothed_aggregation_solver(At, symmetry="nonsymmetric", max_coarse=500)
        else:
            raise SolverError(f"amg={amg!r} is not one of 'auto', 'air', 'rs', 'sa'")
        x = ml.solve(b, tol=tol, maxiter=maxiter, accel="bicgstab", residuals=res)
        rel = float(np.linalg.norm(b - At @ x) / max(np.linalg.norm(b), 1e-300))
        ok, info["method"] = rel <= 10 * tol, f"{amg}-bicgstab (scaled)"
        nb = max(np.linalg.norm(b), 1e-300)
        for _ in range(4):  # BiCGStab stops on its recursive residual: refine on the true one
            if ok:
                break
            r = b - At @ x
            res2 = []
            x = x + ml.solve(r, tol=min(0.1, tol * nb / np.linalg.norm(r)), maxiter=maxiter,
                             accel="bicgstab", residuals=res2)
            res += res2[1:]
            rel = float(np.linalg.norm(b - At @ x) / nb)
            ok = rel <= 10 * tol
        if not ok and rel <= STAGNATION_RESIDUAL:
            # refinement stagnated at the rounding floor of the scaled system
            # (its entries span e^{±κh}); Φ is then accurate to about this residual
            ok = True
            info["stagnated"] = True
        info.update(iterations=len(res) - 1, residual=rel, levels=len(ml.levels))
        if not ok:
            raise SolverError(f"AMG-Krylov did not converge: relative residual {rel:.2e} after "
                              f"{len(res) - 1} iterations (tol={tol:g}); try solver='direct' "
                              "or a finer/better-shaped mesh")
    else:
        raise SolverError(f"solver={solver!r} is not one of 'auto', 'direct', 'amg'")
    return x, info
