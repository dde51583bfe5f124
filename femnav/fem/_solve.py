"""The mesh solve: mesh → assemble → estimate of V → sweeps of scaled solves → field.

The linear algebra is in :mod:`femnav.linalg` (the scaled solve, the estimates of
V, the sweeps, the positivity check and local repair of the maximum principle,
shared with the grid and C-space solves).
"""

from __future__ import annotations

import time
import warnings
from typing import TYPE_CHECKING, Any

import numpy as np

from .._progress import stage
from .._simplex import longest_edge, signed_volumes
from .._validate import positive_number
from ..errors import FemnavWarning, MeshError, ProblemError, SolverError
from ..geometry import ImplicitWorld
from ..mesh import WorldMesh, check_mesh_matches, components_without_goal, mesh_world
from ._assemble import assemble, assemble_parts, dirichlet_data, smooth_nodal, wave_vectors
from ._basis import make_basis
from ..linalg import (REPAIR_LIMIT, SolverOptions, complement, estimate_value, row_signs,
                      sweep_solve, warm_value)
from ..problem import NavigationProblem

if TYPE_CHECKING:
    from ._field import NavigationField

__all__ = ["solve_mesh", "mesh_for", "KH_LIMIT", "DEFAULT_H_DIVISOR"]

#: h when none is given: the world's size (its bounding-box diagonal) over this —
#: a first solve that takes seconds in 2D and shows the layout of V
DEFAULT_H_DIVISOR = 50
KH_LIMIT = 300.0  # largest κh (longest edge) a solve accepts: the scaled entries reach e^{±2κh}


def mesh_for(problem: NavigationProblem, h: float | None = None, *, goal_h: float | None = None,
             mesher: str | None = None, max_elements: int | None = None) -> WorldMesh:
    """The mesh :func:`solve_mesh` makes for a problem: of its world at ``h`` (default the
    world's size / :data:`DEFAULT_H_DIVISOR`), stretched by an anisotropic Σ (Delaunay
    in the Σ⁻¹ metric), aligned with a singular Σ's eigenvectors where it has one."""
    if h is None:
        h = problem.world.scale / DEFAULT_H_DIVISOR
    kw: dict[str, Any] = {} if max_elements is None else {"max_elements": max_elements}
    if mesher is not None:
        kw["mesher"] = mesher
    S = problem.sigma
    # a singular Σ has no metric to stretch the mesh by (see _singular_mesh)
    aniso = not np.allclose(S, S[0, 0] * np.eye(len(S))) and not problem.singular
    make = mesh_world
    if problem.dim == 3:
        from ..mesh import mesh_world3d as make
    mesh = _singular_mesh(problem, h) if problem.singular else None
    if mesh is None:
        mesh = make(problem.world, h, goal_h=goal_h, sigma=S if aniso else None, **kw)
    return mesh


def solve_mesh(problem: NavigationProblem, h: float | None = None, *, order: int = 1,
               mesh: WorldMesh | None = None, goal_h: float | None = None,
               max_elements: int | None = None, mesher: str | None = None,
               initial: NavigationField | None = None,
               options: SolverOptions | None = None) -> NavigationField:
    """Solve a navigation problem on a body-fitted mesh; return its :class:`NavigationField`.

    The mesh route of :func:`femnav.solve` (a :class:`~femnav.World` or a
    :class:`~femnav.World3D`).

    Parameters
    ----------
    problem : NavigationProblem
    h : float
        Mesh size (ignored when ``mesh`` is given). Default: domain size / 50.
        Any real number > 0 (numpy scalars too).
    order : {1, 2}
        P1 (maximum principle) or P2 (isoparametric, higher order).
    mesh : WorldMesh, optional
        A mesh made by :func:`~femnav.mesh.mesh_world` or read by
        :func:`~femnav.mesh.load_mesh`.
    goal_h : float, optional
        Finer mesh size at the goals. Where κh ≫ 1 the relative error of V is
        largest in the first ring of nodes around a curved goal (measured on
        the exact annulus with α = 1e6, κh ≈ 70: 3.2 % at h = 0.05, 1.0 % with
        goal_h = 0.01).
    max_elements : int, optional
        Mesh budget (see :func:`~femnav.mesh.mesh_world`).
    mesher : str, optional
        The mesher that makes the mesh (ignored when ``mesh`` is given):
        ``"triangle"``, ``"cdt"`` or ``"gmsh"`` in 2D, ``"tetgen"`` or
        ``"gmsh"`` in 3D (see :func:`~femnav.mesh.mesh_world`,
        :func:`~femnav.mesh.mesh_world3d`). Default: their default.
    initial : NavigationField, optional
        Warm start: a field of the same world (another mesh, order or λ), whose
        V at the new DOFs replaces the graph estimate of V
        (:func:`~femnav.linalg.estimate_value`) as the scaling of the solve and
        the first sweep's plane-wave directions (:func:`~femnav.linalg.warm_value`:
        the boundary DOFs keep φ, a costly wall's layer is not carried over);
        the symmetric SA + CG path starts from Ψ = e^{−W/λ} up to a constant
        (``scaled_solve(warm=True)``). The solution does not depend on it, up
        to the solve's tolerances (``tol``, and ``fit_rtol`` for fitted sweeps).
        Measured on adaptive sequences (``tests/benchmarks/adapt.py``, case
        ``warm``): SA + CG 16 → 10–14 iterations, the α = 100 maze's fitted
        sweeps 5 → 3–4 per mesh; a direct solve gains nothing.
    options : SolverOptions, optional
        On meshes: ``fitted`` is the plane-wave fitted reaction of P1 with a state
        cost (:func:`fitted_reaction`) along ∇V, updated from the previous sweep's
        V until V changes by less than ``fit_rtol`` × its range (at most
        ``max_sweeps`` solves; Anderson-mixed, they stop early with a
        :class:`FemnavWarning` when the change stops falling, see
        :func:`~femnav.linalg.sweep_solve`); not used where the largest κh
        (κ = √(2q/(λ σ²_min)), h the longest edge) is below ``fit_kh``.
        ``monotone`` (P1): ``True`` removes every positive off-diagonal entry of the
        matrix by adding the least symmetric zero-row-sum diffusion
        (:func:`~femnav.linalg.enforce_m_matrix` without a cap): the maximum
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

    Raises
    ------
    ProblemError
        A bad ``h``, ``goal_h`` or ``order``; an ``initial`` that is not a
        NavigationField of this problem's world; a state cost too large for the
        mesh: κh > :data:`KH_LIMIT` with κ = √(2 max q/(λ σ²_min)) and h the
        longest edge (the scaled system's entries and the fitted reaction reach
        e^{±2κh}, which leaves double range near κh ≈ 350; measured on the exact
        annulus: α = 1e8 at κh = 707 gave V 11 % off with stalled sweeps,
        q ≡ 1e300 a V wrong by 146 orders of magnitude without an error). The
        message gives the largest accepted α (or max q) for the mesh and the h
        that would take the given one.
    MeshError
        A mesh over budget, or a mesher failure.
    SolverError
        A solve that does not converge or loses positivity.
    """
    from ._field import NavigationField

    opts = SolverOptions() if options is None else options
    solver, tol, maxiter, amg = opts.solver, opts.tol, opts.maxiter, opts.amg
    fitted, max_sweeps, fit_rtol, fit_kh = opts.fitted, opts.max_sweeps, opts.fit_rtol, opts.fit_kh
    monotone = opts.monotone
    if order not in (1, 2):
        raise ProblemError(f"order={order!r} must be 1 or 2")
    if initial is not None:
        _check_initial(initial, problem, NavigationField)
    if isinstance(problem.world, ImplicitWorld):
        raise ProblemError("an ImplicitWorld is solved on a Cartesian grid: use femnav.solve, "
                           "which sends it to femnav.grid")
    if h is not None:
        h = positive_number("h", h, ProblemError)
    if goal_h is not None:
        goal_h = positive_number("goal_h", goal_h, ProblemError)
    if mesh is not None and not isinstance(mesh, WorldMesh):
        raise ProblemError(f"mesh={mesh!r} must be a WorldMesh (from femnav.mesh_world, "
                        "mesh_world3d, grid_mesh or load_mesh)")
    timing = {}
    with stage("solve: mesh"):
        t0 = time.perf_counter()
        if mesh is not None:
            check_mesh_matches(mesh, problem.world)
        if mesh is None:
            mesh = mesh_for(problem, h, goal_h=goal_h, mesher=mesher, max_elements=max_elements)
        timing["mesh"] = time.perf_counter() - t0
    for piece in components_without_goal(mesh):
        costs = {n: problem.cost_of(n) for n in piece["parts"]}
        warnings.warn(
            f"a piece of free space ({piece['n_cells']} cells, around "
            f"{np.round(piece['point'], 3).tolist()}) is not connected to any goal; "
            f"its V is set by its boundary costs {costs}, so a robot there cannot reach "
            "a goal", FemnavWarning, stacklevel=2)

    with stage("solve: assemble"):
        t0 = time.perf_counter()
        basis = make_basis(mesh, order)
        p1 = order == 1
        parts = assemble_parts(problem, basis, lumped=p1)
        A = assemble(problem, basis, lumped=p1, upwind=p1, parts=parts, monotone=monotone is True and p1)
        bdofs, phi = dirichlet_data(problem, mesh, basis)
        if len(bdofs) == 0:
            raise SolverError("the mesh has no boundary DOFs; nothing fixes the solution")
        if p1:  # under "auto" the repair's own warning (if any) says it, once
            info_m = _check_m_matrix(A, bdofs, singular=problem.singular,
                                     warn=monotone is False or problem.singular)
        timing["assemble"] = time.perf_counter() - t0

    with stage("solve: linear solves"):
        t0 = time.perf_counter()
        x = basis.doflocs.T
        n = basis.N
        interior = complement(n, bdofs)
        kh = _kappa_h(problem, mesh, parts["q"])
        W = (estimate_value(problem, A, x, bdofs, phi) if initial is None else
             warm_value(initial, x, bdofs, phi))
        # plane-wave fitting only matters where κh is not small
        fit = fitted and p1 and parts["M"] is not None and kh > fit_kh

        if fit:  # the mesh's gradient maps and cell volumes, once for all refits
            from ._recover import gradient_averager

            pm, tm = mesh.mesh.p.T, mesh.mesh.t.T
            nodal_gradient, volumes = gradient_averager(pm, tm), np.abs(signed_volumes(pm, tm))

        def refit(W):
            g = smooth_nodal(mesh.mesh, nodal_gradient(W), volumes=volumes)
            return assemble(problem, basis, parts=parts, wave=wave_vectors(problem, x, g, parts["q"]),
                            monotone=monotone is True)

        hint = ("use order=1 (maximum principle) or refine the mesh" if order == 2 else
                "the matrix is not an M-matrix on this mesh (3D or loaded meshes); pass "
                "options=fn.SolverOptions(monotone=True) (CLI: --monotone on) to enforce the "
                "maximum principle")
        V, info = sweep_solve(A, interior, bdofs, phi, W, problem.lam,
                              max_sweeps=max_sweeps, refit=refit if fit else None,
                              fit_rtol=fit_rtol, repair=monotone == "auto" and p1,
                              repair_limit=REPAIR_LIMIT, what="the solve", unit="DOFs", hint=hint,
                              solver=solver, tol=tol, maxiter=maxiter, amg=amg,
                              dim3=problem.dim == 3, coarse=basis.coarse_prolongation(),
                              warm=initial is not None, coords=x if _round_noise(problem) else None)
        if "monotone_repaired" in info:
            warnings.warn(f"the P1 matrix is not an M-matrix on this mesh and the solve lost "
                          f"positivity; repaired the maximum principle at {info['monotone_repaired']} "
                          f"of {n} DOFs (first-order there); to enforce it everywhere pass "
                          "options=fn.SolverOptions(monotone=True) (CLI: --monotone on); on "
                          "tetrahedral meshes refining does not remove it",
                          FemnavWarning, stacklevel=2)
        timing["solve"] = time.perf_counter() - t0
    info["seconds"] = timing
    info["warm"] = initial is not None
    if p1:
        info["m_matrix"] = info_m
    info["mesh"] = dict(mesh.stats)
    return NavigationField(problem=problem, wmesh=mesh, basis=basis, V=V, info=info,
                           G=getattr(problem, "G", None))


def _check_initial(initial, problem, field_type) -> None:
    """A :class:`ProblemError` unless ``initial`` is a field of ``problem``'s world: the
    same world object, or one of the same dimension and part names whose mesh
    :func:`~femnav.mesh.check_mesh_matches` accepts."""
    if not isinstance(initial, field_type):
        raise ProblemError(f"initial={type(initial).__name__} must be a NavigationField (a "
                           "previous solve of the same world) or None")
    old = initial.problem.world
    if old is problem.world:
        return
    why = None
    if initial.dim != problem.dim:
        why = f"it is {initial.dim}D, the problem {problem.dim}D"
    elif tuple(getattr(old, "part_names", ())) != tuple(getattr(problem.world, "part_names", ())):
        why = (f"its parts {list(getattr(old, 'part_names', ()))} differ from the world's "
               f"{list(getattr(problem.world, 'part_names', ()))}")
    else:
        try:
            check_mesh_matches(initial.wmesh, problem.world)
        except MeshError as exc:
            why = str(exc)
    if why is not None:
        raise ProblemError(f"initial= must be a field of the problem's world: {why}")


def _round_noise(problem) -> bool:
    """Whether Σ's eigenvalues are within 100 of each other: the direct solve then orders
    by nested dissection of the DOF points (:func:`femnav.linalg.nested_dissection`).
    On a mesh made in the metric of a Σ with eigenvalues 1e6 apart SuperLU did not
    return in that order (COLAMD's there)."""
    ev = np.linalg.eigvalsh(np.asarray(problem.sigma, float))
    return bool(ev[0] > 0 and ev[-1] <= 100 * ev[0])


def _kappa_h(problem, mesh, q_over_lam) -> float:
    """The largest κh, κ = √(2q/(λσ²_min)) and h the longest edge; a
    :class:`ProblemError` naming ``alpha`` (or ``q``) past :data:`KH_LIMIT`."""
    if q_over_lam is None or len(q_over_lam) == 0:
        return 0.0
    hmax = longest_edge(mesh.mesh.p.T, mesh.mesh.t.T)
    ev = np.linalg.eigvalsh(problem.sigma)
    smin = ev[ev > 1e-12 * ev[-1]][0]  # the smallest diffusion that acts
    with np.errstate(over="ignore"):
        qmax = float(np.max(q_over_lam))
        kh = float(np.sqrt(2 * qmax / smin) * hmax)
    if kh <= KH_LIMIT:
        return kh
    lam = problem.lam
    largest = KH_LIMIT ** 2 * lam * smin / (2 * hmax ** 2)
    with np.errstate(over="ignore", divide="ignore"):
        need = KH_LIMIT / np.sqrt(2 * qmax / smin)
    what = (f"alpha={problem.alpha:g}" if problem.q is None else
            f"q (largest value {qmax * lam:.3g})")
    limit = "alpha" if problem.q is None else "max q"
    raise ProblemError(
        f"{what} is too large for this mesh: κh = √(2q/(λσ²_min))·h = {kh:.3g} exceeds "
        f"{KH_LIMIT:g} (h = {hmax:.3g} the longest edge, λ = {lam:g}), beyond which the "
        f"scaled system leaves double range (its entries reach e^(±2κh)); accepted: {limit} "
        f"≤ {largest:.3g} on this mesh, or refine the mesh to h ≤ {need:.3g}")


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
    from ..mesh import grid_mesh

    try:
        return grid_mesh(problem.world, h)
    except MeshError:
        return None


def _check_m_matrix(A, bdofs, singular=False, warn=True) -> bool:
    """Whether the interior rows of ``A`` have off-diagonals ≤ 0 and row sums ≥ 0;
    warn (:class:`FemnavWarning`, when ``warn``) when not: the maximum principle is not
    guaranteed."""
    interior = np.ones(A.shape[0], bool)
    interior[bdofs] = False
    n_pos, n_neg, worst = row_signs(A, interior)
    if not (n_pos or n_neg):
        return True
    if not warn:
        return False
    why = ("with a singular sigma use a mesh aligned with its eigenvectors "
           "(femnav.mesh.grid_mesh for rectilinear worlds)" if singular else
           "SolverOptions(monotone='auto') repairs it where a solve loses positivity; "
           "SolverOptions(monotone=True) (CLI: --monotone on) enforces it everywhere")
    warnings.warn(f"the P1 matrix is not an M-matrix: {n_pos} positive off-diagonal "
                  f"entries (up to {worst:.3g} of the diagonal) and {n_neg} "
                  f"negative row sums on interior rows; the maximum principle is not guaranteed; "
                  f"{why}", FemnavWarning, stacklevel=3)
    return False
