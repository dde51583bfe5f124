"""The scaled linear solve of ``A Ψ = 0``: direct (sparse LU) or AMG-Krylov.

Unknowns are scaled as ``Ψᵢ = exp(−Wᵢ/λ) Φᵢ`` with ``W`` an estimate of V
(:mod:`._estimate`, then the previous sweep's V; see :func:`sweep_solve`),
rows are scaled to unit diagonal, and ``V = W − λ log Φ``. Ψ itself may
underflow; V does not, and an iterative solve's residual is measured where
Φ = O(1), so it keeps relative accuracy in Ψ (a residual stop on Ψ itself
does not).
"""

from __future__ import annotations

import collections.abc

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import ProblemError, SolverError
from ._dissect import nested_dissection, ordered_splu
from ._krylov import POINTWISE_ERROR, conjugated_solve, krylov_chain, pointwise_cg
from ._ordered import TRIANGULAR_WEIGHT, ordered_gauss_seidel, upper_weight
from ._sa import sa_hierarchy
from ._scaled import scaled_system
from ._scatter import row_signs

__all__ = ["scaled_solve", "direct_is_cheaper", "DIRECT_LIMIT", "DIRECT_LIMIT_3D", "DROP",
           "DIRECT_LIMIT_SYMMETRIC", "STAGNATION_RESIDUAL", "SYMMETRIC_SPREAD", "DIRECT_FALLBACK",
           "TIME_BUDGET", "REUSE_SPREAD", "REUSE_MAXITER", "DIRECT_LIMIT_SCALED"]

#: unknowns from which the direct solve orders by nested dissection (else COLAMD)
ND_MIN_UNKNOWNS = 20_000
DIRECT_LIMIT = 200_000  # unknowns up to which solver="auto" uses a direct solve (2D)
DIRECT_LIMIT_3D = 5_000  # the same in 3D, where LU fills in much more (the shell, LU / AMG: 0.15 /
# 0.02 s at 4.4k unknowns, 1.1–1.7 / 0.2 s at 10.7k; with drift 0.09 / 0.20, 1.43 / 0.22 s)
DIRECT_LIMIT_SYMMETRIC = 20_000  # 2D: the same where the unscaled SA + CG path applies
# (no drift, W within SYMMETRIC_SPREAD·λ): measured on the corridor, Laplace and α = 1,
# LU / SA + CG 0.39 / 0.30 s at 20k, 1.10 / 0.77 s at 49k, 6.0 / 3.1 s at 155k, V within 5e−6
DIRECT_LIMIT_SCALED = 1_000_000  # 2D: the same for the scaled nonsymmetric system (see scaled_solve)
STAGNATION_RESIDUAL = 1e-7  # accepted when iterative refinement stops improving above tol
SYMMETRIC_SPREAD = 20.0  # max (max W − min W)/λ for the unscaled symmetric AMG path
DIRECT_FALLBACK = 1_000_000  # 2D P1-equivalent unknowns up to which a failed AMG falls back to LU
TIME_BUDGET = 300.0  # seconds for all AMG-Krylov attempts of one scaled solve
REUSE_SPREAD = 30.0  # max |W − W_old|/λ at which a stored factorization/hierarchy is reused
REUSE_MAXITER = 40  # BiCGStab iterations a reused preconditioner gets before a fresh build
DROP = 1e-20  # scaled entries below this (unit diagonal) are left out of LU / multigrid setup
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


def _symmetric_amg(Aii, AIB, Wi, phi, lam, tol, maxiter, info, reuse=None, P=None, warm=False):
    """Small dynamic range, no drift: SA + CG on the unscaled symmetric system.

    CG (:func:`~._krylov.pointwise_cg`) stops at the relative residual ``tol``
    *and* when its estimate of every Ψᵢ's relative error is below
    :data:`~._krylov.POINTWISE_ERROR`, so the smallest Ψ keeps its digits
    whatever the range of W or of the boundary data (with q = 0 the estimate W
    is flat while Ψ spans the boundary data's range); entries below
    ``e^{−spread}`` (the range of W and of the finite φ over λ, plus 3 decades:
    a P2 undershoot, a basis function that decays faster than W) get that much
    absolute accuracy, and ``info["spread"]`` tells :func:`~._sweeps.sweep_solve`
    to sweep again where V spans more. For
    an M-matrix the discrete maximum principle bounds Ψ by the boundary values
    (above always, below too where the rows sum to zero); the iterate is
    projected onto those bounds, which only moves it towards the discrete
    solution. ``warm``: CG starts from ``Ψ = e^{(w0 − W)/λ}`` (W an earlier
    solution) instead of 0. Returns Φ like :func:`scaled_solve`.
    """
    n = Aii.shape[0]
    w0 = Wi.min()
    rhs = -np.bincount(AIB.row, AIB.data * np.exp((w0 - phi[AIB.col]) / lam), minlength=n)
    nb = max(float(np.linalg.norm(rhs)), 1e-300)
    x0 = np.exp((w0 - Wi) / lam) if warm else None
    # Ψ has relative accuracy down to e^{−spread} (W's and the finite boundary data's
    # range, and 3 decades more), absolute accuracy below it (see sweep_solve)
    top = max(float(Wi.max()), float(np.max(phi[np.isfinite(phi)], initial=w0)))
    spread = (top - w0) / lam + np.log(1e3)
    info["spread"] = spread
    # (a floor that underflows to 0 would leave 0/0 in the estimate where Ψ underflows)
    cg_kw = {"tol": tol, "floor": max(float(np.exp(-spread)), float(np.finfo(float).tiny))}
    old = None if reuse is None else reuse.get("sa")
    if old is not None and old.levels[0].A.shape == Aii.shape:
        # the hierarchy of an earlier sweep (a re-fitted matrix differs on the diagonal)
        with np.errstate(all="ignore"):
            psi, res, est = pointwise_cg(Aii, rhs, old.aspreconditioner(cycle="V"), x0=x0,
                                         maxiter=REUSE_MAXITER, **cg_kw)
        rel = float(np.linalg.norm(rhs - Aii @ psi) / nb)
        if np.all(np.isfinite(psi)) and rel <= 10 * tol and est <= POINTWISE_ERROR:
            info.update(method="sa-cg reused (unscaled, symmetric)", iterations=len(res) - 1,
                        residual=rel, levels=len(old.levels), reused=True, pointwise=est)
            return _clip_symmetric(Aii, AIB, Wi, phi, lam, w0, psi, info)
    ml = sa_hierarchy(Aii, P)
    if reuse is not None:
        reuse.clear()
        reuse["sa"] = ml
    psi, res, est = pointwise_cg(Aii, rhs, ml.aspreconditioner(cycle="V"), x0=x0,
                                 maxiter=maxiter, **cg_kw)
    rel = float(np.linalg.norm(rhs - Aii @ psi) / nb)
    info.update(method="sa-cg (unscaled, symmetric" + (", P1 coarse level)" if P is not None
                                                        else ")"),
                iterations=len(res) - 1, residual=rel, levels=len(ml.levels), pointwise=est)
    if not (rel <= 10 * tol and est <= 10 * POINTWISE_ERROR):
        what = f"{est:.2e}" if np.isfinite(est) else "not estimated yet (3 steps needed)"
        raise SolverError(f"AMG-Krylov did not converge: relative residual {rel:.2e} (tol={tol:g}) "
                          f"and relative error of Ψ {what} (bound {POINTWISE_ERROR:g}) after "
                          f"{len(res) - 1} iterations (maxiter={maxiter}); raise maxiter, try "
                          "solver='direct' or a finer/better-shaped mesh")
    return _clip_symmetric(Aii, AIB, Wi, phi, lam, w0, psi, info)


def _clip_symmetric(Aii, AIB, Wi, phi, lam, w0, psi, info):
    """Project Ψ onto the maximum-principle bounds (an M-matrix); return Φ."""
    n = Aii.shape[0]
    no_positive = row_signs(Aii, np.ones(n, bool), 0.0)[0] == 0  # off-diagonals ≤ 0
    if no_positive and AIB.data.max(initial=0.0) <= 0:  # an M-matrix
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
                 amg: str = "auto", dim3: bool = False,
                 reuse: dict | None = None, coarse=None,
                 warm: bool = False,
                 coords: np.ndarray | None = None,
                 order: collections.abc.Callable[[], np.ndarray] | None = None) -> tuple[np.ndarray, dict]:
    """Solve ``A Ψ = 0`` with ``Ψ = exp(−φ/λ)`` on ``bdofs`` in scaled unknowns.

    Parameters
    ----------
    A : (n, n) sparse
    interior, bdofs : (ni,) int, (nb,) int
        The unknowns and the Dirichlet DOFs.
    phi, W, lam : (nb,) float, (n,) float, float
        Boundary values, the estimate of V (``W[bdofs]`` must equal ``phi``), λ.
    solver : {"auto", "direct", "amg"}
        ``"auto"``: sparse LU where :func:`direct_is_cheaper` predicts it
        (:data:`DIRECT_LIMIT` P1 unknowns in 2D, :data:`DIRECT_LIMIT_3D` in 3D,
        fewer for denser rows such as P2 — in 2D only where the unscaled
        symmetric path would take it: a 2D scaled system goes to LU up to
        :data:`DIRECT_LIMIT` unknowns at any density), else AMG. A 2D system that the
        unscaled SA + CG path takes (no drift, W within :data:`SYMMETRIC_SPREAD`·λ)
        goes to AMG from :data:`DIRECT_LIMIT_SYMMETRIC` unknowns. In 2D the scaled system
        of a problem without drift whose W spans more than
        :data:`SYMMETRIC_SPREAD`·λ goes to LU up to :data:`DIRECT_LIMIT_SCALED`
        (with drift the limit stays :data:`DIRECT_LIMIT`): measured on the
        α = 100 maze at 418k unknowns (κh = 1), SuperLU took 5 s, AIR's setup
        alone 8 s and its BiCGStab stopped at the rounding floor (1.2e−8).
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
    reuse : dict, optional
        Kept by the caller across solves of nearby systems (the sweeps of
        :func:`~._sweeps.sweep_solve`): the LU factors or the multigrid of the
        last fresh solve and the W they were built for. A later system in
        scales W' is the earlier one conjugated by ``Δ = diag(e^{−(W'−W)/λ})``
        (``Ã' = Δ⁻¹ÃΔ`` for the same A), so ``Δ⁻¹ M Δ`` preconditions BiCGStab
        from Φ = 1; it is tried first where ``|W' − W| ≤`` :data:`REUSE_SPREAD`·λ
        and kept when it converges within :data:`REUSE_MAXITER` iterations
        and the time the last fresh solve took (a re-fitted A differs only on
        the diagonal); else a fresh solve replaces it. Not used with ``solver="direct"`` (a fresh LU each time). Measured on the α = 100 maze at 418k unknowns: 2–4
        iterations, 1.4–1.7 s against 5 s for a new LU and 8 s for AIR's setup.
    coarse : (n, n_c) sparse, optional
        A coarse space for the symmetric multigrid path (P2: the P1 functions,
        :meth:`~femnav.fem.LazyBasis.coarse_prolongation`); coarse DOF ``j`` is
        DOF ``j``. Restricted to the interior DOFs and used as the first coarse level.
    warm : bool
        ``W`` is an earlier solution (a warm start): the symmetric SA + CG path
        starts from ``Ψ = e^{−W/λ}`` instead of 0. The scaled paths always start
        from Φ = 1, which is that same guess.
    coords : (ni, d) float, optional
        The unknowns' points: a sparse LU is then made in their nested-dissection
        order (:func:`~._dissect.nested_dissection`) instead of SuperLU's COLAMD.
    order : callable, optional
        ``order() -> (ni,) int``: that order, made elsewhere (see ``sweep_solve(coords=)``).

    Returns
    -------
    phi_int : (ni,) float
        Φ at the interior DOFs, ``Ψ = exp(−W/λ) Φ``.
    info : dict
        ``solver``, ``unknowns``, ``residual``, ``iterations`` (and ``method``,
        ``levels``, ``attempts``, ``upper_weight``, ``stagnated`` for AMG;
        ``clipped`` on the symmetric path; ``reused`` when a stored
        preconditioner solved it).

    Raises
    ------
    SolverError
        When every AMG-Krylov attempt failed (within :data:`TIME_BUDGET`
        seconds) and the system is too large for the direct fall-back; the
        message lists the attempts and what to change.
    """
    Wi = W[interior]
    n = len(interior)
    info = {"solver": solver, "unknowns": n}
    if n == 0:
        return np.zeros(0), info
    # A_II's asymmetry, and the scaled, row-normalised system Ã Φ = b (see scaled_system)
    # in the same pass unless the unscaled symmetric path may take the solve (within
    # SYMMETRIC_SPREAD): there Ã is made below only if a direct solve is chosen (its exps
    # were 0.34 s of a 12 s solve at 966k unknowns, unused by SA + CG)
    narrow = float(np.ptp(Wi)) / lam <= SYMMETRIC_SPREAD
    worst, big, nnz, At, b = scaled_system(A, interior, bdofs, W, phi, lam, values=not narrow)
    no_drift = worst <= 1e-12 * big
    symmetric = no_drift and narrow
    if solver == "direct":
        reuse = None  # asked for: a fresh LU every time
    if solver == "auto":
        if symmetric or dim3:
            cheap = direct_is_cheaper(n, nnz, dim3,
                                      limit=DIRECT_LIMIT_SYMMETRIC if not dim3 else None)
        else:  # 2D scaled (nonsymmetric) systems: LU to DIRECT_LIMIT unknowns at any row
            # density (P2 with drift, LU / RS + BiCGStab: 1.7 / 3.3 s at 79k, 9.7 / 25 s at 250k)
            cheap = n <= DIRECT_LIMIT
        if no_drift and not (cheap or symmetric or dim3):  # the scaled system of a large
            # spread (minimum time): LU is cheaper further (drift keeps the AMG limit)
            cheap = direct_is_cheaper(n, nnz, dim3, limit=DIRECT_LIMIT_SCALED)
        solver = "direct" if cheap else "amg"
        info["solver"] = solver
    if solver == "amg" and symmetric:
        P = None
        if coarse is not None:
            keep = interior[interior < coarse.shape[1]]
            P = sp.csr_matrix(coarse)[interior][:, keep].tocsr()
        Aint = sp.csr_matrix(A)[interior]
        return _symmetric_amg(Aint[:, interior].tocsr(), Aint[:, bdofs].tocoo(), Wi, phi, lam,
                              tol, maxiter, info, reuse, P, warm)
    if solver not in ("direct", "amg"):
        raise ProblemError(f"solver={solver!r} is not one of 'auto', 'direct', 'amg'")
    if At is None:
        _, _, _, At, b = scaled_system(A, interior, bdofs, W, phi, lam)
    if reuse is not None:
        x = _reused(At, b, Wi, lam, reuse, tol, info)
        if x is not None:
            return x, info
    Ad = _dropped(At)
    if solver == "direct":
        # the nested-dissection order pays from tens of thousands of unknowns (the floor
        # plan's 46k: 0.16 s against COLAMD's 0.25 s); below, COLAMD. SuperLU in that order
        # did not return on a 300-unknown mesh with Σ's eigenvalues 1e6 apart
        perm = (None if coords is None or Ad.shape[0] < ND_MIN_UNKNOWNS else
                nested_dissection(coords, Ad) if order is None else order())
        x, M = _direct(At, b, info, Ad, perm)
    else:
        x, M = _amg_chain(At, b, Wi, amg, dim3, tol, maxiter, info, Ad)
    if reuse is not None:
        reuse.clear()
        if M is not None:
            reuse.update(M=M, W=Wi.copy(), name=info.get("method", "lu").split(" ")[0],
                         levels=info.get("levels", 1))
    return x, info


def _reused(At, b, Wi, lam, reuse, tol, info):
    """Solve with the stored preconditioner (:func:`~._krylov.conjugated_solve`), or None."""
    M0 = reuse.get("M")
    if M0 is None or len(reuse["W"]) != len(Wi):
        return None
    dW = (Wi - reuse["W"]) / lam
    if not np.max(np.abs(dW), initial=0.0) <= REUSE_SPREAD:
        return None
    # at most the cost of the fresh solve it replaces
    x, chain = conjugated_solve(At, b, M0, np.exp(-dW), name=reuse["name"],
                                levels=reuse["levels"], tol=tol, maxiter=REUSE_MAXITER,
                                budget=max(reuse.get("seconds", TIME_BUDGET), 0.05),
                                floor=STAGNATION_RESIDUAL)
    ok = chain["converged"] or (chain["floor"] and chain["residual"] <= STAGNATION_RESIDUAL)
    if not ok:
        return None
    info.update(method=f"{reuse['name']} reused (scaled)", iterations=chain["iterations"],
                residual=chain["residual"], levels=reuse["levels"], reused=True)
    if not chain["converged"]:
        info["stagnated"] = True
    return x


def _dropped(At):
    """``At`` without its entries below :data:`DROP` (the setup matrix of LU and multigrid).

    Where κh ≫ 1 the row-scaled entries towards higher W are ``O(e^{−2κh})``
    (down to 1e−58 at κh = 50); their fill-in in the LU factors is subnormal,
    which made every triangular solve ~4× slower and tripled the fill (the
    α = 1e6 annulus, 17.7k unknowns: 1.12M → 0.36M factor entries). The
    solves still run on the full ``At`` (one refinement step after LU, the
    Krylov iterations of the multigrid), so the answer does not change.
    """
    small = np.abs(At.data) < DROP
    if not small.any():
        return At
    Ad = At.copy()
    Ad.data[small] = 0.0
    Ad.eliminate_zeros()
    return Ad


def _norm(v) -> float:
    """2-norm without overflow (entries of scaled systems reach 1e200: their squares
    overflow in a plain ``np.linalg.norm``)."""
    m = float(np.max(np.abs(v), initial=0.0))
    return m * float(np.linalg.norm(v / m)) if m > 0 and np.isfinite(m) else m


def _direct(At, b, info, Ad=None, perm=None):
    """Sparse LU of the row-scaled system (diagonal pivots preferred), of ``Ad`` (default
    ``At``; in the order ``perm`` if given, else COLAMD's) with one refinement step on ``At``."""
    # an M-matrix needs no pivoting, and row interchanges would mix rows of very
    # different scales
    Ad = At if Ad is None else Ad
    try:
        kw = dict(diag_pivot_thresh=0.0, options={"SymmetricMode": False})
        lu = (spla.splu(Ad.tocsc(), permc_spec="COLAMD", **kw) if perm is None else
              ordered_splu(Ad, perm, **kw))
    except RuntimeError as exc:
        raise SolverError(f"the sparse LU failed ({exc}); the scaled system is out of "
                          "range: refine the mesh (κh too large) or keep fitted=True") from None
    x = lu.solve(b)
    nb = max(_norm(b), 1e-300)
    r = b - At @ x
    if Ad is not At:
        xn = x + lu.solve(r)
        rn = b - At @ xn
        if _norm(rn) < _norm(r):
            x, r = xn, rn
    info["residual"] = float(_norm(r) / nb)
    info["iterations"] = 1
    return x, lu


def _amg_chain(At, b, Wi, amg, dim3, tol, maxiter, info, Ad=None):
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

    Ad = At if Ad is None else Ad  # the setup matrix (see _dropped)
    names = ("air", "rs", "sa")
    if amg not in names + ("auto",):
        raise ProblemError(f"amg={amg!r} is not one of 'auto', 'air', 'rs', 'sa'")
    weight = upper_weight(At, Wi)
    info["upper_weight"] = weight
    cache = {}

    def multigrid(name):
        def make():
            if name not in cache:
                if name == "air":
                    cache[name] = pyamg.air_solver(Ad, max_coarse=500)
                elif name == "rs":
                    cache[name] = pyamg.ruge_stuben_solver(Ad, max_coarse=500)
                else:
                    cache[name] = pyamg.smoothed_aggregation_solver(
                        Ad, symmetry="nonsymmetric", max_coarse=500)
            return cache[name].aspreconditioner(), len(cache[name].levels)
        return make

    def ordered():
        return ordered_gauss_seidel(Ad, Wi), 1

    if amg == "auto":
        primary = "air" if not dim3 and abs(At - At.T).max() > 0.5 else "rs"
    else:
        primary = amg
    other = "rs" if primary == "air" else "air"
    attempts = [(primary, multigrid(primary), "bicgstab"), (primary, multigrid(primary), "gmres"),
                (other, multigrid(other), "bicgstab"), ("ordered-gs", ordered, "gmres")]
    if amg == "auto" and weight <= TRIANGULAR_WEIGHT:
        attempts.insert(0, ("ordered-gs", ordered, "bicgstab"))
    # from Φ = 1, Ψ = e^{−W/λ} (krylov_chain drops a start worse than 0)
    x, chain = krylov_chain(At, b, attempts, tol=tol, maxiter=maxiter, accept=10 * tol,
                            budget=TIME_BUDGET, floor=STAGNATION_RESIDUAL, x0=np.ones_like(b))
    info.update(method=chain["method"], iterations=chain["iterations"], residual=chain["residual"],
                levels=chain["levels"], attempts=chain["attempts"])
    if chain["converged"]:
        return x, chain["preconditioner"]
    if chain["residual"] <= STAGNATION_RESIDUAL:
        # refinement stagnated at the rounding floor of the scaled system
        # (its entries span e^{±κh}); Φ is then accurate to about this residual
        info["stagnated"] = True
        return x, chain["preconditioner"]
    n = At.shape[0]
    if direct_is_cheaper(n, At.nnz, dim3, limit=DIRECT_FALLBACK * (0.1 if dim3 else 1.0)):
        info["attempts"].append("direct: fall-back")
        info["method"] = "direct (after AMG-Krylov failed)"
        return _direct(At, b, info, Ad)
    raise SolverError(
        f"AMG-Krylov did not converge: best relative residual {chain['residual']:.2e} "
        f"(tol={tol:g}) after {'; '.join(chain['attempts'])}; the system is too large for "
        f"the direct fall-back ({n} unknowns): try a coarser mesh (smaller κh = "
        "√(2q/(λσ²))·h), a larger lam, amg='air'/'rs'/'sa', or solver='direct'")
