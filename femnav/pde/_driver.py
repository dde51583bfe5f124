"""The scaled linear solve: V over the full dynamic range, direct or AMG.

Unknowns are scaled as ``Ψᵢ = exp(−Wᵢ/λ) Φᵢ`` with ``W`` an estimate of V (a
graph shortest path with edge weight ``√(2qλ)·|e|_{Σ⁻¹}`` from the boundary
values φ, then the previous sweep's V), rows are scaled to unit diagonal, and
``V = W − λ log Φ``. Ψ itself may underflow; V does not, and an iterative
solve's residual is measured where Φ = O(1), so it keeps relative accuracy in
Ψ (a residual stop on Ψ itself does not).
"""

from __future__ import annotations

import time
import warnings

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.sparse.csgraph import dijkstra

from ..errors import FemnavWarning, SolverError
from ..mesh import WorldMesh, components_without_goal, mesh_world
from ._assemble import (
    assemble,
    assemble_parts,
    dirichlet_data,
    enforce_m_matrix,
    make_basis,
    smooth_nodal,
    wave_vectors,
)
from ._problem import NavigationProblem

__all__ = ["solve", "scaled_solve", "estimate_value", "max_plus_bound", "DIRECT_LIMIT", "DIRECT_LIMIT_3D",
           "SYMMETRIC_SPREAD"]

DIRECT_LIMIT = 200_000  # unknowns up to which solver="auto" uses a direct solve (2D)
DIRECT_LIMIT_3D = 20_000  # the same in 3D, where sparse LU fills in much more
STAGNATION_RESIDUAL = 1e-7  # accepted when iterative refinement stops improving above tol
SYMMETRIC_SPREAD = 20.0  # max (max W − min W)/λ for the unscaled symmetric AMG path


def estimate_value(problem, A, x, bdofs, phi):
    """Graph shortest-path estimate of V on the DOF graph of ``A``."""
    n = A.shape[0]
    C = sp.triu(abs(A) + abs(A).T, k=1).tocoo()  # symmetric pattern: upwinding drops a_ij or a_ji
    i, j = C.row, C.col
    e = x[j] - x[i]
    w_, Q = np.linalg.eigh(problem.sigma)
    w_ = np.where(w_ > 1e-12 * w_[-1], w_, w_[-1])  # singular Σ: null directions as the widest
    Sinv = (Q / w_) @ Q.T
    length = np.sqrt(np.einsum("ka,ab,kb->k", e, Sinv, e))
    lam = problem.lam
    if problem.q is None and problem.alpha == 0:
        q = np.zeros(len(i))
    else:
        q = problem.state_cost(0.5 * (x[i] + x[j]))
    w = np.sqrt(2 * q * lam) * length
    tiny = 1e-12 * lam
    w = np.maximum(w, tiny)
    pmin = phi.min()
    rows = np.r_[i, j, np.full(len(bdofs), n)]
    cols = np.r_[j, i, bdofs]
    vals = np.r_[w, w, phi - pmin + tiny]
    G = sp.csr_matrix((vals, (rows, cols)), shape=(n + 1, n + 1))
    dist = dijkstra(G, directed=True, indices=n)[:n]
    if not np.all(np.isfinite(dist)):
        raise SolverError(f"{np.sum(~np.isfinite(dist))} DOFs are not connected to any "
                          "boundary; the mesh has free-floating nodes")
    return pmin + dist


def max_plus_bound(A, bdofs, phi, lam):
    """Upper bound of the discrete V from the M-matrix ``A`` itself.

    Row i gives ``Ψᵢ ≥ (|aᵢⱼ|/aᵢᵢ) Ψⱼ``, so ``Vᵢ ≤ Vⱼ + λ log(aᵢᵢ/|aᵢⱼ|)``; the
    shortest paths with these edge weights from the boundary values bound V
    from above, and are tight where κh ≫ 1 (one neighbour dominates each row).

    Returns
    -------
    (n,) float
    """
    n = A.shape[0]
    C = sp.csr_matrix(A).tocoo()
    off = (C.row != C.col) & (C.data < 0)
    diag = A.diagonal()
    i, j = C.row[off], C.col[off]
    w = lam * np.log(np.maximum(diag[i] / -C.data[off], 1.0)) + 1e-12 * lam
    isb = np.zeros(n, bool)
    isb[bdofs] = True
    keep = ~isb[i]  # boundary rows are fixed
    pmin = phi.min()
    rows = np.r_[j[keep], np.full(len(bdofs), n)]
    cols = np.r_[i[keep], bdofs]
    vals = np.r_[w[keep], phi - pmin + 1e-12 * lam]
    G = sp.csr_matrix((vals, (rows, cols)), shape=(n + 1, n + 1))
    return pmin + dijkstra(G, directed=True, indices=n)[:n]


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


def scaled_solve(A, interior, bdofs, phi, W, lam, *, solver="auto", tol=1e-10, maxiter=500,
                 amg="auto", dim3=False):
    """Solve ``A Ψ = 0`` with ``Ψ = exp(−φ/λ)`` on ``bdofs`` in scaled unknowns.

    Parameters
    ----------
    A : (n, n) sparse
    interior, bdofs : int arrays
    phi : (nb,) float
    W : (n,) float
        Estimate of V; ``W[bdofs]`` must equal ``phi``.
    lam : float
    solver : {"auto", "direct", "amg"}
        ``"auto"``: sparse LU up to :data:`DIRECT_LIMIT` unknowns, else AMG.
    amg : {"auto", "air", "rs", "sa"}
        Multigrid for nonsymmetric scaled systems (drift, or a non-constant W),
        with BiCGStab: pyamg's AIR (built for advection-like, nearly triangular
        systems — the scaled system is one when κh ≫ 1), classical Ruge–Stüben
        (cheapest setup; "auto" takes it when the row-scaled system is nearly
        symmetric, max |ã_ij − ã_ji| ≤ 0.5) or smoothed aggregation. A symmetric problem whose W spans at most
        :data:`SYMMETRIC_SPREAD`·λ is solved unscaled with smoothed aggregation
        and CG to a tolerance tightened by ``exp(−spread)``.

    Returns
    -------
    phi_int : (ni,) float
        Φ at the interior DOFs, ``Ψ = exp(−W/λ) Φ``.
    info : dict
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


REPAIR_LIMIT = 0.05  # largest share of DOFs monotone="auto" may make first-order


def solve(problem: NavigationProblem, h: float | None = None, *, order: int = 1,
          mesh: WorldMesh | None = None, goal_h: float | None = None, solver: str = "auto",
          tol: float = 1e-10, max_elements: int | None = None, fitted: bool = True,
          max_sweeps: int = 6, fit_rtol: float = 1e-4, fit_kh: float = 0.3,
          maxiter: int = 500, amg: str = "auto", monotone: bool | str = "auto"):
    """Solve a navigation problem; return its :class:`~femnav.field.NavigationField`.

    Parameters
    ----------
    problem : NavigationProblem
    h : float
        Mesh size (ignored when ``mesh`` is given). Default: domain size / 50.
    order : {1, 2}
        P1 (maximum principle) or P2 (isoparametric, higher order).
    mesh : WorldMesh, optional
        A mesh made by :func:`~femnav.mesh.mesh_world` or read by
        :func:`~femnav.mesh.load_mesh`.
    goal_h : float, optional
        Finer mesh size at the goals.
    solver : {"auto", "direct", "amg"}
    tol : float
        Relative residual of the iterative solve (on the scaled system).
    max_elements : int, optional
        Mesh budget (see :func:`~femnav.mesh.mesh_world`).
    fitted : bool
        P1 with a state cost: use the plane-wave fitted reaction
        (:func:`fitted_reaction`) along the direction of ∇V, updated from the
        previous sweep's V until V changes by less than ``fit_rtol`` × its range
        (at most ``max_sweeps`` solves). Keeps V accurate when κh ≫ 1. Not used
        when the largest κh (κ = √(2q/(λ σ²_min)), h the longest edge) is below
        ``fit_kh``, where plain lumping is as accurate.
    maxiter : int
        Iteration limit of the AMG-Krylov solve.
    amg : {"auto", "air", "rs", "sa"}
        Multigrid of the scaled nonsymmetric solve (see :func:`scaled_solve`).
    monotone : {"auto", True, False}
        P1 only. ``True``: remove every positive off-diagonal entry of the
        matrix by adding the least symmetric zero-row-sum diffusion
        (:func:`enforce_m_matrix` without a cap). Guarantees the maximum
        principle (Ψ > 0, no interior extremum) on any mesh, at the price of
        an inconsistent diffusion where entries were removed (measured on the
        3D shell: L2 rate 2.1 → 1.2 for Laplace, 2.2 → 0.3 screened).
        ``"auto"``: only where a solve lost positivity, the 1-ring of the
        offending DOFs is repaired that way and the solve repeated (a
        :class:`FemnavWarning` says how many DOFs; more than
        ``REPAIR_LIMIT`` = 5 % of the DOFs is an error). ``False``: raise a
        :class:`SolverError` instead. 2D meshes made by femnav are Delaunay in
        the Σ⁻¹ metric, so their P1 diffusion needs no repair; 3D
        tetrahedral meshes are not (about a quarter of their off-diagonals
        are positive).

    Returns
    -------
    NavigationField
    """
    from ..field import NavigationField

    if order not in (1, 2):
        raise SolverError(f"order={order!r} must be 1 or 2")
    timing = {}
    t0 = time.perf_counter()
    if mesh is None:
        if h is None:
            h = problem.world.scale / 50
        kw = {} if max_elements is None else {"max_elements": max_elements}
        S = problem.sigma
        # a singular Σ has no metric to stretch the mesh by (see _singular_mesh)
        aniso = not np.allclose(S, S[0, 0] * np.eye(len(S))) and not problem.singular
        mesher = mesh_world
        if problem.dim == 3:
            from ..mesh import mesh_world3d as mesher
        mesh = _singular_mesh(problem, h) if problem.singular else None
        if mesh is None:
            mesh = mesher(problem.world, h, goal_h=goal_h, sigma=S if aniso else None, **kw)
    timing["mesh"] = time.perf_counter() - t0
    for piece in components_without_goal(mesh):
        costs = {n: problem.cost_of(n) for n in piece["parts"]}
        warnings.warn(
            f"a piece of free space ({piece['n_cells']} cells, around "
            f"{np.round(piece['point'], 3).tolist()}) is not connected to any goal; "
            f"its V is set by its boundary costs {costs}, so a robot there cannot reach "
            "a goal", FemnavWarning, stacklevel=2)

    t0 = time.perf_counter()
    basis = make_basis(mesh, order)
    parts = assemble_parts(problem, basis, lumped=order == 1)
    if monotone not in ("auto", True, False):
        raise SolverError(f"monotone={monotone!r} must be 'auto', True or False")
    repair = np.zeros(basis.N, bool) if monotone == "auto" and order == 1 else None
    A = assemble(problem, basis, lumped=order == 1, upwind=order == 1, parts=parts,
                 monotone=monotone is True and order == 1)
    bdofs, phi = dirichlet_data(problem, mesh, basis)
    if len(bdofs) == 0:
        raise SolverError("the mesh has no boundary DOFs; nothing fixes the solution")
    if problem.singular and order == 1:
        _check_m_matrix(A, bdofs)
    timing["assemble"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    x = basis.doflocs.T
    n = basis.N
    interior = np.setdiff1d(np.arange(n), bdofs)
    lam = problem.lam
    W = estimate_value(problem, A, x, bdofs, phi)
    W[bdofs] = phi
    fit = fitted and order == 1 and parts["M"] is not None
    if fit:  # plane-wave fitting only matters where κh is not small
        e = mesh.mesh.p[:, mesh.mesh.facets]
        hmax = np.max(np.linalg.norm(e[:, 0] - e[:, 1], axis=0))
        ev = np.linalg.eigvalsh(problem.sigma)
        smin = ev[ev > 1e-12 * ev[-1]][0]  # the smallest diffusion that acts
        fit = np.sqrt(2 * parts["q"].max() / smin) * hmax > fit_kh
    info = {}
    history = []
    for sweep in range(max_sweeps if fit else 3):
        if fit:
            from ..field import average_gradient

            g = smooth_nodal(mesh.mesh, average_gradient(mesh.mesh.p.T, mesh.mesh.t.T, W))
            A = assemble(problem, basis, parts=parts, wave=wave_vectors(problem, x, g, parts["q"]),
                         monotone=monotone is True)
            if repair is not None and repair.any():
                A = enforce_m_matrix(A, where=repair)
            # the graph estimate (sweep 0) or the last V with the old directions can be
            # far from this matrix's solution where κh ≫ 1; its max-plus bound is not
            W = np.minimum(W, max_plus_bound(A, bdofs, phi, lam))
        for _attempt in range(6):
            Phi, info = scaled_solve(A, interior, bdofs, phi, W, lam, solver=solver, tol=tol,
                                     maxiter=maxiter, amg=amg, dim3=problem.dim == 3)
            bad = ~(np.isfinite(Phi) & (Phi > 0))
            if repair is None or not np.any(bad) or not np.all(np.isfinite(Phi)):
                break
            ring = np.zeros(n, bool)
            ring[interior[bad]] = True
            ring |= (abs(A) @ ring.astype(float)) > 0
            if not np.any(ring & ~repair) or (repair | ring).sum() > REPAIR_LIMIT * n:
                break  # nothing left to repair, or too much for a local repair: raise
            repair |= ring
            A = enforce_m_matrix(A, where=repair)
        if np.any(bad):
            hint = ("use order=1 (maximum principle) or refine the mesh" if order == 2 else
                    "the matrix is not an M-matrix on this mesh (3D or loaded meshes); pass "
                    "monotone=True to enforce the maximum principle, or refine the mesh")
            raise SolverError(
                f"the solve lost positivity at {bad.sum()} of {len(Phi)} DOFs "
                f"(min Φ = {np.nanmin(Phi):.3g}); {hint}")
        logphi = np.log(Phi)
        W = W.copy()
        W[interior] -= lam * logphi
        change = lam * np.max(np.abs(logphi), initial=0.0)
        history.append(change)
        if (logphi.size == 0 or np.ptp(logphi) < 30) and (
                not fit or (sweep > 0 and change <= fit_rtol * max(np.ptp(W), lam))):
            break
    V = W
    if repair is not None and repair.any():
        info["monotone_repaired"] = int(repair.sum())
        warnings.warn(f"the P1 matrix is not an M-matrix on this mesh and the solve lost "
                      f"positivity; repaired the maximum principle at {int(repair.sum())} of {n} "
                      "DOFs (first-order there); refine the mesh or pass monotone=True",
                      FemnavWarning, stacklevel=2)
    info["sweeps"] = len(history)
    info["sweep_change"] = history
    timing["solve"] = time.perf_counter() - t0
    info["seconds"] = timing
    info["mesh"] = dict(mesh.stats)
    return NavigationField(problem=problem, wmesh=mesh, basis=basis, V=V, info=info,
                           G=getattr(problem, "G", None))


def _singular_mesh(problem, h):
    """For a singular Σ: a structured mesh aligned with the axes (rectilinear 2D worlds).

    The P1 matrix of ``Tr(Σ∇²)`` with a singular Σ has positive off-diagonal
    entries on a generic triangulation, which the drift's upwinding does not
    remove (a consistent scheme cannot): right triangles with axis-parallel
    legs make them ≤ 0 for a diagonal Σ. Returns None (mesh as usual) when Σ
    is not diagonal, or the world is not 2D and rectilinear.
    """
    S = problem.sigma
    if problem.dim != 2 or not np.allclose(S, np.diag(np.diag(S))):
        return None
    from ..errors import MeshError
    from ..mesh import grid_mesh

    try:
        return grid_mesh(problem.world, h)
    except MeshError:
        return None


def _check_m_matrix(A, bdofs):
    """Warn when the interior rows of ``A`` keep positive off-diagonal entries."""
    C = sp.csr_matrix(A).tocoo()
    interior = np.ones(A.shape[0], bool)
    interior[bdofs] = False
    sel = (C.row != C.col) & interior[C.row]
    diag = np.abs(A.diagonal())
    rel = C.data[sel] / np.maximum(diag[C.row[sel]], 1e-300)
    if rel.size and rel.max() > 1e-10:
        warnings.warn(f"the P1 matrix has {np.sum(rel > 1e-10)} positive off-diagonal entries "
                      f"(up to {rel.max():.3g} of the diagonal) that the drift's upwinding does "
                      "not remove: with a singular sigma use a mesh aligned with its "
                      "eigenvectors (femnav.dynamics.grid_mesh for rectilinear worlds); the "
                      "maximum principle may fail", FemnavWarning, stacklevel=3)
