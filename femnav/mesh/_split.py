"""Red refinement of a tetrahedral mesh: every tet into 8, every boundary face into 4.

Bey's rule with the shortest inner diagonal: the four corner tets are scaled
copies of the parent, and the inner octahedron is cut along the shortest of its
three diagonals into four, so the tets stay within a bounded number of
similarity classes however often the mesh is split. The split of the cells is
one compiled pass (:func:`_split_cells`); at 805k → 6.4M tets it took 4.8 s as
numpy fancy indexing and stacking.
"""

from __future__ import annotations

import numpy as np

from .._compat import jit
from ._worldmesh import simplex_entities

__all__ = ["red_refine", "TET_EDGES"]

TET_EDGES = ((0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3))  # local edges, midpoint order

# the octahedron's three diagonals as (local midpoint a, local midpoint b, the ring of
# the other four in cyclic order), midpoints numbered as TET_EDGES
_DIAGONALS = np.array([[2, 4, 0, 1, 5, 3], [1, 3, 0, 2, 5, 4], [0, 5, 1, 2, 3, 4]], np.int64)


@jit
def _split_cells(t, m, p, diagonals):  # pragma: no cover - compiled
    """Children of the cells ``t : (nt, 4)`` with edge midpoints ``m : (nt, 6)``
    (vertex indices into ``p``), block-major: child k of cell c is row k·nt + c."""
    nt = t.shape[0]
    out = np.empty((8 * nt, 4), np.int64)
    for c in range(nt):
        v0, v1, v2, v3 = t[c, 0], t[c, 1], t[c, 2], t[c, 3]
        m01, m12, m02, m03, m13, m23 = m[c, 0], m[c, 1], m[c, 2], m[c, 3], m[c, 4], m[c, 5]
        out[c, 0], out[c, 1], out[c, 2], out[c, 3] = v0, m01, m02, m03
        out[nt + c, 0], out[nt + c, 1], out[nt + c, 2], out[nt + c, 3] = v1, m01, m12, m13
        out[2 * nt + c, 0], out[2 * nt + c, 1] = v2, m02
        out[2 * nt + c, 2], out[2 * nt + c, 3] = m12, m23
        out[3 * nt + c, 0], out[3 * nt + c, 1] = v3, m03
        out[3 * nt + c, 2], out[3 * nt + c, 3] = m13, m23
        best, lbest = 0, np.inf
        for k in range(3):  # the shortest diagonal; ties to the first
            a, b = m[c, diagonals[k, 0]], m[c, diagonals[k, 1]]
            s = 0.0
            for i in range(3):
                s += (p[a, i] - p[b, i]) ** 2
            s = np.sqrt(s)
            if s < lbest:
                best, lbest = k, s
        a, b = m[c, diagonals[best, 0]], m[c, diagonals[best, 1]]
        for k in range(4):
            r = (4 + k) * nt + c
            out[r, 0], out[r, 1] = a, b
            out[r, 2] = m[c, diagonals[best, 2 + k]]
            out[r, 3] = m[c, diagonals[best, 2 + (k + 1) % 4]]
    return out


def red_refine(p: np.ndarray, t: np.ndarray, faces: np.ndarray, fleaf: np.ndarray):
    """Split every tet into 8 and every boundary face into 4.

    Parameters
    ----------
    p : (n, 3) float
        Vertices.
    t : (nt, 4) int
        Tetrahedra.
    faces : (nf, 3) int
        Boundary faces (each a face of a tet of ``t``).
    fleaf : (nf,) int
        A label per face, handed on to its four children.

    Returns
    -------
    p : (n + ne, 3) float
        The old vertices, then the ``ne`` edge midpoints in the lexicographic order
        of their edges.
    t : (8 nt, 4) int64
        Child k of tet c at row ``k·nt + c``: four corner tets (k < 4, vertex k of
        the parent kept, the same orientation), four around the shortest inner
        diagonal (orientation not kept: re-orient before use).
    faces : (4 nf, 3) int64
    fleaf : (4 nf,) int
    """
    n = np.int64(len(p))
    edges, t2e, _ = simplex_entities(t, TET_EDGES, n)  # (2, ne) in the order of their keys
    p = np.vstack([p, 0.5 * (np.take(p, edges[0], axis=0) + np.take(p, edges[1], axis=0))])
    m = np.ascontiguousarray((t2e + n).T)
    t = _split_cells(np.ascontiguousarray(t, dtype=np.int64), m, p, _DIAGONALS)
    uk = edges[0] * n + edges[1]
    f = np.sort(faces, axis=1).astype(np.int64)
    mid = [n + np.searchsorted(uk, f[:, i] * n + f[:, j]) for i, j in ((0, 1), (1, 2), (0, 2))]
    a, b, c = f.T
    faces = np.vstack([np.c_[a, mid[0], mid[2]], np.c_[b, mid[0], mid[1]],
                       np.c_[c, mid[2], mid[1]], np.c_[mid[0], mid[1], mid[2]]])
    return p, t, faces, np.tile(fleaf, 4)
