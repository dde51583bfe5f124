"""The free space of an :class:`~femnav.geometry.ImplicitWorld` as a :class:`PathDomain`.

Rollouts and paths on an n-dimensional grid field (:class:`~femnav.field.GridFieldND`)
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
velocity only, not at a position obstacle. No Brownian-bridge test (no
projection onto the user's surfaces).
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import product

import numpy as np

from ._domain import boundary_crossing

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
    _normals : (n_nodes, n) float
        Unit normal of the nearest boundary (NaN where unknown), set by
        :meth:`from_field`.
    """

    field: object
    table: np.ndarray
    bridge = False
    _normals = None

    @classmethod
    def from_field(cls, field) -> GridDomain:
        world = field.problem.world
        shape = field.V.shape
        n = len(shape)
        X = field.origin + np.indices(shape).reshape(n, -1).T * field.h
        tab = np.full((len(X), 4), np.inf)
        b = np.asarray(world.bounds)
        near = np.full(len(X), -1)  # nearest boundary: a box axis k, or n + the part's index
        for k, per in enumerate(world.periodic):
            if not per:
                d = np.minimum(X[:, k] - b[k, 0], b[k, 1] - X[:, k])
                near[d < tab[:, 0]] = k
                tab[:, 1] = np.minimum(tab[:, 1], d)
                tab[:, 0] = np.minimum(tab[:, 0], d)
        names = (*world.obstacles, *world.goals)
        for p, name in enumerate(names):
            d = world.distance(name, X)
            if d is None:
                continue  # a predicate: no distance
            d = np.maximum(d, 0.0)
            col = 1 if name in world.obstacles else 2
            near[d < tab[:, 0]] = n + p
            tab[:, col] = np.minimum(tab[:, col], d)
            tab[:, 0] = np.minimum(tab[:, 0], d)
        tab[:, 3] = 0.0
        out = cls(field, tab)
        object.__setattr__(out, "_normals", out._nearest_normals(X, near, names))
        return out

    def _nearest_normals(self, X, near, names):
        """Unit normal ``(N, n)`` of the nearest boundary at each node: the box face's
        axis, or the central-difference gradient of the nearest part's signed
        distance (step h/2) within 3 cells of it; NaN elsewhere (unknown)."""
        n = X.shape[1]
        nrm = np.full(X.shape, np.nan)
        for k in range(n):
            nrm[near == k] = np.eye(n)[k]
        reach = 3 * float(np.max(self.field.h))
        for p, name in enumerate(names):
            sel = np.flatnonzero((near == n + p) & (self.table[:, 0] < reach))
            if sel.size == 0:
                continue
            g = np.empty((sel.size, n))
            for k in range(n):
                e = np.zeros(n)
                e[k] = 0.25 * self.field.h[k]
                g[:, k] = (self.world.evaluate(name, self.wrap(X[sel] + e))
                           - self.world.evaluate(name, self.wrap(X[sel] - e))) / (2 * e[k])
            nrm[sel] = g / np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-300)
        return nrm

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
        x = np.array(x, dtype=float)
        b = np.asarray(self.world.bounds)
        for k, per in enumerate(self.world.periodic):
            if per:
                x[:, k] = b[k, 0] + np.mod(x[:, k] - b[k, 0], b[k, 1] - b[k, 0])
        return x

    def locate(self, x: np.ndarray):
        x = self.wrap(np.atleast_2d(x))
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

    def classify(self, x):
        x = self.wrap(np.atleast_2d(x))
        part = self.world.part_at(x)
        if (part < 0).any() and "wall" in self.part_names:  # outside the grid's box
            part[part < 0] = self.part_names.index("wall")
        return part

    def project(self, x):
        raise NotImplementedError("grid domains have no Brownian-bridge projection")

    def noise_table(self, sigma):
        """The table with column 3 = ``nᵀΣn`` of the nearest boundary's normal (the
        wall-step limit applies where noise acts across it); the largest ``Σ_kk``
        where the normal is unknown (far from any surface, or a predicate part)."""
        tab = self.table.copy()
        S = np.asarray(sigma, dtype=float)
        tab[:, 3] = float(np.max(np.diag(S)))
        if self._normals is None:
            return tab
        nrm = self._normals
        known = np.isfinite(nrm).all(axis=1)
        tab[known, 3] = np.einsum("na,ab,nb->n", nrm[known], S, nrm[known])
        return tab

    def interpolate(self, table, cells, bary):
        f = self.field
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
