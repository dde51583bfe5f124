"""Boundary vertices of a tetrahedral mesh moved onto the exact curved surfaces.

A mesher's boundary is the chord surface of the curved parts: TetGen puts 60 %
of a spherical shell's boundary vertices on the chords, at up to twice h²/8R off
the sphere, and a red refinement (:mod:`._split`) puts every new boundary
midpoint there. :func:`snap_vertices` projects them onto their
:class:`~femnav.geometry.Surface`. What blocks it on convex walls are *caps*:
flat tets with two boundary faces on one curved surface (a ridge of the chord
surface), which a projection flattens or inverts. :func:`drop_boundary_caps`
removes them first, so their other two faces become the boundary.

Measured on the exact shell of ``tests/test_3d.py`` (h = 0.1, TetGen at h):
406 caps held 23 % of the outer sphere's vertices off it.
"""

from __future__ import annotations

import numpy as np

from .._simplex import facet_normals, signed_volumes
from ..errors import MeshError
from ._worldmesh import _keys

__all__ = ["snap_vertices", "drop_boundary_caps", "SNAP_HALVINGS", "CAP_COS"]

SNAP_HALVINGS = 6  # a blocked projection is tried at 1/2, 1/4, ... 1/64 of its length
CAP_COS = 0.7  # a cap: its two boundary faces' normals within 45° of each other

_TET_FACES = ((1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2))  # the face opposite vertex i


def drop_boundary_caps(p: np.ndarray, t: np.ndarray, faces: np.ndarray, fleaf: np.ndarray,
                       leaf_surf):
    """Remove the tets with two boundary faces on one curved surface, nearly coplanar.

    Parameters
    ----------
    p : (n, 3) float
    t : (nt, 4) int
    faces : (nf, 3) int
        Boundary faces, each a face of one tet of ``t``.
    fleaf : (nf,) int
        The primitive (leaf) of each face; ``leaf_surf[k]`` its exact surface or None.

    Returns
    -------
    t : (nt − k, 4) int
    faces : (nf, 3) int
        The caps' two boundary faces replaced by their two inner ones, same leaf.
    fleaf : (nf,) int
    k : int
        The number of caps removed. A cap is kept where a vertex would lose its last
        tet or where two caps share an inner face.
    """
    t = np.asarray(t, dtype=np.int64)
    n = len(p)
    # faces keyed by the ranks of the boundary vertices (any other vertex: one rank past
    # them), so the keys stay far from int64 overflow at any mesh size
    bv = np.unique(faces)
    rank = np.full(n, len(bv), np.int64)
    rank[bv] = np.arange(len(bv))
    nb = len(bv) + 1
    fk = _keys(rank[faces], nb)
    order = np.argsort(fk)
    loc = np.stack([_keys(rank[t[:, list(f)]], nb) for f in _TET_FACES], axis=1)  # (nt, 4)
    pos = np.minimum(np.searchsorted(fk, loc, sorter=order), len(fk) - 1)
    hit = fk[order[pos]] == loc
    cand = np.flatnonzero(hit.sum(axis=1) == 2)
    if not cand.size:
        return t, faces, fleaf, 0
    fi = order[pos[cand]]  # (c, 4) face index where hit
    h = hit[cand]
    two = np.where(h, fi, -1)
    two = np.sort(two, axis=1)[:, 2:]  # the two boundary faces of each candidate
    lf = fleaf[two]
    curved_leaf = np.array([s is not None for s in leaf_surf])
    ok = (lf[:, 0] == lf[:, 1]) & curved_leaf[lf[:, 0]]
    nrm = [facet_normals(p, faces[two[:, k]]) for k in range(2)]
    for k in range(2):  # on the curved part (not a cylinder's flat end)
        for leaf in np.unique(lf[ok, 0]):
            sel = ok & (lf[:, 0] == leaf)
            ok[sel] &= leaf_surf[leaf].curved(nrm[k][sel])
    ok &= np.abs(np.sum(nrm[0] * nrm[1], axis=1)) > CAP_COS  # faces' orientation is arbitrary
    cand, h, lf = cand[ok], h[ok], lf[ok, 0]
    inner = np.stack([t[cand][:, list(f)] for f in _TET_FACES], axis=1)[~h].reshape(-1, 2, 3)
    ik = _keys(rank[inner.reshape(-1, 3)], nb).reshape(-1, 2)
    uk, cnt = np.unique(ik, return_counts=True)
    shared = np.isin(ik, uk[cnt > 1]).any(axis=1)
    keep = np.ones(len(t), bool)
    keep[cand[~shared]] = False
    uses = np.bincount(t[keep].ravel(), minlength=n)
    orphan = (uses[t[cand]] == 0).any(axis=1)  # would leave a vertex without a tet
    drop = ~shared & ~orphan
    if not drop.any():
        return t, faces, fleaf, 0
    keep = np.ones(len(t), bool)
    keep[cand[drop]] = False
    gone = np.zeros(len(faces), bool)
    gone[order[pos[cand[drop]]][h[drop]]] = True
    faces = np.vstack([np.asarray(faces)[~gone], inner[drop].reshape(-1, 3)])
    fleaf = np.concatenate([np.asarray(fleaf)[~gone], np.repeat(lf[drop], 2)])
    return t[keep], faces, fleaf, int(drop.sum())


def snap_vertices(p, t, faces, fleaf, leaf_surf, first_new):
    """Project vertices ≥ ``first_new`` that lie only on one curved surface onto it
    (``t`` positively oriented). A move that would flatten a tet to under 1e-3 of
    its volume is halved until it does not (:data:`SNAP_HALVINGS` times, then
    undone), so boundary slivers keep their vertices near the surface."""
    own = np.array([-1 if s is None else k for k, s in enumerate(leaf_surf)])[fleaf]
    curved = np.zeros(len(faces), bool)
    for k, s in enumerate(leaf_surf):
        sel = np.flatnonzero(fleaf == k)
        if s is not None and sel.size:
            curved[sel] = s.curved(facet_normals(p, faces[sel]))
    v, o = faces.ravel(), np.repeat(own, 3)
    order = np.lexsort((o, v))  # per vertex: the smallest and largest owner
    vs, os_ = v[order], o[order]
    st = np.flatnonzero(np.r_[True, vs[1:] != vs[:-1]])
    en = np.r_[st[1:], len(vs)] - 1
    verts, lo, hi = vs[st], os_[st], os_[en]
    anyc = np.zeros(len(p), bool)
    anyc[v[np.repeat(curved, 3)]] = True
    ok = (lo == hi) & (lo >= 0) & anyc[verts] & (verts >= first_new)
    q = p.copy()
    for k, s in enumerate(leaf_surf):
        sel = verts[ok & (lo == k)]
        if sel.size:
            q[sel] = s.project(p[sel])
    moved = np.zeros(len(p), bool)
    moved[verts[ok]] = True
    near = np.flatnonzero(moved[t].any(axis=1))  # only tets touching a moved vertex
    tn = t[near]

    d0 = signed_volumes(p, tn)
    for it in range(SNAP_HALVINGS + 10):  # shorten the moves that flatten or invert a tet
        bad = np.unique(tn[signed_volumes(q, tn) <= 1e-3 * d0])  # (boundary slivers)
        bad = bad[moved[bad]]
        if not bad.size:
            return q
        if it < SNAP_HALVINGS:  # half way back: as near the surface as the tets allow
            q[bad] = 0.5 * (p[bad] + q[bad])
        else:
            q[bad], moved[bad] = p[bad], False
    raise MeshError("projecting refined boundary vertices onto curved surfaces inverted "
                    "tetrahedra; use a smaller refine or a finer h")
