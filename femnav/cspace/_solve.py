"""The C-space solve: the shared solve driver (:func:`~femnav.linalg.sweep_solve`) on ``PᵀAP``
of the periodic mesh."""


from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validate import positive_number
from ..errors import ProblemError, SolverError, warn_deprecated
from ..fem import assemble, assemble_parts, dirichlet_data, make_basis
from ..linalg import estimate_value, max_plus_bound, sweep_solve
from ..linalg import DIRECT_LIMIT_3D, SOLVER_OPTION_NAMES, SolverOptions
from ..problem import NavigationProblem
from ._field import CSpaceField
from ._layer import check_wall_layer, wall_layer
from ._mesh import CSpaceMesh, mesh_cspace
from ._space import TWO_PI, CSpace

__all__ = ["solve_cspace", "solve_cspace_problem", "DIRECT_LIMIT_3D"]  # DIRECT_LIMIT_3D: the one of femnav.linalg


def _embedding(cmesh):
    """θ on a circle of radius ℓ: the nodes ``(n, 4)`` and the map back from the
    embedding, for :func:`~femnav.linalg.estimate_value` (chords across the seam
    have the right length)."""
    ell, z = cmesh.cspace.ell, cmesh.nodes
    ang = z[:, 2] / ell
    x4 = np.column_stack([z[:, :2], ell * np.cos(ang), ell * np.sin(ang)])

    def back(x):
        return np.column_stack([x[:, :2], ell * np.mod(np.arctan2(x[:, 3], x[:, 2]), TWO_PI)])

    return x4, back


def _problem(cspace, problem, given):
    """The user's ``problem`` (checked to be on ``cspace``), or one made from ``given``."""
    given = {k: v for k, v in given.items() if v is not None}
    if problem is None:
        return NavigationProblem(cspace, **given)
    if given:
        raise ProblemError(f"solve_cspace: give either problem= or the problem's parameters, "
                           f"not both (got problem= and {sorted(given)})")
    if not isinstance(problem, NavigationProblem):
        raise ProblemError(f"problem={problem!r} must be a NavigationProblem")
    if problem.world is not cspace:
        raise ProblemError("problem: its world must be this cspace (NavigationProblem(cspace, "
                           f"...)), got a {type(problem.world).__name__}")
    return problem


def solve_cspace(cspace: CSpace, *, problem: NavigationProblem | None = None,
                 sigma: ArrayLike | None = None, lam: float | None = None,
                 alpha: float | None = None, q: Callable[..., Any] | None = None,
                 drift: Callable[..., Any] | None = None, costs: Mapping[str, Any] | None = None,
                 R: ArrayLike | None = None, G: ArrayLike | Callable[..., Any] | None = None,
                 degenerate: bool | None = None, dirichlet: str | None = None,
                 h: float | None = None, n_theta: int = 18, mesh: CSpaceMesh | None = None,
                 **legacy: Any) -> CSpaceField:
    """Deprecated: ``fn.solve(fn.NavigationProblem(cspace, ...), h, n_theta=...)``.

    Keeps working for one release (a :class:`~femnav.errors.FemnavDeprecationWarning`);
    the problem's parameters build ``NavigationProblem(cspace, ...)`` and the solver
    keywords (``solver``, ``tol``, ``maxiter``, ``amg``, ``max_sweeps``) a
    :class:`~femnav.SolverOptions` (or pass ``options=``).
    """
    warn_deprecated("fn.solve_cspace(cspace, ...)",
                    "fn.solve(fn.NavigationProblem(cspace, ...), h, n_theta=...)")
    options = legacy.pop("options", None)
    bad = sorted(set(legacy) - set(SOLVER_OPTION_NAMES))
    if bad:
        raise ProblemError(f"solve_cspace got an unknown keyword {bad[0]!r}")
    if legacy:
        options = (options or SolverOptions()).replace(**legacy)
    problem = _problem(cspace, problem, dict(
        sigma=sigma, lam=lam, alpha=alpha, q=q, drift=drift, costs=costs, R=R, G=G,
        degenerate=degenerate, dirichlet=dirichlet))
    return solve_cspace_problem(problem, h, n_theta=n_theta, mesh=mesh, options=options)


def solve_cspace_problem(problem: NavigationProblem, h: float | None = None, *,
                         n_theta: int = 18, mesh: CSpaceMesh | None = None,
                         options: SolverOptions | None = None,
                         check_layer: bool = True) -> CSpaceField:
    """Solve the navigation PDE on the periodic C-space; return a :class:`CSpaceField`.

    The C-space route of :func:`femnav.solve`.

    Parameters
    ----------
    problem : NavigationProblem
        On a :class:`CSpace` (``NavigationProblem(cspace, ...)``): Σ in scaled
        coordinates ``(x, y, ℓ_θ θ)`` (R = λΣ⁻¹ there); ``q``, ``drift``, ``G``
        and callable costs take scaled points ``(N, 3)``; parts are
        ``cspace.part_names``.
    h, n_theta : float, int
        Mesh (ignored when ``mesh`` is given); default ``h = cspace.scale / 40``.
    mesh : CSpaceMesh, optional
    options : SolverOptions, optional
        ``solver="auto"``: direct up to :data:`DIRECT_LIMIT_3D` unknowns (the 3D
        limit of :func:`~femnav.linalg.scaled_solve`), else AMG; ``max_sweeps``
        re-scalings of the unknowns (:func:`~femnav.linalg.sweep_solve`);
        ``fitted``, ``fit_rtol``, ``fit_kh`` and ``monotone`` do not apply.
    check_layer : bool
        Warn (:class:`~femnav.FemnavWarning`) when the wall layer next to the
        C-obstacles is thinner than the labelling resolution ρ, so that closed-loop
        rollouts cost more than V (:func:`~femnav.cspace._layer.wall_layer`; the
        numbers are in ``info["wall_layer"]`` either way).

    Returns
    -------
    CSpaceField

    Raises
    ------
    ProblemError
        A problem not on a C-space, a bad ``h`` or ``n_theta``.
    SolverError
        No boundary value, or a solve that loses positivity.
    """
    cspace = problem.world
    if not isinstance(cspace, CSpace):
        raise ProblemError(f"problem: its world must be a CSpace, got a "
                           f"{type(cspace).__name__}")
    opts = SolverOptions() if options is None else options
    max_sweeps, solver, tol, maxiter, amg = (opts.max_sweeps, opts.solver, opts.tol,
                                             opts.maxiter, opts.amg)
    timing = {}
    t0 = time.perf_counter()
    if mesh is None:
        h = cspace.scale / 40 if h is None else positive_number("h", h, ProblemError)
        mesh = mesh_cspace(cspace, h, n_theta)
    cmesh = mesh
    timing["mesh"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    basis = make_basis(cmesh.wmesh, 1)
    A = assemble(problem, basis, parts=assemble_parts(problem, basis))
    P = cmesh.P
    Ar = (P.T @ A @ P).tocsr()
    nr = Ar.shape[0]
    phi = np.full(nr, np.inf)
    fd, fphi = dirichlet_data(problem, cmesh.wmesh, basis)
    np.fmin.at(phi, fd % nr, fphi)
    x = cmesh.nodes
    labelled = cmesh.labels >= 0
    if problem.dirichlet == "exit":  # boundary vertices: dirichlet_data's exit rule decides
        w = cmesh.wmesh
        labelled[np.unique(w.facets[:, w.boundary_facets()]) % nr] = False
    cost = problem.dirichlet_cost if problem.degenerate else problem.boundary_cost
    for k, name in enumerate(cspace.part_names):
        sel = np.flatnonzero(labelled & (cmesh.labels == k))
        if sel.size:
            phi[sel] = np.fmin(phi[sel], cost(name, x[sel]))  # NaN: not imposed here
    bd = np.flatnonzero(np.isfinite(phi))
    if bd.size == 0:
        raise SolverError("no node carries a boundary value; nothing fixes the solution")
    phib, interior = phi[bd], np.flatnonzero(~np.isfinite(phi))
    timing["assemble"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    x4, back = _embedding(cmesh)
    S, S4 = problem.sigma, np.zeros((4, 4))
    S4[:2, :2], S4[2, 2], S4[3, 3] = S[:2, :2], S[2, 2], S[2, 2]
    W = np.minimum(estimate_value(problem, Ar, x4, bd, phib, sigma=S4, to_x=back),
                   max_plus_bound(Ar, bd, phib, problem.lam))
    W, info = sweep_solve(Ar, interior, bd, phib, W, problem.lam, max_sweeps=max_sweeps,
                          what="the C-space solve", unit="DOFs",
                          hint="refine the mesh (h, n_theta)", solver=solver, tol=tol,
                          maxiter=maxiter, amg=amg, dim3=True)
    timing["solve"] = time.perf_counter() - t0
    layer = wall_layer(cmesh, W, problem.lam, h)
    info.update(seconds=timing, mesh=dict(cmesh.stats), wall_layer=layer)
    if check_layer:
        check_wall_layer(layer)
    return CSpaceField.from_values(cmesh, problem, W, info, basis=basis)
