"""Valid simplex meshes: no flat cell, no fold, no overlap.

A mesh is *valid* when

* every cell has a non-zero signed area (volume), relative to the mesh's largest;
* every interior facet has its two cells on opposite sides of it (no fold: a
  fold leaves the M-matrix sign pattern intact but the rows stop reproducing
  linear functions, an inconsistent scheme);
* in 2D, the angles of the cells at each interior vertex sum to 2π (no overlap:
  a patch that winds twice around its vertex sums to 4π, one that leaves a gap
  to less than 2π).

:func:`fold_report` measures the three; :func:`check_valid` raises a
:class:`~femnav.MeshError` that names the first bad places. scikit-fem's meshes
keep no orientation (it sorts each cell's vertices), so orientation is judged per
facet pair, not by the sign of each cell alone.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._compat import jit
from .._simplex import signed_volumes
from ..errors import MeshError

__all__ = ["fold_report", "check_valid", "guarded_moves", "FLAT_CELL", "ANGLE_SUM_TOL"]

#: a cell is flat when d!·|signed volume| ≤ this × the product of its edges from vertex 0
#: (collinear / coplanar vertices up to rounding; as the assembly's test in
#: :mod:`femnav.linalg._scatter`): a tiny but well-shaped cell in a narrow gap is not flat
FLAT_CELL = 1e-12
#: |Σ angles − 2π| at an interior vertex above this (radians) is an overlap or a gap
ANGLE_SUM_TOL = 1e-6


@jit
def _volume(p, t, c):  # pragma: no cover - compiled
    """d! × the signed volume of cell ``c`` and the product of its edges from vertex 0."""
    d = p.shape[1]
    v0 = t[c, 0]
    prod = 1.0
    for k in range(1, d + 1):
        acc = 0.0
        for a in range(d):
            e = p[t[c, k], a] - p[v0, a]
            acc += e * e
        prod *= np.sqrt(acc)
    ax, ay = p[t[c, 1], 0] - p[v0, 0], p[t[c, 1], 1] - p[v0, 1]
    bx, by = p[t[c, 2], 0] - p[v0, 0], p[t[c, 2], 1] - p[v0, 1]
    if d == 2:
        return ax * by - ay * bx, prod
    az, bz = p[t[c, 1], 2] - p[v0, 2], p[t[c, 2], 2] - p[v0, 2]
    cx, cy, cz = p[t[c, 3], 0] - p[v0, 0], p[t[c, 3], 1] - p[v0, 1], p[t[c, 3], 2] - p[v0, 2]
    return (ay * bz - az * by) * cx + (az * bx - ax * bz) * cy + (ax * by - ay * bx) * cz, prod


@jit
def _side(p, facets, f, q):  # pragma: no cover - compiled
    """Orientation of vertex ``q`` against facet ``f`` (the sign of its side)."""
    a = facets[0, f]
    if p.shape[1] == 2:
        b = facets[1, f]
        return ((p[b, 0] - p[a, 0]) * (p[q, 1] - p[a, 1])
                - (p[b, 1] - p[a, 1]) * (p[q, 0] - p[a, 0]))
    b, c = facets[1, f], facets[2, f]
    ux, uy, uz = p[b, 0] - p[a, 0], p[b, 1] - p[a, 1], p[b, 2] - p[a, 2]
    vx, vy, vz = p[c, 0] - p[a, 0], p[c, 1] - p[a, 1], p[c, 2] - p[a, 2]
    wx, wy, wz = p[q, 0] - p[a, 0], p[q, 1] - p[a, 1], p[q, 2] - p[a, 2]
    return (uy * vz - uz * vy) * wx + (uz * vx - ux * vz) * wy + (ux * vy - uy * vx) * wz


@jit
def _opposite(t, c, facets, f):  # pragma: no cover - compiled
    """The vertex of cell ``c`` not on facet ``f``."""
    s = 0
    for k in range(t.shape[1]):
        s += t[c, k]
    for k in range(facets.shape[0]):
        s -= facets[k, f]
    return s


@jit
def _validity(p, t, facets, f2t, flat_tol):  # pragma: no cover - compiled
    """Flat cells, folded interior facets and (2D) the angle sums at the vertices, in one pass.

    Returns ``flat (m,) bool``, ``folded (nf,) bool``, ``angle (n,)`` (zeros in 3D)
    and ``interior (n,) bool`` (a vertex of some cell and of no boundary facet)."""
    n, d, m = p.shape[0], p.shape[1], t.shape[0]
    flat = np.zeros(m, np.bool_)
    for c in range(m):
        vol, prod = _volume(p, t, c)  # d!·signed volume
        flat[c] = np.abs(vol) <= flat_tol * prod
    nf = facets.shape[1]
    folded = np.zeros(nf, np.bool_)
    interior = np.zeros(n, np.bool_)
    for c in range(m):
        for k in range(d + 1):
            interior[t[c, k]] = True
    for f in range(nf):
        c2 = f2t[1, f]
        if c2 < 0:
            for k in range(d):
                interior[facets[k, f]] = False
            continue
        s1 = _side(p, facets, f, _opposite(t, f2t[0, f], facets, f))
        s2 = _side(p, facets, f, _opposite(t, c2, facets, f))
        # both opposite vertices strictly on one side (a vertex on the facet's line/plane
        # makes a flat cell, reported as such)
        folded[f] = np.sign(s1) == np.sign(s2) and s1 != 0
    angle = np.zeros(n)
    if d == 2:
        for c in range(m):
            for i in range(3):
                o, u, v = t[c, i], t[c, (i + 1) % 3], t[c, (i + 2) % 3]
                e1x, e1y = p[u, 0] - p[o, 0], p[u, 1] - p[o, 1]
                e2x, e2y = p[v, 0] - p[o, 0], p[v, 1] - p[o, 1]
                angle[o] += np.arctan2(np.abs(e1x * e2y - e1y * e2x), e1x * e2x + e1y * e2y)
    return flat, folded, angle, interior


def fold_report(p: np.ndarray, t: np.ndarray, entities: tuple | None = None) -> dict[str, Any]:
    """The validity of a simplex mesh (one compiled pass over cells and facets).

    Parameters
    ----------
    p : (n, d) float
        Vertices (d = 2 or 3).
    t : (m, d+1) int
        Cells.
    entities : (facets, t2f, f2t), optional
        The mesh's facets as :func:`~femnav.mesh.simplex_entities` gives them
        (made when not given).

    Returns
    -------
    dict
        ``flat``: indices of flat cells; ``folded``: ``(k, 2)`` cell pairs whose
        shared facet has both on one side; ``overlap``: (2D) interior vertices
        whose angle sum is not 2π, with ``angle_sum`` their sums; ``valid``: bool.
    """
    from ._worldmesh import simplex_entities

    p = np.ascontiguousarray(p, dtype=float)
    if len(p) >= 2**31:
        raise MeshError(f"a mesh of {len(p)} vertices is too large for 32-bit vertex indices")
    # the cells and facets in the layout and dtype scikit-fem and mesh_entities keep them:
    # mesh.t.T is read in place (int64 copies of the cells and facets took 0.2-0.4 s at
    # 1e6 vertices, as long as the pass itself)
    t = np.asfortranarray(t, dtype=np.int32)
    d = p.shape[1]
    if entities is None:
        import skfem

        ref = (skfem.MeshTri if d == 2 else skfem.MeshTet).elem.refdom.facets
        entities = simplex_entities(t, ref, len(p))
    facets = np.ascontiguousarray(entities[0], dtype=np.int32)
    f2t = np.ascontiguousarray(entities[2], dtype=np.int32)
    flat, folded, ang, interior = _validity(p, t, facets, f2t, FLAT_CELL)
    folded = np.flatnonzero(folded)
    out: dict[str, Any] = {"flat": np.flatnonzero(flat),
                           "folded": np.column_stack([f2t[0, folded],
                                                      f2t[1, folded]]).astype(np.int64),
                           "overlap": np.zeros(0, int), "angle_sum": np.zeros(0)}
    if d == 2:
        bad = np.flatnonzero(interior & (np.abs(ang - 2 * np.pi) > ANGLE_SUM_TOL))
        out["overlap"], out["angle_sum"] = bad, ang[bad]
    out["valid"] = not (len(out["flat"]) or len(folded) or len(out["overlap"]))
    return out


def check_valid(p: np.ndarray, t: np.ndarray, where: str = "the mesh",
                entities: tuple | None = None) -> None:
    """Raise a :class:`~femnav.MeshError` naming the first bad places unless the mesh is valid
    (see :func:`fold_report`); ``where`` names the step that made it."""
    r = fold_report(p, t, entities)
    if r["valid"]:
        return
    p = np.asarray(p, dtype=float)
    t = np.asarray(t, dtype=np.int64)
    parts = []
    if len(r["flat"]):
        parts.append(f"{len(r['flat'])} flat cells (first at "
                     f"{np.round(p[t[r['flat'][0]]].mean(axis=0), 6).tolist()})")
    if len(r["folded"]):
        parts.append(f"{len(r['folded'])} folded facets (cells on one side; first at "
                     f"{np.round(p[t[r['folded'][0, 0]]].mean(axis=0), 6).tolist()})")
    if len(r["overlap"]):
        k = r["overlap"][0]
        parts.append(f"{len(r['overlap'])} interior vertices whose angles do not sum to 2π "
                     f"(first at {np.round(p[k], 6).tolist()}: {r['angle_sum'][0] / np.pi:.4g}π)")
    raise MeshError(f"{where} is not a valid mesh: {'; '.join(parts)}. This is a femnav bug "
                    "where outlines meet or nearly meet; a slightly different h, or "
                    "mesher='triangle', usually avoids it until it is fixed")


def guarded_moves(p0: np.ndarray, p1: np.ndarray, t: np.ndarray, rounds: int = 40
                  ) -> tuple[np.ndarray, int]:
    """Vertex moves ``p0 → p1`` (e.g. onto curves) held back where they would fold a cell.

    A cell *turns over* when its signed volume changes sign or falls to a tenth of
    what it was. The moved vertices of such cells go back halfway to ``p0``, and again
    until no cell turns over (at most ``rounds`` times; then they stay at ``p0``).

    Parameters
    ----------
    p0 : (n, d) float
        A valid mesh's vertices.
    p1 : (n, d) float
        The wanted positions.
    t : (m, d+1) int

    Returns
    -------
    p : (n, d) float
    n_held : int
        How many vertices did not reach ``p1``.
    """
    t = np.asarray(t, dtype=np.int64)
    moved = np.any(p1 != p0, axis=1)
    if not moved.any():
        return p1, 0
    # only cells with a moved vertex can turn over (d! × the volumes: the test below is
    # scale free; in 2D the same doubles, twice, as the areas it used to take)
    cand = np.flatnonzero(moved[t].any(axis=1))
    tc = np.ascontiguousarray(t[cand])
    v0 = signed_volumes(p0, tc)  # the mesher's cells, valid
    p = p1.copy()
    held = np.zeros(len(p0), bool)
    for k in range(rounds + len(p0) + 1):  # halvings, then back to p0 (each pass one more)
        v = signed_volumes(p, tc)
        bad = ~(v * np.sign(v0) > 0.1 * np.abs(v0))
        if not bad.any():
            break
        verts = np.unique(tc[bad])
        verts = verts[moved[verts] & np.any(p[verts] != p0[verts], axis=1)]
        if verts.size == 0:  # every bad cell is back at the mesher's own (valid) shape
            break
        held[verts] = True
        # halve the moves; past ``rounds`` halvings put the vertices back (a vertex held
        # back can turn over another cell that was fine: hence the loop, not one pass)
        p[verts] = p0[verts] if k >= rounds else 0.5 * (p[verts] + p0[verts])
    return p, int(held.sum())
