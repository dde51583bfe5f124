"""Lagrange bases whose scikit-fem ``CellBasis`` is built only when it is needed.

The solve needs a basis's DOF count, DOF locations and element-to-DOF map, which
follow from the mesh alone: for P1 the vertices; for P2 the vertices, then one
DOF per edge (triangles: per facet, in ``t2f`` order; tetrahedra: per edge, in
``t2e`` order), located at the mesh's quadratic nodes (isoparametric meshes) or
at the edge midpoints — scikit-fem's own numbering (a test checks it against
``CellBasis``). Building the ``CellBasis`` itself (quadrature values of every
basis function on every cell: seconds at 1e6 DOFs) happens only when an
attribute of it is used, e.g. the drift or a state-cost quadrature.
"""

from __future__ import annotations

import numpy as np
import skfem

from ..mesh import WorldMesh, p2_mesh, simplex_entities

__all__ = ["LazyBasis", "P1Basis", "make_basis"]


class LazyBasis:
    """A P1 or P2 Lagrange basis on a simplex mesh; the ``CellBasis`` is built lazily.

    Parameters
    ----------
    mesh : skfem.MeshTri, MeshTri2, MeshTet or MeshTet2
    elem : skfem.Element
        ``ElementTriP1/P2`` or ``ElementTetP1/P2``.
    intorder : int, optional
        Quadrature order of the ``CellBasis`` when it is built.
    edges : ((2, ne) int, (k, nc) int), optional
        The mesh's edges and cell-to-edge map in scikit-fem's numbering (for
        triangles its facets and ``t2f``: :attr:`~femnav.mesh.WorldMesh.facets`),
        when already known; else scikit-fem builds them (2 s at 1e6 DOFs).
    facets : (d, nf) int, optional
        The mesh's facets in scikit-fem's numbering (tetrahedra; for triangles
        they are the edges), when already known.
    """

    def __init__(self, mesh, elem, intorder: int | None = None, edges=None, facets=None):
        self.mesh, self.elem, self.intorder = mesh, elem, intorder
        self._cb = None
        self._dofs = None
        self._loc = None
        self._known_edges = edges
        self._known_facets = facets

    @property
    def _edges(self):
        """Edge DOFs: (2, n_edges) vertex pairs and (n_edge_dofs, n_cells) cell map."""
        if self._known_edges is not None:
            return self._known_edges
        m = self.mesh
        return (m.facets, m.t2f) if m.dim() == 2 else (m.edges, m.t2e)

    @property
    def N(self) -> int:
        n = self.mesh.nvertices
        return n if self.elem.maxdeg == 1 else n + self._edges[0].shape[1]

    @property
    def element_dofs(self) -> np.ndarray:
        """``(n_local, n_cells) int``."""
        if self.elem.maxdeg == 1:
            return self.mesh.t
        if self._dofs is None:
            self._dofs = np.vstack([self.mesh.t, self.mesh.nvertices + self._edges[1]])
        return self._dofs

    @property
    def doflocs(self) -> np.ndarray:
        """``(d, N) float``."""
        m = self.mesh
        if self.elem.maxdeg == 1:
            return m.p[:, : m.nvertices]
        if self._loc is None:
            loc = getattr(m, "doflocs", None)
            if loc is None or loc.shape[1] != self.N:  # a straight mesh: edge midpoints
                e = self._edges[0]
                loc = np.hstack([m.p, 0.5 * (m.p[:, e[0]] + m.p[:, e[1]])])
            self._loc = loc  # (a quadratic mesh: its own nodes)
        return self._loc

    def facet_dofs(self, facets) -> np.ndarray:
        """``(k,) int``: the DOFs on the mesh facets ``facets`` (sorted, unique) — what
        ``CellBasis.get_dofs(facets).all()`` returns, without building the CellBasis."""
        m, facets = self.mesh, np.asarray(facets, dtype=np.int64)
        nv = m.nvertices
        known = self._edges[0] if m.dim() == 2 else self._known_facets
        fv = (m.facets if known is None else known)[:, facets]
        if self.elem.maxdeg == 1:
            return np.unique(fv)
        if m.dim() == 2:
            edges = facets
        else:  # the three edges of each face, found among the sorted edges by their keys
            e = self._edges[0].astype(np.int64)
            key = e[0] * nv + e[1]
            f = np.sort(fv, axis=0).astype(np.int64)
            want = np.concatenate([f[0] * nv + f[1], f[1] * nv + f[2], f[0] * nv + f[2]])
            edges = np.searchsorted(key, want)
        return np.unique(np.concatenate([fv.ravel(), nv + edges]))

    def coarse_prolongation(self):
        """``(N, n_vertices)`` csr: the P1 functions of the vertices as P2 functions
        (1 at its vertex, ½ at the edges around it), or None for P1.

        Coarse DOF ``j`` is fine DOF ``j`` (the vertices come first), so a solver can
        restrict it to the interior DOFs; the multigrid of P2 systems uses it as its
        first coarse level (:func:`~femnav.linalg.scaled_solve`, ``coarse=``).
        """
        if self.elem.maxdeg == 1:
            return None
        import scipy.sparse as sp

        nv, e = self.mesh.nvertices, self._edges[0]
        ne = e.shape[1]
        rows = np.concatenate([np.arange(nv), nv + np.arange(ne), nv + np.arange(ne)])
        cols = np.concatenate([np.arange(nv), e[0], e[1]])
        vals = np.concatenate([np.ones(nv), np.full(2 * ne, 0.5)])
        return sp.csr_matrix((vals, (rows, cols)), shape=(self.N, nv))

    @property
    def cell_basis(self) -> skfem.CellBasis:
        if self._cb is None:
            kw = {} if self.intorder is None else {"intorder": self.intorder}
            self._cb = skfem.CellBasis(self.mesh, self.elem, **kw)
        return self._cb

    def __getattr__(self, name):
        if name.startswith("__") or name in ("mesh", "elem", "intorder", "_cb", "_dofs", "_loc",
                                             "_known_edges", "_known_facets"):
            raise AttributeError(name)
        return getattr(self.cell_basis, name)


P1Basis = LazyBasis  # the former name (P1 only)


def make_basis(wm: WorldMesh, order: int) -> LazyBasis:
    """P1 or (isoparametric) P2 Lagrange basis on a triangle or tetrahedron mesh."""
    tet = isinstance(wm.mesh, skfem.MeshTet)
    if order == 1:
        return LazyBasis(wm.mesh, skfem.ElementTetP1() if tet else skfem.ElementTriP1())
    if tet:
        from ..mesh import p2_mesh3d

        m = p2_mesh3d(wm) if len(wm.curve_facets) else wm.mesh
        edges = simplex_entities(wm.mesh.t.T, wm.mesh.elem.refdom.edges, wm.mesh.nvertices)
        return LazyBasis(m, skfem.ElementTetP2(), intorder=4, edges=edges[:2], facets=wm.facets)
    return LazyBasis(p2_mesh(wm), skfem.ElementTriP2(), intorder=4, edges=(wm.facets, wm.t2f))
