"""The meshed free space of a World as a :class:`~femnav.paths.PathDomain`
(:class:`RolloutDomain`): a mesh locator, boundary distances for the
Brownian-bridge test, exit parts by ``World.part_at``."""

from __future__ import annotations

import math
from dataclasses import dataclass
from collections.abc import Callable
from functools import partial
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.spatial import cKDTree

from .._simplex import closest_on_segment, interpolate_p1, neighbours, safe_inv, volumes
from ..paths import boundary_crossing
from ._locate import PointLocator

if TYPE_CHECKING:
    from ..geometry import World, World3D
    from ..mesh import WorldMesh
    from ..problem import NavigationProblem

__all__ = ["RolloutDomain"]


def _closest(x, F):
    """Closest points ``(K, d)`` to ``x : (K, d)`` on the facets ``F : (K, d, d)``
    (segments in 2-D, triangles in 3-D)."""
    def seg(a, b):
        return closest_on_segment(x, a, b)[0]
    if x.shape[1] == 2:
        return seg(F[:, 0], F[:, 1])
    a, b, c = F[:, 0], F[:, 1], F[:, 2]
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    y = x - np.einsum("kd,kd->k", x - a, n)[:, None] * n
    inside = np.ones(len(x), bool)
    for u, v in ((a, b), (b, c), (c, a)):
        inside &= np.einsum("kd,kd->k", np.cross(v - u, y - u), n) >= 0
    cand = np.stack([y, seg(a, b), seg(b, c), seg(c, a)], 1)
    dist = np.linalg.norm(cand - x[:, None], axis=2)
    dist[:, 0] = np.where(inside, dist[:, 0], np.inf)
    return cand[np.arange(len(x)), dist.argmin(axis=1)]


@dataclass(frozen=True, eq=False)
class RolloutDomain:
    """The meshed free space of a World as a :class:`PathDomain`: a locator and
    boundary distances.

    Attributes
    ----------
    locator : PointLocator
    t : (n_cells, d+1) int
    table : (n_vertices, 4) float
        Per vertex: distance to the boundary, to obstacles and walls, to goals;
        column 3 is filled by :meth:`noise_table`.
    normals : (n_vertices, d) float
        Unit normal of each vertex's nearest boundary facet.
    facets : (n_facets, d, d) float
        Boundary facets (vertex coordinates) ...
    facet_part : (n_facets,) int
        ... and the index of their part in ``part_names``.
    tree : scipy.spatial.cKDTree
        Of the facet centroids.
    part_names : tuple of str
    part_classes : tuple of str
    h : float
        Mean edge length.
    world : World
    """

    locator: PointLocator
    t: np.ndarray
    table: np.ndarray
    normals: np.ndarray
    facets: np.ndarray
    facet_part: np.ndarray
    tree: cKDTree
    part_names: tuple
    part_classes: tuple
    h: float
    world: object
    geo: np.ndarray
    nbr: np.ndarray

    @classmethod
    def from_mesh(cls, wmesh: WorldMesh, world: World | World3D,
                  locator: PointLocator | None = None) -> RolloutDomain:
        """Build from a :class:`~femnav.mesh.WorldMesh` of ``world``."""
        m = wmesh.mesh
        nv, d = m.nvertices, m.dim()
        p, t = m.p.T[:nv], np.ascontiguousarray(m.t.T, dtype=np.intp)
        locator = locator or PointLocator(p, t)
        names = list(world.part_names) + [n for n in m.boundaries if n not in world.part_names]
        classes = [world.part_class(n) if n in world.part_names else
                   wmesh.part_class.get(n, "obstacle") for n in names]
        fids = [np.asarray(f, int) for f in m.boundaries.values()]
        F = p[wmesh.facets.T[np.concatenate(fids)]]
        fpart = np.concatenate([np.full(len(f), names.index(n)) for n, f in
                                zip(m.boundaries, fids)])
        goal = np.array([classes[i] == "goal" for i in fpart])
        e = F[:, 1] - F[:, 0]
        nrm = (np.c_[-e[:, 1], e[:, 0]] if d == 2 else np.cross(e, F[:, 2] - F[:, 0]))
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        table, normals = np.full((nv, 4), np.inf), np.zeros((nv, d))
        for col, sel in ((1, ~goal), (2, goal)):
            if sel.any():
                table[:, col], j = _nearest(p, F[sel])
                closer = table[:, col] <= table[:, 0]
                table[closer, 0], normals[closer] = table[closer, col], nrm[sel][j[closer]]
        table[:, 3] = 0.0
        vol = volumes(p, t)
        h = float((vol.mean() * (4 / math.sqrt(3) if d == 2 else 6 * math.sqrt(2))) ** (1 / d))
        v0 = p[t[:, 0]]
        tinv = safe_inv((p[t[:, 1:]] - v0[:, None]).transpose(0, 2, 1))  # NaN: degenerate
        geo = np.ascontiguousarray(np.column_stack([v0, tinv.reshape(len(t), -1)]))
        return cls(locator, t, table, normals, F, fpart, cKDTree(F.mean(axis=1)), tuple(names),
                   tuple(classes), h, world, geo, neighbours(t))

    @classmethod
    def for_problem(cls, problem: NavigationProblem, h: float | None = None) -> RolloutDomain:
        """Mesh ``problem.world`` (mesh size ``h``, default domain size / 100)."""
        h = h or problem.world.scale / 100
        if problem.dim == 3:
            from ..mesh import mesh_world3d as mesher
        else:
            from ..mesh import mesh_world as mesher
        return cls.from_mesh(mesher(problem.world, h), problem.world)

    bridge = True

    @property
    def scale(self) -> float:
        return self.world.scale

    @property
    def outcomes(self) -> tuple:
        return tuple("goal" if c == "goal" else "collision" for c in self.part_classes)

    def wrap(self, x: np.ndarray) -> np.ndarray:
        return x

    def locate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(cells, bary)`` of ``x : (K, d)`` in the mesh (cells −1 outside)."""
        return self.locator.locate(x)

    def advance(self, a: np.ndarray, b: np.ndarray, cells: np.ndarray,
                warm: bool = True) -> tuple[np.ndarray, np.ndarray, float]:
        """Locate the step ends ``b : (K, d)``: from the previous ``cells`` when
        ``warm``, else from scratch; see :class:`PathDomain`."""
        if warm:
            return self._relocate(b, cells)
        return (*self.locator.locate(b), 0.0)

    def exits(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Steps ``a → b`` that left the mesh: the crossing of the mesh boundary
        (bisection) and the part ``world.part_at(b)`` — or, where ``b`` is free
        space (between a curve and its chords), the part nearest to the crossing."""
        if len(a) == 0:
            return np.zeros((0, a.shape[1])), np.zeros(0, int)
        ex = boundary_crossing(self.locator, a, b)
        part = np.asarray(self.world.part_at(b), int)
        free = part < 0
        part[free] = self.nearest_part(ex[free])
        return ex, part

    def nearest_part(self, x: np.ndarray) -> np.ndarray:
        """Part index ``(N,)`` of the boundary facet nearest to each ``x : (N, d)``."""
        return self.facet_part[_nearest(x, self.facets, self.tree)[1]]

    def project(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest boundary points ``(N, d)`` of ``x : (N, d)`` and their part ``(N,)``."""
        j = _nearest(x, self.facets, self.tree)[1]
        return _closest(x, self.facets[j]), self.facet_part[j]

    def noise_table(self, sigma: np.ndarray) -> np.ndarray:
        """The table with column 3 = ``nᵀΣn`` of the nearest facet's normal."""
        tab = self.table.copy()
        tab[:, 3] = np.einsum("na,ab,nb->n", self.normals, sigma, self.normals)
        return tab

    def interpolate(self, table: np.ndarray, cells: np.ndarray, bary: np.ndarray) -> np.ndarray:
        """``(K, table columns)`` P1 interpolation at located points (cells ≥ 0)."""
        return interpolate_p1(self.t, cells, bary, table)

    def relocate(self, x: np.ndarray, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Locate ``x : (K, d)`` trying the previous ``cells : (K,)`` and a neighbour first.

        Returns ``cells (K,)`` and ``bary (K, d+1)`` as :meth:`PointLocator.locate`
        (faster than it when most points stay in their simplex).
        """
        return self._relocate(x, cells)[:2]

    def _relocate(self, x, cells):
        """:meth:`relocate` and the fraction of points still in their previous simplex."""
        cells, bary, mn = self._bary(x, cells)
        miss = np.flatnonzero(~(mn >= 0))  # NaN: a miss
        if miss.size:
            # one step across the face with the most negative barycentric
            nb = self.nbr[cells[miss], np.argmin(bary[miss], axis=1)]
            ok = nb >= 0
            c2, b2, m2 = self._bary(x[miss[ok]], nb[ok])
            hit = m2 >= 0
            cells[miss[ok][hit]], bary[miss[ok][hit]] = c2[hit], b2[hit]
            rest = np.concatenate([miss[~ok], miss[ok][~hit]])
            if rest.size:
                cells[rest], bary[rest] = self.locator.locate(x[rest])
        return cells, bary, 1.0 - miss.size / max(len(x), 1)

    def _bary(self, x, cells):
        d = x.shape[1]
        g = np.take(self.geo, cells, axis=0)
        dx = [x[:, k] - g[:, k] for k in range(d)]
        lam = [sum(g[:, d + i * d + k] * dx[k] for k in range(d)) for i in range(d)]
        lam.insert(0, 1.0 - sum(lam))
        mn = lam[0]
        for li in lam[1:]:
            mn = np.minimum(mn, li)
        return cells.copy(), np.column_stack(lam), mn

    def compiled_steps(self, problem: Any, field: Any, controlled: bool,
                       policy: Callable[..., Any] | None) -> Callable[..., Any] | None:
        """The compiled steps of :mod:`._compiled` for this case, or None (see
        :meth:`femnav.paths.PathDomain.compiled_steps`)."""
        from ._compiled import run_steps, tables  # numba kernels: loaded on first rollout

        tabs = tables(self, problem, field, controlled, policy)
        return None if tabs is None else partial(run_steps, tabs, self)

    def classify(self, x: np.ndarray) -> np.ndarray:
        """Part index of points outside the mesh: ``world.part_at``, else nearest facet."""
        if len(x) == 0:
            return np.zeros(0, int)
        part = np.asarray(self.world.part_at(x), int)
        free = part < 0
        part[free] = self.nearest_part(x[free])
        return part


def _nearest(p, F, tree=None):
    """Distance ``(n,)`` from ``p : (n, d)`` to the nearest facet of ``F`` and its index
    (exact among the 8 facets with the nearest centroids)."""
    if len(p) == 0:
        return np.zeros(0), np.zeros(0, int)
    k = min(8, len(F))
    _, j = (tree or cKDTree(F.mean(axis=1))).query(p, k=k)
    j = j.reshape(len(p), k)
    pr = np.repeat(p, k, axis=0)
    dist = np.linalg.norm(pr - _closest(pr, F[j.ravel()]), axis=1).reshape(-1, k)
    a = dist.argmin(axis=1)
    r = np.arange(len(p))
    return dist[r, a], j[r, a]


