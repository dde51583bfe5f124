"""The paper's own method: finite differences on a Cartesian grid.

Nodes ``x_ij = (x0 + i h, y0 + j h)`` cover the bounding box of the domain.
A node is a *Dirichlet node* when it touches (is inside or on the boundary of)
an obstacle, a goal or the outside of the domain; its value is ``Ψ =
exp(−φ/λ)`` with φ the smallest cost of the parts it touches (the same rule
femnav's finite elements use at a boundary DOF).  All other nodes are free
unknowns.  The boundary is thus a staircase: V converges at O(h) on curved
boundaries and exactly represents rectangles aligned with the grid.

"Touches" is decided by the even-odd rule on the same polygons
:meth:`~femnav.geometry.World.part_at` uses, rasterised row by row (a
scanline, O(rows × edges)), at the four points ``x ± ε(1, ±1)``, ε = 1e-6 h:
a node exactly on a part's boundary is a Dirichlet node of that part.

At a free node the operator ``−(q/λ)Ψ + f·∇Ψ + ½Tr(Σ∇²Ψ)`` is discretised as
``Σ_o w_o (Ψ_{x+o} − Ψ_x) − (q/λ) Ψ_x`` over the 8 neighbours ``o``:

* diffusion ``½Tr(Σ∇²Ψ)``: the 9-point stencil.  ``cross="monotone"`` (the
  default when Σ is diagonally dominant, ``|Σ12| ≤ min(Σ11, Σ22)``) is the
  positive-coefficient (Kushner–Dupuis) form of the cross derivative,
  ``Ψxy ≈ ±(Ψ_NE + Ψ_SW + 2Ψ − Ψ_E − Ψ_W − Ψ_N − Ψ_S)/(2h²)`` (NE/SW for
  Σ12 > 0, NW/SE for Σ12 < 0), second order and with all ``w_o ≥ 0``;
  ``cross="central"`` is ``(Ψ_NE − Ψ_NW − Ψ_SE + Ψ_SW)/(4h²)``, second order
  but with negative weights (no maximum principle);
* drift ``f·∇Ψ``: first-order upwinding, ``f⁺_x(Ψ_E − Ψ)/h + f⁻_x(Ψ_W − Ψ)/h``
  and likewise in y;
* reaction ``(q/λ)Ψ`` on the diagonal.

With all ``w_o ≥ 0`` the matrix is an M-matrix: Ψ > 0, no interior minimum
of V.  The system is solved with SciPy's sparse direct solver in the scaled
unknowns of :func:`femnav.linalg.scaled_solve` (``Ψ = exp(−W/λ) Φ``, W the
shortest-path estimate :func:`femnav.linalg.estimate_value` of V on the grid
graph) by femnav's solve driver :func:`femnav.linalg.sweep_solve`, so V keeps its
relative accuracy where Ψ underflows.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from .._validate import positive_number
from ..errors import FemnavError, FemnavWarning, ProblemError, SolverError
from ..problem import NavigationProblem
from ..linalg import SolverOptions, estimate_value, sweep_solve

__all__ = ["GridField", "solve_fdm", "rasterize", "grid_parts"]

# neighbour offsets (di, dj) in x (i) and y (j)
_E, _W, _N, _S = (1, 0), (-1, 0), (0, 1), (0, -1)
_NE, _SW, _NW, _SE = (1, 1), (-1, -1), (-1, 1), (1, -1)


def _edges(polys):
    p = np.vstack([np.asarray(q, float) for q in polys]) if polys else np.zeros((0, 2))
    q = np.vstack([np.roll(np.asarray(q, float), -1, axis=0) for q in polys]) if polys else p
    return p, q


def rasterize(polys, xs, ys):
    """Even-odd inside test of grid points against closed polygons, by scanline.

    Parameters
    ----------
    polys : list of (n_k, 2) float
        Closed contours (the last vertex joins the first), e.g.
        ``CrossSection.to_polygons()``.
    xs : (nx,) float
        Increasing column coordinates.
    ys : (ny,) float
        Row coordinates.

    Returns
    -------
    (ny, nx) bool
        True where the point ``(xs[i], ys[j])`` is inside (odd crossing count).
    """
    P, Q = _edges(polys)
    out = np.zeros((len(ys), len(xs)), bool)
    if len(P) == 0:
        return out
    dy = Q[:, 1] - P[:, 1]
    for j, y in enumerate(ys):
        m = (P[:, 1] <= y) != (Q[:, 1] <= y)
        if not m.any():
            continue
        xc = np.sort(P[m, 0] + (y - P[m, 1]) * (Q[m, 0] - P[m, 0]) / dy[m])
        out[j] = np.searchsorted(xc, xs, side="right") % 2 == 1
    return out


def _touch(shape, xs, ys, eps, seg):
    """Closed and open inside masks (ny, nx) from the four ε-diagonal points."""
    polys = shape.section(seg).to_polygons()
    masks = [rasterize(polys, xs + sx * eps, ys + sy * eps) for sx in (-1, 1) for sy in (-1, 1)]
    return np.logical_or.reduce(masks), np.logical_and.reduce(masks)


def grid_parts(problem: NavigationProblem, xs, ys, h):
    """Classify grid nodes: free, or Dirichlet with the cost φ of the part they touch.

    Parameters
    ----------
    problem : NavigationProblem
    xs : (nx,) float
    ys : (ny,) float
    h : float
        Grid spacing (sets ε = 1e-6 h).

    Returns
    -------
    free : (ny, nx) bool
    phi : (ny, nx) float
        Smallest boundary cost of the parts a node touches (``inf`` at free nodes).
    label : (ny, nx) int
        Index into ``world.part_names`` of that part, −1 at free nodes.
    """
    world = problem.world
    seg = min(world.scale / 2000, h / 4)
    eps = 1e-6 * h
    X, Y = np.meshgrid(xs, ys)
    pts = np.c_[X.ravel(), Y.ravel()]
    phi = np.full(X.shape, np.inf)
    label = np.full(X.shape, -1)
    _, dom_open = _touch(world.domain, xs, ys, eps, seg)
    outside = ~dom_open
    outside[[0, -1], :] = True  # the grid's edge nodes are never unknowns
    outside[:, [0, -1]] = True
    parts = [("wall", outside)]
    for name, shape in list(world.obstacles.items()) + list(world.goals.items()):
        parts.append((name, _touch(shape, xs, ys, eps, seg)[0]))
    names = world.part_names
    for name, mask in parts:
        if not mask.any():
            continue
        c = np.full(X.shape, np.inf)
        c.ravel()[mask.ravel()] = problem.boundary_cost(name, pts[mask.ravel()])
        better = c < phi
        phi[better], label[better] = c[better], names.index(name)
    return ~np.isfinite(phi), phi, label


def _stencil(S, h, cross):
    """Constant diffusion weights ``{offset: w}`` of ``½Tr(Σ∇²Ψ)``."""
    s11, s12, s22 = S[0, 0], S[0, 1], S[1, 1]
    dominant = abs(s12) <= min(s11, s22) * (1 + 1e-12)
    if cross == "auto":
        cross = "monotone" if dominant else "central"
        if not dominant:
            warnings.warn(f"sigma={S.tolist()} is not diagonally dominant: the grid method uses "
                          "the central cross-derivative stencil, which has no maximum "
                          "principle", FemnavWarning, stacklevel=3)
    c = 0.5 / h**2
    if cross == "monotone":
        if not dominant:
            raise ProblemError(f"cross='monotone' needs a diagonally dominant sigma "
                               f"(|s12| <= min(s11, s22)), got sigma={S.tolist()}")
        a = abs(s12)
        w = {_E: c * (s11 - a), _W: c * (s11 - a), _N: c * (s22 - a), _S: c * (s22 - a)}
        pair = (_NE, _SW) if s12 >= 0 else (_NW, _SE)
        w.update({pair[0]: c * a, pair[1]: c * a})
    elif cross == "central":
        w = {_E: c * s11, _W: c * s11, _N: c * s22, _S: c * s22,
             _NE: c * s12 / 2, _SW: c * s12 / 2, _NW: -c * s12 / 2, _SE: -c * s12 / 2}
    else:
        raise ProblemError(f"cross={cross!r} is not one of 'auto', 'monotone', 'central'")
    return {o: v for o, v in w.items() if v != 0.0}, cross


@dataclass(frozen=True, eq=False)
class GridField:
    """Solution of the paper's grid method: a baseline-only view of V.

    It answers the queries of the :class:`~femnav.field.Field` protocol that a
    comparison needs — ``value``, ``gradient``, ``desirability``, ``control``,
    ``contains`` — and nothing else: no ``descend``, ``simulate``, ``save`` or path
    hooks (:func:`femnav.compare` rolls it out through its own policy on the mesh
    of the same world). For navigation use a field of :func:`femnav.solve`.

    Attributes
    ----------
    problem : NavigationProblem
    h : float
        Grid spacing.
    origin : (2,) float
        The node ``(i, j) = (0, 0)``; node ``(i, j)`` is ``origin + h (i, j)``.
    V : (ny, nx) float
        V at every node: solved at free nodes, φ at Dirichlet nodes.
    free : (ny, nx) bool
        The unknowns.
    label : (ny, nx) int
        Part index (into ``world.part_names``) of each Dirichlet node, −1 if free.
    info : dict
        ``unknowns``, ``seconds`` (per stage), ``solver``, ``residual``,
        ``sweeps``, ``cross``, ``grid`` (nx, ny).
    """

    problem: NavigationProblem
    h: float
    origin: np.ndarray
    V: np.ndarray
    free: np.ndarray
    label: np.ndarray
    info: dict = field(default_factory=dict)

    dim = 2

    @property
    def lam(self) -> float:
        return self.problem.lam

    @property
    def xs(self):
        """Node x coordinates, ``(nx,)``."""
        return self.origin[0] + self.h * np.arange(self.V.shape[1])

    @property
    def ys(self):
        """Node y coordinates, ``(ny,)``."""
        return self.origin[1] + self.h * np.arange(self.V.shape[0])

    @cached_property
    def nodal_gradient(self):
        """Central-difference ∇V at the nodes, ``(ny, nx, 2)`` (one-sided at the grid edge)."""
        gy, gx = np.gradient(self.V, self.h)
        return np.stack([gx, gy], axis=-1)

    def _cells(self, x):
        x = np.asarray(x, dtype=float)
        single = x.ndim == 1
        x = np.atleast_2d(x)
        if x.ndim != 2 or x.shape[1] != 2:
            raise FemnavError(f"points must have shape (N, 2) or (2,), got {np.shape(x)}")
        ny, nx = self.V.shape
        s = (x - self.origin) / self.h
        with np.errstate(invalid="ignore"):
            ok = (s[:, 0] >= 0) & (s[:, 0] <= nx - 1) & (s[:, 1] >= 0) & (s[:, 1] <= ny - 1)
        s = np.where(ok[:, None], s, 0.0)
        i = np.minimum(s[:, 0].astype(int), nx - 2)
        j = np.minimum(s[:, 1].astype(int), ny - 2)
        t, u = s[:, 0] - i, s[:, 1] - j
        F = self.free
        ok &= F[j, i] | F[j, i + 1] | F[j + 1, i] | F[j + 1, i + 1]
        return single, ok, i, j, t, u

    def _bilinear(self, A, x):
        single, ok, i, j, t, u = self._cells(x)
        if A.ndim == 2:
            A = A[..., None]
        t, u = t[:, None], u[:, None]
        out = ((1 - t) * (1 - u) * A[j, i] + t * (1 - u) * A[j, i + 1]
               + (1 - t) * u * A[j + 1, i] + t * u * A[j + 1, i + 1])
        out[~ok] = np.nan
        return single, out

    def contains(self, x):
        """True where the grid solution is defined: the point's grid cell has a free
        corner.  ``x : (N, 2)`` → ``(N,)`` bool."""
        single, ok = self._cells(x)[:2]
        return bool(ok[0]) if single else ok

    def value(self, x):
        """Bilinear interpolant of V at ``x : (N, 2)`` → ``(N,)`` (NaN outside)."""
        single, out = self._bilinear(self.V, x)
        return out[0, 0] if single else out[:, 0]

    def desirability(self, x):
        """Ψ = exp(−V/λ) at ``x : (N, 2)`` → ``(N,)``."""
        return np.exp(-self.value(x) / self.lam)

    def gradient(self, x):
        """Bilinear interpolant of the central-difference ∇V: ``(N, 2)`` → ``(N, 2)``."""
        single, out = self._bilinear(self.nodal_gradient, x)
        return out[0] if single else out

    def control(self, x):
        """``u* = −R⁻¹∇V`` (G = I) at ``x : (N, 2)`` → ``(N, 2)``."""
        g = self.gradient(x)
        return -(g @ np.linalg.inv(self.problem.control_cost).T)


def _check_h(h):
    return positive_number("h", h, ProblemError)


def solve_fdm(problem: NavigationProblem, h: float, *, cross: str = "auto",
              max_nodes: int = 10_000_000, options: SolverOptions | None = None) -> GridField:
    """Solve a navigation problem by finite differences on a grid of spacing ``h``.

    Parameters
    ----------
    problem : NavigationProblem
        A planar (d = 2) problem; Σ constant, q and drift as callables are fine.
    h : float
        Grid spacing; the grid starts at the lower-left corner of the domain's
        bounding box and covers it.
    cross : {"auto", "monotone", "central"}
        Cross-derivative stencil (module docstring).
    options : SolverOptions, optional
        Only ``max_sweeps`` applies (re-scalings of the unknowns when Φ still
        spans > e³⁰; :func:`femnav.linalg.sweep_solve`): the baseline always
        solves by sparse LU.
    max_nodes : int
        Budget of grid nodes (the bounding box's); a larger grid is refused.

    Returns
    -------
    GridField

    Raises
    ------
    ProblemError
        On a non-planar problem, a bad ``h``, ``cross`` or ``max_sweeps``, or a
        grid over budget.
    SolverError
        When there are no free nodes or the solve loses positivity (no V).
    """
    if problem.dim != 2:
        raise ProblemError(f"problem: the grid method is planar (d = 2), got d = {problem.dim}")
    h = _check_h(h)
    max_sweeps = (SolverOptions() if options is None else options).max_sweeps
    timing = {}
    t0 = time.perf_counter()
    b = problem.world.domain.bounds(problem.world.scale / 2000)
    origin = np.array([b[0], b[1]], float)
    nx = int(np.ceil((b[2] - b[0]) / h - 1e-9)) + 1
    ny = int(np.ceil((b[3] - b[1]) / h - 1e-9)) + 1
    if nx * ny > max_nodes:
        raise ProblemError(f"h={h:g} gives a {nx} x {ny} grid ({nx * ny} nodes), more than "
                           f"max_nodes={max_nodes}; choose a larger h")
    xs, ys = origin[0] + h * np.arange(nx), origin[1] + h * np.arange(ny)
    free, phi_nodes, label = grid_parts(problem, xs, ys, h)
    timing["classify"] = time.perf_counter() - t0
    nf = int(free.sum())
    if nf == 0:
        raise SolverError(f"h={h:g}: the grid has no free node; choose a smaller h")

    t0 = time.perf_counter()
    w, cross_used = _stencil(problem.sigma, h, cross)
    jf, if_ = np.nonzero(free)
    X = np.c_[xs[if_], ys[jf]]
    f = problem.drift_at(X)
    fp, fm = np.maximum(f, 0) / h, np.maximum(-f, 0) / h
    weights = {o: np.full(nf, v) for o, v in w.items()}
    for o, arr in ((_E, fp[:, 0]), (_W, fm[:, 0]), (_N, fp[:, 1]), (_S, fm[:, 1])):
        weights[o] = weights.get(o, 0.0) + arr
    flat = np.full(nx * ny, -1)
    flat[jf * nx + if_] = np.arange(nf)
    nbr = {o: (jf + o[1]) * nx + (if_ + o[0]) for o in weights}
    used = np.unique(np.concatenate(list(nbr.values())))
    bnodes = used[flat[used] < 0]
    flat[bnodes] = nf + np.arange(len(bnodes))
    n = nf + len(bnodes)
    rows = np.concatenate([np.arange(nf)] * len(weights))
    cols = np.concatenate([flat[nbr[o]] for o in weights])
    wv = np.concatenate([weights[o] for o in weights])
    diag = wv.reshape(len(weights), nf).sum(axis=0) + problem.state_cost(X) / problem.lam
    A = sp.csr_matrix((np.r_[-wv, diag], (np.r_[rows, np.arange(nf)], np.r_[cols, np.arange(nf)])),
                      shape=(n, n))
    bj, bi = np.divmod(bnodes, nx)
    phi = phi_nodes[bj, bi]
    timing["assemble"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    xall = np.vstack([X, np.c_[xs[bi], ys[bj]]])
    interior, bdofs = np.arange(nf), nf + np.arange(len(bnodes))
    G = A.copy()
    G.eliminate_zeros()  # the graph: the stencil's couplings (drift weights may vanish)
    W, info = sweep_solve(A, interior, bdofs, phi, estimate_value(problem, G, xall, bdofs, phi),
                          problem.lam, max_sweeps=max_sweeps, what="grid_fdm: the solve",
                          unit="nodes", hint=f"cross={cross_used!r}: V = −λ log Ψ is undefined "
                          "there; use cross='monotone' (diagonally dominant sigma) or a smaller h",
                          solver="direct")
    Vf = W[:nf]
    timing["solve"] = time.perf_counter() - t0
    V = np.where(free, 0.0, phi_nodes)
    V[jf, if_] = Vf
    info.update(unknowns=nf, cross=cross_used, grid=(nx, ny), h=h, seconds=timing)
    return GridField(problem=problem, h=h, origin=origin, V=V, free=free, label=label, info=info)
