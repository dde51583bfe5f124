"""The tagged simplex mesh (:class:`WorldMesh`), its facets, readers and checks.

scikit-fem builds a mesh's facets (``facets``, ``t2f``, ``f2t``) lazily with
three ``np.unique(axis=…)`` sorts. femnav builds the same arrays (same
numbering: facets in lexicographic order of their sorted vertices) in one
compiled pass that buckets the facets by their smallest vertex and sorts each
small bucket (:func:`mesh_entities`) and keeps them in the :class:`WorldMesh`, beside the scikit-fem
mesh, never inside it: femnav's own code reads ``wm.facets`` / ``wm.t2f`` /
``wm.f2t``; scikit-fem still builds its own copy where it needs one (a P2 basis,
``FacetBasis``, ``boundary_facets``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
import skfem

from .._compat import jit
from .._simplex import facet_normals
from ..errors import MeshError, MeshOptionError

__all__ = ["WorldMesh", "simplex_mesh", "mesh_entities", "simplex_entities", "facet_index",
           "with_named_boundaries", "load_mesh", "components_without_goal", "outward_normals",
           "DEFAULT_MAX_ELEMENTS"]

DEFAULT_MAX_ELEMENTS = 5_000_000


@jit
def _facet_key(t, local, ix, c, n):  # pragma: no cover - compiled
    """Smallest vertex of local facet ``ix`` of cell ``c`` and the other two (one)
    sorted, as one integer ``mid·n + high`` (``high``)."""
    a, b = t[c, local[ix, 0]], t[c, local[ix, 1]]
    if a > b:
        a, b = b, a
    if local.shape[1] == 2:
        return a, b
    e = t[c, local[ix, 2]]
    if e < a:
        return e, a * n + b
    if e < b:
        return a, e * n + b
    return a, b * n + e


@jit
def _entities(t, local, n):  # pragma: no cover - compiled
    nt, nloc, d = t.shape[0], local.shape[0], local.shape[1]
    m = nt * nloc
    start = np.zeros(n + 1, np.int64)
    for c in range(nt):
        for ix in range(nloc):
            lo, _ = _facet_key(t, local, ix, c, n)
            start[lo + 1] += 1
    for v in range(n):
        start[v + 1] += start[v]
    key = np.empty(m, np.int64)  # the other vertices of the facet, as one integer
    orig = np.empty(m, np.int64)  # ix·nt + c: the flat index into t2f
    nxt = start[:n].copy()
    for ix in range(nloc):  # in the order (local facet, cell): equal keys keep it
        for c in range(nt):
            lo, k = _facet_key(t, local, ix, c, n)
            p = nxt[lo]
            nxt[lo] += 1
            key[p] = k
            orig[p] = ix * nt + c
    for v in range(n):  # stable insertion sort of each (small) bucket by its keys
        for a in range(start[v] + 1, start[v + 1]):
            k, o = key[a], orig[a]
            b = a - 1
            while b >= start[v] and key[b] > k:
                key[b + 1], orig[b + 1] = key[b], orig[b]
                b -= 1
            key[b + 1], orig[b + 1] = k, o
    facets = np.empty((d, m), t.dtype)
    t2f = np.empty(nloc * nt, np.int64)
    f2t = np.full((2, m), -1, np.int32)
    nf = 0
    for v in range(n):
        a = start[v]
        while a < start[v + 1]:
            b = a + 1
            while b < start[v + 1] and key[b] == key[a]:
                b += 1
            facets[0, nf] = v
            k = key[a]
            for r in range(d - 1, 0, -1):
                facets[r, nf] = k % n
                k //= n
            for e in range(a, b):
                t2f[orig[e]] = nf
            f2t[0, nf] = orig[a] % nt
            if b - a > 1:
                f2t[1, nf] = orig[b - 1] % nt
            nf += 1
            a = b
    return facets[:, :nf].copy(), t2f.reshape(nloc, nt), f2t[:, :nf].copy()


def mesh_entities(mesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Facets of a simplex mesh, bucketed by their smallest vertex (compiled).

    Parameters
    ----------
    mesh : skfem.Mesh
        Triangles or tetrahedra (``mesh.t : (d+1, nc)``).

    Returns
    -------
    facets : (d, nf) int
        Sorted vertices of each facet, facets in lexicographic order: the same
        array as scikit-fem's ``mesh.facets``.
    t2f : (d+1, nc) int
        Facets of each cell, in scikit-fem's local order (``mesh.t2f``).
    f2t : (2, nf) int32
        The one or two cells of each facet, −1 for none (``mesh.f2t``); of two,
        first the one whose (local facet, cell) comes first.
    """
    t = mesh.t
    n = int(t.max()) + 1 if t.size else 0
    facets, t2f, f2t = simplex_entities(t.T, mesh.elem.refdom.facets, n)
    return facets.astype(t.dtype, copy=False), t2f, f2t


def simplex_entities(t: np.ndarray, local, n: int):
    """The distinct sub-simplices (edges or faces) of the cells ``t``.

    Parameters
    ----------
    t : (nc, d+1) int
        Cells (vertex indices ``< n``).
    local : (k, m) int
        The sub-simplices of one cell as local vertex indices, ``m`` = 2 (edges)
        or 3 (faces).
    n : int
        Number of vertices.

    Returns
    -------
    ent : (m, ne) int
        Sorted vertices of each distinct sub-simplex (the dtype of ``t``), in
        lexicographic order (``np.unique`` of their keys).
    t2e : (k, nc) int64
        The sub-simplex of each cell's local one.
    e2t : (2, ne) int32
        The first and last cell of each (in the order (local index, cell)), −1
        for the second where only one cell has it: the facet-to-cell map when
        ``local`` are the facets.
    """
    local = np.ascontiguousarray(local, dtype=np.int64)
    if float(n) ** (local.shape[1] - 1) >= 2.0**62:  # the keys would overflow
        raise MeshError(f"a mesh of {n} vertices is too large for 64-bit facet keys")
    t = np.asarray(t)
    if t.dtype not in (np.int32, np.int64):
        t = t.astype(np.int64)
    return _entities(t, local, int(n))  # any layout: mesh.t.T is read without a copy


@dataclass(frozen=True, eq=False)
class WorldMesh:
    """A tagged simplex mesh of the free space.

    Attributes
    ----------
    mesh : skfem.MeshTri or skfem.MeshTet
        With ``mesh.boundaries[name]`` the facet indices of each part.
    part_class : dict of str to str
        ``"wall"``, ``"obstacle"`` or ``"goal"`` for each boundary name.
    curve_facets : (k,) int
        Boundary facets lying on a curved primitive ...
    curve_index : (k,) int
        ... and the index of that primitive in ``curves``.
    curves : tuple of Conic or Surface
    stats : dict
        Timing and size figures of the mesher.
    entities : tuple, optional
        ``(facets, t2f, f2t)`` of the mesh when the mesher already built them
        (:func:`mesh_entities`); built on first use otherwise.
    """

    mesh: skfem.Mesh
    part_class: dict
    curve_facets: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    curve_index: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    curves: tuple = ()
    stats: dict = field(default_factory=dict)
    entities: tuple | None = field(default=None, repr=False)

    @property
    def names(self) -> tuple[str, ...]:
        """The boundary parts' names."""
        return tuple(self.mesh.boundaries)

    @cached_property
    def _entities(self):
        ent = self.entities
        if ent is not None and ent[1].shape == (self.mesh.t.shape[0], self.mesh.nelements):
            return ent
        return mesh_entities(self.mesh)  # none given (or for another mesh: a replaced one)

    @property
    def facets(self) -> np.ndarray:
        """``(d, nf) int``: vertices of each facet (numbered as ``mesh.facets``)."""
        return self._entities[0]

    @property
    def t2f(self) -> np.ndarray:
        """``(d+1, nc) int``: facets of each cell (as ``mesh.t2f``)."""
        return self._entities[1]

    @property
    def f2t(self) -> np.ndarray:
        """``(2, nf) int``: cells of each facet, −1 for none (as ``mesh.f2t``)."""
        return self._entities[2]

    def boundary_facets(self) -> np.ndarray:
        """``(k,) int``: facets with one cell (as ``mesh.boundary_facets()``)."""
        return np.flatnonzero(self.f2t[1] == -1)


def simplex_mesh(p, t) -> skfem.Mesh:
    """A ``skfem.MeshTri`` / ``MeshTet`` from ``p : (n, d)``, ``t : (nc, d+1)``
    (its facets: :func:`mesh_entities`)."""
    p = np.ascontiguousarray(np.asarray(p, dtype=np.float64).T)
    t = np.asarray(t)
    if p.shape[0] == 3:  # (scikit-fem keeps a tet's vertex order, so its orientation)
        return skfem.MeshTet(p, np.ascontiguousarray(t.T, dtype=np.int32))  # one copy
    # each triangle's vertices ascending, as scikit-fem's MeshTri ``sort_t`` makes
    # them, but per row (scikit-fem sorts the (3, nc) array by columns: 0.33 s at 1.8M
    # triangles, and again in every ``with_boundaries``): min, the middle one (by xor,
    # no overflow) and max written into the (3, nc) array (np.sort of the rows, then
    # the transposed copy, took 2.7x as long)
    if t.dtype.kind not in "iu":
        t = t.astype(np.int64)
    a, b, c = t[:, 0], t[:, 1], t[:, 2]
    lo, hi = np.minimum(np.minimum(a, b), c), np.maximum(np.maximum(a, b), c)
    ts = np.empty((3, len(t)), np.int32)
    ts[0], ts[1], ts[2] = lo, a ^ b ^ c ^ lo ^ hi, hi
    return skfem.MeshTri(p, ts, sort_t=False)


def _keys(nodes, n, sorted_columns=False):
    """Integer key of each sorted row of ``nodes : (k, m)`` (lexicographic order);
    with ``sorted_columns``, ``nodes : (m, k)`` whose columns are sorted already (a
    facet array: no sort, no transposed copy)."""
    cols = np.asarray(nodes) if sorted_columns else np.sort(np.asarray(nodes), axis=1).T
    if float(n) ** cols.shape[0] >= 2.0**63:  # the keys would overflow
        raise MeshError(f"a mesh of {n} vertices is too large for 64-bit facet keys")
    key = cols[0].astype(np.int64)
    for c in range(1, cols.shape[0]):
        key = key * n + cols[c]
    return key


def facet_index(mesh, nodes, facets=None) -> np.ndarray:
    """Index of the facet with vertices ``nodes : (k, d)`` of ``mesh``, or −1.

    ``mesh`` is a :class:`WorldMesh` or a scikit-fem mesh; ``facets : (d, nf)``,
    when given, its facet array (default: the WorldMesh's, or
    :func:`mesh_entities`).
    """
    if facets is None:
        facets = mesh.facets if isinstance(mesh, WorldMesh) else mesh_entities(mesh)[0]
    m = mesh.mesh if isinstance(mesh, WorldMesh) else mesh
    n = m.nvertices
    fkey = _keys(facets, n, sorted_columns=True)  # sorted ascending by construction
    key = _keys(np.asarray(nodes), n)
    pos = np.minimum(np.searchsorted(fkey, key), len(fkey) - 1)
    return np.where(fkey[pos] == key, pos, -1)


def with_named_boundaries(mesh, boundaries) -> skfem.Mesh:
    """``mesh.with_boundaries(boundaries)`` (``boundaries``: name → facet indices)."""
    return mesh.with_boundaries(boundaries)


def load_mesh(path: str | Path) -> WorldMesh:
    """Read a tagged triangle mesh (gmsh ``.msh`` with physical names, or ``.vtu``).

    Boundary parts are the line cells' physical groups; a name starting with
    ``goal`` is a goal, ``wall`` the wall, any other an obstacle.

    Raises
    ------
    MeshError
        When the file cannot be read, has no triangles or no named boundary lines.
    """
    from pathlib import Path

    import meshio

    if not isinstance(path, (str, Path)) and not hasattr(path, "__fspath__"):
        raise MeshOptionError(f"load_mesh path={path!r} must be a file name (str or Path)")
    if not Path(path).is_file():
        raise MeshError(f"cannot read mesh file {str(path)!r}: no such file")
    try:
        m = meshio.read(path)
    except (Exception, SystemExit) as exc:  # meshio raises many types, even SystemExit
        raise MeshError(f"cannot read mesh file {str(path)!r}: {exc or 'unknown format'}") from None
    tris = [c.data for c in m.cells if c.type == "triangle"]
    lines = [(i, c.data) for i, c in enumerate(m.cells) if c.type == "line"]
    if not tris:
        raise MeshError(f"mesh file {str(path)!r} holds no triangles")
    phys = m.cell_data.get("gmsh:physical")
    if not lines or phys is None or not m.field_data:
        raise MeshError(f"mesh file {str(path)!r} has no named boundary lines "
                        "(gmsh physical groups of dimension 1)")
    id2name = {int(v[0]): k for k, v in m.field_data.items() if int(v[1]) == 1}
    used = np.unique(np.vstack(tris))
    remap = -np.ones(len(m.points), int)
    remap[used] = np.arange(len(used))
    p = m.points[used, :2]
    t = remap[np.vstack(tris)]
    mesh = simplex_mesh(p, t)
    ent = mesh_entities(mesh)
    boundaries = {}
    for i, data in lines:
        f = facet_index(mesh, remap[data], ent[0])
        for tag in np.unique(phys[i]):
            name = id2name.get(int(tag), f"part{int(tag)}")
            sel = (phys[i] == tag) & (f >= 0)
            boundaries[name] = np.union1d(boundaries.get(name, []), f[sel]).astype(int)
    mesh = with_named_boundaries(mesh, boundaries)
    cls = {n: ("wall" if n == "wall" else "goal" if n.startswith("goal") else "obstacle")
           for n in boundaries}
    return WorldMesh(mesh, cls, stats={"n_elements": mesh.nelements,
                                       "n_vertices": mesh.nvertices}, entities=ent)


@jit
def _vertex_components(t, n):  # pragma: no cover - compiled
    """``(ncomp, labels : (n,))``: vertices joined through the cells ``t : (nc, k)``."""
    parent = np.arange(n)
    for c in range(t.shape[0]):
        a = t[c, 0]
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        for j in range(1, t.shape[1]):
            b = t[c, j]
            while parent[b] != b:
                parent[b] = parent[parent[b]]
                b = parent[b]
            if a != b:
                if a < b:
                    parent[b] = a
                else:
                    parent[a] = b
                    a = b
    label = np.full(n, -1, np.int64)
    ncomp = 0
    for v in range(n):  # roots in increasing order: components numbered by smallest vertex
        r = v
        while parent[r] != r:
            r = parent[r]
        if label[r] < 0:
            label[r] = ncomp
            ncomp += 1
        label[v] = label[r]
    return ncomp, label


def components_without_goal(wm: WorldMesh) -> list:
    """Connected pieces of the meshed free space whose boundary touches no goal.

    Returns
    -------
    list of dict
        One per such piece: ``n_cells``, ``point`` (a vertex inside it, ``(d,)``)
        and ``parts`` (the names on its boundary).
    """
    m = wm.mesh
    t = m.t
    n = m.nvertices
    nc = t.shape[1]
    # vertices connected through cells (union–find over each cell's vertices, compiled:
    # the sparse graph and scipy's components took 4.6 s at 6.4M tets)
    ncomp, lab_v = _vertex_components(np.ascontiguousarray(t.T), n)
    if ncomp == 1:
        return [] if any(wm.part_class.get(k) == "goal" for k in m.boundaries) else \
            [{"n_cells": nc, "point": m.p[:, 0], "parts": sorted(m.boundaries)}]
    has_goal = np.zeros(ncomp, bool)
    parts = [set() for _ in range(ncomp)]
    for name, f in m.boundaries.items():
        comps = np.unique(lab_v[wm.facets[0, f]])
        for c in comps:
            parts[c].add(name)
        if wm.part_class.get(name) == "goal":
            has_goal[comps] = True
    lab_c = lab_v[t[0]]
    out = []
    for c in np.flatnonzero(~has_goal):
        inside = np.flatnonzero(lab_c == c)
        if len(inside) == 0:
            continue  # a stray vertex, not a piece of free space
        out.append({"n_cells": int(len(inside)), "point": m.p[:, t[:, inside[0]]].mean(axis=1),
                    "parts": sorted(parts[c])})
    return out


def outward_normals(mesh, facets) -> np.ndarray:
    """Unit outward normals ``(k, d)`` of boundary ``facets : (k,)`` of a simplex mesh.

    ``mesh`` is a :class:`WorldMesh` (its facet arrays are used) or a scikit-fem
    mesh (then scikit-fem's ``facets`` and ``f2t``, built on first use).
    """
    if isinstance(mesh, WorldMesh):
        F, f2t, mesh = mesh.facets, mesh.f2t, mesh.mesh
    else:
        F, f2t = mesh.facets, mesh.f2t
    p = mesh.p.T
    fv = F[:, facets].T
    n = facet_normals(p, fv)
    inward = p[mesh.t[:, f2t[0, facets]].T].mean(axis=1) - p[fv].mean(axis=1)
    return n * -np.sign(np.einsum("kd,kd->k", n, inward))[:, None]
