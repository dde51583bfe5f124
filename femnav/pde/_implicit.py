"""Navigation problems on an :class:`~femnav.geometry.ImplicitWorld`: a Cartesian grid in n ≤ 6 dimensions.

Nodes ``origin + h·i`` fill the box (periodic axes: ``n_k`` nodes spaced
``L_k/n_k``, the last one joined to the first; other axes: both faces carry
nodes, which are the wall). A node is a Dirichlet node when it is on a wall
face or inside a part (``f(x) ≤ 0``), with the smallest cost of those parts;
the rest are unknowns. At an unknown the operator
``−(q/λ)Ψ + f·∇Ψ + ½ Σ_kk ∂²_k Ψ`` is the paper's finite-difference stencil on
2n + 1 points: central second differences and first-order upwinded drift,
all off-diagonal weights ≥ 0, so the matrix is an M-matrix (Ψ > 0, no interior
minimum of V). Σ must be diagonal here (a general Σ needs a wider monotone
stencil, not built). The boundary is a staircase (V converges at O(h) near
curved boundaries). Same solve as everything else: the graph shortest-path
estimate W and the scaled sweeps of :func:`~femnav.pde.sweep_solve`.
Indices are int64 and no per-node Python object exists; the matrix holds
2n + 1 entries per unknown.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from .._validate import count
from ..errors import ProblemError, SolverError
from ..field import GridFieldND
from ._estimate import estimate_value
from ._sweeps import sweep_solve

__all__ = ["solve_implicit"]


def _axes(world, h):
    b = np.asarray(world.bounds)
    n = world.dim
    hs = np.broadcast_to(np.asarray(h, dtype=float), (n,)).copy()
    if not np.all(np.isfinite(hs) & (hs > 0)):
        raise ProblemError(f"h={h!r} must be a number > 0 or one per axis ({n})")
    L = b[:, 1] - b[:, 0]
    counts = np.empty(n, np.int64)
    for k, per in enumerate(world.periodic):
        counts[k] = max(3, int(round(L[k] / hs[k]))) if per else max(3, int(round(L[k] / hs[k])) + 1)
    spacing = np.where(world.periodic, L / counts, L / (counts - 1))
    return b[:, 0].copy(), spacing, counts


def solve_implicit(problem, h, *, max_sweeps: int = 6, max_nodes: int = 40_000_000,
                   solver: str = "auto", tol: float = 1e-10):
    """Solve a navigation problem on an ImplicitWorld by finite differences on a grid.

    Parameters
    ----------
    problem : NavigationProblem
        With an :class:`~femnav.geometry.ImplicitWorld`; Σ diagonal and positive
        definite; f and q may be callables.
    h : float or (n,) float
        Node spacing (per axis), rounded so that the nodes fit the box.
    max_sweeps : int
        Scaled sweeps (see :func:`~femnav.pde.sweep_solve`).
    max_nodes : int
        Budget of grid nodes (free or not); a larger grid is refused. The
        default 4e7 keeps the peak memory of a 6D grid under ~10 GB (measured:
        16⁶ = 1.7e7 nodes, 3.5 GB).
    solver : {"auto", "direct", "amg"}
        ``auto``: multigrid for 3–6D grids above 5000 unknowns (4D, 49.6k
        unknowns: SA + CG 0.75 s, SuperLU 451 s), else as in :func:`solve`.
    tol : float

    Returns
    -------
    GridFieldND
    """
    world = problem.world
    n = world.dim
    S = np.asarray(problem.sigma, dtype=float)
    if not np.allclose(S, np.diag(np.diag(S)), rtol=0, atol=1e-12 * np.abs(S).max()):
        raise ProblemError(f"solve_implicit needs a diagonal sigma (the 2n+1-point stencil), got "
                           f"{S.tolist()}; rotate the coordinates to Σ's axes")
    if problem.degenerate or np.any(np.diag(S) <= 0):
        raise ProblemError("solve_implicit needs a positive definite sigma (degenerate noise "
                           "is not supported on implicit worlds yet)")
    max_sweeps = count("max_sweeps", max_sweeps, 1, ProblemError)
    origin, hs, shape = _axes(world, h)
    total = int(np.prod(shape))
    if total > count("max_nodes", max_nodes, 1, ProblemError):
        raise ProblemError(f"h={h!r} gives a grid of {' x '.join(map(str, shape))} = {total} "
                           f"nodes, more than max_nodes={max_nodes}; use a larger h")
    timing = {}
    t0 = time.perf_counter()
    grids = np.indices(shape).reshape(n, -1).T  # (total, n) int
    X = origin + grids * hs
    phi_node = np.full(total, np.inf)
    names = world.part_names
    wall = np.zeros(total, bool)
    for k, per in enumerate(world.periodic):
        if not per:
            wall |= (grids[:, k] == 0) | (grids[:, k] == shape[k] - 1)
    if wall.any():
        phi_node[wall] = problem.boundary_cost("wall", X[wall])
    ins = world.inside(X)
    for name, mask in ins.items():
        if mask.any():
            phi_node[mask] = np.minimum(phi_node[mask], problem.boundary_cost(name, X[mask]))
    free = ~np.isfinite(phi_node)
    nf = int(free.sum())
    if nf == 0:
        raise SolverError(f"h={h!r}: the grid has no free node; choose a smaller h")
    timing["classify"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    flat = np.full(total, -1, np.int64)
    fi = np.flatnonzero(free)
    flat[fi] = np.arange(nf)
    Xf = X[fi]
    drift = problem.drift_at(Xf)
    strides = np.array([int(np.prod(shape[k + 1:])) for k in range(n)], np.int64)
    gf = grids[fi]
    nbrs, wts = [], []
    for k in range(n):
        d = 0.5 * S[k, k] / hs[k] ** 2
        for sgn in (1, -1):
            j = gf[:, k] + sgn
            if world.periodic[k]:
                j = np.mod(j, shape[k])
            nbrs.append(fi + (j - gf[:, k]) * strides[k])
            wts.append(d + np.maximum(sgn * drift[:, k], 0.0) / hs[k])
    nb = np.concatenate(nbrs)
    used = np.unique(nb)
    bnodes = used[flat[used] < 0]
    flat[bnodes] = nf + np.arange(len(bnodes))
    wv = np.concatenate(wts)
    diag = wv.reshape(2 * n, nf).sum(axis=0) + problem.state_cost(Xf) / problem.lam
    rows = np.tile(np.arange(nf), 2 * n)
    N = nf + len(bnodes)
    A = sp.csr_matrix((np.r_[-wv, diag], (np.r_[rows, np.arange(nf)], np.r_[flat[nb], np.arange(nf)])),
                      shape=(N, N))
    phi = phi_node[bnodes]
    timing["assemble"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    xall = np.vstack([Xf, X[bnodes]])
    # periodic axes: measure edge lengths on a circle (chords across the seam are short)
    cols, sig = [], []
    for k, per in enumerate(world.periodic):
        if per:
            L = shape[k] * hs[k]
            r = L / (2 * np.pi)
            a = 2 * np.pi * (xall[:, k] - origin[k]) / L
            cols += [r * np.cos(a), r * np.sin(a)]
            sig += [S[k, k], S[k, k]]
        else:
            cols.append(xall[:, k])
            sig.append(S[k, k])
    emb = np.column_stack(cols)
    G = A.copy()
    G.eliminate_zeros()
    to_x = None
    if any(world.periodic):
        def to_x(y):
            out, c = [], 0
            for k, per in enumerate(world.periodic):
                if per:
                    L = shape[k] * hs[k]
                    out.append(origin[k] + np.mod(np.arctan2(y[:, c + 1], y[:, c]), 2 * np.pi)
                               * L / (2 * np.pi))
                    c += 2
                else:
                    out.append(y[:, c])
                    c += 1
            return np.column_stack(out)
    if solver == "auto" and n >= 3 and nf > 5000:
        solver = "amg"  # the LU fill of 3-6D grids grows far faster than multigrid's work
    W0 = estimate_value(problem, G, emb, np.arange(nf, N), phi, sigma=np.diag(sig), to_x=to_x)
    W, info = sweep_solve(A, np.arange(nf), np.arange(nf, N), phi, W0, problem.lam,
                          max_sweeps=max_sweeps, what="solve_implicit", unit="nodes",
                          hint="", solver=solver, tol=tol)
    timing["solve"] = time.perf_counter() - t0
    V = np.where(free, 0.0, phi_node)
    V[fi] = W[:nf]
    info.update(unknowns=nf, grid=tuple(int(s) for s in shape), h=hs.tolist(), seconds=timing)
    return GridFieldND(problem=problem, origin=origin, h=hs, V=V.reshape(shape),
                       free=free.reshape(shape), info=info)
