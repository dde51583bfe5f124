"""Navigation problems on an :class:`~femnav.geometry.ImplicitWorld`: a Cartesian grid in n ≤ 6 dimensions.

Nodes ``origin + h·i`` fill the box (periodic axes: ``n_k`` nodes spaced
``L_k/n_k``, the last one joined to the first; other axes: both faces carry
nodes, which are the wall). A node is a Dirichlet node when it is on a wall
face or inside a part (``f(x) ≤ 0``), with the smallest cost of those parts;
the rest are unknowns. At an unknown the operator
``−(q/λ)Ψ + f·∇Ψ + ½ Σ_kk ∂²_k Ψ`` is the paper's finite-difference stencil on
2n + 1 points, plus one face diagonal where the drift has two nonzero
components: central second differences and first-order upwinded drift (along
the axes, and along the diagonal shared by a node's two largest drift
components: :func:`._implicit_stencil.drift_rates`), all off-diagonal
weights ≥ 0, so the matrix is an M-matrix (Ψ > 0, no interior minimum of V).
Σ is positive semi-definite; a full Σ is split over the axes and face
diagonals where it is diagonally dominant in grid units
(:func:`._implicit_stencil.directions`), else a ProblemError says what to
change. Next to a part given by a signed distance the stencil is
Shortley–Weller's (the true distance to the surface along each axis,
:mod:`._implicit_stencil`): V converges at second order (measured on the 3D
shell: mean error 0.0056 → 0.0014 from h = 0.1 to 0.05; predicates, a
staircase: 0.131 → 0.067). Degenerate Σ (noise on some axes only): boundary
values are used only where the process can exit (upwinding; see
:mod:`._implicit_stencil`). Same solve as everything else: the graph
shortest-path estimate W and the scaled sweeps of
:func:`~femnav.linalg.sweep_solve` (multigrid: Ruge–Stüben in 3–6D, AIR's setup
fills in). The field's nodes beyond a surface get ghost values
(:func:`._implicit_stencil.ghost_values`). Node indices are int32 below 2³¹
nodes and no per-node Python object exists; with a diagonal Σ the matrix
holds at most 2n + 2 entries per unknown (a full Σ adds its face diagonals).
``scheme="semi-lagrangian"`` replaces these rows by steps of a fixed length
(:mod:`._implicit_sl`), for transport with degenerate noise.
"""

from __future__ import annotations

import time

import numpy as np

from .._validate import count
from ..errors import ProblemError, SolverError
from ._field import GridFieldND
from ..linalg._estimate import estimate_value
from ._sl import sl_rows
from ._stencil import THETA_MIN, directions, ghost_values, grid_axes, grid_rows
from ..linalg._sweeps import sweep_solve
from ..linalg import SolverOptions

__all__ = ["solve_implicit"]


def solve_implicit(problem, h, *, max_nodes: int = 40_000_000, shortley_weller: bool = True,
                   ghost_nodes: bool = True, scheme: str = "upwind",
                   options: SolverOptions | None = None) -> GridFieldND:
    """Solve a navigation problem on an ImplicitWorld by finite differences on a grid.

    Parameters
    ----------
    problem : NavigationProblem
        With an :class:`~femnav.geometry.ImplicitWorld`; Σ diagonal (positive
        semi-definite when ``problem.degenerate``); f and q may be callables.
    h : float or (n,) float
        Node spacing (per axis), rounded so that the nodes fit the box.
    max_nodes : int
        Budget of grid nodes (free or not); a larger grid is refused. The
        default 4e7 keeps the peak memory of a 6D grid under ~10 GB (measured:
        16⁶ = 1.7e7 nodes, 3.5 GB).
    shortley_weller : bool
        Shortley–Weller rows next to parts given by signed distances (default);
        False: the staircase (the nodes inside), as for predicates.
    ghost_nodes : bool
        Extrapolated values at the nodes beyond a surface (default), so that the
        field meets φ at the surface; False: φ at those nodes (the staircase field).
    scheme : {"upwind", "semi-lagrangian"}
        ``upwind``: the finite-difference rows above (a continuous-time chain on
        the grid). ``semi-lagrangian``: one step of fixed length Δt per row,
        interpolated multilinearly (:mod:`._implicit_sl`): no numerical spread
        along the drift, far less across it, for transport-dominated problems
        with degenerate noise (ex11 at h_p = 0.1: closed-loop collisions
        27 % → 16 %; at h_p = 0.05 its certificate holds); first order at the
        parts (the staircase), a diagonal Σ only, up to (noise patterns) ×
        2^(axes the drift moves) entries per row. Its field is the
        multilinear Ψ (no ghost nodes: ``ghost_nodes`` and ``shortley_weller``
        do not apply).

    options : SolverOptions, optional
        ``solver="auto"`` takes multigrid for 3–6D grids above 5000 unknowns (4D,
        49.6k unknowns: SA + CG 0.75 s, SuperLU 451 s), else as on meshes;
        ``fitted``, ``fit_rtol``, ``fit_kh`` and ``monotone`` do not apply (the
        grid rows are an M-matrix by construction).

    Returns
    -------
    GridFieldND
    """
    world = problem.world
    n = world.dim
    S = np.asarray(problem.sigma, dtype=float)
    opts = SolverOptions() if options is None else options
    max_sweeps, solver, tol, amg = opts.max_sweeps, opts.solver, opts.tol, opts.amg
    if scheme not in ("upwind", "semi-lagrangian"):
        raise ProblemError(f"scheme={scheme!r} is not one of 'upwind', 'semi-lagrangian'")
    sl = scheme == "semi-lagrangian"
    origin, hs, shape = grid_axes(world, h)
    if not sl:
        directions(S, hs)  # a ProblemError now when Σ has no monotone stencil on this grid
    total = int(np.prod(shape))
    if total > count("max_nodes", max_nodes, 1, ProblemError):
        raise ProblemError(f"h={h!r} gives a grid of {' x '.join(map(str, shape))} = {total} "
                           f"nodes, more than max_nodes={max_nodes}; use a larger h")
    timing = {}
    t0 = time.perf_counter()
    free, phi_node = _classify(problem, origin, hs, shape, exit_costs=sl)
    nf = int(free.sum())
    if nf == 0:
        raise SolverError(f"h={h!r}: the grid has no free node; choose a smaller h")
    timing["classify"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    if sl:
        A, xall, phi, bnode = sl_rows(problem, origin, hs, shape, free, phi_node)
        ghost, ghost_nodes = None, False
    else:
        A, xall, phi, bnode, ghost = grid_rows(problem, origin, hs, shape, free, phi_node,
                                               sw=shortley_weller)
    N = A.shape[0]
    if N == nf:
        raise SolverError(f"h={h!r}: no boundary value reaches the unknowns (no exit)")
    timing["assemble"] = time.perf_counter() - t0

    t0 = time.perf_counter()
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
    # Σ in the embedding (periodic axes doubled: their diagonal only, an estimate)
    sig_e = S if not any(world.periodic) else np.diag(sig)
    W0 = estimate_value(problem, A, emb, np.arange(nf, N), phi, sigma=sig_e, to_x=to_x)
    W, info = sweep_solve(A, np.arange(nf), np.arange(nf, N), phi, W0, problem.lam,
                          max_sweeps=max_sweeps, what="solve_implicit", unit="nodes",
                          hint="", solver=solver, tol=tol, amg=amg, maxiter=opts.maxiter,
                          dim3=n >= 3)
    timing["solve"] = time.perf_counter() - t0
    V = np.where(np.isnan(phi_node), np.inf, phi_node)
    V[free] = W[:nf]
    used = np.zeros(total, bool)
    used[bnode[bnode >= 0]] = True
    sign = ghost_values(V, free, used, ghost, problem.lam) if ghost_nodes else None
    layer = _layer(problem, origin, hs, shape, free, phi_node) \
        if ghost_nodes and not problem.singular else None
    info.update(unknowns=nf, grid=tuple(int(s) for s in shape), h=hs.tolist(), seconds=timing,
                boundary_points=int(np.sum(bnode < 0)), scheme=scheme)
    return GridFieldND(problem=problem, origin=origin, h=hs, V=V.reshape(tuple(shape)),
                       free=free.reshape(tuple(shape)), info=info,
                       sign=None if sign is None else sign.reshape(tuple(shape)),
                       layer=layer)


def _on_surface(hs) -> float:
    """A node whose part function is at most this is the part's (on its surface).

    A free node closer to a surface than ``THETA_MIN·h`` has its Shortley–Weller
    link clipped at ``THETA_MIN``: its value was that of a boundary 0.01 h away,
    V ≈ V_neighbour + λ ln(1/THETA_MIN) instead of ≈ φ, and the field's wall layer
    skipped its cells (no corner inside). A disc of radius 8h with nodes on it at
    rounding distance 1e−16: V at 1e−8 from it 4.28 against φ = 15, repulsion
    (−∂V/∂n)·d/λ 0 instead of 1. With a scaled distance the band is ``THETA_MIN·h``
    over the scale, at most a few hundredths of a cell in practice.
    """
    return THETA_MIN * float(np.min(hs))


def _classify(problem, origin, hs, shape, chunk: int = 1 << 18, exit_costs: bool = False):
    """Free nodes ``(total,) bool`` and φ at the others ``(total,)`` (NaN where a
    degenerate problem imposes none, unless ``exit_costs``: the parts' exit costs
    everywhere; the smallest φ of the parts containing a node, or lying on its
    surface: :func:`_on_surface`)."""
    world = problem.world
    snap = _on_surface(hs)
    total = int(np.prod(shape))
    cost = problem.dirichlet_cost if getattr(problem, "degenerate", False) and not exit_costs \
        else problem.boundary_cost
    free = np.ones(total, bool)
    phi = np.full(total, np.nan)
    goal_nodes = dict.fromkeys(world.goals, 0)
    for s0 in range(0, total, chunk):
        idx = np.arange(s0, min(total, s0 + chunk))
        g = np.array(np.unravel_index(idx, tuple(shape))).T
        X = origin + g * hs
        wall = np.zeros(len(idx), bool)
        for k, per in enumerate(world.periodic):
            if not per:
                wall |= (g[:, k] == 0) | (g[:, k] == shape[k] - 1)
        ph = np.full(len(idx), np.nan)
        if wall.any():
            ph[wall] = cost("wall", X[wall])
        busy = wall
        for name in (*world.obstacles, *world.goals):
            mask = world.evaluate(name, X) <= snap  # (a predicate: −1 inside, +1 outside)
            if name in goal_nodes:
                goal_nodes[name] += int(mask.sum())
            if mask.any():
                ph[mask] = np.fmin(ph[mask], cost(name, X[mask]))
                busy = busy | mask
        free[idx] = ~busy
        phi[idx] = ph
    # (a goal given by a distance that holds no node is not reached through the
    # Shortley–Weller rows either: measured, V = the wall cost everywhere)
    empty = [name for name, k in goal_nodes.items() if k == 0]
    if empty:
        raise ProblemError(
            f"goals[{empty[0]!r}] holds no grid node at h={np.round(hs, 6).tolist()} (it is "
            "empty, thinner than h or outside the box): V would be the wall cost everywhere; "
            "use a smaller h or a larger goal")
    return free, phi


def _layer(problem, origin, hs, shape, free, phi_node, chunk: int = 1 << 18):
    """Per node: the smallest signed distance ``(total,) float32`` of the parts given
    by distances, the part containing the node ``(total,) int8`` (−1: none; index
    into ``part_names``) and φ ``(total,)`` (see :class:`~femnav.grid.GridFieldND`);
    None when no part has a distance."""
    world = problem.world
    snap = _on_surface(hs)
    total = int(np.prod(shape))
    names = world.part_names
    dn = np.full(total, np.inf, np.float32)
    pn = np.full(total, -1, np.int8)
    deep = np.zeros(total, np.float32)
    any_d = False
    for s0 in range(0, total, chunk):
        idx = np.arange(s0, min(total, s0 + chunk))
        X = origin + np.array(np.unravel_index(idx, tuple(shape))).T * hs
        for name in (*world.obstacles, *world.goals):
            d = world.distance(name, X)
            if d is None:
                continue
            any_d = True
            dn[idx] = np.minimum(dn[idx], d)
            on = d <= snap  # inside or on the surface, as _classify
            ins = on & (d < deep[idx]) | (on & (pn[idx] < 0))
            pn[idx[ins]] = names.index(name)
            deep[idx[ins]] = np.minimum(deep[idx[ins]], d[ins])
    if not any_d:
        return None
    pn[free] = -1
    return dn, pn, phi_node
