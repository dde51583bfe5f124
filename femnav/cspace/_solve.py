"""The C-space solve: the shared scaled solve on ``PᵀAP`` of the periodic mesh."""


from __future__ import annotations

import time
from dataclasses import dataclass
from functools import cached_property
from types import SimpleNamespace

import numpy as np

from ..errors import SolverError
from ..field import NavigationField
from ..pde import assemble, assemble_parts, dirichlet_data, make_basis
from ..pde import estimate_value, max_plus_bound, scaled_solve
from ..pde import NavigationProblem
from ._field import CSpaceField
from ._mesh import mesh_cspace
from ._space import TWO_PI, CSpace

__all__ = ["solve_cspace", "DIRECT_LIMIT_3D"]

DIRECT_LIMIT_3D = 30_000  # reduced unknowns up to which solver="auto" is a direct solve


@dataclass(frozen=True, eq=False)
class _PeriodicField(NavigationField):
    """NavigationField on the unreduced mesh with the periodic recovered gradient."""

    cmesh: object = None

    @cached_property
    def locator(self):
        return self.cmesh.locator

    @cached_property
    def nodal_gradient(self):
        return self.cmesh.periodic_gradient(self.V[: self.cmesh.n_theta * self.cmesh.n2])


def _estimate(problem, A, cmesh, bdofs, phi):
    """:func:`~femnav.solve.estimate_value` with θ embedded on a circle of radius ℓ
    (chord lengths across the seam are right)."""
    ell, z = cmesh.cspace.ell, cmesh.nodes
    ang = z[:, 2] / ell
    x4 = np.column_stack([z[:, :2], ell * np.cos(ang), ell * np.sin(ang)])
    S = problem.sigma
    S4 = np.zeros((4, 4))
    S4[:2, :2], S4[2, 2], S4[3, 3] = S[:2, :2], S[2, 2], S[2, 2]

    def back(x):
        return np.column_stack([x[:, :2], ell * np.mod(np.arctan2(x[:, 3], x[:, 2]), TWO_PI)])

    proxy = SimpleNamespace(sigma=S4, lam=problem.lam, alpha=problem.alpha, q=problem.q,
                            state_cost=lambda x: problem.state_cost(back(x)))
    return estimate_value(proxy, A, x4, bdofs, phi)


def solve_cspace(cspace: CSpace, *, sigma, lam, alpha=0.0, q=None, drift=None, costs=None,
                 h=None, n_theta=18, mesh=None, solver="auto", tol=1e-10):
    """Solve the navigation PDE on the periodic C-space; return a :class:`CSpaceField`.

    Parameters
    ----------
    cspace : CSpace
    sigma : float or (3, 3) float
        Σ in scaled coordinates ``(x, y, ℓ_θ θ)``; R = λΣ⁻¹ there.
    lam, alpha, q, drift, costs
        As for :class:`~femnav.NavigationProblem` (``q``, ``drift`` and callable
        costs take scaled points ``(N, 3)``); parts are ``cspace.part_names``.
    h, n_theta : float, int
        Mesh (ignored when ``mesh`` is given).
    mesh : CSpaceMesh, optional
    solver : {"auto", "direct", "amg"}
        "auto": direct up to :data:`DIRECT_LIMIT_3D` unknowns.
    """
    timing = {}
    t0 = time.perf_counter()
    cmesh = mesh if mesh is not None else mesh_cspace(cspace, h or cspace.scale / 40, n_theta)
    timing["mesh"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    problem = NavigationProblem(cspace, sigma=sigma, lam=lam, alpha=alpha, q=q, drift=drift,
                                costs=costs or {})
    basis = make_basis(cmesh.wmesh, 1)
    A = assemble(problem, basis, parts=assemble_parts(problem, basis))
    P = cmesh.P
    Ar = (P.T @ A @ P).tocsr()
    nr = Ar.shape[0]
    phi = np.full(nr, np.inf)
    fd, fphi = dirichlet_data(problem, cmesh.wmesh, basis)
    np.fmin.at(phi, fd % nr, fphi)
    x = cmesh.nodes
    for k, name in enumerate(cspace.part_names):
        sel = np.flatnonzero(cmesh.labels == k)
        if sel.size:
            phi[sel] = np.fmin(phi[sel], problem.boundary_cost(name, x[sel]))
    bd = np.flatnonzero(np.isfinite(phi))
    if bd.size == 0:
        raise SolverError("no node carries a boundary value; nothing fixes the solution")
    phib, interior = phi[bd], np.flatnonzero(~np.isfinite(phi))
    timing["assemble"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    W = np.minimum(_estimate(problem, Ar, cmesh, bd, phib), max_plus_bound(Ar, bd, phib, lam))
    W[bd] = phib
    if solver == "auto":
        solver = "direct" if len(interior) <= DIRECT_LIMIT_3D else "amg"
    info = {}
    for sweep in range(3):
        Phi, info = scaled_solve(Ar, interior, bd, phib, W, problem.lam, solver=solver, tol=tol)
        if not np.all(np.isfinite(Phi) & (Phi > 0)):
            raise SolverError(f"the C-space solve lost positivity (min Φ = {np.nanmin(Phi):.3g})")
        W = W.copy()
        W[interior] -= problem.lam * np.log(Phi)
        if Phi.size == 0 or np.ptp(np.log(Phi)) < 30:
            break
    timing["solve"] = time.perf_counter() - t0
    info.update(sweeps=sweep + 1, seconds=timing, mesh=dict(cmesh.stats))
    nav = _PeriodicField(problem=problem, wmesh=cmesh.wmesh, basis=basis, V=P @ W, info=info,
                         cmesh=cmesh)
    return CSpaceField(cspace, cmesh, problem, W, nav, info)
