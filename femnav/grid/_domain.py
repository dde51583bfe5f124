"""The free space of an :class:`~femnav.geometry.ImplicitWorld` as a :class:`PathDomain`.

Rollouts and paths on an n-dimensional grid field (:class:`~femnav.grid.GridFieldND`)
check the user's own functions at every step: a point is free when no obstacle
or goal function says it is inside and it is inside the box (periodic axes
wrap). A location is the grid cell of the point (flat index of its lower
corner) and its fractional coordinates ``t : (K, n)`` in that cell (the field's
multilinear evaluation reads the same pair). The exit of a step is bisected on
the user's functions (resolution ``2⁻¹⁴`` of the step): like the SE(2) C-space,
a thin obstacle crossed within one step is missed; the step is at most about
half a cell (the default dt), so features thinner than that can be. Distances
to the boundary (the wall-step limit, clearance) come from the parts given as
signed distances and from the box faces; predicate parts have none (no limit
there). The wall-step limit applies where ``nᵀΣn > 0`` for the normal n of the
nearest boundary (a box face's axis, or the central-difference gradient of
the nearest part's distance within 3 cells), as on meshes: with noise on the
velocity only, not at a position obstacle. An obstacle the world declares a
lower bound of the distance (``ImplicitWorld(lower_bounds=...)``) limits the
steps with the user's value itself rather than the first-order ``d/|∇d|``
(below), which a strongly curved surface makes too large.

Brownian bridge (as on meshes): between steps a path is stopped with the
probability ``exp(−2 d₀d₁ / (nᵀΣn · dt))`` and its exit is the nearest point of
the nearest surface with a distance (:meth:`GridDomain.project`: a box face, or
a Newton projection on the part's signed distance). Without it the exits come
late by O(√dt): on the 3D shell (exact V = 1.569 at r = 0.6, h = 0.05, exact u*
as well as the grid's) cost − V was 0.09, 0.08, 0.04 (± 0.022) at
dt = 6.3e-4, 3.1e-4, 1.6e-4; that bias, not the field, made the closed loop look
first order in h (dt ∝ h²). Predicate parts have no distance: no bridge there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._compat import jit
from ..paths import boundary_crossing
from ._eval import HAVE_NUMBA, grid_interpolate, grid_locate

__all__ = ["GridDomain"]


@dataclass(frozen=True, eq=False)
class GridDomain:
    """Rollout domain of a grid field (see the module notes).

    Attributes
    ----------
    field : GridFieldND
    table : (n_nodes, 4) float
        Per node: distance to the boundary, to obstacles and walls, to goals
        (inf where unknown), and 0 (filled by :meth:`noise_table`).
    _normals : ((K,) int, (K, n) float)
        The nodes where the nearest boundary's unit normal is known (box faces;
        parts with a distance, within 3 cells), and those normals; set by
        :meth:`from_field`.
    """

    field: object
    table: np.ndarray
    bridge = True
    _normals = None
    _stretch = 1.0

    @classmethod
    def from_field(cls, field, chunk: int = 1 << 16) -> GridDomain:
        """The domain of ``field``, its node table built ``chunk`` nodes at a time
        (no (all nodes × n) array: 5–6D grids)."""
        world = field.problem.world
        shape = field.V.shape
        total = int(np.prod(shape))
        tab = np.full((total, 4), np.inf)
        tab[:, 3] = 0.0
        idx_all, nrm_all, stretch = [], [], 1.0
        for s0 in range(0, total, chunk):
            idx = np.arange(s0, min(total, s0 + chunk))
            X = field.origin + np.array(np.unravel_index(idx, shape)).T * field.h
            nrm, st = _node_table(world, X, field.h, tab[s0:s0 + chunk])  # a view: filled
            stretch = max(stretch, st)
            known = np.flatnonzero(np.isfinite(nrm[:, 0]))
            idx_all.append(idx[known])
            nrm_all.append(nrm[known])
        out = cls(field, tab)
        object.__setattr__(out, "_normals", (np.concatenate(idx_all), np.concatenate(nrm_all)))
        object.__setattr__(out, "_stretch", stretch)
        return out

    # -- PathDomain ----------------------------------------------------------
    @property
    def world(self):
        return self.field.problem.world

    @property
    def h(self) -> float:
        return float(np.min(self.field.h))

    @property
    def scale(self) -> float:
        return self.world.scale

    @property
    def part_names(self) -> tuple:
        return self.world.part_names

    @property
    def outcomes(self) -> tuple:
        return tuple("goal" if self.world.part_class(n) == "goal" else "collision"
                     for n in self.part_names)

    def wrap(self, x: np.ndarray) -> np.ndarray:
        return self.world.wrap(np.array(x, dtype=float))

    def locate(self, x: np.ndarray):
        x = self.wrap(np.atleast_2d(x))
        if HAVE_NUMBA and x.shape[1] == self.field.dim:
            f = self.field
            x = np.ascontiguousarray(x, dtype=float)
            cells = np.empty(len(x), np.int64)
            t = np.empty(x.shape)
            grid_locate(x, f.origin_array, f._eval_tables[3], f._eval_tables[1],
                        f._eval_tables[2], cells, t)
            cells[self.world.part_at(x) >= 0] = -1
            return cells, t
        _, ok, i, t = self.field._locate(x)
        free = ok & (self.world.part_at(x) < 0)
        cells = np.full(len(x), -1, np.int64)
        if free.any():
            cells[free] = np.ravel_multi_index(tuple(i[free].T), self.field.V.shape)
        return cells, t

    def advance(self, a, b, cells, warm=True):
        new, t = self.locate(b)
        return new, t, float(np.mean(new == cells)) if len(cells) else 1.0

    def exits(self, a, b):
        if len(a) == 0:
            return np.zeros((0, a.shape[1])), np.zeros(0, int)
        ex = boundary_crossing(self, a, b)
        part = self.classify(b)
        return ex, part

    def compiled_steps(self, problem, field, controlled: bool, policy):
        """None: the kernel's numpy steps (see :meth:`femnav.paths.PathDomain.compiled_steps`)."""
        return None

    def classify(self, x):
        x = self.wrap(np.atleast_2d(x))
        part = self.world.part_at(x)
        if (part < 0).any() and "wall" in self.part_names:  # outside the grid's box
            part[part < 0] = self.part_names.index("wall")
        return part

    def project(self, x):
        """Nearest boundary points ``(K, n)`` and their parts ``(K,)`` of points near it
        (Brownian-bridge exits): the nearest of the box faces (non-periodic axes) and
        the surfaces of the parts given by signed distances (nearest by the
        first-order distance ``d/|∇d|``, central differences with step 10⁻⁴ h), on
        which the point is projected by two Newton steps ``y ← y − d(y) ∇d/|∇d|²``
        (the point itself where they leave its neighbourhood)."""
        x = self.wrap(np.atleast_2d(x))
        K = len(x)
        world = self.world
        names = self.part_names
        best = np.full(K, np.inf)
        pt, part = x.copy(), np.full(K, -1)
        b = np.asarray(world.bounds)
        for k, per in enumerate(world.periodic):
            if per:
                continue
            for side in (0, 1):
                d = np.abs(x[:, k] - b[k, side])
                sel = d < best
                best[sel], part[sel] = d[sel], names.index("wall")
                pt[sel] = x[sel]
                pt[sel, k] = b[k, side]
        eps = 1e-4 * self.field.h
        for name in (*world.obstacles, *world.goals):
            d = world.distance(name, x)
            if d is None:
                continue
            g = _gradient(world, name, x, eps)
            gn = np.clip(np.linalg.norm(g, axis=1), 1e-2, 1e2)
            est = np.maximum(d, 0.0) / gn  # the first-order distance d/|∇d|
            sel = np.flatnonzero(est < best)
            if sel.size == 0:
                continue
            best[sel], part[sel] = est[sel], names.index(name)
            y = x[sel] - (d[sel] / gn[sel] ** 2)[:, None] * g[sel]
            g = _gradient(world, name, y, eps)
            g2 = np.maximum(np.einsum("kn,kn->k", g, g), 1e-300)
            y = y - (world.evaluate(name, world.wrap(y.copy())) / g2)[:, None] * g
            far = np.linalg.norm(y - x[sel], axis=1) > 2 * est[sel] + float(np.max(self.field.h))
            y[far] = x[sel][far]  # Newton left the neighbourhood (a kink): the point itself
            pt[sel] = world.wrap(y)
        return pt, part

    def point_distances(self, x: np.ndarray, info: np.ndarray) -> np.ndarray:
        """``info : (K, ≥2)`` (interpolated table rows at ``x : (K, n)``) with columns 0
        and 1 lowered to the distances at the points themselves where info[:, 0] is
        below 3 cells times the largest ``1/|∇d|`` of the node table (the nodal
        values are ``d/|∇d|``, so a point with d below 3 cells may read up to that
        much more: ex12's scaled clearance, 1/|∇d| up to 5, read 3.5–7.7 cells at
        points 1–2 cells from a disc, and their steps jumped in): the box faces,
        and each part's ``d/|∇d|`` (central differences, step h/4). The nodal
        interpolant stays about h/4 above the
        true distance at a curved surface, which lets the wall-step limit take
        Euler steps whose noise jumps into it (4D ball, h = 1/6: collisions 4.4 %
        with the interpolant, 2.9 % with these; bound 0.24 %). The rollout kernel
        calls it after each step (the step limits, the bridge, the clearance)."""
        out = np.array(info, dtype=float)
        near = np.flatnonzero(out[:, 0] < 3 * float(np.max(self.field.h)) * self._stretch)
        if near.size == 0:
            return out
        tab = np.full((near.size, 4), np.inf)
        _node_table(self.world, self.wrap(x[near]), self.field.h, tab)
        out[near, 0] = np.minimum(out[near, 0], tab[:, 0])
        out[near, 1] = np.minimum(out[near, 1], tab[:, 1])
        return out

    def noise_table(self, sigma):
        """The table with column 3 = ``nᵀΣn`` of the nearest boundary's normal (the
        wall-step limit applies where noise acts across it); the largest ``Σ_kk``
        where the normal is unknown (far from any surface, or a predicate part)."""
        tab = self.table.copy()
        S = np.asarray(sigma, dtype=float)
        tab[:, 3] = float(np.max(np.diag(S)))
        if self._normals is None:
            return tab
        at, nrm = self._normals
        tab[at, 3] = np.einsum("na,ab,nb->n", nrm, S, nrm)
        return tab

    def interpolate(self, table, cells, bary):
        f = self.field
        if HAVE_NUMBA:
            out = np.empty((len(cells), table.shape[1]))
            grid_interpolate(np.ascontiguousarray(table, dtype=float), f._eval_tables[1],
                             f._eval_tables[2], np.ascontiguousarray(cells, dtype=np.int64),
                             np.ascontiguousarray(bary, dtype=float), out)
            return out
        i = np.array(np.unravel_index(cells, f.V.shape)).T
        ci = f._corner_index(i)
        C = f._corners
        w = np.where(C[None] == 1, bary[:, None, :], 1.0 - bary[:, None, :]).prod(axis=2)
        vals = table[ci]  # (K, 2ⁿ, cols)
        # unknown (inf) distances stay inf: a plain product would give 0·inf = NaN
        inf = ~np.isfinite(vals).all(axis=1)
        out = np.einsum("kc,kcj->kj", w, np.where(np.isfinite(vals), vals, 0.0))
        out[inf] = np.inf
        return out


def _gradient(world, name, X, eps):
    """Central-difference gradient ``(K, n)`` of a part's function at ``X : (K, n)`` (one
    call of the function on the stacked shifted points: it is row-wise)."""
    K, n = X.shape
    E = np.zeros((2 * n, n))  # rows 2k, 2k+1: +eps_k, -eps_k on axis k
    E[2 * np.arange(n), np.arange(n)] = eps
    E[2 * np.arange(n) + 1, np.arange(n)] = -np.asarray(eps, dtype=float) * np.ones(n)
    Y = world.wrap((X[None] + E[:, None, :]).reshape(-1, n))  # the 2n shifted copies
    f = world.evaluate(name, Y).reshape(2 * n, K)
    return ((f[0::2] - f[1::2]) / (2 * np.asarray(eps, dtype=float) * np.ones(n))[:, None]).T


def _node_table(world, X, h, tab):
    """Fill ``tab : (K, 4)`` (columns 0–2) at the nodes ``X : (K, n)``; return the unit
    normal ``(K, n)`` of the nearest boundary (NaN where unknown) and the largest
    ``1/|∇d|`` applied (1.0 for none).

    A part's value d is taken as its distance, corrected to ``d/|∇d|`` within 3
    cells of its surface (central differences, step h/4): exact for a signed
    distance (|∇d| = 1), and a first-order distance for a scaled one (ex12's
    workspace clearance over the reach, a lower bound several times too small,
    made the Brownian bridge stop 29 % of the paths at discs instead of 6 %).
    An obstacle in ``world.lower_bounds`` enters column 1 (the step limits, the
    clearance) as the user's value itself; column 0 (the bridge) takes ``d/|∇d|``.
    """
    K, n = X.shape
    b = np.asarray(world.bounds)
    best = np.full(K, np.inf)
    nrm = np.full((K, n), np.nan)
    axes = np.flatnonzero(~np.asarray(world.periodic, bool))
    if axes.size:  # the nearest box face (the first axis of equal distances)
        D = np.minimum(X[:, axes] - b[axes, 0], b[axes, 1] - X[:, axes])
        best = D.min(axis=1)
        nrm[:] = np.eye(n)[axes[np.argmin(D, axis=1)]]
        tab[:, 1] = np.minimum(tab[:, 1], best)
    reach = 3 * float(np.max(h))
    stretch = 1.0
    exits = tab[:, 1].copy()  # the boundary distance of the exits: f/|∇f| everywhere
    lower = getattr(world, "lower_bounds", ())
    for name in (*world.obstacles, *world.goals):
        d = world.distance(name, X)
        if d is None:
            continue  # a predicate: no distance
        d = np.maximum(d, 0.0)
        near = np.flatnonzero(d < reach)
        g = (_gradient(world, name, X[near], 0.25 * np.asarray(h)) if near.size
             else np.zeros((0, n)))
        col = 1 if name in world.obstacles else 2
        if HAVE_NUMBA:
            stretch = max(stretch, _part_update(d, near, g, tab, col, name in lower, exits, best,
                                                nrm))
            continue
        raw = d.copy()
        if near.size:
            gn = np.linalg.norm(g, axis=1)
            gn = np.clip(gn, 1e-2, 1e2)
            pos = d[near] > 0  # outside the part (inside, d = 0 whatever |∇d|)
            if pos.any():
                stretch = max(stretch, float(np.max(1 / gn[pos])))
            d[near] = d[near] / gn
        # a declared lower bound limits the steps as it is (column 1), not f/|∇f|
        tab[:, col] = np.minimum(tab[:, col], raw if name in lower else d)
        if col == 1:
            exits = np.minimum(exits, d)
        sel = d < best
        best[sel] = d[sel]
        nrm[sel] = np.nan  # far from the surface: unknown
        if near.size:
            m = sel[near]
            nrm[near[m]] = g[m] / np.maximum(np.linalg.norm(g[m], axis=1, keepdims=True), 1e-300)
    tab[:, 0] = np.minimum(exits, tab[:, 2])
    return nrm, stretch


@jit
def _part_update(d, near, g, tab, col, lower, exits, best, nrm):  # pragma: no cover - compiled
    """One part's step of :func:`_node_table` after the user's calls (the numpy lines
    beside it, in one pass): ``d : (K,)`` its distance (≥ 0) at the points, ``g : (J, n)``
    its gradient at the points ``near``; updates ``tab``'s column ``col`` (the user's
    value where ``lower``), ``exits``, ``best`` and ``nrm``; returns the largest
    ``1/|∇d|`` applied outside the part (1.0 for none)."""
    K = d.size
    J, n = g.shape
    raw = d.copy()
    stretch = 1.0
    gn = np.empty(J)
    for jj in range(J):
        p = near[jj]
        acc = 0.0
        for k in range(n):
            acc += g[jj, k] * g[jj, k]
        gn[jj] = min(max(math.sqrt(acc), 1e-2), 1e2)
        if d[p] > 0:  # outside the part (inside, d = 0 whatever |∇d|)
            stretch = max(stretch, 1 / gn[jj])
        d[p] = d[p] / gn[jj]
    sel = np.zeros(K, np.bool_)
    for p in range(K):
        v = raw[p] if lower else d[p]
        if v < tab[p, col]:
            tab[p, col] = v
        if col == 1 and d[p] < exits[p]:
            exits[p] = d[p]
        if d[p] < best[p]:
            best[p] = d[p]
            sel[p] = True
            for k in range(n):
                nrm[p, k] = np.nan  # far from the surface: unknown
    for jj in range(J):
        p = near[jj]
        if sel[p]:
            acc = 0.0
            for k in range(n):
                acc += g[jj, k] * g[jj, k]
            nn = max(math.sqrt(acc), 1e-300)
            for k in range(n):
                nrm[p, k] = g[jj, k] / nn
    return stretch
