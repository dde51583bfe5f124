"""Periodic (x, y, θ) meshes, the C-space solve, the C-space field and its paths.

Mesh. One triangle mesh of the reference point's domain (a structured
right-triangle grid of the box, or a body-fitted :func:`~femnav.mesh_world`
mesh of a World) is extruded in ``s = ℓ_θ θ`` with ``n_theta`` layers
``θ_k = 2πk/n_theta`` (k = 0..n_theta; the last layer is a copy of the first)
and every prism is split into 3 tetrahedra by sorted vertex index, so faces
match between neighbouring prisms, between layers and across the seam. On the
box grid the tetrahedra are orthoschemes (Kuhn simplices): all dihedral
angles ≤ 90°, so for a diagonal Σ the P1 matrix is an M-matrix (maximum
principle, no interior local minimum of V) — in fact the 7-point finite
difference stencil of the paper's grid method.

Periodicity. The two copies of the seam layer are identified with the 0/1
matrix ``P`` (full DOFs × reduced DOFs); the solve is on ``PᵀAP`` and
``V_full = P V``, so values agree across the seam exactly. The recovered
gradient is computed on a copy of the mesh extended by two ghost layers on
each side, so seam nodes are interior nodes of their patches and both copies
get the same gradient.

Resolution. C-obstacle and C-goal are imposed as Dirichlet values at the
nodes classified exactly (:meth:`~femnav.cspace.CSpace.label_slice`); their
boundary is resolved to within one cell. A pose takes the label of the vertex
of its cell with the largest barycentric weight (:meth:`CSpaceMesh.label_at`);
that vertex is within ``h_xy`` (longest 2D edge) in (x, y) and ``h_θ`` in θ, so
no robot point moves more than ``ρ = h_xy + r h_θ`` (r the robot radius)
between the two poses (:attr:`CSpaceMesh.resolution`). A wrong label therefore
lies within ρ of the boundary in that motion metric
(:meth:`~femnav.cspace.CSpace.motion_bound`): a wrongly "obstacle" pose has
clearance ≤ ρ, a wrongly "free" pose reaches a free pose by moving no robot
point more than ρ.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from ..errors import GeometryError, MeshError, MeshOptionError
from ..fem import PointLocator
from ..fem import recover_gradient
from .._simplex import orient
from .._validate import positive_number
from ..mesh import (
    WorldMesh,
    facet_index,
    mesh_entities,
    mesh_world,
    simplex_mesh,
    structured_grid,
    with_named_boundaries,
)
from ._space import TWO_PI, CSpace, _poses

__all__ = ["CSpaceMesh", "mesh_cspace", "extruded_mesh", "grid_triangles", "extrude"]



def grid_triangles(lower, upper, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Right-triangle grid of a box: nodes ``(n, 2)`` (x fastest), triangles
    ``(m, 3)`` (each square cut along its (0,0)–(1,1) diagonal), boundary edges ``(k, 2)``."""
    lo, hi = np.asarray(lower, float), np.asarray(upper, float)
    nx, ny = (max(2, int(math.ceil((hi[i] - lo[i]) / h - 1e-9)) + 1) for i in (0, 1))
    p, t = structured_grid(np.linspace(lo[0], hi[0], nx), np.linspace(lo[1], hi[1], ny),
                           x_fastest=True)
    ix, iy = np.arange(nx - 1), np.arange(ny - 1)
    e = np.vstack([np.c_[ix, ix + 1], np.c_[ix, ix + 1] + (ny - 1) * nx,
                   np.c_[iy * nx, (iy + 1) * nx], np.c_[iy * nx, (iy + 1) * nx] + nx - 1])
    return p, t, e


def extrude(p2, t2, k0: int, k1: int, n_theta: int, ell: float) -> tuple[np.ndarray, np.ndarray]:
    """Layers ``k0..k1`` of the extrusion: nodes ``(k − k0)·n2 + i`` at
    ``(x_i, y_i, ℓ·2πk/n_theta)``, 3 positively oriented tets per prism."""
    n2 = len(p2)
    ks = np.arange(k0, k1 + 1)
    p = np.column_stack([np.tile(p2, (len(ks), 1)), np.repeat(ell * TWO_PI * ks / n_theta, n2)])
    a, b, c = np.sort(t2, axis=1).T
    o = (np.arange(len(ks) - 1) * n2)[:, None]
    u = o + n2
    t = np.concatenate([np.stack([a + o, b + o, c + o, c + u], -1),
                        np.stack([a + o, b + o, b + u, c + u], -1),
                        np.stack([a + o, a + u, b + u, c + u], -1)]).reshape(-1, 4)
    return p, orient(p, t, swap=(1, 2))[0]


@dataclass(frozen=True, eq=False)
class CSpaceMesh:
    """A periodic extruded tetrahedral mesh of a :class:`~femnav.cspace.CSpace`.

    Attributes
    ----------
    cspace : CSpace
    wmesh : WorldMesh
        The unreduced ``MeshTet`` (layers 0..n_theta) in scaled coordinates, with
        named boundary facets (``wall`` and a World's parts); the seam faces are
        not boundaries.
    p2 : (n2, 2) float
    t2 : (m, 3) int
        The 2D mesh.
    n_theta : int
    P : (n_full, n_red) csr_matrix
        Periodic identification (0/1).
    labels : (n_red,) int
        Exact node labels (index into ``cspace.part_names`` or −1), from the
        θ slices; boundary-facet nodes that are otherwise free carry their part.
    stats : dict
    edges : dict of str to (k, 2) int
        The 2D mesh's boundary edges by part name.
    """

    cspace: CSpace
    wmesh: WorldMesh
    p2: np.ndarray
    t2: np.ndarray
    n_theta: int
    P: sp.csr_matrix
    labels: np.ndarray
    stats: dict = field(default_factory=dict)
    edges: dict = field(default_factory=dict)

    @property
    def n2(self):
        return len(self.p2)

    @property
    def nodes(self):
        """Scaled coordinates of the reduced DOFs ``(n_red, 3)`` (layers 0..n_theta−1)."""
        return self.wmesh.mesh.p.T[: self.n_theta * self.n2]

    @property
    def h_xy(self):
        """Longest edge of the 2D mesh."""
        e = self.p2[self.t2] - self.p2[np.roll(self.t2, 1, axis=1)]
        return float(np.linalg.norm(e, axis=2).max())

    @property
    def h_theta(self):
        return TWO_PI / self.n_theta

    @property
    def resolution(self):
        """ρ = h_xy + r·h_θ: workspace distance within which a mesh label may be wrong."""
        return self.h_xy + self.cspace.robot.radius * self.h_theta

    @cached_property
    def locator(self):
        """Point locator of the unreduced mesh (2D location, then the layer's prism)."""
        return _PrismLocator(self)

    @cached_property
    def _ghost(self):
        g = 2
        p, t = extrude(self.p2, self.t2, -g, self.n_theta + g, self.n_theta, self.cspace.ell)
        k = np.repeat(np.arange(-g, self.n_theta + g + 1), self.n2)
        i = np.tile(np.arange(self.n2), self.n_theta + 2 * g + 1)
        return p, t, np.mod(k, self.n_theta) * self.n2 + i, g * self.n2

    def periodic_gradient(self, V):
        """Recovered ∇V ``(n_full, 3)`` (scaled) of reduced nodal ``V : (n_red,)``."""
        p, t, red, off = self._ghost
        g = recover_gradient(p, t, V[red])
        return g[off: off + (self.n_theta + 1) * self.n2]

    def label_at(self, poses, return_node=False):
        """Mesh classification of ``poses : (N, 3)``: the label of the vertex of the
        containing cell with the largest barycentric weight (0, the wall, outside).

        With ``return_node`` also that vertex's reduced DOF (−1 outside); its
        scaled coordinates are ``nodes[node]``.
        """
        p, single = _poses(poses)
        cells, bary = self.locator.locate(self.cspace.to_scaled(p))
        ok = cells >= 0
        out, node = np.zeros(len(p), int), np.full(len(p), -1)
        v = self.wmesh.mesh.t[np.argmax(bary[ok], axis=1), cells[ok]]
        node[ok] = v % (self.n_theta * self.n2)
        out[ok] = self.labels[node[ok]]
        if single:
            return (int(out[0]), int(node[0])) if return_node else int(out[0])
        return (out, node) if return_node else out


class _PrismLocator:
    """``locate(z) -> (cells, bary)`` like :class:`~femnav.fem.PointLocator`, for
    the extruded mesh: the 2D triangle (barycentrics β for its sorted vertices
    a < b < c), the layer and the height w ∈ [0, 1] in it; the prism's tets
    (a,b,c,c'), (a,b,b',c'), (a,a',b',c') hold w ≤ β_c, β_c ≤ w ≤ β_b + β_c and
    w ≥ β_b + β_c."""

    def __init__(self, cm):
        self.cm, self.loc2 = cm, PointLocator(cm.p2, cm.t2)
        self.order = np.argsort(cm.t2, axis=1)
        self.t = cm.wmesh.mesh.t.T
        self.hs = cm.cspace.ell * cm.h_theta

    def locate(self, z):
        z = np.atleast_2d(np.asarray(z, float))
        n, nt, m = len(z), self.cm.n_theta, len(self.cm.t2)
        cells, bary = np.full(n, -1), np.full((n, 4), np.nan)
        tri, b2 = self.loc2.locate(z[:, :2])
        u = z[:, 2] / self.hs
        ok = np.flatnonzero((tri >= 0) & (u >= -1e-9) & (u <= nt + 1e-9))
        if ok.size == 0:
            return cells, bary
        k = np.clip(np.floor(u[ok]), 0, nt - 1).astype(int)
        w = np.clip(u[ok] - k, 0.0, 1.0)
        ba, bb, bc = np.take_along_axis(b2[ok], self.order[tri[ok]], axis=1).T
        j = np.where(w <= bc, 0, np.where(w <= bb + bc, 1, 2))
        lam = np.select([j[:, None] == 0, j[:, None] == 1],
                        [np.column_stack([ba, bb, bc - w, w]),
                         np.column_stack([ba, bb - (w - bc), w - bc, bc])],
                        np.column_stack([1 - w, w - bb - bc, bb, bc]))
        c = (j * nt + k) * m + tri[ok]
        srt = np.sort(self.cm.t2[tri[ok]], axis=1)
        n2 = len(self.cm.p2)
        second = np.where(j == 2, srt[:, 0] + (k + 1) * n2, srt[:, 1] + k * n2)
        swap = self.t[c, 1] != second  # orientation fix swapped columns 1 and 2
        lam[swap] = lam[swap][:, [0, 2, 1, 3]]
        cells[ok], bary[ok] = c, lam
        return cells, bary


def _check_labels(cspace, labels, h, n_theta):
    """GeometryError when no node of the C-space mesh is free or none is in a goal:
    the solve would give the wall or obstacle cost everywhere."""
    goals = [k for k, n in enumerate(cspace.part_names) if cspace.part_class(n) == "goal"]
    hint = f"(h={h:g}, n_theta={n_theta}, robot radius {cspace.robot.radius:.6g})"
    if not np.any(labels < 0):
        raise GeometryError(
            f"no pose of the C-space mesh is collision-free {hint}: the robot overlaps an "
            "obstacle at every node, so no path can reach a goal; make the robot smaller, "
            "the obstacles smaller or the domain larger")
    if not np.any(np.isin(labels, goals)):
        names = [cspace.part_names[k] for k in goals]
        raise GeometryError(
            f"no node of the C-space mesh lies in the goal {names} {hint}: the goal is empty "
            "or thinner than the mesh, and V would equal the wall/obstacle cost everywhere; "
            "check that the target can be grasped without collision, or refine h and n_theta")


def mesh_cspace(cspace: CSpace, h: float, n_theta: int = 18) -> CSpaceMesh:
    """Mesh ``cspace`` with 2D size ``h`` and ``n_theta`` layers in θ.

    A box domain gets the structured grid (:func:`grid_triangles`), a World
    domain :func:`~femnav.mesh_world` of it (its parts become named facets).
    """
    h = positive_number("h", h, MeshOptionError)
    if int(n_theta) != n_theta or n_theta < 3:
        raise MeshOptionError(f"n_theta={n_theta!r} must be an integer >= 3")
    n_theta = int(n_theta)
    t0 = time.perf_counter()
    if cspace.world is not None:
        w2 = mesh_world(cspace.world, h)
        m2 = w2.mesh
        p2, t2 = m2.p.T, m2.t.T
        named = {n: w2.facets[:, f].T for n, f in m2.boundaries.items()}
    else:
        b = cspace.bounds
        p2, t2, e = grid_triangles(b[:2], b[2:], h)
        named = {"wall": e}
    return extruded_mesh(cspace, p2, t2, named, n_theta, h=h, t0=t0)


def extruded_mesh(cspace: CSpace, p2, t2, named, n_theta: int, labels=None, *,
                  h: float | None = None, t0: float | None = None) -> CSpaceMesh:
    """The periodic C-space mesh of a given 2D mesh (what :func:`mesh_cspace` builds
    after meshing, and what a loaded C-space field rebuilds).

    Parameters
    ----------
    cspace : CSpace
    p2 : (n2, 2) float
    t2 : (m, 3) int
        The 2D mesh of the reference point's domain.
    named : dict of str to (k, 2) int
        Its boundary edges by part name.
    n_theta : int
    labels : (n_theta * n2,) int, optional
        Node labels; default: classified exactly (:meth:`CSpace.label_slice`).
    h : float, optional
        The mesh size (for the message of an empty free space or goal).

    Returns
    -------
    CSpaceMesh
    """
    t0 = time.perf_counter() if t0 is None else t0
    p2, t2 = np.asarray(p2, float), np.asarray(t2, int)
    n2 = len(p2)
    p, t = extrude(p2, t2, 0, n_theta, n_theta, cspace.ell)
    mesh = simplex_mesh(p, t)
    ent = mesh_entities(mesh)
    bnd, k = {}, np.arange(n_theta)[:, None] * n2
    for name, e in named.items():
        i, j = np.sort(e, axis=1).T
        tri = np.concatenate([np.stack([i + k, j + k, j + k + n2], -1),
                              np.stack([i + k, i + k + n2, j + k + n2], -1)]).reshape(-1, 3)
        f = facet_index(mesh, tri, ent[0])
        if np.any(f < 0):
            raise MeshError("internal: an extruded boundary face is not a mesh facet")
        bnd[name] = np.unique(f)
    mesh = with_named_boundaries(mesh, bnd)
    nf, nr = (n_theta + 1) * n2, n_theta * n2
    P = sp.csr_matrix((np.ones(nf), (np.arange(nf), np.arange(nf) % nr)), shape=(nf, nr))
    if labels is None:
        labels = np.concatenate([cspace.label_slice(p2, TWO_PI * kk / n_theta)
                                 for kk in range(n_theta)])
        for name, f in bnd.items():
            v = np.unique(ent[0][:, f]) % nr
            labels[v[labels[v] < 0]] = cspace.part_names.index(name)
        _check_labels(cspace, labels, h or float('nan'), n_theta)
    else:
        labels = np.asarray(labels, int)
        if labels.shape != (nr,):
            raise MeshError(f"labels has shape {labels.shape}; the mesh has {nr} reduced nodes")
    stats = {"n_elements": mesh.nelements, "n_vertices": mesh.nvertices, "n_dofs": nr,
             "n2": n2, "n_theta": n_theta, "seconds": time.perf_counter() - t0}
    wm = WorldMesh(mesh, {n: cspace.part_class(n) for n in bnd}, stats=stats, entities=ent)
    edges = {n: np.asarray(e, int).reshape(-1, 2) for n, e in named.items()}
    return CSpaceMesh(cspace, wm, p2, t2, n_theta, P, labels, stats, edges)
