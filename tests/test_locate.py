"""Tests of femnav.field point location: point location, barycentrics, P1 evaluation."""

import numpy as np
import pytest
import skfem

from femnav.errors import GeometryError
from femnav.fem import PointLocator, interpolate_p1, p1_cell_gradients


def _mesh(kind):
    m = {"circle": lambda: skfem.MeshTri.init_circle(3),
         "square": lambda: skfem.MeshTri().refined(3),
         "tet": lambda: skfem.MeshTet().refined(2)}[kind]()
    return m, np.ascontiguousarray(m.p.T), np.ascontiguousarray(m.t.T)


def _holed_square():
    """Non-convex mesh: a refined square with the cells near its centre removed."""
    m = skfem.MeshTri().refined(4)
    p, t = m.p.T, m.t.T
    keep = np.linalg.norm(p[t].mean(axis=1) - 0.5, axis=1) > 0.25
    return p, t[keep]


def _brute(p, t, x, tol=1e-10):
    """Barycentrics of every point in every simplex: ``(N, n_cells, d+1)``."""
    xs = p[t]
    jac = (xs[:, 1:] - xs[:, :1]).transpose(0, 2, 1)  # columns: edges
    rhs = x[:, None, :] - xs[None, :, 0]
    lam = np.linalg.solve(jac[None], rhs[..., None])[..., 0]
    lam = np.concatenate([1 - lam.sum(-1, keepdims=True), lam], axis=-1)
    return lam.min(-1) >= -tol, lam


def _random_points(p, n, seed, grow=0.1):
    rng = np.random.default_rng(seed)
    lo, hi = p.min(0), p.max(0)
    span = hi - lo
    return lo - grow * span + (1 + 2 * grow) * span * rng.random((n, p.shape[1]))


def _check_against_brute(p, t, x, cells, bary):
    inside, lam = _brute(p, t, x)
    np.testing.assert_array_equal(cells >= 0, inside.any(axis=1))
    found = np.flatnonzero(cells >= 0)
    assert inside[found, cells[found]].all()
    np.testing.assert_allclose(bary[found], lam[found, cells[found]], atol=1e-12)
    np.testing.assert_allclose(np.einsum("nk,nkd->nd", bary[found], p[t[cells[found]]]),
                               x[found], atol=1e-12)
    assert np.isnan(bary[cells < 0]).all()


@pytest.mark.parametrize("kind", ["circle", "square", "tet"])
def test_random_points_match_brute_force(kind):
    _, p, t = _mesh(kind)
    x = _random_points(p, 600, seed=1)
    loc = PointLocator(p, t)
    cells, bary = loc.locate(x)
    assert cells.shape == (600,) and bary.shape == (600, p.shape[1] + 1)
    assert (cells >= 0).any() and (cells < 0).any()
    _check_against_brute(p, t, x, cells, bary)
    np.testing.assert_array_equal(loc.contains(x), cells >= 0)


@pytest.mark.parametrize("grid_factor", [0.2, 0.5, 2.0])
def test_non_convex_mesh_and_grid_factors(grid_factor):
    p, t = _holed_square()
    x = _random_points(p, 800, seed=2)
    cells, bary = PointLocator(p, t, grid_factor=grid_factor).locate(x)
    hole = np.linalg.norm(x - 0.5, axis=1) < 0.2
    assert hole.any() and (cells[hole] < 0).all()
    _check_against_brute(p, t, x, cells, bary)


@pytest.mark.parametrize("kind", ["circle", "tet"])
def test_small_batch_path_matches_batch_path(kind):
    _, p, t = _mesh(kind)
    x = _random_points(p, 60, seed=3)
    loc = PointLocator(p, t)
    cells, bary = loc.locate(x)
    one = [loc.locate(xi) for xi in x]  # shape (d,) input: N = 1
    np.testing.assert_array_equal(np.concatenate([c for c, _ in one]), cells)
    np.testing.assert_allclose(np.concatenate([b for _, b in one]), bary, atol=1e-14)
    three = [loc.locate(x[i:i + 3]) for i in range(0, 60, 3)]
    np.testing.assert_array_equal(np.concatenate([c for c, _ in three]), cells)
    _check_against_brute(p, t, x[:5], *loc.locate(x[:5]))  # N = 5: vectorised path


@pytest.mark.parametrize("kind", ["circle", "square", "tet"])
def test_outside_far_and_nan_points(kind):
    _, p, t = _mesh(kind)
    d = p.shape[1]
    bad = np.array([[1e3] * d, [-1e3] * d, [np.nan] * d, [0.1] + [np.nan] * (d - 1),
                    [np.inf] * d, [-np.inf] + [0.0] * (d - 1), [1.5] * d, [-1.5] * d])
    loc = PointLocator(p, t)
    for x in (bad, bad[:3], np.tile(bad, (4, 1))):  # small and vectorised paths
        cells, bary = loc.locate(x)
        assert (cells == -1).all() and np.isnan(bary).all()
        assert np.isnan(loc.interpolate(x, p[:, 0])).all()
        assert not loc.contains(x).any()


@pytest.mark.parametrize("kind", ["circle", "square", "tet"])
def test_nodes_and_edge_midpoints_are_found(kind):
    m, p, t = _mesh(kind)
    loc = PointLocator(p, t)
    cells, bary = loc.locate(p)
    assert (cells >= 0).all()
    assert (t[cells] == np.arange(len(p))[:, None]).any(axis=1).all()  # a vertex of its cell
    np.testing.assert_allclose(bary.max(axis=1), 1.0, atol=1e-12)
    edges = (m.facets if p.shape[1] == 2 else m.edges).T
    mid = p[edges].mean(axis=1)
    for x in (mid, mid[:2], mid[-1]):  # vectorised and small paths
        x = np.atleast_2d(x)
        ce, be = loc.locate(x)
        assert (ce >= 0).all()
    ce, be = loc.locate(mid)
    ends = edges[:, :, None] == t[ce][:, None, :]
    assert ends.any(axis=2).all()  # both endpoints are vertices of the cell
    np.testing.assert_allclose(np.sort(be, axis=1)[:, -2:], 0.5, atol=1e-12)


@pytest.mark.parametrize("dim", [2, 3])
def test_tolerance_on_the_boundary(dim):
    """Points a rounding error outside the mesh are found, points 1e-6 out are not."""
    m = skfem.MeshTri().refined(3) if dim == 2 else skfem.MeshTet().refined(2)
    p, t = m.p.T, m.t.T
    loc = PointLocator(p, t)
    rng = np.random.default_rng(9)
    base = 0.05 + 0.9 * rng.random((40, dim))
    for offset, found in ((0.0, True), (-1e-13, True), (1 + 1e-13, True),
                          (-1e-6, False), (1 + 1e-6, False)):
        x = base.copy()
        x[:, rng.integers(0, dim)] = offset  # on (or just off) a face of the cube
        for cells in (loc.locate(x)[0], np.concatenate([loc.locate(xi)[0] for xi in x])):
            assert ((cells >= 0) == found).all(), (offset, found)
    b = m.boundary_nodes()
    one = np.concatenate([loc.locate(xi)[0] for xi in p[b]])  # small path, on the boundary
    assert (t[one] == b[:, None]).any(axis=1).all()


@pytest.mark.parametrize("kind", ["circle", "square", "tet"])
def test_interpolation_of_linear_function_is_exact(kind):
    _, p, t = _mesh(kind)
    coef = np.array([2.0, -3.0, 0.5])[:p.shape[1]]
    f = lambda y: 1.0 + y @ coef  # noqa: E731
    x = _random_points(p, 500, seed=4)
    loc = PointLocator(p, t)
    val = loc.interpolate(x, f(p))
    inside = loc.contains(x)
    np.testing.assert_allclose(val[inside], f(x[inside]), atol=1e-12, rtol=0)
    assert np.isnan(val[~inside]).all()
    vec = loc.interpolate(x, np.column_stack([f(p), -2 * f(p)]))
    assert vec.shape == (500, 2)
    np.testing.assert_allclose(vec[inside, 1], -2 * f(x[inside]), atol=1e-12)
    cells, bary = loc.locate(x)
    np.testing.assert_array_equal(interpolate_p1(t, cells, bary, f(p)), val)
    for xi in x[:5]:
        np.testing.assert_allclose(loc.interpolate(xi, f(p)), [f(xi)] if loc.contains(xi)[0]
                                   else [np.nan], atol=1e-12)


@pytest.mark.parametrize("kind", ["circle", "tet"])
def test_cell_gradients_of_linear_function(kind):
    _, p, t = _mesh(kind)
    coef = np.array([2.0, -3.0, 0.5])[:p.shape[1]]
    u = 1.0 + p @ coef
    g = p1_cell_gradients(p, t, u)
    assert g.shape == (len(t), p.shape[1])
    np.testing.assert_allclose(g, np.broadcast_to(coef, g.shape), atol=1e-12)
    loc = PointLocator(p, t)
    np.testing.assert_allclose(loc.cell_gradients(u), g, atol=1e-14)
    x = _random_points(p, 200, seed=5)
    gx = loc.gradient(x, u)
    inside = loc.contains(x)
    np.testing.assert_allclose(gx[inside], np.broadcast_to(coef, gx[inside].shape), atol=1e-12)
    assert np.isnan(gx[~inside]).all()
    # a nonlinear field: the gradient of the containing cell
    u2 = np.sin(3 * p[:, 0]) + p[:, 1] ** 2
    cells = loc.locate(x)[0]
    np.testing.assert_allclose(loc.gradient(x, u2)[inside],
                               p1_cell_gradients(p, t, u2)[cells[inside]])


def test_many_points_over_several_chunks():
    m = skfem.MeshTri().refined(5)
    p, t = m.p.T, m.t.T
    x = _random_points(p, 100_000, seed=6, grow=0.05)
    loc = PointLocator(p, t)
    val = loc.interpolate(x, 1 + 2 * p[:, 0] - p[:, 1])
    inside = ((x >= 0) & (x <= 1)).all(axis=1)
    np.testing.assert_array_equal(np.isfinite(val), inside)
    np.testing.assert_allclose(val[inside], 1 + 2 * x[inside, 0] - x[inside, 1], atol=1e-12)


def test_clustered_mesh_far_apart_components():
    """Two small components 1e4 apart: the grid is capped, location still exact."""
    m = skfem.MeshTri().refined(3)
    p0, t0 = m.p.T, m.t.T
    p = np.vstack([p0, p0 + [1e4, 0.0]])
    t = np.vstack([t0, t0 + len(p0)])
    loc = PointLocator(p, t)
    assert loc._offsets.size <= 8 * len(t) + 65
    rng = np.random.default_rng(7)
    x = rng.random((400, 2)) * 1.2 - 0.1 + np.where(rng.random((400, 1)) < 0.5, 0, 1e4) * [1, 0]
    cells, bary = loc.locate(x)
    _check_against_brute(p, t, x, cells, bary)


def test_degenerate_cells_are_ignored():
    m = skfem.MeshTri().refined(2)
    p = np.vstack([m.p.T, [[2.0, 0.0], [3.0, 0.0], [4.0, 0.0]]])
    n = len(p)
    t = np.vstack([m.t.T, [[n - 3, n - 2, n - 1]]])  # zero area
    loc = PointLocator(p, t)
    x = np.array([[3.0, 0.0], [2.5, 0.0], [0.3, 0.3]] * 3)
    cells, _ = loc.locate(x)
    assert (cells[x[:, 0] > 1] == -1).all() and (cells[x[:, 0] < 1] >= 0).all()
    assert np.isnan(loc.cell_gradients(p[:, 0])[-1]).all()
    with pytest.raises(GeometryError, match="zero volume"):
        p1_cell_gradients(p, t, p[:, 0])


def test_degenerate_cell_glued_to_the_mesh_is_never_entered():
    """A zero-area cell sharing a boundary edge: the walk must not step into it."""
    m = skfem.MeshTri().refined(2)
    p = np.vstack([m.p.T, [[0.375, 0.0]]])  # the midpoint of a boundary edge
    left, right = (np.flatnonzero((p[:, 1] == 0) & (p[:, 0] == c))[0] for c in (0.25, 0.5))
    t = np.vstack([m.t.T, [[left, right, len(p) - 1]]])
    loc = PointLocator(p, t)
    assert (loc._nbr == len(t) - 1).sum() == 0
    rng = np.random.default_rng(10)
    x = np.column_stack([0.25 + 0.25 * rng.random(50), -1e-3 * rng.random(50)])  # just below
    for cells in (loc.locate(x)[0], np.concatenate([loc.locate(xi)[0] for xi in x])):
        assert (cells == -1).all()
    inside = x * [1, -1]
    cells, bary = loc.locate(inside)
    assert (cells >= 0).all() and (cells < len(m.t.T)).all()
    _check_against_brute(m.p.T, m.t.T, inside, cells, bary)


def test_locator_copies_its_input():
    _, p, t = _mesh("square")
    p, t = p.copy(), t.copy()
    loc = PointLocator(p, t)
    x = _random_points(p, 50, seed=8, grow=0.0)
    before = loc.locate(x)
    p += 10.0
    t[:] = 0
    after = loc.locate(x)
    np.testing.assert_array_equal(before[0], after[0])
    assert not loc.p.flags.writeable and not loc.t.flags.writeable


def test_empty_query():
    _, p, t = _mesh("circle")
    cells, bary = PointLocator(p, t).locate(np.empty((0, 2)))
    assert cells.shape == (0,) and bary.shape == (0, 3)


@pytest.mark.parametrize("p, t", [
    (np.zeros((4, 4)), np.zeros((1, 5), int)),            # 4-D nodes
    (np.zeros((3, 2)), np.zeros((1, 4), int)),            # 2-D nodes, tetrahedra
    (np.zeros((3, 2)), np.array([[0, 1, 3]])),            # index out of range
    (np.zeros((3, 2)), np.array([[0.0, 1.0, 2.0]])),      # float simplices
    (np.full((3, 2), np.nan), np.array([[0, 1, 2]])),     # NaN nodes
    (np.zeros((3, 2)), np.zeros((0, 3), int)),            # no simplices
])
def test_bad_mesh_raises(p, t):
    with pytest.raises(GeometryError):
        PointLocator(p, t)


def test_bad_queries_raise():
    _, p, t = _mesh("circle")
    loc = PointLocator(p, t)
    with pytest.raises(GeometryError, match="x:"):
        loc.locate(np.zeros((5, 3)))
    with pytest.raises(GeometryError, match="x:"):
        loc.locate(np.zeros(3))
    with pytest.raises(GeometryError, match="values:"):
        loc.interpolate(np.zeros((2, 2)), np.zeros(len(p) + 1))
    with pytest.raises(GeometryError, match="u:"):
        loc.gradient(np.zeros((2, 2)), np.zeros((len(p), 2)))
    with pytest.raises(GeometryError, match="tol"):
        PointLocator(p, t, tol=-1.0)


@pytest.mark.parametrize("kind", ["square", "tet"])
def test_simplex_module_geometry_facts(kind):
    """femnav._simplex: barycentrics reproduce the point and sum to 1, volumes add up
    to the unit square/cube, ∇λ of a linear field is exact, facet normals are
    orthogonal to the facets, orient makes every det positive."""
    from femnav import _simplex as sx

    m, p, t = _mesh(kind)
    d = p.shape[1]
    assert abs(sx.volumes(p, t).sum() - 1.0) < 1e-12
    v0, tinv, det, bad = sx.affine_maps(p, t)
    assert not bad.any()
    rng = np.random.default_rng(0)
    w = rng.dirichlet(np.ones(d + 1), len(t))
    x = np.einsum("nk,nkd->nd", w, p[t])
    np.testing.assert_allclose(sx.barycentric(x, v0, tinv), w, atol=1e-12)
    a = rng.normal(size=d)
    np.testing.assert_allclose(sx.cell_gradients(t, tinv, p @ a), np.tile(a, (len(t), 1)),
                               atol=1e-12)
    lg = sx.lambda_gradients(p, t)
    np.testing.assert_allclose(np.einsum("nk,nkd->nd", (p @ a)[t], lg), np.tile(a, (len(t), 1)),
                               atol=1e-12)
    np.testing.assert_allclose(sx.interpolate_p1(t, np.arange(len(t)), w, p @ a), x @ a,
                               atol=1e-12)
    tt = t.copy()
    tt[::2, [0, 1]] = tt[::2, [1, 0]]
    tt, vol = sx.orient(p, tt)
    assert np.all(sx.signed_volumes(p, tt) > 0) and np.allclose(vol, np.abs(det))
    faces = t[:, :d]
    n = sx.facet_normals(p, faces)
    for k in range(1, d):
        assert np.abs(np.einsum("nd,nd->n", n, p[faces[:, k]] - p[faces[:, 0]])).max() < 1e-12
    q, s = sx.closest_on_segment(np.array([[0.5, 2.0], [-1.0, 0.0]]), np.zeros(2),
                                 np.array([1.0, 0.0]))
    np.testing.assert_allclose(q, [[0.5, 0.0], [0.0, 0.0]])
    np.testing.assert_allclose(s, [0.5, 0.0])
    nb = sx.neighbours(t)
    c, i = np.nonzero(nb >= 0)
    face = np.array([np.delete(t[a], b) for a, b in zip(c, i)])
    assert np.all(np.isin(face, t[nb[c, i]]).reshape(len(c), d).all(axis=1))
    assert np.all((nb[nb[c, i]] == c[:, None]).any(axis=1))  # symmetric
    assert (nb < 0).sum() == len(m.boundary_facets())


@pytest.mark.parametrize("kind", ["circle", "tet"])
def test_facet_neighbours_are_the_sorted_faces_neighbours(kind):
    """The neighbours from the mesh's facet tables (the field's locator) are the array
    the face sort gives, and each pair of neighbours shares the face opposite the
    vertex (and a boundary face has −1)."""
    from femnav._simplex import neighbours
    from femnav.fem._locate import facet_neighbours

    m, p, t = _mesh(kind)
    nbr = facet_neighbours(m.t2f, m.f2t, m.elem.refdom.facets)
    assert np.array_equal(nbr, neighbours(t))
    for c in range(0, len(t), 7):
        for i in range(t.shape[1]):
            face = set(np.delete(t[c], i))
            if nbr[c, i] >= 0:
                assert face <= set(t[nbr[c, i]]) and nbr[nbr[c, i]].tolist().count(c) == 1
            else:
                assert sum(face <= set(row) for row in t) == 1
    loc = PointLocator(p, t, neighbours=nbr)
    x = _random_points(p, 2000, 4)
    assert np.array_equal(loc.locate(x)[0], PointLocator(p, t).locate(x)[0])
    with pytest.raises(GeometryError, match="neighbours"):
        PointLocator(p, t, neighbours=nbr[:, :2])
