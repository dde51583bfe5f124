"""Estimates of V before the solve: graph shortest paths from the boundary values.

:func:`estimate_value` is the one shortest-path (Dijkstra) estimate of V that
every solve starts from (finite elements, the C-space, the grid baseline); a
coordinates/metric hook (``x``, ``sigma``, ``to_x``) measures edges in an
embedding, e.g. θ on a circle. :func:`max_plus_bound` is an upper bound of the
discrete V read off the M-matrix itself. :func:`warm_value` is the other
estimate a solve may start from: a previous field's V (warm start, e.g. the
last mesh of an adaptive sequence).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from .._compat import jit
from ..errors import ProblemError, SolverError
from ._scatter import csr_find

__all__ = ["estimate_value", "max_plus_bound", "warm_value", "undirected_edges"]


@jit
def _edges(indptr, indices, data, n):  # pragma: no cover - compiled
    """Pairs i < j with a stored entry at (i, j) or (j, i); rows' indices sorted."""
    cnt = 0
    for r in range(n):
        for p in range(indptr[r], indptr[r + 1]):
            c = indices[p]
            if c > r or (c < r and csr_find(indptr, indices, c, r) < 0):
                cnt += 1
    out_i = np.empty(cnt, np.int64)
    out_j = np.empty(cnt, np.int64)
    k = 0
    for r in range(n):
        for p in range(indptr[r], indptr[r + 1]):
            c = indices[p]
            if c > r:
                out_i[k], out_j[k] = r, c
                k += 1
            elif c < r and csr_find(indptr, indices, c, r) < 0:
                out_i[k], out_j[k] = c, r
                k += 1
    return out_i, out_j


@jit
def _metric_lengths(x, i, j, Sinv):  # pragma: no cover - compiled
    """``|x_j − x_i|`` in the metric ``Sinv`` for every edge."""
    out = np.empty(len(i))
    k = x.shape[1]
    for e in range(len(i)):
        acc = 0.0
        for a in range(k):
            da = x[j[e], a] - x[i[e], a]
            for b in range(k):
                acc += da * Sinv[a, b] * (x[j[e], b] - x[i[e], b])
        out[e] = np.sqrt(max(acc, 0.0))
    return out


def undirected_edges(A) -> tuple[np.ndarray, np.ndarray]:
    """The graph of a sparse matrix's off-diagonal pattern, each edge once.

    Returns
    -------
    i, j : (m,) int
        ``i < j`` for every stored entry ``a_ij`` or ``a_ji`` (stored zeros included).
    """
    A = sp.csr_matrix(A)
    if not A.has_sorted_indices:
        A = A.sorted_indices()
    return _edges(A.indptr, A.indices, A.data, A.shape[0])


def estimate_value(problem, A, x: np.ndarray, bdofs: np.ndarray, phi: np.ndarray, *,
                   sigma: np.ndarray | None = None,
                   to_x: Callable[[np.ndarray], np.ndarray] | None = None) -> np.ndarray:
    """Graph shortest-path estimate of V on the DOF graph of ``A``.

    The graph has an edge ``i – j`` wherever ``aᵢⱼ ≠ 0`` or ``aⱼᵢ ≠ 0`` (upwinding
    may drop one of the pair), of weight ``max(√(2 q λ)·|xⱼ − xᵢ|_{Σ⁻¹}, 10⁻¹²λ)``
    with q at the edge midpoint, and a source joined to each boundary DOF by
    ``φ − min φ + 10⁻¹²λ``; the estimate is ``min φ`` plus the distance from the
    source (the eikonal ``|∇V|_Σ = √(2qλ)`` along mesh edges).

    Parameters
    ----------
    problem : NavigationProblem
        Gives ``lam``, ``sigma`` and the state cost (``q``, ``alpha``, ``state_cost``).
    A : (n, n) sparse
        Its nonzero off-diagonal pattern is the graph (stored zeros count as edges:
        call ``A.eliminate_zeros()`` first where they are not couplings).
    x : (n, k) float
        Coordinates of the DOFs in which edge lengths are measured: the DOF
        locations (``k = d``), or an embedding of them (the C-space's θ on a
        circle of radius ℓ, ``k = 4``: chords across the seam have the right length).
    bdofs : (nb,) int
    phi : (nb,) float
        Boundary values at ``bdofs``.
    sigma : (k, k) float, optional
        Σ in the coordinates ``x`` (default ``problem.sigma``). A singular Σ's null
        directions are measured as its widest ones.
    to_x : callable, optional
        Maps edge midpoints ``(N, k)`` in ``x`` back to points ``(N, d)`` at which
        ``problem.state_cost`` is evaluated (default: the identity).

    Returns
    -------
    (n,) float
        ``φ`` (up to 10⁻¹²λ) at ``bdofs``, an estimate of V elsewhere.

    Raises
    ------
    SolverError
        When some DOF is connected to no boundary DOF.
    """
    n = A.shape[0]
    x = np.asarray(x, dtype=float)
    i, j = undirected_edges(A)  # upwinding may drop a_ij or a_ji: the pattern's union
    w_, Q = np.linalg.eigh(problem.sigma if sigma is None else np.asarray(sigma, dtype=float))
    w_ = np.where(w_ > 1e-12 * w_[-1], w_, w_[-1])  # singular Σ: null directions as the widest
    Sinv = (Q / w_) @ Q.T
    length = _metric_lengths(np.ascontiguousarray(x), i, j, np.ascontiguousarray(Sinv))
    lam = problem.lam
    if problem.q is None:  # q ≡ α: no midpoints to evaluate
        q = problem.alpha
    else:
        mid = 0.5 * (x[i] + x[j])
        q = problem.state_cost(mid if to_x is None else to_x(mid))
    w = np.sqrt(2 * q * lam) * length
    tiny = 1e-12 * lam
    w = np.maximum(w, tiny)
    pmin = phi.min()
    # each edge once and an undirected search: a shortest path from the source never
    # returns to it, so the source's edges need no direction (half the graph to build)
    idx = np.int32 if n < 2**31 - 2 else np.int64
    rows = np.concatenate([i.astype(idx), np.full(len(bdofs), n, dtype=idx)])
    cols = np.concatenate([j.astype(idx), np.asarray(bdofs, dtype=idx)])
    vals = np.concatenate([w, phi - pmin + tiny])
    if np.all(rows[1:] >= rows[:-1]):  # a symmetric pattern: the edges come in row order
        indptr = np.zeros(n + 2, dtype=idx)  # (no COO → CSR sort: 0.8 s at 1e6 3D)
        np.cumsum(np.bincount(rows, minlength=n + 1), out=indptr[1:])
        G = sp.csr_matrix((vals, cols, indptr), shape=(n + 1, n + 1))
    else:
        G = sp.csr_matrix((vals, (rows, cols)), shape=(n + 1, n + 1))
    dist = dijkstra(G, directed=False, indices=n)[:n]
    if not np.all(np.isfinite(dist)):
        raise SolverError(f"{np.sum(~np.isfinite(dist))} DOFs are not connected to any "
                          "boundary; the mesh has free-floating nodes")
    return pmin + dist


def max_plus_bound(A, bdofs: np.ndarray, phi: np.ndarray, lam: float) -> np.ndarray:
    """Upper bound of the discrete V from the M-matrix ``A`` itself.

    Row i gives ``Ψᵢ ≥ (|aᵢⱼ|/aᵢᵢ) Ψⱼ``, so ``Vᵢ ≤ Vⱼ + λ log(aᵢᵢ/|aᵢⱼ|)``; the
    shortest paths with these edge weights from the boundary values bound V
    from above, and are tight where κh ≫ 1 (one neighbour dominates each row).

    Parameters
    ----------
    A : (n, n) sparse
    bdofs : (nb,) int
    phi : (nb,) float
    lam : float

    Returns
    -------
    (n,) float
        ``inf`` where no path of negative off-diagonals reaches a boundary DOF.
    """
    n = A.shape[0]
    A = sp.csr_matrix(A)
    isb = np.zeros(n, np.bool_)
    isb[bdofs] = True
    pmin = phi.min()
    bdofs = np.asarray(bdofs, np.int64)
    indptr, indices, w = _max_plus_graph(A.indptr, A.indices, A.data, isb, bdofs,
                                         phi - pmin + 1e-12 * lam)
    edges = slice(0, indptr[n])  # the matrix's edges; then the source's
    w[edges] = lam * np.log(np.maximum(w[edges], 1.0)) + 1e-12 * lam
    G = sp.csr_matrix((w, indices, indptr), shape=(n + 1, n + 1))
    return pmin + dijkstra(G, directed=True, indices=n)[:n]


@jit
def _max_plus_graph(indptr, indices, data, isb, bdofs, source):  # pragma: no cover - compiled
    """:func:`max_plus_bound`'s graph in CSR, ``n + 1`` rows: row j holds the edges
    j → i of every negative off-diagonal ``aᵢⱼ`` of a row i that is not fixed, with
    ``aᵢᵢ/|aᵢⱼ|`` as the weight (the caller takes λ log of it); row n (the source)
    the edges to ``bdofs`` of weight ``source``. A counting sort by column."""
    n = len(indptr) - 1
    diag = np.zeros(n)
    count = np.zeros(n + 2, np.int64)
    for i in range(n):
        for p in range(indptr[i], indptr[i + 1]):
            j = indices[p]
            if j == i:
                diag[i] += data[p]
            elif data[p] < 0 and not isb[i]:
                count[j + 1] += 1
    count[n + 1] = len(bdofs)
    for j in range(n + 1):
        count[j + 1] += count[j]
    out_ptr = count.copy()
    out_idx = np.empty(count[n + 1], np.int64)
    out_w = np.empty(count[n + 1])
    for i in range(n):
        if isb[i]:
            continue
        for p in range(indptr[i], indptr[i + 1]):
            j = indices[p]
            if j != i and data[p] < 0:
                q = count[j]
                out_idx[q] = i
                out_w[q] = diag[i] / -data[p]
                count[j] = q + 1
    for k in range(len(bdofs)):
        out_idx[count[n] + k] = bdofs[k]
        out_w[count[n] + k] = source[k]
    return out_ptr, out_idx, out_w


def warm_value(initial, x: np.ndarray, bdofs: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """A previous field's V at the DOFs ``x`` of a new mesh: the warm-start estimate of V.

    W is the linear interpolant of the old V on the old mesh's P1 cells, except
    in the old cells at the boundary whose boundary vertices have a V above the
    cell's interior vertices (a costly wall): there those values are lowered to
    the interior vertices' largest. The linear interpolant climbs to the wall's
    cost across the whole old cell, while the new, finer mesh's layer is
    thinner (measured on the α = 100 maze, λ = 0.04, h = 0.1 → 0.06: V 12–14
    too high 0.02–0.04 from the walls, 300λ, and a fitted first sweep that
    changed V by 14 instead of the graph estimate's 0.8). Not the log-space
    interpolant (Ψ linear, the field's value where κh is small): it is below V
    by up to about κh·λ wherever V rises across a cell (2.1 next to the goal of
    an annulus with κh = 5, λ = 0.7), while inside, where V changes by less
    than λ over a cell, the two differ by less than that change. DOFs outside
    the old mesh (between a curve and the old mesh's chords) or in an old cell
    whose vertices all lie on the boundary (a corner: the old V there is the
    wall's cost, seen 10 above the new V at a maze corner) take the V of the
    nearest old interior vertex; the boundary DOFs keep ``phi``. Like
    :func:`estimate_value` the result only sets the scaling of the solve
    (and, fitted, the first plane-wave directions): the solution does not
    depend on it.

    Parameters
    ----------
    initial : NavigationField
        The previous field (any order, any mesh of the same world); its V at the
        mesh vertices is used.
    x : (n, d) float
        DOF locations of the new mesh.
    bdofs : (nb,) int
    phi : (nb,) float
        Boundary values at ``bdofs``.

    Returns
    -------
    (n,) float
        ``phi`` at ``bdofs``, the old field's V elsewhere.
    """
    m = initial.mesh
    Vv = np.asarray(initial.V, dtype=float)[: m.nvertices]
    t = np.asarray(m.t).T
    inner = np.ones(m.nvertices, bool)
    inner[m.boundary_nodes()] = False
    cells, bary = initial.locator.locate(x)
    W = np.full(len(x), np.nan)
    found = np.flatnonzero(cells >= 0)
    nodes = t[cells[found]]
    live = inner[nodes].any(axis=1)  # not a corner cell
    found, nodes = found[live], nodes[live]
    Vn = Vv[nodes]
    top = np.where(inner[nodes], Vn, -np.inf).max(axis=1)  # the interior vertices' largest V
    W[found] = np.einsum("nk,nk->n", np.maximum(bary[found], 0.0), np.minimum(Vn, top[:, None]))
    bad = ~np.isfinite(W)
    if bad.any():
        from scipy.spatial import cKDTree

        keep = np.flatnonzero(inner) if inner.any() else np.arange(m.nvertices)
        _, k = cKDTree(m.p.T[keep]).query(x[bad])
        W[bad] = Vv[keep[k]]
    W[bdofs] = phi
    if not np.all(np.isfinite(W)):  # an old V that was not finite (never from solve)
        raise ProblemError("initial: the previous field's V is not finite at some of the new "
                           "mesh's DOFs; solve without initial=")
    return W
