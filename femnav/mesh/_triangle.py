"""Body-fitted triangle meshes of a world's free space with named boundaries.

The mesher is Shewchuk's Triangle (through the ``triangle`` wheel): constrained
Delaunay quality meshes (minimum angle 30°) that carry a marker onto every
piece of an input segment they split, so each boundary facet knows the part it
lies on. For an anisotropic Σ the mesh is made in the coordinates
``y = T x`` in which Σ becomes isotropic (``T = (Σ/s)^{-1/2}``) and mapped back:
a Delaunay mesh in y is what makes the P1 matrix of ``Tr(Σ∇²)`` an M-matrix.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
import skfem
import triangle as tr
from scipy.spatial import cKDTree

from ..errors import MeshError
from ..geometry import World

__all__ = ["WorldMesh", "mesh_world", "load_mesh", "p2_mesh", "simplex_mesh", "facet_index",
           "with_named_boundaries", "components_without_goal", "delaunay_flips", "outward_normals", "DEFAULT_MAX_ELEMENTS"]

DEFAULT_MAX_ELEMENTS = 5_000_000
_EQ_AREA = math.sqrt(3) / 4  # area of the equilateral triangle of unit side


@dataclass(frozen=True, eq=False)
class WorldMesh:
    """A tagged simplex mesh of the free space.

    Attributes
    ----------
    mesh : skfem.MeshTri
        With ``mesh.boundaries[name]`` the facet indices of each part.
    part_class : dict of str to str
        ``"wall"``, ``"obstacle"`` or ``"goal"`` for each boundary name.
    curve_facets : (k,) int
        Boundary facets lying on a curved primitive ...
    curve_index : (k,) int
        ... and the index of that primitive in ``curves``.
    curves : tuple of Conic
    stats : dict
        Timing and size figures of the mesher.
    """

    mesh: skfem.Mesh
    part_class: dict
    curve_facets: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    curve_index: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    curves: tuple = ()
    stats: dict = field(default_factory=dict)

    @property
    def names(self):
        return tuple(self.mesh.boundaries)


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
    tol = 1e-7
    short = np.linalg.norm(b - a, axis=1) <= 3 * seg
    for ci, (c, k) in enumerate(zip(curves, owner)):
        sel = np.flatnonzero((labels == k) & short & (out < 0))
        if sel.size:
            on = (c.residual(a[sel]) < tol) & (c.residual(b[sel]) < tol)
            out[sel[on]] = ci
    return tuple(curves), out


def _triangulate(inp, opts):
    try:
        return tr.triangulate(inp, opts)
    except RuntimeError as exc:
        raise MeshError(f"Triangle failed on the free-space outline ({exc}); parts that touch "
                        "in a sliver or at a point can cause this: move them apart or merge "
                        "them") from None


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


def _hole_points(vertices, segments, polys):
    """Points inside every removed region, from a first unrefined triangulation."""
    t = _triangulate({"vertices": vertices, "segments": segments}, "pQ")
    if "triangles" not in t or len(t["triangles"]) == 0:
        raise MeshError("Triangle failed to triangulate the free-space outline")
    c = t["vertices"][t["triangles"]].mean(axis=1)
    from matplotlib.path import Path  # heavy: imported where used

    count = np.zeros(len(c), int)
    for p in polys:
        count += Path(p, closed=False).contains_points(c)
    return c[count % 2 == 0]


def mesh_world(world: World, h: float, *, goal_h: float | None = None, sigma=None,
               min_angle: float = 30.0, max_elements: int = DEFAULT_MAX_ELEMENTS) -> WorldMesh:
    """Mesh the free space of ``world`` with quality triangles of size about ``h``.

    Parameters
    ----------
    world : World
    h : float
        Target edge length (triangle areas ≤ that of the equilateral of side h).
    goal_h : float, optional
        Finer size at the goal boundaries, graded to ``h`` away from them.
    sigma : (2, 2) float, optional
        Constant SPD diffusion; when anisotropic, the mesh is Delaunay in the
        metric Σ⁻¹ (made in coordinates where Σ is isotropic).
    min_angle : float
        Minimum angle in degrees (in the Σ-metric), at most 33.
    max_elements : int
        Budget; the element count is estimated before meshing and a
        :class:`MeshError` raised when it would exceed the budget.

    Returns
    -------
    WorldMesh
    """
    if not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0):
        raise MeshError(f"h={h!r} must be a finite number > 0")
    if goal_h is not None and not (math.isfinite(goal_h) and 0 < goal_h):
        raise MeshError(f"goal_h={goal_h!r} must be a finite number > 0")
    goal_h = min(goal_h or h, h)
    times = {}
    t0 = time.perf_counter()
    T = np.eye(2)
    if sigma is not None:
        S = np.asarray(sigma, float) * np.ones((1, 1)) if np.ndim(sigma) == 0 else np.asarray(sigma, float)
        S = S * np.eye(2) if S.shape == (1, 1) else S
        w, Q = np.linalg.eigh(S)
        w = w / np.sqrt(w.prod())
        T = Q @ np.diag(w ** -0.5) @ Q.T
    smin = np.linalg.svd(T, compute_uv=False)[-1]
    hy, gy = h * smin, goal_h * smin
    _, _, _, free = world.sections(h, goal_h)
    area = free.area()
    est = 1.6 * area * abs(np.linalg.det(T)) / (_EQ_AREA * hy**2)
    if goal_h < h:
        gl = sum(np.linalg.norm(p - np.roll(p, -1, axis=0), axis=1).sum()
                 for s in world.goals.values() for p in s.section(goal_h).to_polygons())
        est += 1.6 * gl * smin * (hy / 0.3) / (_EQ_AREA * gy * hy)
    if est > max_elements:
        raise MeshError(f"h={h:g} would give about {est:.3g} triangles, more than "
                        f"max_elements={max_elements}; use a larger h or raise max_elements")
    polys = [np.asarray(p, float) for p in free.to_polygons()]
    if not polys:
        raise MeshError("the free space has no boundary to mesh")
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
    segs, marks = _split_at_vertices(vtx, seg_m[good], (np.arange(len(seg)) + 1)[good],
                                     1e-9 * world.scale)
    inp = {"vertices": vtx, "segments": segs, "segment_markers": marks}
    holes = _hole_points(vtx, segs, [p @ T.T for p in polys])
    if len(holes):
        inp["holes"] = holes
    opts = f"pq{min_angle:g}a{np.format_float_positional(_EQ_AREA * hy**2, trim='-')}Q"
    out = _triangulate(inp, opts)
    if goal_h < h:
        gpts = vy[np.isin(labels[seg[:, 0]], [names.index(g) for g in world.goals])]
        gtree = cKDTree(gpts) if len(gpts) else None
        for _ in range(3):
            c = out["vertices"][out["triangles"]].mean(axis=1)
            d, _ = gtree.query(c)
            size = np.minimum(hy, gy + 0.3 * d)
            out["triangle_max_area"] = _EQ_AREA * size**2
            area_t = _tri_area(out["vertices"], out["triangles"])
            if np.all(area_t <= out["triangle_max_area"] * 1.01):
                break
            out = _triangulate({k: out[k] for k in ("vertices", "triangles", "segments",
                                                      "segment_markers", "triangle_max_area")}
                                 | ({"holes": holes} if len(holes) else {}),
                                 f"rpq{min_angle:g}aQ")
    times["triangle"] = time.perf_counter() - t0
    if "triangles" not in out or len(out["triangles"]) == 0:
        raise MeshError("Triangle returned no triangles; check that the world has free space")

    t0 = time.perf_counter()
    p = out["vertices"] @ np.linalg.inv(T).T
    tri = out["triangles"]
    bseg = np.sort(out["segments"], axis=1)
    bmark = out["segment_markers"].reshape(-1) - 1
    # put boundary vertices that Triangle inserted on chords back on their curve
    bc = ecurve[bmark]
    for ci in np.unique(bc[bc >= 0]):
        nodes = np.unique(bseg[bc == ci])
        p[nodes] = curves[ci].project(p[nodes])
    # the projection moves boundary vertices off Triangle's Delaunay positions:
    # flip back to a (constrained) Delaunay mesh in the Σ-metric, so every edge
    # with an interior end keeps a non-positive P1 stiffness entry
    tri, n_flips = delaunay_flips(p @ T.T, tri)
    mesh = simplex_mesh(p, tri)
    fidx = facet_index(mesh, bseg)
    if np.any(fidx < 0):
        raise MeshError("internal: a boundary segment from Triangle is not a mesh facet")
    bnd = np.flatnonzero(np.bincount(mesh.t2f.ravel(), minlength=mesh.facets.shape[1]) == 1)
    if not np.all(np.isin(bnd, fidx)):
        raise MeshError(f"{np.sum(~np.isin(bnd, fidx))} boundary facets carry no part name")
    part = labels[bmark]
    boundaries = {name: np.unique(fidx[part == k]) for k, name in enumerate(names)
                  if np.any(part == k)}
    mesh = with_named_boundaries(mesh, boundaries)
    keep = bc >= 0
    times["facets"] = time.perf_counter() - t0
    stats = {"n_elements": mesh.nelements, "n_vertices": mesh.nvertices,
             "estimated_elements": est, "delaunay_flips": n_flips, "seconds": times}
    return WorldMesh(mesh, {n: world.part_class(n) for n in boundaries},
                     fidx[keep], bc[keep], curves, stats)


def _keys(nodes, n):
    """Integer key of each sorted row of ``nodes : (k, m)`` (lexicographic order)."""
    nodes = np.sort(nodes, axis=1).astype(np.int64)
    key = nodes[:, 0]
    for c in range(1, nodes.shape[1]):
        key = key * n + nodes[:, c]
    return key


def _prime_facets(mesh):
    """Set scikit-fem's cached ``facets``, ``t2f`` and ``f2t`` from one stable sort
    of integer facet keys.

    The same arrays as scikit-fem's ``build_entities`` / ``build_inverse`` (which
    sort with ``np.unique(axis=1)`` three times; 3.6 s → 0.4 s for 1.7M
    triangles): facets numbered in lexicographic order of their sorted vertices.
    """
    n, t = mesh.nvertices, mesh.t
    d = t.shape[0] - 1
    if float(n) ** d >= 2.0**62:
        return mesh  # keys would overflow: let scikit-fem build them
    nt, local = t.shape[1], mesh.elem.refdom.facets
    s = np.sort(np.hstack([t[ix] for ix in local]), axis=0).astype(np.int64)
    key = s[0]
    for c in range(1, d):
        key = key * n + s[c]
    order = np.argsort(key, kind="stable")
    sk = key[order]
    first = np.r_[True, sk[1:] != sk[:-1]]
    inv = np.empty(len(key), np.int64)
    inv[order] = np.cumsum(first) - 1
    st = np.flatnonzero(first)
    en = np.r_[st[1:], len(key)] - 1
    mesh._facets = np.ascontiguousarray(s[:, order[st]].astype(t.dtype))
    mesh._t2f = inv.reshape(len(local), nt)
    mesh._f2t = np.vstack([order[st] % nt,
                           np.where(st == en, -1, order[en] % nt)]).astype(np.int32)
    return mesh


def simplex_mesh(p, t):
    """A ``skfem.MeshTri`` / ``MeshTet`` from ``p : (n, d)``, ``t : (nc, d+1)``,
    with its facets built fast (see :func:`_prime_facets`)."""
    cls = skfem.MeshTri if p.shape[1] == 2 else skfem.MeshTet
    return _prime_facets(cls(np.ascontiguousarray(p.T), np.ascontiguousarray(t.T)))


def facet_index(mesh, nodes):
    """Index of the facet with vertices ``nodes : (k, d)`` of ``mesh``, or −1."""
    n = mesh.nvertices
    fkey = _keys(mesh.facets.T, n)  # sorted ascending by construction
    key = _keys(np.asarray(nodes), n)
    pos = np.minimum(np.searchsorted(fkey, key), len(fkey) - 1)
    return np.where(fkey[pos] == key, pos, -1)


def with_named_boundaries(mesh, boundaries):
    """``mesh.with_boundaries(boundaries)`` keeping the facets already built."""
    out = mesh.with_boundaries(boundaries)
    for a in ("_facets", "_t2f", "_f2t"):
        if hasattr(mesh, a):
            setattr(out, a, getattr(mesh, a))
    return out


def delaunay_flips(p, tri, max_rounds: int = 1000):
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


def _tri_area(p, t):
    a, b, c = p[t[:, 0]], p[t[:, 1]], p[t[:, 2]]
    return 0.5 * np.abs((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1])
                        - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def p2_mesh(wm: WorldMesh) -> skfem.MeshTri2:
    """Quadratic (isoparametric) mesh: edge midpoints on curved parts moved onto the curve."""
    M = skfem.MeshTri2.from_mesh(wm.mesh)
    doflocs = M.doflocs.copy()
    if len(wm.curve_facets):
        dofs = M.dofs.facet_dofs[0, wm.curve_facets]
        for ci in np.unique(wm.curve_index):
            sel = wm.curve_index == ci
            d = dofs[sel]
            doflocs[:, d] = wm.curves[ci].project(doflocs[:, d].T).T
    return replace(M, doflocs=doflocs)


def load_mesh(path) -> WorldMesh:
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
    boundaries = {}
    for i, data in lines:
        f = facet_index(mesh, remap[data])
        for tag in np.unique(phys[i]):
            name = id2name.get(int(tag), f"part{int(tag)}")
            sel = (phys[i] == tag) & (f >= 0)
            boundaries[name] = np.union1d(boundaries.get(name, []), f[sel]).astype(int)
    mesh = with_named_boundaries(mesh, boundaries)
    cls = {n: ("wall" if n == "wall" else "goal" if n.startswith("goal") else "obstacle")
           for n in boundaries}
    return WorldMesh(mesh, cls, stats={"n_elements": mesh.nelements,
                                       "n_vertices": mesh.nvertices})


def components_without_goal(wm: WorldMesh):
    """Connected pieces of the meshed free space whose boundary touches no goal.

    Returns
    -------
    list of dict
        One per such piece: ``n_cells``, ``point`` (a vertex inside it, ``(d,)``)
        and ``parts`` (the names on its boundary).
    """
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    m = wm.mesh
    t = m.t
    n = m.nvertices
    nc = t.shape[1]
    rows = np.repeat(np.arange(nc), t.shape[0])
    G = sp.csr_matrix((np.ones(t.size), (rows, t.T.ravel())), shape=(nc, n))
    ncomp, lab_v = connected_components(G.T @ G, directed=False)
    if ncomp == 1:
        return [] if any(wm.part_class.get(k) == "goal" for k in m.boundaries) else \
            [{"n_cells": nc, "point": m.p[:, 0], "parts": sorted(m.boundaries)}]
    has_goal = np.zeros(ncomp, bool)
    parts = [set() for _ in range(ncomp)]
    for name, f in m.boundaries.items():
        comps = np.unique(lab_v[m.facets[0, f]])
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


def outward_normals(mesh, facets):
    """Unit outward normals ``(k, d)`` of boundary ``facets : (k,)`` of a simplex mesh."""
    p = mesh.p.T
    F = p[mesh.facets[:, facets].T]  # (k, d, d)
    e = F[:, 1] - F[:, 0]
    n = np.c_[e[:, 1], -e[:, 0]] if p.shape[1] == 2 else np.cross(e, F[:, 2] - F[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    cell = mesh.f2t[0, facets]
    inward = p[mesh.t[:, cell].T].mean(axis=1) - F.mean(axis=1)
    return n * -np.sign(np.einsum("kd,kd->k", n, inward))[:, None]
