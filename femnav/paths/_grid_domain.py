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
there). No Brownian-bridge test (no projection onto the user's surfaces).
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
    """

    field: object
    table: np.ndarray
    bridge = False

    @classmethod
    def from_field(cls, field) -> GridDomain:
        world = field.problem.world
        shape = field.V.shape
        n = len(shape)
        X = field.origin + np.indices(shape).reshape(n, -1).T * field.h
        tab = np.full((len(X), 4), np.inf)
        b = np.asarray(world.bounds)
        for k, per in enumerate(world.periodic):
            if not per:
                tab[:, 1] = np.minimum(tab[:, 1], np.minimum(X[:, k] - b[k, 0], b[k, 1] - X[:, k]))
        for name in (*world.obstacles, *world.goals):
            d = world.distance(name, X)
            if d is None:
                continue  # a predicate: no distance
            col = 1 if name in world.obstacles else 2
            tab[:, col] = np.minimum(tab[:, col], np.maximum(d, 0.0))
        tab[:, 0] = np.minimum(tab[:, 1], tab[:, 2])
        tab[:, 3] = 0.0
        return cls(field, tab)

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
        tab = self.table.copy()
        # the wall-step limit applies where noise acts across the nearest wall: Σ is
        # diagonal and positive definite on implicit worlds, so everywhere
        tab[:, 3] = float(np.min(np.diag(sigma)))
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
