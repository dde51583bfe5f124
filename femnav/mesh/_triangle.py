"""Body-fitted triangle meshes of a world's free space with named boundaries.

One pipeline for every 2D mesher (:mod:`._backends`: Triangle, PythonCDT,
gmsh): the free-space outline becomes a planar straight-line graph whose
segments carry a marker; the backend makes quality constrained Delaunay
triangles and hands the marker back on every piece of a segment it split, so
each boundary facet knows the part it lies on. The rest is shared: boundary
vertices inserted on chords are projected onto their curve, the mesh is
flipped back to Delaunay in the Σ-metric, facets named. For an anisotropic Σ
the mesh is made in the coordinates ``y = T x`` in which Σ becomes isotropic
(``T = (Σ/s)^{-1/2}``) and mapped back: a Delaunay mesh in y is what makes the
P1 matrix of ``Tr(Σ∇²)`` an M-matrix. With a size field (``size=``,
``goal_h``) the curved chords are split to it before meshing
(:mod:`._curvesplit`). (Over 450 lines because :func:`mesh_world` is one
pipeline, and the two Delaunay helpers are its last step.)
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
import skfem
from scipy.spatial import cKDTree

from .._compat import jit
from .._simplex import renumber
from .._validate import count, finite, positive_number, real, spd
from ..errors import MeshError, MeshOptionError
from ..geometry import World
from ._backends import DEFAULT_MESHER_2D, NAMES, PSLG, check_mesher, triangle_backend
from ._budget import check_cap, clean_outline, estimate_elements, steiner_cap
from ._curvesplit import split_curved_segments
from ._valid import check_valid, guarded_moves
from ._worldmesh import (
    DEFAULT_MAX_ELEMENTS,
    WorldMesh,
    facet_index,
    mesh_entities,
    simplex_mesh,
    with_named_boundaries,
)

__all__ = ["mesh_world", "p2_mesh", "delaunay_flips", "is_delaunay", "not_delaunay"]
_EQ_AREA = math.sqrt(3) / 4  # area of the equilateral triangle of unit side


def _label_edges(world: World, polys, seg, gseg):
    """Part name index for every edge of the free-space polygons."""
    names = list(world.part_names)
    pts, lab = [], []
    parts = [("wall", world.domain, seg)] + [(n, s, seg) for n, s in world.obstacles.items()] \
        + [(n, s, gseg) for n, s in world.goals.items()]
    spacing = min(seg, gseg) / 8
    for name, shape, sl in parts:
        for poly in shape.section(sl).to_polygons():
            a, b = poly, np.roll(poly, -1, axis=0)
            L = np.linalg.norm(b - a, axis=1)
            k = np.maximum(1, np.ceil(L / spacing).astype(int))
            idx = np.repeat(np.arange(len(a)), k)
            s = (np.arange(k.sum()) - np.repeat(np.cumsum(k) - k, k)) / np.repeat(k, k)
            pts.append(a[idx] + s[:, None] * (b - a)[idx])
            lab.append(np.full(len(idx), names.index(name)))
    tree = cKDTree(np.vstack(pts))
    lab = np.concatenate(lab)
    mids = np.vstack([(p + np.roll(p, -1, axis=0)) / 2 for p in polys])
    _, j = tree.query(mids)
    return lab[j]


def _curve_of_edges(world, names, labels, a, b, seg, scale):
    """Index into ``curves`` of the primitive each edge ``a→b`` is a chord of, or -1."""
    shapes = {"wall": world.domain, **world.obstacles, **world.goals}
    curves, owner = [], []
    for k, n in enumerate(names):
        for c in shapes[n].curves():
            curves.append(c)
            owner.append(k)
    out = np.full(len(a), -1)
    tol = 1e-5  # relative; manifold3d 3.x rounds small circles to ~1e-7 of their radius
    short = np.linalg.norm(b - a, axis=1) <= 3 * seg
    for ci, (c, k) in enumerate(zip(curves, owner)):
        sel = np.flatnonzero((labels == k) & short & (out < 0))
        if sel.size:
            on = (c.residual(a[sel]) < tol) & (c.residual(b[sel]) < tol)
            out[sel[on]] = ci
    return tuple(curves), out


def _backend(mesher):
    """The 2D backend function of ``mesher`` (:mod:`._backends`, :mod:`._cdt`, :mod:`._gmsh`)."""
    if check_mesher(mesher, 2) == "triangle":
        return triangle_backend
    if mesher == "cdt":
        from ._cdt import cdt_backend
        return cdt_backend
    from ._gmsh import gmsh_backend_2d
    return gmsh_backend_2d


def _split_at_vertices(v, seg, marks, tol):
    """Split segments that pass through another vertex (contours touching at a point).

    Triangle needs a planar straight-line graph: no vertex inside a segment.
    """
    tree = cKDTree(v)
    a, b = v[seg[:, 0]], v[seg[:, 1]]
    L = np.linalg.norm(b - a, axis=1)
    out_s, out_m = [], []
    cand = tree.query_ball_point((a + b) / 2, L / 2 + tol)
    for k, idx in enumerate(cand):
        idx = [i for i in idx if i != seg[k, 0] and i != seg[k, 1]]
        if idx:
            e = (b[k] - a[k]) / L[k]
            w = v[idx] - a[k]
            s_ = w @ e
            dist = np.abs(w[:, 0] * e[1] - w[:, 1] * e[0])
            on = (dist < tol) & (s_ > tol) & (s_ < L[k] - tol)
            if np.any(on):
                chain = [seg[k, 0]] + [idx[i] for i in np.argsort(s_) if on[i]] + [seg[k, 1]]
                out_s += [(chain[i], chain[i + 1]) for i in range(len(chain) - 1)]
                out_m += [marks[k]] * (len(chain) - 1)
                continue
        out_s.append(tuple(seg[k]))
        out_m.append(marks[k])
    return np.asarray(out_s, int).reshape(-1, 2), np.asarray(out_m, int)


def mesh_world(world: World, h: float, *, goal_h: float | None = None,
               sigma: ArrayLike | None = None, min_angle: float = 30.0,
               max_elements: int = DEFAULT_MAX_ELEMENTS,
               size: Callable[[Any], Any] | None = None,
               mesher: str = DEFAULT_MESHER_2D) -> WorldMesh:
    """Mesh the free space of ``world`` with quality triangles of size about ``h``.

    Parameters
    ----------
    world : World
    h : float
        Target edge length (triangle areas ≤ that of the equilateral of side h).
    goal_h : float, optional
        Finer size at the goal boundaries, graded to ``h`` away from them.
    size : callable, optional
        ``size(x : (N, 2)) -> (N,)``: a target edge length at points, capped at
        ``h`` (e.g. a size field from :meth:`~femnav.NavigationField.error_estimate`);
        applied like ``goal_h``, by refining triangles whose centroid asks for a
        smaller size (a few rounds of the mesher's refinement; gmsh: a size
        callback).
    sigma : (2, 2) float, optional
        Constant SPD diffusion; when anisotropic, the mesh is Delaunay in the
        metric Σ⁻¹ (made in coordinates where Σ is isotropic).
    min_angle : float
        Minimum angle in degrees (in the Σ-metric), at most 33 (Triangle and
        CDT refine to it; gmsh's Frontal-Delaunay triangles measured ≥ 30°
        but are not bounded by it).
    max_elements : int
        Budget: the element count is estimated before meshing (area, and the
        graded layers around outline edges shorter than h) and a
        :class:`MeshError` raised when it would exceed the budget; the mesher
        itself is capped (Steiner points; gmsh: checked on its result), so a
        world whose features are far below h raises instead of growing. Free
        space thinner than 1e−3·h is removed before meshing (see :mod:`._budget`).
    mesher : {"triangle", "cdt", "gmsh"}
        The backend that triangulates the outline (:mod:`._backends`):
        ``"triangle"`` (Shewchuk's Triangle; free for research, not for
        commercial use), ``"cdt"`` (PythonCDT, MPL-2.0; ``pip install
        PythonCDT``) or ``"gmsh"`` (GPL-2.0-or-later; ``pip install gmsh``).
        Everything else (part names, curve projection, Delaunay flips in the
        Σ-metric, sizes, budget) is the same code for all three.
    Returns
    -------
    WorldMesh
        ``stats["mesher"]`` names the backend, ``stats["seconds"][mesher]`` its time.

    Raises
    ------
    MeshError
        Bad arguments, a budget exceeded, an unknown mesher or one whose
        package is not installed (the message says what to install).
    """
    backend = _backend(mesher)
    h = positive_number("h", real("h", h, MeshOptionError), MeshOptionError)
    if goal_h is not None:
        goal_h = positive_number("goal_h", real("goal_h", goal_h, MeshOptionError), MeshOptionError)
    goal_h = min(goal_h or h, h)
    min_angle = finite("min_angle", min_angle, 0.0, error=MeshOptionError)
    if min_angle > 33.0:
        raise MeshOptionError(f"min_angle={min_angle:g} must be <= 33 degrees: Triangle does not "
                        "terminate above about 34")
    max_elements = count("max_elements", max_elements, 1, MeshOptionError)
    if size is not None and not callable(size):
        raise MeshOptionError(f"size={size!r} must be None or a callable x (N, 2) -> (N,) sizes")
    if not isinstance(world, World):
        raise MeshOptionError(f"world must be a femnav World, got {type(world).__name__}")
    times = {}
    t0 = time.perf_counter()
    T = np.eye(2)
    if sigma is not None:
        w, Q = np.linalg.eigh(spd("sigma", sigma, 2, error=MeshOptionError))
        w = w / np.sqrt(w.prod())
        T = Q @ np.diag(w ** -0.5) @ Q.T
    smin = np.linalg.svd(T, compute_uv=False)[-1]
    _, _, _, free = world.regions(h, goal_h)
    free, cleaned = clean_outline(free, goal_h)
    area = free.area()
    polys = [np.asarray(p, float) for p in free.to_polygons()]
    if not polys:
        raise MeshError("the free space has no boundary to mesh")
    hy, gy = h * smin, goal_h * smin
    est = estimate_elements([p @ T.T for p in polys], area, hy, abs(np.linalg.det(T)))
    if goal_h < h:
        gl = sum(np.linalg.norm(p - np.roll(p, -1, axis=0), axis=1).sum()
                 for s in world.goals.values() for p in s.section(goal_h).to_polygons())
        est += 1.6 * gl * smin * (hy / 0.3) / (_EQ_AREA * gy * hy)
    if est > max_elements:
        raise MeshOptionError(f"h={h:g} would give about {est:.3g} triangles, more than "
                        f"max_elements={max_elements}; use a larger h or raise max_elements")
    names = list(world.part_names)
    labels = _label_edges(world, polys, h, goal_h)
    n = np.array([len(p) for p in polys])
    start = np.cumsum(n) - n
    vx = np.vstack(polys)
    nxt = np.concatenate([(np.arange(k) + 1) % k + s for k, s in zip(n, start)])
    seg = np.c_[np.arange(len(vx)), nxt]
    curves, ecurve = _curve_of_edges(world, names, labels, vx, vx[nxt], h, world.scale)
    times["outline"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    vy = vx @ T.T
    # contours that touch share vertices: merge them (Triangle crashes on segments
    # between duplicated vertices) and drop the segments that become degenerate
    key = np.round(vy / (1e-11 * world.scale), 0)
    _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inv = inv.ravel()
    seg_m = inv[seg]
    good = seg_m[:, 0] != seg_m[:, 1]
    srt = np.sort(seg_m, axis=1)
    _, uniq = np.unique(srt, axis=0, return_index=True)
    good &= np.isin(np.arange(len(seg)), uniq)
    vtx = vy[first]
    contour = np.repeat(np.arange(len(polys)), n)
    segs, marks = _split_at_vertices(vtx, seg_m[good], (np.arange(len(seg)) + 1)[good],
                                     1e-9 * world.scale)
    sizing = None
    if goal_h < h or size is not None:
        gtree = None
        if goal_h < h:
            gpts = vy[np.isin(labels[seg[:, 0]], [names.index(g) for g in world.goals])]
            gtree = cKDTree(gpts) if len(gpts) else None
        Tinv = np.linalg.inv(T)

        def sizing(c):
            """Target edge length (meshing coordinates) at points ``c : (N, 2)``."""
            s_t = np.full(len(c), hy)
            if gtree is not None:
                s_t = np.minimum(s_t, gy + 0.3 * gtree.query(c)[0])
            if size is not None:
                want = np.asarray(size(c @ Tinv.T), dtype=float).reshape(-1)
                if want.shape != (len(c),) or not np.all(np.isfinite(want) & (want > 0)):
                    raise MeshError("size(x) must return one finite size > 0 per point")
                s_t = np.minimum(s_t, smin * want)
            return s_t
        sizing.rounds = 3 if size is None else 8  # refinement rounds of Triangle's 'r'
        # curved chords split to the size first (see _curvesplit): no folds after projection
        vtx, segs, marks = split_curved_segments(vtx, segs, marks, ecurve, curves, sizing, T)
    pslg = PSLG(vtx, segs, marks, contour[marks - 1], [p @ T.T for p in polys])
    cap = steiner_cap(max_elements, len(vtx))
    out = backend(pslg, max_area=_EQ_AREA * hy**2, min_angle=min_angle, cap=cap, sizing=sizing)
    check_cap(out, len(vtx), cap, max_elements, h, NAMES[mesher])
    times[mesher] = time.perf_counter() - t0

    t0 = time.perf_counter()
    # vertices in a space-filling-curve order, cells by their first vertex: the
    # mesher's insertion order scatters neighbours (see locality_order)
    verts, tris, segs_out, smarks = _drop_unused(out["vertices"], out["triangles"],
                                                 out["segments"],
                                                 out["segment_markers"].reshape(-1))
    p, tri, bseg = renumber(verts @ np.linalg.inv(T).T, tris, segs_out)
    bseg = np.sort(bseg, axis=1)
    bmark = smarks - 1
    # put boundary vertices that the mesher inserted on chords back on their curve; where
    # outlines meet or nearly meet a full move can fold cells (both cells of a facet on one
    # side): such moves are halved until no cell turns over (see guarded_moves)
    bc = ecurve[bmark]
    p_mesher = p.copy()
    for ci in np.unique(bc[bc >= 0]):
        nodes = np.unique(bseg[bc == ci])
        p[nodes] = curves[ci].project(p[nodes])
    p, n_held = guarded_moves(p_mesher, p, tri)
    # the projection moves boundary vertices off the mesher's Delaunay positions
    # (and gmsh's meshes need not be Delaunay at all): flip back to a
    # (constrained) Delaunay mesh in the Σ-metric, so every edge with an interior
    # end keeps a non-positive P1 stiffness entry
    mesh = simplex_mesh(p, tri)
    ent = mesh_entities(mesh)
    n_flips = 0
    bad = not_delaunay(p @ T.T, mesh.t, ent)  # checked on the facets the mesh needs anyway
    if len(bad):
        tri, n_flips, ent = _flip_near(p @ T.T, np.ascontiguousarray(mesh.t.T), ent, bad)
        mesh = simplex_mesh(p, tri)
    check_valid(mesh.p.T, mesh.t.T, f"the {NAMES[mesher]} mesh after projection and flips",
                entities=(ent[0], ent[1], ent[2]))
    fidx = facet_index(mesh, bseg, ent[0])
    if np.any(fidx < 0):
        raise MeshError(f"internal: a boundary segment from {NAMES[mesher]} is not a mesh facet")
    bnd = np.flatnonzero(ent[2][1] == -1)
    if not np.all(np.isin(bnd, fidx)):
        raise MeshError(f"{np.sum(~np.isin(bnd, fidx))} boundary facets carry no part name")
    part = labels[bmark]
    boundaries = {name: np.unique(fidx[part == k]) for k, name in enumerate(names)
                  if np.any(part == k)}
    mesh = with_named_boundaries(mesh, boundaries)
    keep = bc >= 0
    times["facets"] = time.perf_counter() - t0
    stats = {"n_elements": mesh.nelements, "n_vertices": mesh.nvertices,
             "estimated_elements": est, "delaunay_flips": n_flips, "seconds": times,
             "projections_held": n_held,
             "outline_cleaned": cleaned, "mesher": mesher}
    return WorldMesh(mesh, {n: world.part_class(n) for n in boundaries},
                     fidx[keep], bc[keep], curves, stats, entities=ent)


def _drop_unused(v, tri, seg, marks):
    """The mesher's vertices without those no triangle uses (a duplicate of an input
    vertex, which Triangle keeps in its list: a DOF coupled to nothing), and the
    segments between used vertices."""
    used = np.zeros(len(v), bool)
    used[np.asarray(tri).ravel()] = True
    if used.all():
        return v, tri, seg, marks
    new = np.full(len(v), -1, np.int64)
    new[used] = np.arange(int(used.sum()))
    seg = new[np.asarray(seg)]
    ok = (seg >= 0).all(axis=1)
    return v[used], new[np.asarray(tri)], seg[ok], np.asarray(marks)[ok]


def is_delaunay(p, t, entities) -> bool:
    """Whether every interior edge is locally Delaunay (``cot α + cot β ≥ 0``, see
    :func:`delaunay_flips`), read off the mesh's facets.

    Parameters
    ----------
    p : (n, 2) float
        Vertex positions in the metric.
    t : (3, nt) int
    entities : tuple
        ``(facets, t2f, f2t)`` of the mesh (:func:`~._worldmesh.mesh_entities`).

    Returns
    -------
    bool

    Notes
    -----
    Triangle's constrained Delaunay meshes only lose the property where
    boundary vertices were moved onto their curves, so this one compiled pass
    over the facets usually replaces the flip rounds' own edge sort (4.7 s at
    1e6 vertices).
    """
    return len(not_delaunay(p, t, entities)) == 0


def not_delaunay(p, t, entities) -> np.ndarray:
    """``(k,) int``: the interior facets that are not locally Delaunay (see
    :func:`is_delaunay`; same arguments)."""
    facets, _, f2t = entities
    flag = _violations(np.ascontiguousarray(p, dtype=float), np.ascontiguousarray(t),
                       np.ascontiguousarray(facets), np.ascontiguousarray(f2t))
    return np.flatnonzero(flag)


@jit
def _violations(p, t, facets, f2t):  # pragma: no cover - compiled
    bad = np.zeros(facets.shape[1], np.bool_)
    for f in range(facets.shape[1]):
        if f2t[1, f] < 0:
            continue
        a, b = facets[0, f], facets[1, f]
        viol = 0.0
        for k in range(2):
            c = f2t[k, f]
            o = t[0, c] + t[1, c] + t[2, c] - a - b  # the vertex opposite the edge in cell c
            ux, uy = p[a, 0] - p[o, 0], p[a, 1] - p[o, 1]
            vx, vy = p[b, 0] - p[o, 0], p[b, 1] - p[o, 1]
            viol += (ux * vx + uy * vy) / max(abs(ux * vy - uy * vx), 1e-300)
        bad[f] = viol < -1e-10
    return bad


def _flip_near(p, tri, entities, bad):
    """:func:`delaunay_flips` on the patch of triangles within 2 vertex rings of the bad
    facets ``bad`` (its rim edges stay fixed), then within 8 rings, then on the whole
    mesh, until the result is Delaunay: a few flips after the curve projection need not
    re-sort every edge of a million-triangle mesh. Returns the triangles, the number of
    flips and the facets of the result (``mesh_entities``)."""
    tri = np.array(tri, dtype=np.int64, copy=True)
    total = 0
    for rings in (2, 8):
        cells = np.unique(entities[2][:, bad])
        cells = cells[cells >= 0]
        for _ in range(rings):
            near = np.zeros(len(p), bool)
            near[tri[cells].ravel()] = True
            cells = np.flatnonzero(near[tri].any(axis=1))
        tri[cells], n = delaunay_flips(p, tri[cells])
        total += n
        entities = mesh_entities(simplex_mesh(p, tri))
        bad = not_delaunay(p, tri.T, entities)
        if not len(bad):
            return tri, total, entities
    tri, n = delaunay_flips(p, tri)  # the patches did not settle it: every edge
    return tri, total + n, mesh_entities(simplex_mesh(p, tri))


def delaunay_flips(p, tri, max_rounds: int = 1000) -> tuple[np.ndarray, int]:
    """Lawson edge flips until every interior edge of ``tri`` is locally Delaunay.

    Parameters
    ----------
    p : (n, 2) float
        Vertex positions in the metric in which Delaunay is wanted.
    tri : (nt, 3) int
        Triangles; all of one orientation.

    Returns
    -------
    tri : (nt, 3) int
        The flipped triangles (same orientation; boundary edges unchanged).
    n_flips : int

    Notes
    -----
    An edge shared by two triangles is locally Delaunay when the angles
    opposite it sum to at most π, i.e. ``cot α + cot β ≥ 0``: exactly the
    condition for its P1 stiffness entry ``−(cot α + cot β)/2`` of the
    Laplacian to be ≤ 0. Flipping terminates (Lawson) and ends in the
    constrained Delaunay triangulation with the boundary edges fixed.
    """
    tri = np.array(tri, dtype=np.int64, copy=True)
    n_flips = 0
    for _ in range(max_rounds):
        nt = len(tri)
        loc = np.arange(3)
        a = tri[:, (loc + 1) % 3].ravel()  # edge opposite local vertex i: (i+1, i+2)
        b = tri[:, (loc + 2) % 3].ravel()
        o = tri.ravel()
        key = np.minimum(a, b) * (len(p) + 1) + np.maximum(a, b)
        order = np.argsort(key, kind="stable")
        ks = key[order]
        pair = np.flatnonzero(ks[1:] == ks[:-1])
        e1, e2 = order[pair], order[pair + 1]

        def cot(e):
            u, v = p[a[e]] - p[o[e]], p[b[e]] - p[o[e]]
            cross = np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
            return np.einsum("ij,ij->i", u, v) / np.maximum(cross, 1e-300)

        viol = cot(e1) + cot(e2)
        bad = np.flatnonzero(viol < -1e-10)
        if len(bad) == 0:
            return tri, n_flips
        used = np.zeros(nt, bool)
        for k in bad[np.argsort(viol[bad])]:
            t1, t2 = e1[k] // 3, e2[k] // 3
            if used[t1] or used[t2]:
                continue
            used[t1] = used[t2] = True
            o1, o2, va, vb = o[e1[k]], o[e2[k]], a[e1[k]], b[e1[k]]
            tri[t1] = (o1, va, o2)  # quad o1 → a → o2 → b keeps the orientation
            tri[t2] = (o1, o2, vb)
            n_flips += 1
    raise MeshError(f"internal: Delaunay flips did not finish in {max_rounds} rounds")


def p2_mesh(wm: WorldMesh) -> skfem.MeshTri2:
    """Quadratic (isoparametric) mesh: edge midpoints on curved parts moved onto the curve.

    Parameters
    ----------
    wm : WorldMesh
        From :func:`mesh_world` (or any triangle WorldMesh).

    Returns
    -------
    skfem.MeshTri2
        Same triangles, facet numbering and named boundaries as ``wm.mesh``;
        the P2 nodes are the vertices, then one per facet (edge) in facet order.
    """
    m, F = wm.mesh, wm.facets
    doflocs = np.hstack([m.p, 0.5 * (m.p[:, F[0]] + m.p[:, F[1]])])
    if len(wm.curve_facets):
        dofs = m.nvertices + np.asarray(wm.curve_facets)
        for ci in np.unique(wm.curve_index):
            d = dofs[wm.curve_index == ci]
            doflocs[:, d] = wm.curves[ci].project(doflocs[:, d].T).T
    M = skfem.MeshTri2(doflocs, m.t)
    return M.with_boundaries(dict(m.boundaries)) if m.boundaries else M
