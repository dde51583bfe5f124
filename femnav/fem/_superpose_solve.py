"""The basis solves of :func:`solve_basis`: one scaled solve per group of boundary DOFs.

The representation and the composition are in :mod:`._superpose` (its module
notes say what is exact); here the groups are found (``dirichlet_data`` with
trial costs, so the exit rule and :class:`~femnav.Condition` masks are kept),
the operator of the reference solve is frozen, and each group is solved by the
sweeps of :func:`~femnav.linalg.sweep_solve` (P1) or signed scaled solves (P2).
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Sequence
from typing import Any
from dataclasses import replace

import numpy as np
import scipy.sparse as sp

from ..errors import FemnavWarning, ProblemError, SolverError
from ..field import PSI_FLOOR
from ..mesh import WorldMesh
from ._assemble import assemble, assemble_parts, dirichlet_data, smooth_nodal, wave_vectors
from ._solve import solve_mesh
from ..linalg import (LOG_SPREAD, SOLVER_OPTION_NAMES, SolverOptions, complement,
                      estimate_value, max_plus_bound, options_from, scaled_solve, sweep_solve)
from ..linalg._linear import DIRECT_FALLBACK, direct_is_cheaper
from ..problem import NO_CONDITION, Condition, NavigationProblem
from ._superpose import SuperpositionBasis

__all__ = ["solve_basis"]


def solve_basis(problem: NavigationProblem, h: float | None = None, *,
                parts: Sequence[str] | None = None, order: int = 1, mesh: WorldMesh | None = None,
                goal_h: float | None = None, max_elements: int | None = None,
                options: SolverOptions | None = None, **legacy: Any) -> SuperpositionBasis:
    """Solve once per group of boundary DOFs; compose fields for any constant costs later.

    Parameters
    ----------
    problem : NavigationProblem
    h : float, optional
        Mesh size, as in :func:`~femnav.fem.solve`.
    parts : sequence of str, optional
        The parts whose costs may change (default: every part of the world).
        The others keep the problem's costs (callables allowed) and cost one
        basis function together.
    order, mesh, goal_h, max_elements
        As in :func:`femnav.solve`.
    options : SolverOptions, optional
        The reference solve's and every basis solve's (``max_sweeps`` bounds the
        basis functions' sweeps too).
    **legacy
        The solver options as keywords (``tol=...``): deprecated, use ``options``.

    Returns
    -------
    SuperpositionBasis

    Raises
    ------
    ProblemError
        ``parts`` naming no part of the world, repeating one, or a part whose
        problem cost is :data:`~femnav.NO_CONDITION` or a :class:`~femnav.Condition`.
    SolverError
        Where the reference solve repaired the maximum principle locally, or a
        basis solve lost positivity; and as :func:`~femnav.fem.solve`.
    """
    bad_kw = sorted(set(legacy) - set(SOLVER_OPTION_NAMES))
    if bad_kw:
        raise ProblemError(f"solve_basis got an unknown keyword {bad_kw[0]!r}; accepted: parts, "
                           f"order, mesh, goal_h, max_elements, options")
    opts = options_from(options, legacy, "fn.solve_basis")
    fitted, fit_kh, monotone = opts.fitted, opts.fit_kh, opts.monotone
    names = tuple(problem.world.part_names)
    parts = names if parts is None else parts
    if isinstance(parts, str) or not isinstance(parts, (list, tuple)) or \
            not all(isinstance(p, str) for p in parts):
        raise ProblemError(f"parts={parts!r} must be a list of part names of the world; "
                           f"accepted: {list(names)}")
    parts = tuple(parts)
    bad = [p for p in parts if p not in names]
    if bad or not parts or len(set(parts)) != len(parts):
        raise ProblemError(f"parts={list(parts)!r} must name distinct parts of the world "
                           f"(at least one); accepted: {list(names)}")
    for p in parts:
        c = problem.cost_of(p)
        if c is NO_CONDITION or isinstance(c, Condition):
            raise ProblemError(f"parts: {p!r} has cost {c!r}; a basis part needs a plain cost")
    t0 = time.perf_counter()
    ref = solve_mesh(problem, h, order=order, mesh=mesh, goal_h=goal_h,
                     max_elements=max_elements, options=opts)
    if "monotone_repaired" in ref.info:
        raise SolverError("solve_basis: the P1 matrix needed a local repair of the maximum "
                          f"principle ({ref.info['monotone_repaired']} DOFs), which would differ "
                          "between basis functions; pass monotone=True")
    _ = ref.locator  # built once, shared by every composed field
    t_ref = time.perf_counter() - t0
    t0 = time.perf_counter()
    A, x = _frozen_operator(problem, ref, fitted, fit_kh, monotone)
    bdofs, _ = dirichlet_data(problem, ref.wmesh, ref.basis)
    member = {p: np.isin(bdofs, _part_dofs(problem, ref, p)) for p in names}
    rest = [p for p in names if p not in parts]
    phi_rest = np.full(len(bdofs), np.inf)
    for r in rest:
        sel = member[r]
        phi_rest[sel] = np.fmin(phi_rest[sel], problem.boundary_cost(r, x[bdofs[sel]]))
    sig = np.column_stack([member[p] for p in parts])
    groups, rest_cost, dof_sets, data = [], [], [], []
    fixed = ~sig.any(axis=1)
    if fixed.any():
        groups.append(frozenset())
        rest_cost.append(0.0)
        dof_sets.append(bdofs[fixed])
        data.append(phi_rest[fixed])
    # the other groups: DOFs alike in the basis parts they touch and their fixed-part cost
    keys, which = np.unique(np.column_stack([sig[~fixed], phi_rest[~fixed]]), axis=0,
                            return_inverse=True)
    for k, key in enumerate(keys):
        groups.append(frozenset(p for p, m in zip(parts, key[:-1]) if m))
        rest_cost.append(float(key[-1]))
        dof_sets.append(bdofs[~fixed][which.ravel() == k])
        data.append(np.zeros(len(dof_sets[-1])))
    interior = complement(len(x), bdofs)
    values = np.full((len(groups), len(x)), np.inf)
    signs = np.zeros((len(groups), len(x)))
    per = []
    kw = {"solver": opts.solver, "tol": opts.tol, "maxiter": opts.maxiter, "amg": opts.amg,
          "dim3": problem.dim == 3, "max_sweeps": opts.max_sweeps}
    coupled = abs(sp.csr_matrix(A)[interior]).sum(axis=0).A1 > 0  # columns reaching unknowns
    for gi, (dofs, phi) in enumerate(zip(dof_sets, data)):
        values[gi, dofs] = phi
        signs[gi, dofs] = 1.0
        if not coupled[dofs].any():  # e.g. a corner DOF whose neighbours are all on ∂Ω
            per.append({"dofs": len(dofs), "sweeps": 0, "solver": None, "retry": None,
                        "residual": None, "negative": 0})
            continue  # Ψ_g = 0 at every unknown
        W = _estimate(problem, A, x, dofs, phi, bdofs)
        what = f"the basis solve of {sorted(groups[gi]) or 'the fixed parts'}"
        if ref.order == 1:  # an M-matrix: Ψ_g > 0, checked by the sweeps
            V, info = _positive_sweeps(A, interior, dofs, phi, W, problem.lam, what, kw)
            s = np.ones(len(interior))
        else:
            V, s, info = _signed_sweeps(A, interior, dofs, phi, W, problem.lam, what, kw)
        values[gi, interior] = V[interior]
        signs[gi, interior] = s
        per.append({"dofs": len(dofs), "sweeps": info["sweeps"],
                    "solver": info.get("method", info["solver"]), "retry": info.get("retried"),
                    "residual": info.get("residual"), "negative": int(np.sum(s < 0))})
    info = {"seconds": {"reference": t_ref, "basis": time.perf_counter() - t0},
            "groups": per, "fitted": _fit_active(problem, ref, fitted, fit_kh)}
    out = SuperpositionBasis(problem=problem, parts=parts, reference=ref, groups=tuple(groups),
                             rest_cost=np.array(rest_cost), values=values, signs=signs, info=info)
    _ = out._table  # the composition table, built once
    info["seconds"]["basis"] = time.perf_counter() - t0
    return out


def _positive_sweeps(A, interior, dofs, phi, W, lam, what, kw):
    """P1: :func:`~femnav.linalg.sweep_solve`; an AMG solve that lost positivity is repeated
    with the sparse LU (where :func:`~femnav.linalg.direct_is_cheaper` allows a fall-back).

    A basis function is 0 on every other part, so it can fall far below its
    graph estimate (which sees no absorbing boundary); when that estimate spans
    less than :data:`~femnav.linalg.SYMMETRIC_SPREAD` λ the first sweep is the
    unscaled symmetric AMG solve, whose clipped iterate is then 0 where Ψ_g is
    tiny (measured: 13 of 2.3e5 DOFs behind the shelves of the warehouse at
    h = 0.025). The LU solves the scaled system, which has no such floor.
    """
    hint = "refine the mesh or pass monotone=True"
    try:
        # (where the unscaled symmetric path's tolerance did not cover the range of V_g,
        # sweep_solve itself sweeps once more, scaled by V_g)
        return sweep_solve(A, interior, dofs, phi, W, lam, what=what, hint=hint, **kw)
    except SolverError as exc:
        limit = DIRECT_FALLBACK * (0.1 if kw["dim3"] else 1.0)
        n = len(interior)
        if "lost positivity" not in str(exc) or kw["solver"] == "direct" or not \
                direct_is_cheaper(n, A.nnz * n // A.shape[0], kw["dim3"], limit=limit):
            raise
    V, info = sweep_solve(A, interior, dofs, phi, W, lam, what=what, hint=hint,
                          **{**kw, "solver": "direct"})
    info["retried"] = "direct (the AMG solve lost positivity)"
    return V, info


def _signed_sweeps(A, interior, dofs, phi, W, lam, what, kw):
    """P2: ``V_g = −λ log |Ψ_g|`` and the sign of Ψ_g by scaled solves (no maximum principle).

    A P2 basis function with data 1 on its group and 0 on the next group's DOFs
    undershoots below 0 near the jump (the sum of all of them, the solution, is
    positive), so :func:`~femnav.linalg.sweep_solve` (which checks Φ > 0) does not
    apply. The scaled solve (:func:`~femnav.linalg.scaled_solve`) is repeated with
    ``W ← W − λ log max(|Φ|, e^{−LOG_SPREAD})`` until that logarithm spans less
    than :data:`LOG_SPREAD` (at most ``max_sweeps``, as :func:`sweep_solve`
    without refitting; at least 2 after an unscaled AMG solve, see
    :func:`_positive_sweeps`). Returns V ``(n,)``, the sign of Φ ``(ni,)`` and the info.
    """
    scale = np.array(W, dtype=float)
    scale[dofs] = phi
    kw = dict(kw)
    max_sweeps = kw.pop("max_sweeps")
    for sweep in range(max_sweeps):
        Phi, info = scaled_solve(A, interior, dofs, phi, scale, lam, **kw)
        if not np.all(np.isfinite(Phi)):
            raise SolverError(f"{what} is not finite at {int(np.sum(~np.isfinite(Phi)))} DOFs; "
                              "refine the mesh or use order=1")
        mag = np.abs(Phi)
        logphi = np.log(np.maximum(mag, np.exp(-LOG_SPREAD)))
        V = scale.copy()
        V[interior] -= lam * logphi
        scaled = logphi.size == 0 or np.ptp(logphi) < LOG_SPREAD
        # after an unscaled first solve once more (see _positive_sweeps)
        if (scaled and (sweep > 0 or "unscaled" not in str(info.get("method")))) or \
                sweep == max_sweeps - 1:
            break
        scale = V
    info["sweeps"] = sweep + 1
    V[interior] = scale[interior] - lam * np.log(np.maximum(mag, PSI_FLOOR))
    return V, np.sign(Phi), info


def _estimate(problem, A, x, dofs, phi, bdofs):
    """The scaling of a basis solve: the graph estimate capped by the max-plus bound.

    Without the other groups' rows (Ψ_g = 0 there, so their rows bound nothing);
    the graph estimate alone overshoots V_g by up to ~8 % of the distance far
    from the group (e^{100s} in Φ on the screened test case), the bound is
    tight where κh ≫ 1 (see :func:`~femnav.linalg.max_plus_bound`).
    """
    W = estimate_value(problem, A, x, dofs, phi)
    if problem.q is None and problem.alpha == 0:
        return W
    keep = np.ones(A.shape[0])
    keep[np.setdiff1d(bdofs, dofs)] = 0.0
    return np.minimum(W, max_plus_bound(sp.diags(keep) @ A, dofs, phi, problem.lam))


def _part_dofs(problem, ref, part):
    """The boundary DOFs at which ``part`` imposes its cost (exit rule and masks kept)."""
    def trial(name, value):
        c = problem.cost_of(name)
        if c is NO_CONDITION:
            return c
        return Condition(value, c.where) if isinstance(c, Condition) else value

    if problem.cost_of(part) is NO_CONDITION:
        return np.zeros(0, int)
    costs = {n: trial(n, 0.0 if n == part else 1.0) for n in problem.world.part_names}
    with warnings.catch_warnings():  # the problem has warned about its G, R already
        warnings.simplefilter("ignore", FemnavWarning)
        trial_problem = replace(problem, costs=costs)
    dofs, phi = dirichlet_data(trial_problem, ref.wmesh, ref.basis)
    return dofs[phi == 0.0]


def _fit_active(problem, ref, fitted, fit_kh):
    """Whether :func:`~femnav.fem.solve` used the fitted reaction (P1, q > 0, κh > fit_kh)."""
    if not (fitted and ref.order == 1 and (problem.q is not None or problem.alpha > 0)):
        return False
    wm = ref.wmesh
    e = wm.mesh.p[:, wm.facets]
    hmax = np.max(np.linalg.norm(e[:, 0] - e[:, 1], axis=0))
    ev = np.linalg.eigvalsh(problem.sigma)
    smin = ev[ev > 1e-12 * ev[-1]][0]
    qmax = problem.state_cost(ref.basis.doflocs.T).max() / problem.lam
    return bool(np.sqrt(2 * qmax / smin) * hmax > fit_kh)


def _frozen_operator(problem, ref, fitted, fit_kh, monotone):
    """The matrix of the reference solve (the fitted reaction frozen at its V) and the DOFs."""
    from ._recover import average_gradient

    basis = ref.basis
    p1 = ref.order == 1
    x = basis.doflocs.T
    parts = assemble_parts(problem, basis, lumped=p1)
    if _fit_active(problem, ref, fitted, fit_kh):
        mesh = ref.wmesh.mesh
        g = smooth_nodal(mesh, average_gradient(mesh.p.T, mesh.t.T, ref.V))
        A = assemble(problem, basis, parts=parts, wave=wave_vectors(problem, x, g, parts["q"]),
                     monotone=monotone is True)
    else:
        A = assemble(problem, basis, lumped=p1, upwind=p1, parts=parts,
                     monotone=monotone is True and p1)
    return A, x
