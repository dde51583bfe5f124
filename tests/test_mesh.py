"""Boundary tagging, mesh quality and reading tagged meshes from files."""

from pathlib import Path

import numpy as np
import pytest
from exact import annulus_log_psi

import femnav as fn

MESHES = Path(__file__).resolve().parents[1] / "meshes"


def rect_distance(x, lo, hi):
    """Distance of points x (N, 2) to the boundary of the rectangle [lo, hi]."""
    lo, hi = np.asarray(lo), np.asarray(hi)
    inside = np.all((x >= lo) & (x <= hi), axis=1)
    d_in = np.min(np.c_[x - lo, hi - x], axis=1)
    d_out = np.linalg.norm(np.maximum(np.maximum(lo - x, x - hi), 0), axis=1)
    return np.where(inside, d_in, d_out)


def test_demo_world_tags():
    world = fn.corridor_world(1.5)
    wm = fn.mesh_world(world, 0.2)
    m = wm.mesh
    named = np.concatenate(list(m.boundaries.values()))
    assert np.array_equal(np.sort(named), np.sort(m.boundary_facets()))
    assert len(np.unique(named)) == len(named)  # each facet has exactly one name
    assert set(m.boundaries) == {"wall", "west", "east", "dock"}
    mid = lambda f: m.p[:, m.facets[:, f]].mean(axis=1).T  # noqa: E731
    ends = lambda f: m.p[:, m.facets[:, f]].transpose(1, 2, 0).reshape(-1, 2)  # noqa: E731
    assert np.max(rect_distance(ends(m.boundaries["west"]), (3, 4), (6.5, 6))) < 1e-9
    # the east obstacle is clipped by the wall: its facets lie on its three inner sides
    east = ends(m.boundaries["east"])
    assert np.max(rect_distance(east, (8, 4), (10, 6))) < 1e-9
    assert np.all(east[:, 0] < 10 - 1e-9) or np.all(mid(m.boundaries["east"])[:, 0] < 10)
    r = np.linalg.norm(ends(m.boundaries["dock"]) - (9, 9), axis=1)
    assert np.max(np.abs(r - 0.5)) < 1e-9
    wall = mid(m.boundaries["wall"])
    assert np.max(rect_distance(wall, (0, 0), (10, 10))) < 1e-9
    # the wall does not run along the part of x = 10 covered by the east obstacle
    assert not np.any((np.abs(wall[:, 0] - 10) < 1e-9) & (wall[:, 1] > 4) & (wall[:, 1] < 6))


def test_size_and_quality():
    wm = fn.mesh_world(fn.corridor_world(1.5), 0.25)
    m = wm.mesh
    e = m.p[:, m.facets]
    L = np.linalg.norm(e[:, 0] - e[:, 1], axis=0)
    assert L.max() < 0.25 * 1.6
    # minimum angle ≥ 30° (Triangle's q30), allowing for the curve snapping
    p = m.p.T[m.t.T]
    ang = []
    for i in range(3):
        a, b = p[:, (i + 1) % 3] - p[:, i], p[:, (i + 2) % 3] - p[:, i]
        ang.append(np.degrees(np.arccos(np.sum(a * b, 1) / np.linalg.norm(a, axis=1)
                                        / np.linalg.norm(b, axis=1))))
    assert np.min(ang) > 28


def test_goal_refinement():
    world = fn.corridor_world(1.5)
    coarse = fn.mesh_world(world, 0.4)
    fine = fn.mesh_world(world, 0.4, goal_h=0.05)
    f = fine.mesh
    L = np.linalg.norm(np.diff(f.p[:, f.facets[:, f.boundaries["dock"]]], axis=1)[:, 0], axis=0)
    assert L.max() < 0.05 * 1.5
    assert fine.mesh.nelements < 4 * coarse.mesh.nelements


def test_anisotropic_mesh_is_delaunay_in_sigma_metric():
    """Meshing in y = Σ^{-1/2} x makes the P1 matrix of Tr(Σ∇²) an M-matrix."""
    import skfem
    from skfem import BilinearForm, asm

    S = np.array([[10.0, 0.0], [0.0, 1.0]])
    world = fn.World(fn.box((0, 0), (4, 4)), obstacles={"o": fn.disc((2, 2), 0.7)},
                     goals={"g": fn.disc((3.4, 3.4), 0.3)})
    wm = fn.mesh_world(world, 0.2, sigma=S)

    @BilinearForm
    def a(u, v, w):
        return S[0, 0] * u.grad[0] * v.grad[0] + S[1, 1] * u.grad[1] * v.grad[1]

    A = asm(a, skfem.CellBasis(wm.mesh, skfem.ElementTriP1())).tocoo()
    inner = np.setdiff1d(np.arange(wm.mesh.nvertices), wm.mesh.boundary_nodes())
    keep = np.isin(A.row, inner) & np.isin(A.col, inner) & (A.row != A.col)
    assert A.data[keep].max() <= 1e-10 * np.abs(A.data).max()
    # same world meshed isotropically has positive off-diagonals for this Σ
    wm0 = fn.mesh_world(world, 0.2)
    A0 = asm(a, skfem.CellBasis(wm0.mesh, skfem.ElementTriP1())).tocoo()
    assert A0.data[A0.row != A0.col].max() > 0


def test_budget_error_before_meshing():
    with pytest.raises(fn.MeshError, match="max_elements"):
        fn.mesh_world(fn.corridor_world(1.5), 0.001, max_elements=100_000)


def test_load_sample_mesh_and_solve():
    wm = fn.load_mesh(MESHES / "annulus.msh")
    assert set(wm.mesh.boundaries) == {"goal", "wall"}
    named = np.concatenate(list(wm.mesh.boundaries.values()))
    assert np.array_equal(np.sort(named), np.sort(wm.mesh.boundary_facets()))
    r = np.linalg.norm(wm.mesh.p[:, wm.mesh.facets[:, wm.mesh.boundaries["goal"]]], axis=0)
    assert np.allclose(r, 0.5)
    world = fn.World(fn.disc((0, 0), 2.0), goals={"goal": fn.disc((0, 0), 0.5)})
    problem = fn.NavigationProblem(world, sigma=1.0, lam=1.0, costs={"goal": 0, "wall": 2})
    field = fn.solve(problem, mesh=wm)
    x = np.array([[1.0, 0.0], [0.0, -1.5]])
    exact = -annulus_log_psi(np.linalg.norm(x, axis=1), 0.5, 2.0, 0, 2, 1.0, 0)
    assert np.allclose(field.value(x), exact, atol=0.03)


def test_load_mesh_errors(tmp_path):
    with pytest.raises(fn.MeshError, match="cannot read"):
        fn.load_mesh(tmp_path / "missing.msh")
    bad = tmp_path / "bad.msh"
    bad.write_text("$MeshFormat\nnot a mesh\n")
    with pytest.raises(fn.MeshError):
        fn.load_mesh(bad)


@pytest.mark.parametrize("kind", ["tri", "tet"])
def test_fast_facets_match_scikit_fem(kind):
    """femnav's facets, t2f and f2t are scikit-fem's own arrays, only built faster, and
    kept beside the mesh: nothing is written into the scikit-fem mesh."""
    import skfem

    from femnav.mesh import WorldMesh, mesh_entities, simplex_mesh, with_named_boundaries

    m0 = skfem.MeshTri.init_circle(5) if kind == "tri" else skfem.MeshTet().refined(3)
    m = simplex_mesh(m0.p.T, m0.t.T)
    before = set(vars(m))
    wm = WorldMesh(m, {}, entities=mesh_entities(m))
    ref = type(m0)(m0.p, m0.t)
    for a in ("facets", "t2f", "f2t"):
        assert np.array_equal(getattr(wm, a), getattr(ref, a)), a
    assert set(vars(m)) == before  # no cached skfem attribute was set
    assert np.array_equal(wm.boundary_facets(), ref.boundary_facets())
    named = with_named_boundaries(m, {"all": wm.boundary_facets()})
    assert np.array_equal(named.boundaries["all"], ref.boundary_facets())
    assert np.array_equal(WorldMesh(named, {}).facets, ref.facets)  # built on first use


def test_p2_mesh_keeps_named_boundaries_and_puts_midpoints_on_curves():
    """The 2D P2 mesh keeps every part name with the same facets (as the 3D one
    does); its nodes are scikit-fem's P2 nodes, with midpoints of curved boundary
    edges on the exact curve."""
    import skfem

    from femnav.mesh import p2_mesh

    wm = fn.mesh_world(fn.corridor_world(1.5), 0.5)
    M = p2_mesh(wm)
    assert set(M.boundaries) == set(wm.mesh.boundaries) == set(fn.corridor_world().part_names)
    for name, f in wm.mesh.boundaries.items():
        assert np.array_equal(M.boundaries[name], f), name
    ref = skfem.MeshTri2.from_mesh(wm.mesh)
    assert np.array_equal(M.t, ref.t)
    moved = wm.mesh.nvertices + wm.curve_facets
    keep = np.setdiff1d(np.arange(ref.doflocs.shape[1]), moved)
    np.testing.assert_allclose(M.doflocs[:, keep], ref.doflocs[:, keep], rtol=0, atol=1e-12)
    dock = fn.corridor_world().goals["dock"].curves()[0]
    on_dock = moved[np.array([wm.curves[k] == dock for k in wm.curve_index])]
    assert on_dock.size and dock.residual(M.doflocs[:, on_dock].T).max() < 1e-12
    # the isoparametric boundary is far closer to the circle than the chords are
    fb = skfem.FacetBasis(M, skfem.ElementTriP2(), facets=M.boundaries["dock"])
    length = skfem.Functional(lambda w: 1.0 + 0 * w.x[0]).assemble(fb)
    e = wm.mesh.p[:, wm.facets[:, wm.mesh.boundaries["dock"]]]
    chords = np.linalg.norm(e[:, 1] - e[:, 0], axis=0).sum()
    assert abs(length - np.pi) < 0.1 * abs(chords - np.pi)


# -- issue 17: the mesh budget is a budget ---------------------------------------
@pytest.mark.parametrize("gap", [1e-5, 1e-8])
def test_gap_far_below_h_is_closed_in_bounded_time(gap):
    """A slit between two obstacles far thinner than h is removed before meshing:
    the mesh has the size of the world without the slit (not 262,963 triangles)."""
    import time
    box, goal = fn.box((0, 0), (4, 4)), {"g": fn.disc((3.5, 3.5), 0.3)}
    slit = fn.World(box, obstacles={"a": fn.rectangle((1, 0.5), (2, 3)),
                                    "b": fn.rectangle((2 + gap, 0.5), (3, 3))}, goals=goal)
    merged = fn.World(box, obstacles={"ab": fn.rectangle((1, 0.5), (3, 3))}, goals=goal)
    t0 = time.perf_counter()
    wm = fn.mesh_world(slit, 0.3, max_elements=20_000)
    assert time.perf_counter() - t0 < 20
    ref = fn.mesh_world(merged, 0.3).mesh.nelements
    assert wm.stats["outline_cleaned"]
    assert abs(wm.mesh.nelements - ref) <= 0.2 * ref


def test_budget_holds_for_a_narrow_channel():
    """A real 1e-3 channel needs ~10× the area estimate: Triangle's Steiner cap
    stops it and the promise max_elements holds (MeshError, never a bigger mesh)."""
    box, goal = fn.box((0, 0), (4, 4)), {"g": fn.disc((3.5, 3.5), 0.3)}
    w = fn.World(box, obstacles={"a": fn.rectangle((1, 0.5), (2, 3)),
                                 "b": fn.rectangle((2.001, 0.5), (3, 3))}, goals=goal)
    for budget in (500, 2000, 4000):
        try:
            wm = fn.mesh_world(w, 0.3, max_elements=budget)
        except fn.MeshError as exc:
            assert "max_elements" in str(exc)
        else:
            assert wm.mesh.nelements <= budget
    assert fn.mesh_world(w, 0.3, max_elements=50_000).mesh.nelements > 4000


def test_size_field_refines_where_asked_and_keeps_names_and_the_m_matrix():
    """mesh_world(size=...): smaller triangles where the size function asks for them."""
    import femnav as fn
    from femnav.mesh import mesh_world

    world = fn.World(fn.box((0, 0), (4, 2)), obstacles={"o": fn.disc((3, 1), 0.4)},
                     goals={"g": fn.disc((0.5, 1), 0.2)})
    fine = lambda x: np.where(x[:, 0] < 2, 0.05, 1.0)  # noqa: E731
    wm = mesh_world(world, 0.2, size=fine, sigma=np.diag([1.0, 0.3]))
    p, t = wm.mesh.p.T, wm.mesh.t.T
    c = p[t].mean(axis=1)
    edge = np.max(np.linalg.norm(p[t][:, [0, 1, 2]] - p[t][:, [1, 2, 0]], axis=2), axis=1)
    left, right = c[:, 0] < 1.8, c[:, 0] > 2.2
    assert np.median(edge[left]) < 0.4 * np.median(edge[right])
    assert set(wm.mesh.boundaries) == {"o", "g", "wall"}
    problem = fn.NavigationProblem(world, sigma=np.diag([1.0, 0.3]))
    field = fn.solve(problem, mesh=wm)
    assert field.info["m_matrix"] is True
    with pytest.raises(fn.MeshError, match="size"):
        mesh_world(world, 0.2, size=0.1)
    with pytest.raises(fn.MeshError, match="size"):
        mesh_world(world, 0.2, size=lambda x: -np.ones(len(x)))


def test_components_without_goal_counts_pieces_through_shared_vertices():
    """Pieces are vertex-connected sets of cells: a pocket sealed off from the goal is
    reported (its size and parts), two pieces touching at one vertex are one."""
    import skfem

    from femnav.mesh import WorldMesh, components_without_goal

    # three unit squares, two triangles each: A = [0,1]², B = [1,2]×[1,2] touching A at
    # (1, 1) only, C = [3,4]×[0,1] apart
    sq = lambda x, y: [[x, y], [x + 1, y], [x + 1, y + 1], [x, y + 1]]  # noqa: E731
    p = np.array(sq(0, 0) + sq(1, 1)[1:] + sq(3, 0), float)  # B reuses A's (1, 1)
    t = np.array([[0, 1, 2], [0, 2, 3], [2, 4, 5], [2, 5, 6], [7, 8, 9], [7, 9, 10]])
    m = skfem.MeshTri(p.T, t.T)
    f = m.facets
    on = lambda x: np.flatnonzero(np.all(np.isin(f, x), axis=0) & (m.f2t[1] == -1))  # noqa: E731
    m = m.with_boundaries({"goal": on([0, 1]), "wall": np.setdiff1d(m.boundary_facets(),
                                                                     on([0, 1]))})
    wm = WorldMesh(m, {"goal": "goal", "wall": "wall"})
    pieces = components_without_goal(wm)
    assert len(pieces) == 1 and pieces[0]["n_cells"] == 2 and pieces[0]["parts"] == ["wall"]
    assert pieces[0]["point"][0] > 3


def test_is_delaunay_sees_a_wrong_diagonal():
    """A thin rhombus split along its long diagonal is not Delaunay; along the short one it is."""
    import skfem

    from femnav.mesh import mesh_entities
    from femnav.mesh._triangle import is_delaunay

    p = np.array([[0.0, 0.0], [1.0, -0.2], [2.0, 0.0], [1.0, 0.2]])
    for t, want in (([[0, 1, 2], [0, 2, 3]], False), ([[0, 1, 3], [1, 2, 3]], True)):
        m = skfem.MeshTri(p.T, np.array(t).T)
        assert is_delaunay(p, m.t, mesh_entities(m)) is want


def test_local_flips_give_the_delaunay_triangulation():
    """A few non-Delaunay edges in a large mesh are flipped in a patch around them; the
    result is the Delaunay triangulation (unique for points in general position)."""
    from scipy.spatial import Delaunay

    import skfem

    from femnav.mesh import mesh_entities
    from femnav.mesh._triangle import _flip_near, is_delaunay, not_delaunay

    def ccw(tri):
        return np.cross(np.c_[p[tri[..., 1]] - p[tri[..., 0]], np.zeros(tri.shape[:-1])[..., None]],
                        np.c_[p[tri[..., 2]] - p[tri[..., 0]], np.zeros(tri.shape[:-1])[..., None]]
                        )[..., 2] > 0

    rng = np.random.default_rng(5)
    p = rng.random((3000, 2))
    t = Delaunay(p).simplices.copy()
    t[~ccw(t)] = t[~ccw(t)][:, [1, 0, 2]]
    want = {tuple(sorted(c)) for c in t.tolist()}
    m = skfem.MeshTri(p.T, t.T)
    ent = mesh_entities(m)
    bad = t.copy()
    inner = np.flatnonzero(ent[2][1] >= 0)
    used = set()
    for f in rng.choice(inner, 40, replace=False):  # flip 40 interior edges the wrong way
        c1, c2 = ent[2][:, f]
        if c1 in used or c2 in used:
            continue
        used |= {c1, c2}
        a, b = ent[0][:, f]
        o1 = (set(bad[c1]) - {a, b}).pop()
        o2 = (set(bad[c2]) - {a, b}).pop()
        for c, tri in ((c1, [o1, a, o2]), (c2, [o1, o2, b])):
            tri = np.array(tri)
            if not ccw(tri[None])[0]:
                tri = tri[[1, 0, 2]]
            bad[c] = tri
    mb = skfem.MeshTri(p.T, bad.T)
    eb = mesh_entities(mb)
    assert not is_delaunay(p, mb.t, eb)
    fixed, n, ent2 = _flip_near(p, bad, eb, not_delaunay(p, mb.t, eb))
    assert n >= len(used) // 2 and is_delaunay(p, fixed.T, ent2)
    assert {tuple(sorted(c)) for c in fixed.tolist()} == want


def test_vertex_components_match_scipy():
    """The compiled union–find labels the vertices as scipy's connected components of the
    path graph through each cell's vertices (same count, same numbering by smallest vertex)."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    from femnav.mesh._worldmesh import _vertex_components

    rng = np.random.default_rng(0)
    for _ in range(30):
        n = int(rng.integers(5, 300))
        t = rng.integers(0, n, size=(int(rng.integers(1, 80)), int(rng.integers(2, 5))))
        k, lab = _vertex_components(t, n)
        G = sp.coo_matrix((np.ones(t[:, :-1].size), (t[:, :-1].ravel(), t[:, 1:].ravel())),
                          shape=(n, n))
        k2, lab2 = connected_components(G, directed=False)
        assert k == k2 and np.array_equal(lab, lab2)


def test_facet_keys_refuse_to_overflow():
    """Triangle keys a·n² + b·n + c overflow int64 from n ≈ 2.1e6 vertices: a MeshError,
    not keys that wrap around and match the wrong facets."""
    from femnav.mesh._worldmesh import _keys

    tri = np.array([[0, 1, 2], [2, 1, 0]])
    assert _keys(tri, 2_000_000)[0] == _keys(tri, 2_000_000)[1] == 2_000_000 + 2
    with pytest.raises(fn.MeshError, match="too large for 64-bit facet keys"):
        _keys(tri, 2_200_000)
