"""Body-fitted tetrahedral meshes of a 3D world's free space with named boundaries.

(A little over ~400 lines: the surface → TetGen → refine → snap pipeline reads as
one piece; the simplex helpers it uses are in :mod:`femnav._simplex`.)

Pipeline: every primitive of every part is realised by manifold3d (curved
facets of size ≈ h) and marked with ``as_original()``; the free space
``domain − obstacles − goals`` is one boolean, and each of its surface
triangles carries the original ID of the primitive it came from
(``MeshGL.run_original_id``; ``run_index`` counts ``tri_verts`` entries), so
its part is known exactly — no distance guessing. TetGen (the ``tetgen``
wheel, AGPL-3) then makes a quality constrained-Delaunay mesh (radius-edge
ratio ≤ 2, dihedral angles ≥ 10°, volume ≤ that of the regular tetrahedron
of edge h) and hands the facet markers back on every refined boundary face.
``refine=k`` meshes at 2^k·h with TetGen and splits every tet into 8, k times
(:mod:`._split`); the mesher's points on curved facets and every split's new
boundary midpoints are projected onto the exact curved surfaces (:mod:`._snap`).
The default ``refine="auto"`` takes k = 1 from :data:`AUTO_REFINE_TETS` and k = 2
from :data:`AUTO_REFINE2_TETS` estimated tetrahedra on. Measured on the exact shell
of ``tests/test_3d.py`` at h = 0.1 / 0.07 / 0.05 (60k–500k tets), L2 error of Ψ
(Laplace): k = 0: 2.0e-3 / 9.5e-4 / –; k = 1: 2.3e-3 / 9.9e-4 / 5.0e-4;
k = 2: 4.1e-3 / 2.3e-3 / 1.1e-3 (max error 0.95–3.1× k = 1's). Before the
projection of the mesher's own points k = 1 gave 5.9e-3 / 2.3e-3 / 1.2e-3. TetGen
makes 16–45k tets/s here (the 1e6-vertex room: 805k tets in 17 s at 2h, 104k in
1.2 s at 4h).
Closed cavities (obstacles or goals that do not touch the wall) get one hole
point each, found by casting a ray from a cavity face into the cavity.

For an anisotropic Σ the mesh is made in ``y = T x`` with ``T = (Σ/s)^{-1/2}``
(``s = det(Σ)^{1/3}``), where Σ is isotropic, and mapped back: a mesh that is
Delaunay in the Σ⁻¹ metric has fewer positive off-diagonals in the P1 matrix
of ``Tr(Σ∇²)``. Unlike 2D, 3D Delaunay does not make that matrix an M-matrix:
about a quarter of its off-diagonals are positive on TetGen meshes.

Over 400 lines: one pipeline (free surface → TetGen → 8-way refinement → snapping
onto curved surfaces) whose steps share the facet bookkeeping; the budget and the
quality limits are in :mod:`femnav.mesh._budget`.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import manifold3d as m3d
import numpy as np
from numpy.typing import ArrayLike
import skfem
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from .._simplex import facet_normals, orient, renumber
from .._validate import count, positive_number, real, spd
from ..errors import MeshError, MeshOptionError
from ..geometry import World3D
from ._backends import DEFAULT_MESHER_3D, NAMES, check_mesher, tetgen_backend
from ._budget import tetgen_quality as _quality
from ._snap import drop_boundary_caps, snap_vertices
from ._split import red_refine
from ._valid import check_valid
from ._worldmesh import (
    DEFAULT_MAX_ELEMENTS,
    WorldMesh,
    _keys,
    mesh_entities,
    simplex_mesh,
    with_named_boundaries,
)

__all__ = ["mesh_world3d", "p2_mesh3d", "TETS_PER_VOLUME", "AUTO_REFINE_TETS", "AUTO_REFINE2_TETS"]

TETS_PER_VOLUME = 1.9  # measured: TetGen tets per regular-tet volume of edge h
AUTO_REFINE_TETS = 1_000_000  # refine="auto": TetGen at 2h and one 8× split from here
AUTO_REFINE2_TETS = 4_000_000  # ... and at 4h with two splits from here
_REG_TET = 1.0 / (6.0 * math.sqrt(2.0))  # volume of the regular tetrahedron of unit edge


def _metric(sigma):
    """``T = (Σ/s)^{-1/2}`` with ``det T = 1`` (identity for isotropic or None)."""
    if sigma is None:
        return np.eye(3)
    w, Q = np.linalg.eigh(spd("sigma", sigma, 3, error=MeshOptionError))
    w = w / np.cbrt(w.prod())
    return Q @ np.diag(w ** -0.5) @ Q.T


def _free_surface(world, h, goal_h):
    """Free-space Manifold, its surface ``V, F``, leaf index per triangle, leaf info."""
    leaves, part_of, surf_of = {}, {}, {}
    names = world.part_names
    parts = [("wall", world.domain, h)] + [(n, s, h) for n, s in world.obstacles.items()] \
        + [(n, s, goal_h) for n, s in world.goals.items()]
    mans = []
    for name, solid, hh in parts:
        before = set(leaves)
        man = solid.manifold(hh, leaves)
        if world.part_class(name) == "goal" and goal_h < h:
            man = man.refine_to_length(goal_h)
        mans.append(man)
        for oid in set(leaves) - before:
            part_of[oid] = names.index(name)
    free = m3d.Manifold.batch_boolean(mans, m3d.OpType.Subtract)
    if free.status() != m3d.Error.NoError:
        raise MeshError(f"the boolean domain − obstacles − goals failed: {free.status().name}")
    g = free.to_mesh64()
    V = np.asarray(g.vert_properties, dtype=float)[:, :3]
    F = np.asarray(g.tri_verts, dtype=np.int64)
    if len(F) == 0:
        raise MeshError("the free space is empty; nothing to mesh")
    run = np.asarray(g.run_index, dtype=np.int64) // 3
    ids = np.asarray(g.run_original_id, dtype=np.int64)
    tri_id = np.repeat(ids, np.diff(run))
    unknown = set(np.unique(tri_id).tolist()) - set(part_of)
    if unknown:
        raise MeshError(f"internal: surface triangles with unknown original IDs {unknown}")
    order = sorted(part_of)
    leaf_index = {oid: k for k, oid in enumerate(order)}
    leaf = np.array([leaf_index[i] for i in tri_id.tolist()], dtype=np.int64)
    for oid in order:
        surf_of[leaf_index[oid]] = leaves[oid]
    leaf_part = np.array([part_of[oid] for oid in order])
    return free, V, F, leaf, leaf_part, [surf_of[k] for k in range(len(order))]


def _check_slivers(world, V, F, part):
    """Raise a clear :class:`MeshError` on free-space edges ≪ the world size
    (near-coincident faces of two parts leave gaps or slivers TetGen cannot mesh)."""
    L = np.linalg.norm(V[F] - V[np.roll(F, 1, axis=1)], axis=2).min(axis=1)
    tiny = L < 1e-6 * world.scale
    if np.any(tiny):
        names = sorted({world.part_names[k] for k in np.unique(part[tiny])})
        raise MeshError(f"the free-space surface has {tiny.sum()} triangles with edges as short "
                        f"as {L.min():.2g} on parts {names}: faces that nearly (not exactly) "
                        "coincide leave slivers; make them overlap or meet exactly")


def _ray_first_hit(o, d, tri):
    """Smallest ``t > 0`` with ``o + t d`` on a triangle of ``tri : (m, 3, 3)`` (inf if none)."""
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    p = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, p)
    ok = np.abs(det) > 1e-300
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = o - tri[:, 0]
    u = np.einsum("ij,ij->i", s, p) * inv
    q = np.cross(s, e1)
    v = (q @ d) * inv
    t = np.einsum("ij,ij->i", e2, q) * inv
    hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-9 * np.linalg.norm(e1, axis=1))
    return t[hit].min() if hit.any() else np.inf


def _hole_points(V, F):
    """One point inside every closed cavity of the surface ``V, F`` (outward oriented)."""
    n = len(V)
    adj = coo_matrix((np.ones(2 * len(F)), (np.r_[F[:, 0], F[:, 1]], np.r_[F[:, 1], F[:, 2]])),
                     shape=(n, n))
    _, comp = connected_components(adj, directed=False)
    tc = comp[F[:, 0]]
    tri = V[F]
    cr = facet_normals(V, F, unit=False)
    vol6 = np.einsum("ij,ij->i", tri[:, 0], cr)  # 6 × signed volume of (origin, face)
    shell_vol = np.bincount(tc, vol6)
    holes = []
    for s in np.flatnonzero(shell_vol < 0):
        sel = np.flatnonzero(tc == s)
        k = sel[np.argmax(np.linalg.norm(cr[sel], axis=1))]
        nrm = cr[k] / np.linalg.norm(cr[k])
        c = tri[k].mean(axis=0)
        t = _ray_first_hit(c, nrm, np.delete(tri, k, axis=0))
        if np.isfinite(t):
            holes.append(c + 0.5 * t * nrm)
    return np.array(holes).reshape(-1, 3)


def _match_facets(ent, faces):
    """Index in ``faces : (k, 3)`` of every boundary facet of a mesh with facets
    ``ent = (facets, t2f, f2t)`` (−1 if none)."""
    bf = np.flatnonzero(ent[2][1] == -1)
    fv = np.sort(ent[0][:, bf].T, axis=1)
    fs = np.sort(faces, axis=1)
    uniq = np.unique(fv)
    nb = np.int64(len(uniq) + 1)

    def key(a):
        i = np.searchsorted(uniq, a)
        i = np.where(uniq[np.minimum(i, len(uniq) - 1)] == a, i, len(uniq))
        return (i[:, 0] * nb + i[:, 1]) * nb + i[:, 2]

    kb, kf = key(fv), key(fs)
    order = np.argsort(kf)
    pos = np.minimum(np.searchsorted(kf[order], kb), len(kf) - 1)
    found = kf[order][pos] == kb
    return bf, np.where(found, order[pos], -1)


def mesh_world3d(world: World3D, h: float, *, goal_h: float | None = None,
                 sigma: ArrayLike | None = None,
                 refine: int | str = "auto", min_ratio: float = 2.0, min_dihedral: float = 10.0,
                 max_elements: int = DEFAULT_MAX_ELEMENTS,
                 mesher: str = DEFAULT_MESHER_3D) -> WorldMesh:
    """Mesh the free space of a :class:`~femnav.geometry.World3D` with quality tets.

    Parameters
    ----------
    world : World3D
    h : float
        Target edge length: tet volumes ≤ that of the regular tet of edge h
        (in the Σ-metric); curved surfaces get facets of about h.
    goal_h : float, optional
        Finer surface size on the goals; TetGen grades the mesh away from them.
    sigma : float or (3, 3) float, optional
        Constant SPD diffusion; when anisotropic the mesh is made in the
        coordinates where Σ is isotropic.
    refine : int or "auto"
        TetGen meshes at size ``h·2^refine``, then each tet is split into 8
        that many times (new boundary vertices projected onto the exact
        curved surfaces). Much faster than TetGen for large meshes; the
        tets stay within a few similarity classes of TetGen's (no longer
        Delaunay), and the error at the same h is larger (see the module
        notes); surfaces without an exact form (STL parts, Minkowski offsets)
        keep facets of size ``h·2^refine``. ``"auto"``: 1 where TetGen at h
        would make more than :data:`AUTO_REFINE_TETS` tetrahedra, 2 above
        :data:`AUTO_REFINE2_TETS`, else 0.
    min_ratio, min_dihedral : float
        TetGen quality bounds (radius-edge ratio ≥ 1.1, dihedral angle in
        [0, 18] degrees: TetGen may not terminate beyond).
    max_elements : int
        Budget; the tet count is estimated first (volume / h³; features much
        smaller than h add more) and :class:`MeshError` raised above it. TetGen
        itself is bounded too: at most ``budget/3`` Steiner points (``-S``), and a
        :class:`MeshError` when it uses them all or returns more tetrahedra
        (gmsh: checked on its result).
    mesher : {"tetgen", "gmsh"}
        The backend that fills the marked free-space surface with tetrahedra
        (:mod:`._backends`): ``"tetgen"`` (AGPL-3.0) or ``"gmsh"``
        (GPL-2.0-or-later, ``pip install gmsh``; keeps the surface triangles,
        Delaunay volume mesh of size h; ``min_ratio``/``min_dihedral`` are
        TetGen's and not used). The surface, budget, refinement, snapping and
        part names are the same code for both.

    Returns
    -------
    WorldMesh
        ``.mesh`` a :class:`skfem.MeshTet` with ``boundaries[name]`` for each
        part; ``curve_facets``/``curve_index``/``curves``: the boundary
        facets of primitives with an exact :class:`~femnav.geometry.Surface`
        (used by :func:`p2_mesh3d`).

    Raises
    ------
    MeshError
        Bad ``h``, budget exceeded, a mesher failure, an unknown mesher or one
        whose package is not installed.
    """
    backend = tetgen_backend
    if check_mesher(mesher, 3) == "gmsh":
        from ._gmsh import gmsh_backend_3d as backend
    h = positive_number("h", real("h", h, MeshOptionError), MeshOptionError)
    if goal_h is not None:
        goal_h = positive_number("goal_h", real("goal_h", goal_h, MeshOptionError), MeshOptionError)
    auto = isinstance(refine, str) and refine == "auto"
    refine = 0 if auto else count("refine", refine, 0, MeshOptionError)
    max_elements = count("max_elements", max_elements, 1, MeshOptionError)
    min_ratio, min_dihedral = _quality(min_ratio, min_dihedral)
    goal_h = min(goal_h or h, h)
    times = {}
    t0 = time.perf_counter()
    T = _metric(sigma)
    smin = np.linalg.svd(T, compute_uv=False)[-1]

    def surface(refine):
        H, GH = h * 2 ** refine, goal_h * 2 ** refine
        free, V, F, leaf, leaf_part, leaf_surf = _free_surface(world, H, GH)
        vmax = _REG_TET * (H * smin) ** 3
        est = TETS_PER_VOLUME * free.volume() / vmax  # det T = 1
        if GH < H:
            goal_leaves = np.flatnonzero(np.isin(leaf_part, [world.part_names.index(g)
                                                             for g in world.goals]))
            est += 4.0 * np.isin(leaf, goal_leaves).sum() * (1 + math.log2(H / GH))
        return H, free, V, F, leaf, leaf_part, leaf_surf, vmax, est * 8 ** refine

    H, free, V, F, leaf, leaf_part, leaf_surf, vmax, est = surface(refine)
    if auto and est > AUTO_REFINE_TETS:
        refine = 1 if est <= AUTO_REFINE2_TETS else 2
        H, free, V, F, leaf, leaf_part, leaf_surf, vmax, est = surface(refine)
    if est > max_elements:
        raise MeshOptionError(f"h={h:g} would give about {est:.3g} tetrahedra, more than "
                        f"max_elements={max_elements}; use a larger h or raise max_elements")
    _check_slivers(world, V, F, leaf_part[leaf])
    holes = _hole_points(V, F)
    times["surface"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    budget = max(max_elements // 8 ** refine, 1)  # tets of the TetGen stage
    cap = max(budget // 3, 64)  # Steiner points: a quality mesh has ~5-6 tets per vertex
    node, elem, faces, fleaf = backend(V @ T.T, F, leaf, holes @ T.T, vmax=vmax, size=H * smin,
                                       min_ratio=min_ratio, min_dihedral=min_dihedral, cap=cap)
    times[mesher] = time.perf_counter() - t0
    if len(elem) == 0:
        raise MeshError(f"{NAMES[mesher]} returned no tetrahedra; check that the world has "
                        "free space")
    n_tetgen = len(elem)
    if len(node) - len(V) >= cap or n_tetgen > budget:
        raise MeshOptionError(f"h={h:g} needs more than max_elements={max_elements} tetrahedra "
                        f"({NAMES[mesher]} stopped at {n_tetgen} tetrahedra, {len(node) - len(V)} added "
                        "points): the world has features much smaller than h (thin gaps, "
                        "small parts, fine surfaces) or the quality bounds are too strict; use "
                        "a larger h, min_ratio nearer 2, a smaller min_dihedral, or raise "
                        "max_elements")
    p = np.asarray(node, float) @ np.linalg.inv(T).T
    t, det = orient(p, np.asarray(elem, dtype=np.int64)[:, :4].copy())
    if abs(det.sum() / 6 - free.volume()) > 1e-4 * free.volume():  # TetGen merges facets
        # closer than 0.1° to coplanar (same part), which moves the surface very slightly
        raise MeshError(f"internal: the tetrahedra fill volume {det.sum() / 6:.6g} but the "
                        f"free space has {free.volume():.6g} (a cavity was meshed or lost)")
    # vertices in a space-filling-curve order, cells by their first vertex (TetGen's
    # insertion order scatters neighbours; see locality_order), after each split too
    # (it appends the midpoints)
    t0 = time.perf_counter()
    p, t, faces = renumber(p, t, faces)
    times["renumber"] = time.perf_counter() - t0
    # the mesher's own points on curved facets lie on the chords (see ._snap): onto
    # the surface with them, caps removed first, as the midpoints of every split below
    t0 = time.perf_counter()
    t, faces, fleaf, n_caps = drop_boundary_caps(p, t, faces, fleaf, leaf_surf)
    p = snap_vertices(p, t, faces, fleaf, leaf_surf, 0)
    times["snap"] = time.perf_counter() - t0
    if refine:
        times["refine"] = 0.0
        for _ in range(refine):
            t0 = time.perf_counter()
            nold = len(p)
            p, t, faces, fleaf = red_refine(p, t, faces, fleaf)
            t, _ = orient(p, t)
            p = snap_vertices(p, t, faces, fleaf, leaf_surf, nold)
            t1 = time.perf_counter()
            p, t, faces = renumber(p, t, faces)
            times["refine"] += t1 - t0
            times["renumber"] += time.perf_counter() - t1

    t0 = time.perf_counter()
    mesh = simplex_mesh(p, t)
    ent = mesh_entities(mesh)
    check_valid(mesh.p.T, mesh.t.T, f"the {mesher} mesh after projection and refinement",
                entities=ent)
    bf, idx = _match_facets(ent, faces)
    bleaf = np.where(idx >= 0, fleaf[np.maximum(idx, 0)], -1)
    if np.any(bleaf < 0):
        raise MeshError(f"{np.sum(bleaf < 0)} of {len(bf)} boundary facets carry no part name")
    part = leaf_part[bleaf]
    boundaries = {name: bf[part == k] for k, name in enumerate(world.part_names)
                  if np.any(part == k)}
    mesh = with_named_boundaries(mesh, boundaries)
    ci = np.cumsum([s is not None for s in leaf_surf]) - 1
    on_surf = np.array([s is not None for s in leaf_surf])[bleaf]
    curves = tuple(s for s in leaf_surf if s is not None)
    times["facets"] = time.perf_counter() - t0
    stats = {"n_elements": int(mesh.nelements), "n_vertices": int(mesh.nvertices),
             "n_tetgen": n_tetgen, "estimated_elements": float(est),
             "n_surface_triangles": len(F), "n_holes": len(holes), "n_caps": n_caps,
             "seconds": times,
             "mesher": mesher, "refine": refine}
    return WorldMesh(mesh, {n: world.part_class(n) for n in boundaries},
                     bf[on_surf], ci[bleaf[on_surf]], curves, stats, entities=ent)


def p2_mesh3d(wm: WorldMesh) -> skfem.MeshTet2:
    """Quadratic (isoparametric) tet mesh with boundary nodes on the exact surfaces.

    A P2 node (vertex or edge midpoint) is projected onto a curved
    :class:`~femnav.geometry.Surface` when all its boundary facets belong
    to that surface's primitive and one of them is on its curved part
    (a cylinder's rim moves radially and stays in the cap plane); nodes
    shared with other parts stay put, so flat faces stay flat.

    Parameters
    ----------
    wm : WorldMesh
        From :func:`mesh_world3d`.

    Returns
    -------
    skfem.MeshTet2
        Same elements, facet numbering and named boundaries as ``wm.mesh``.
    """
    m = wm.mesh
    M = skfem.MeshTet2.from_mesh(m)
    doflocs = M.doflocs.copy()
    if len(wm.curve_facets):
        facets = wm.facets
        bf = wm.boundary_facets()
        owner = np.full(facets.shape[1], -1)
        owner[bf] = len(wm.curves)  # other boundary: a pseudo-surface
        owner[wm.curve_facets] = wm.curve_index
        curved = np.zeros(facets.shape[1], bool)
        for k, s in enumerate(wm.curves):
            f = wm.curve_facets[wm.curve_index == k]
            curved[f] = s.curved(facet_normals(m.p.T, facets[:, f].T))
        # the 3 edges of each boundary facet, as indices into skfem's (sorted) mesh.edges
        fb = facets[:, bf]
        pairs = np.concatenate([fb[[0, 1]], fb[[1, 2]], fb[[0, 2]]], axis=1).T
        ekey = _keys(m.edges, m.nvertices, sorted_columns=True)
        edge_id = np.searchsorted(ekey, _keys(pairs, m.nvertices))
        dof_f = np.concatenate([fb.ravel(), M.dofs.edge_dofs[0][edge_id]])
        fac = np.tile(bf, 6)
        n = M.doflocs.shape[1]
        lo, hi, anyc = np.full(n, np.iinfo(np.int64).max), np.full(n, -2), np.zeros(n, bool)
        np.minimum.at(lo, dof_f, owner[fac])
        np.maximum.at(hi, dof_f, owner[fac])
        anyc[dof_f[curved[fac]]] = True
        for k, s in enumerate(wm.curves):
            d = np.flatnonzero((lo == k) & (hi == k) & anyc)
            doflocs[:, d] = s.project(doflocs[:, d].T).T
    M = replace(M, doflocs=doflocs)
    return M.with_boundaries(dict(m.boundaries)) if m.boundaries else M
