"""Assembly of the discrete operator and its Dirichlet data (scikit-fem).

Discretisation (P1, the default):

* diffusion ``½ Σ∇Ψ·∇v`` on a mesh that is Delaunay in the Σ⁻¹ metric, so its
  off-diagonal entries are ≤ 0;
* reaction ``(q/λ) Ψ v`` lumped at the vertices; where κh is not small the
  lumped weights are *fitted* to plane waves along ∇V (:func:`fitted_reaction`);
* drift ``−(f·∇Ψ) v`` with discrete upwinding: wherever the assembled matrix
  has a positive off-diagonal pair, the smallest symmetric, zero-row-sum
  artificial diffusion that removes it is added (Kuzmin's algebraic upwinding).

The result is an M-matrix with non-negative row sums, so the discrete maximum
principle holds: Ψ > 0 and V has no interior local minimum. P2 uses plain
Galerkin (consistent mass, no upwinding): higher order on smooth problems but
no maximum principle — Ψ can undershoot near steep layers (κh ≳ 1 or mesh
Péclet ≳ 1), in which case :func:`femnav.solve` raises rather than return a
negative Ψ.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import skfem
from skfem import BilinearForm, asm

from .._compat import jit
from .._simplex import signed_volumes
from ..errors import ProblemError
from ..mesh import WorldMesh, outward_normals
from ._assemble_p2 import p2_diffusion_and_mass
from ..problem._problem import NavigationProblem
from ..linalg import cells_to_csr, enforce_m_matrix, p1_cell_pairs

_P2_ELEMENTS = (skfem.ElementTriP2, skfem.ElementTetP2)

__all__ = ["assemble", "assemble_parts", "dirichlet_data", "exit_vertices",
           "fitted_reaction", "wave_vectors", "smooth_nodal",
           "p1_diffusion_and_mass"]


def _quad_points(basis):
    x = np.asarray(basis.global_coordinates())  # (d, nel, nqp)
    return x.reshape(x.shape[0], -1).T, x.shape[1:]


def p1_diffusion_and_mass(mesh, S: np.ndarray) -> tuple[sp.csr_matrix, np.ndarray]:
    """P1 matrices on a simplex mesh without quadrature: ``½∫Σ∇u·∇v`` and the lumped mass.

    Exact for P1 (the gradients are constant per cell); the same matrices as
    scikit-fem's assembly with the vertex rule, compiled
    (:func:`~._scatter.p1_cell_pairs`, :func:`~._scatter.cells_to_csr`). A flat
    cell contributes nothing: zero volume relative to the largest cell
    (|det| ≤ 1e-13 max |det|) or to its own edges (as :func:`femnav._simplex.affine_maps`).

    Parameters
    ----------
    mesh : skfem.MeshTri or skfem.MeshTet
    S : (d, d) float

    Returns
    -------
    D : (n, n) csr_matrix
    m : (n,) float
        Lumped mass (volume / (d + 1) summed over the cells at each vertex).
    """
    p, t = mesh.p.T, mesh.t.T
    d = p.shape[1]
    n = mesh.nvertices
    # the pattern keeps exact zeros (right triangles), which the shortest-path
    # estimate reads as edges
    K, diag, m = p1_cell_pairs(p, t, S, n)
    D, = cells_to_csr(t, K, n, pairs=np.triu_indices(d + 1, 1), symmetric=True, diagonal=diag)
    return D, m


def assemble_parts(problem: NavigationProblem, basis, *, lumped: bool = True) -> dict:
    """The three parts of the operator ``−½∇·Σ∇ − f·∇ + q/λ`` (all DOFs).

    Returns
    -------
    dict
        ``"D"`` diffusion (symmetric), ``"M"`` reaction (lumped for P1 when
        ``lumped``, else consistent; ``None`` when q = 0), ``"C"`` convection
        (``None`` without drift), ``"q"`` q/λ at the DOFs (or ``None``); all
        ``(n, n)`` csr matrices.
    """
    S = problem.sigma
    d = S.shape[0]
    mesh = basis.mesh
    has_q = problem.q is not None or problem.alpha > 0
    parts = {"D": None, "M": None, "C": None, "q": None}
    if has_q:
        parts["q"] = problem.state_cost(basis.doflocs.T) / problem.lam
    if basis.elem.maxdeg == 1 and lumped:
        parts["D"], m = p1_diffusion_and_mass(mesh, S)
        if has_q:  # vertex rule: q/λ at the vertices times the lumped mass
            parts["M"] = sp.diags(m * parts["q"]).tocsr()
    elif basis.elem.maxdeg == 2 and isinstance(basis.elem, _P2_ELEMENTS):
        const_q = has_q and problem.q is None  # q ≡ α: (α/λ) times the mass matrix
        parts["D"], M = p2_diffusion_and_mass(basis, S, mass=const_q)
        if const_q:
            parts["M"] = (problem.alpha / problem.lam) * M
        elif has_q:
            X, shp = _quad_points(basis)
            qv = problem.state_cost(X).reshape(shp) / problem.lam
            parts["M"] = asm(BilinearForm(lambda u, v, w: w.qv * u * v), basis, qv=qv).tocsr()
    else:
        @BilinearForm
        def diffusion(u, v, w):
            return 0.5 * sum(S[a, b] * u.grad[b] * v.grad[a] for a in range(d) for b in range(d))

        @BilinearForm
        def reaction(u, v, w):
            return w.qv * u * v

        cb = getattr(basis, "cell_basis", basis)
        parts["D"] = asm(diffusion, cb).tocsr()
        if has_q:
            X, shp = _quad_points(cb)
            qv = problem.state_cost(X).reshape(shp) / problem.lam
            parts["M"] = asm(reaction, cb, qv=qv).tocsr()
    if problem.drift is not None:
        X, shp = _quad_points(basis)
        f = problem.drift_at(X)
        fk = {f"f{k}": f[:, k].reshape(shp) for k in range(d)}

        @BilinearForm
        def convection(u, v, w):
            return -sum(w[f"f{k}"] * u.grad[k] for k in range(d)) * v

        parts["C"] = asm(convection, getattr(basis, "cell_basis", basis), **fk).tocsr()
    return parts


def fitted_reaction(D, x: np.ndarray, k: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Lumped reaction fitted to plane waves: exact for ``Ψ = exp(−kᵢ·x)`` near node i.

    ``rᵢ = Σⱼ Kᵢⱼ (exp(−kᵢ·(xⱼ − xᵢ)) − 1)`` with ``Kᵢⱼ = −Dᵢⱼ`` the diffusion
    weights. For ``½kᵀΣk = q/λ`` this equals the lumped mass times q/λ up to
    O(|k|²h²) (P1 reproduces quadratics in the mean), and for ``|k|h ≫ 1`` it
    keeps the exact decay ``exp(−|k|h)`` per element that plain lumping loses
    (lumping decays like ``(|k|h)⁻²``). Rows with ``k = 0`` take ``fallback``.

    Parameters
    ----------
    D : (n, n) sparse
    x : (n, d) float
    k : (n, d) float
    fallback : (n,) float

    Returns
    -------
    (n,) float
    """
    D = sp.csr_matrix(D)
    return _fitted(D.indptr, D.indices, D.data, np.ascontiguousarray(x, dtype=float),
                   np.ascontiguousarray(k, dtype=float),
                   np.ascontiguousarray(fallback, dtype=float))


@jit
def _fitted(indptr, indices, data, x, k, fallback):  # pragma: no cover - compiled
    """:func:`fitted_reaction` row by row over the CSR diffusion (one pass, no temporaries)."""
    n, d = x.shape
    out = np.empty(n)
    for i in range(n):
        wave = False
        for a in range(d):
            wave = wave or k[i, a] != 0
        r = 0.0
        for p in range(indptr[i], indptr[i + 1]):
            j = indices[p]
            if j == i:
                continue
            arg = 0.0
            for a in range(d):
                arg -= k[i, a] * (x[j, a] - x[i, a])
            r += -data[p] * np.expm1(min(arg, 700.0))
        out[i] = r if wave and r > 0 else fallback[i]
    return out


def smooth_nodal(mesh, g: np.ndarray, *, volumes: np.ndarray | None = None) -> np.ndarray:
    """One smoothing pass of nodal values: vertex → cell mean → volume-weighted vertex mean.

    Parameters
    ----------
    mesh : skfem.Mesh (simplices)
    g : (n_vertices, k) float
    volumes : (n_cells,) float, optional
        The cells' volumes (any common factor), when the caller has them.

    Returns
    -------
    (n_vertices, k) float
    """
    p, t = mesh.p.T, mesh.t.T
    # d!·volume: only ratios enter
    vol = np.abs(signed_volumes(p, t)) if volumes is None else np.asarray(volumes, float)
    g = np.asarray(g, dtype=float).reshape(len(p), -1)
    return _smooth(np.ascontiguousarray(t), vol, np.ascontiguousarray(g))


@jit
def _smooth(t, vol, g):  # pragma: no cover - compiled
    """:func:`smooth_nodal`'s two means in one pass over the cells."""
    n, k = g.shape
    m, c1 = t.shape
    num = np.zeros((n, k))
    den = np.zeros(n)
    mean = np.empty(k)
    for c in range(m):
        for a in range(k):
            acc = 0.0
            for v in range(c1):
                acc += g[t[c, v], a]
            mean[a] = acc / c1 * vol[c]
        for v in range(c1):
            i = t[c, v]
            den[i] += vol[c]
            for a in range(k):
                num[i, a] += mean[a]
    for i in range(n):
        for a in range(k):
            num[i, a] /= den[i]
    return num


def wave_vectors(problem: NavigationProblem, x: np.ndarray, grad: np.ndarray,
                 qdof: np.ndarray) -> np.ndarray:
    """Plane-wave vectors ``k`` along ``grad`` with ``½kᵀΣk = q/λ`` (0 where grad ≈ 0)."""
    S = problem.sigma
    gs = np.einsum("na,na->n", grad @ S, grad)
    scale = np.sqrt(2 * problem.lam * np.maximum(qdof, 0))  # |∇V|_Σ of the eikonal
    ok = gs > (1e-3 * scale) ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        factor = np.where(ok, np.sqrt(2 * qdof / np.maximum(gs, 1e-300)), 0.0)
    return grad * factor[:, None]


def assemble(problem: NavigationProblem, basis, *, lumped: bool = True, upwind: bool = True,
             parts=None, wave=None, monotone: bool = False) -> sp.csr_matrix:
    """Matrix of the operator ``−½∇·Σ∇ − f·∇ + q/λ`` (all DOFs, before Dirichlet).

    Parameters
    ----------
    problem : NavigationProblem
    basis : skfem.CellBasis
    lumped : bool
        Lumped reaction (vertex quadrature); P1 only.
    upwind : bool
        Apply :func:`enforce_m_matrix` (P1).
    parts : dict, optional
        From :func:`assemble_parts` (assembled when not given).
    wave : (n, d) float, optional
        Plane-wave vectors for :func:`fitted_reaction` (P1 with lumping).
    monotone : bool
        Remove every positive off-diagonal entry (:func:`enforce_m_matrix`
        without a cap): an M-matrix on any mesh, first-order where it acts.

    Returns
    -------
    A : (n, n) scipy.sparse.csr_matrix
    """
    parts = parts or assemble_parts(problem, basis, lumped=lumped)
    A = parts["D"]
    if parts["M"] is not None:
        if wave is not None:
            M = parts["M"].diagonal()
            A = A + sp.diags(fitted_reaction(parts["D"], basis.doflocs.T, wave, M))
        else:
            A = A + parts["M"]
    if parts["C"] is not None:
        A = A + parts["C"]
    A = A.tocsr()
    if upwind and parts["C"] is not None:
        Cabs = abs(parts["C"])
        A = enforce_m_matrix(A, cap=Cabs.maximum(Cabs.T))
    if monotone:
        A = enforce_m_matrix(A)
    return A


def exit_vertices(problem: NavigationProblem, mesh: WorldMesh, facets: np.ndarray) -> np.ndarray:
    """Vertices of boundary ``facets`` where the process can leave the domain.

    A vertex qualifies when, for the outward normal n of one of its facets in
    ``facets``, ``nᵀΣn > 0`` (the diffusion acts across the boundary) or
    ``f·n ≥ 0`` at the vertex (the drift does not enter the domain) — Fichera's
    condition for where a degenerate diffusion needs boundary data.

    Parameters
    ----------
    problem : NavigationProblem
    mesh : WorldMesh
    facets : (k,) int
        Boundary facets of ``mesh``.

    Returns
    -------
    (k,) int
    """
    facets = np.asarray(facets, int)
    if facets.size == 0:
        return np.zeros(0, int)
    n = outward_normals(mesh, facets)
    S = problem.sigma
    diffuse = np.einsum("ka,ab,kb->k", n, S, n) > 1e-12 * np.linalg.eigvalsh(S)[-1]
    verts = mesh.facets[:, facets]  # (d, k)
    active = np.repeat(diffuse[None], len(verts), axis=0)
    if problem.drift is not None:
        x = mesh.mesh.p.T[verts.ravel()]
        f = problem.drift_at(x).reshape(len(verts), len(facets), -1)
        fn = np.einsum("jkd,kd->jk", f, n)
        active |= fn >= -1e-12 * max(np.abs(f).max(), 1e-300)
    else:
        active[:] = True
    return np.unique(verts[active])


def _facet_dofs(basis, facets):
    """The DOFs on ``facets``: the lazy basis's own map, or a CellBasis's ``get_dofs``."""
    if hasattr(type(basis), "facet_dofs"):
        return basis.facet_dofs(facets)
    return basis.get_dofs(facets).all()


def dirichlet_data(problem: NavigationProblem, wm: WorldMesh,
                   basis) -> tuple[np.ndarray, np.ndarray]:
    """Boundary DOFs and their cost φ (the smallest of the parts a DOF touches).

    With ``problem.dirichlet == "exit"`` (P1 only) a part imposes φ only at its
    :func:`exit_vertices`; a degenerate problem's :data:`~femnav.NO_CONDITION`
    and :class:`~femnav.Condition` costs impose nothing where their mask is
    False. DOFs on which no part imposes a value stay unknowns.

    Returns
    -------
    dofs : (nb,) int
    phi : (nb,) float
    """
    n = basis.N
    phi = np.full(n, np.inf)
    x = basis.doflocs.T
    p1 = basis.elem.maxdeg == 1
    exit_rule = getattr(problem, "dirichlet", "all") == "exit"
    if exit_rule and not p1:
        raise ProblemError("dirichlet='exit' needs order=1 (P1)")
    partial = getattr(problem, "degenerate", False)
    for name, facets in wm.mesh.boundaries.items():
        if exit_rule:
            dofs = exit_vertices(problem, wm, facets)
        else:
            # P1: the DOFs of a facet are its vertices (skfem's get_dofs is slow at 1e6)
            dofs = np.unique(wm.facets[:, facets]) if p1 else _facet_dofs(basis, facets)
        cost = problem.dirichlet_cost if partial else problem.boundary_cost
        phi[dofs] = np.fmin(phi[dofs], cost(name, x[dofs]))  # NaN: not imposed here
    dofs = np.flatnonzero(np.isfinite(phi))
    return dofs, phi[dofs]


