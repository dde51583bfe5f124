"""The solve pipeline's compiled pieces: nested-dissection LU, mesh validity, fitted reaction."""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from femnav.linalg import nested_dissection, order_in_background, ordered_splu, scaled_system
from femnav.errors import InputError
from femnav.mesh import fold_report


def _grid_laplacian(k):
    """5-point Laplacian on a k × k grid of unit cells and its node points."""
    T = sp.diags([-np.ones(k - 1), 2 * np.ones(k), -np.ones(k - 1)], [-1, 0, 1])
    I = sp.identity(k)
    A = (sp.kron(T, I) + sp.kron(I, T)).tocsr()
    X = np.stack(np.meshgrid(np.arange(k), np.arange(k), indexing="ij"), -1).reshape(-1, 2)
    return A, X.astype(float)


def test_nested_dissection_is_a_permutation_whose_lu_solves_and_fills_less_than_colamd():
    A, X = _grid_laplacian(120)
    n = A.shape[0]
    perm = nested_dissection(X, A)
    assert np.array_equal(np.sort(perm), np.arange(n))
    b = np.random.default_rng(0).standard_normal(n)
    lu = ordered_splu(A, perm, diag_pivot_thresh=0.0)
    x = lu.solve(b)
    assert np.linalg.norm(A @ x - b) <= 1e-10 * np.linalg.norm(b)
    nd_fill = lu.lu.L.nnz + lu.lu.U.nnz
    colamd = spla.splu(A.tocsc(), permc_spec="COLAMD", diag_pivot_thresh=0.0)
    # nested dissection fills a 2D grid like n log n; COLAMD (an unsymmetric
    # ordering) does measurably worse, a random order far worse
    assert nd_fill < colamd.L.nnz + colamd.U.nnz
    # the row-by-row order (a band of width 120) is what a broken dissection gives
    band = ordered_splu(A, np.arange(n), diag_pivot_thresh=0.0)
    assert nd_fill < 0.5 * (band.lu.L.nnz + band.lu.U.nnz)


def test_nested_dissection_of_points_on_one_line_and_of_repeated_points():
    # every point on the median (a degenerate cut): halved by position, still a permutation
    A, _ = _grid_laplacian(20)
    for X in (np.zeros((400, 2)), np.c_[np.arange(400.0), np.zeros(400)]):
        perm = nested_dissection(X, A)
        assert np.array_equal(np.sort(perm), np.arange(400))


def test_fold_report_finds_flat_cells_and_3d_folds():
    # 2D: a square of two triangles, then one vertex moved onto the diagonal's line
    p = np.array([[0.0, 0], [1, 0], [1, 1], [0, 1]])
    t = np.array([[0, 1, 2], [0, 2, 3]])
    assert fold_report(p, t)["valid"]
    q = p.copy()
    q[1] = [0.5, 0.5]  # on the segment 0–2: cell 0 is flat
    r = fold_report(q, t)
    assert not r["valid"] and list(r["flat"]) == [0]
    # 3D: two tetrahedra on both sides of a face, then the apex of one pushed through it
    p3 = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0.2, 0.2, 1], [0.2, 0.2, -1]])
    t3 = np.array([[0, 1, 2, 3], [0, 1, 2, 4]])
    assert fold_report(p3, t3)["valid"]
    p3[4, 2] = 0.5  # both apexes above the shared face: folded
    r3 = fold_report(p3, t3)
    assert not r3["valid"] and r3["folded"].tolist() == [[0, 1]]


def test_fitted_reaction_matches_its_formula_on_a_mesh():
    import femnav as fn
    from femnav.fem import fitted_reaction, p1_diffusion_and_mass

    world = fn.World(domain=fn.rectangle((0, 0), (1, 1)), goals={"g": fn.disc((0.5, 0.5), 0.1)})
    wm = fn.mesh_world(world, 0.1)
    D, m = p1_diffusion_and_mass(wm.mesh, 0.2 * np.eye(2))
    x = wm.mesh.p.T
    rng = np.random.default_rng(3)
    k = rng.standard_normal(x.shape) * 20
    k[::7] = 0.0
    C = D.tocoo()
    off = C.row != C.col
    i, j = C.row[off], C.col[off]
    want = np.bincount(i, -C.data[off] * np.expm1(-np.einsum("nd,nd->n", k[i], x[j] - x[i])),
                       minlength=len(x))
    want = np.where(np.any(k != 0, axis=1) & (want > 0), want, m)
    assert fitted_reaction(D, x, k, m) == pytest.approx(want, rel=1e-12, abs=1e-300)


def test_grid_route_of_a_yawed_map_is_an_error_that_says_what_to_do(tmp_path):
    import femnav as fn

    (tmp_path / "m.pgm").write_bytes(b"P5\n20 20\n255\n" + bytes([254]) * 400)
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.1\norigin: [1.0, 2.0, 0.5]\n"
                                     "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    frame = fn.read_map(tmp_path / "m.yaml")[1]
    x, y = frame.cell_centre(10, 10)
    goals = {"g": (float(x), float(y), 0.15)}
    assert isinstance(fn.load_map(tmp_path / "m.yaml", goals=goals), fn.World)  # the mesh route
    with pytest.raises(fn.GeometryError, match=r"yaw is 0.*route='mesh'"):
        fn.load_map(tmp_path / "m.yaml", goals=goals, route="grid")


def _room_and_door(nx=60, ny=40, wall=20, door=(19, 21)):
    """5-point graph of an nx × ny grid with a wall at column ``wall`` open in rows ``door``."""
    keep = np.array([[not (i == wall and not door[0] <= j < door[1]) for j in range(ny)]
                     for i in range(nx)]).ravel()
    A, X = _grid_laplacian_rect(nx, ny)
    idx = np.flatnonzero(keep)
    return A[idx][:, idx].tocsr(), X[idx]


def _grid_laplacian_rect(nx, ny):
    Tx = sp.diags([-np.ones(nx - 1), 2 * np.ones(nx), -np.ones(nx - 1)], [-1, 0, 1])
    Ty = sp.diags([-np.ones(ny - 1), 2 * np.ones(ny), -np.ones(ny - 1)], [-1, 0, 1])
    A = (sp.kron(Tx, sp.identity(ny)) + sp.kron(sp.identity(nx), Ty)).tocsr()
    X = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij"), -1).reshape(-1, 2)
    return A, X.astype(float)


def test_nested_dissection_cuts_through_the_door_not_across_the_room():
    # a 60 × 40 grid split by a wall at x = 20 with a door of 2 cells: the top separator
    # (numbered last) is the 2 door nodes (a third of the nodes on one side, within the
    # 30 % balance), not the 40 nodes a median cut at x = 30 would take
    A, X = _room_and_door()
    perm = nested_dissection(X, A)
    assert np.array_equal(np.sort(perm), np.arange(len(X)))
    top = X[perm[-2:]]
    assert np.all(np.abs(top[:, 0] - 20) <= 1) and np.all((top[:, 1] >= 19) & (top[:, 1] < 21))
    # and its LU solves, with less fill than SuperLU's own COLAMD order (80.5k / 88.3k
    # entries measured; the identity order fills ~190k)
    lu = ordered_splu(A, perm, diag_pivot_thresh=0.0)
    b = np.ones(len(X))
    assert np.linalg.norm(A @ lu.solve(b) - b) <= 1e-10 * np.linalg.norm(b)
    colamd = spla.splu(A.tocsc(), permc_spec="COLAMD", diag_pivot_thresh=0.0)
    assert lu.lu.L.nnz + lu.lu.U.nnz < colamd.L.nnz + colamd.U.nnz


def test_the_background_order_is_the_dissection_of_the_interior_block():
    A, X = _grid_laplacian(60)
    interior = np.flatnonzero((X[:, 0] > 0) & (X[:, 1] > 0))
    got = order_in_background(A, interior, X[interior])()
    want = nested_dissection(X[interior], A[interior][:, interior])
    assert np.array_equal(got, want)
    # what the thread raises, the caller gets
    with pytest.raises(InputError, match=r"x of shape \(n, d\)"):
        order_in_background(A, interior, X[interior][:, :1].ravel())()


def test_scaled_system_is_the_row_scaled_conjugated_block():
    # an asymmetric matrix: the dense definition, entry by entry
    rng = np.random.default_rng(3)
    n = 80
    A = (sp.random(n, n, 0.1, random_state=4, format="csr") - sp.random(n, n, 0.1, random_state=5)
         + 6 * sp.identity(n)).tocsr()
    interior, bdofs = np.arange(0, n, 3), np.setdiff1d(np.arange(n), np.arange(0, n, 3))
    W, lam = 5 * rng.random(n), 0.3
    phi = W[bdofs] + rng.random(len(bdofs))
    worst, big, nnz, At, b = scaled_system(A, interior, bdofs, W, phi, lam)
    D = A.toarray()
    Aii, Aib = D[np.ix_(interior, interior)], D[np.ix_(interior, bdofs)]
    Wi = W[interior]
    want = Aii * np.exp((Wi[:, None] - Wi[None, :]) / lam) / np.diag(Aii)[:, None]
    np.testing.assert_allclose(At.toarray(), want, rtol=1e-13, atol=0)
    want_b = -(Aib * np.exp((Wi[:, None] - phi[None, :]) / lam)).sum(axis=1) / np.diag(Aii)
    np.testing.assert_allclose(b, want_b, rtol=1e-12)
    assert worst == pytest.approx(np.abs(Aii - Aii.T).max(), rel=1e-15)
    assert big == pytest.approx(np.abs(Aii).max()) and nnz == np.count_nonzero(Aii)
    # without values: the same asymmetry and count, no system
    assert scaled_system(A, interior, bdofs, W, phi, lam, values=False) == (worst, big, nnz,
                                                                            None, None)
    # the scaled solve of a symmetric problem within SYMMETRIC_SPREAD (the asymmetry pass
    # only), by LU: Ã made after the choice, the same Ψ as the dense solve
    from femnav.linalg import scaled_solve

    S = (A + A.T + 2 * n * sp.identity(n)).tocsr()  # symmetric, diagonally dominant
    Phi, _ = scaled_solve(S, interior, bdofs, np.zeros(len(bdofs)), np.zeros(n), lam,
                          solver="direct")
    Ds = S.toarray()
    psi = np.linalg.solve(Ds[np.ix_(interior, interior)],
                          -Ds[np.ix_(interior, bdofs)].sum(axis=1))  # Ψ = 1 on bdofs
    np.testing.assert_allclose(Phi, psi, rtol=1e-10)


def test_fold_report_reads_every_layout_alike_and_facet_index_finds_the_boundary():
    """The validity pass reads mesh.t.T in place (int32, column-major) and copies other
    layouts; every layout gives the same report. facet_index reads the facet array's
    sorted columns without a sort: each boundary facet is found, given in any vertex
    order, and a pair of vertices that is not a facet is −1."""
    import femnav as fn
    from femnav.mesh import facet_index, mesh_entities

    world = fn.World(fn.box((0, 0), (2, 1)), obstacles={"o": fn.disc((1.0, 0.5), 0.2)},
                     goals={"g": fn.disc((1.7, 0.5), 0.15)})
    m = fn.mesh_world(world, 0.1).mesh
    p, t = m.p.T.copy(), m.t.T
    # a fold: an interior vertex pushed across the far edge of one of its triangles
    bnd = np.unique(m.facets[:, m.boundary_facets()])
    k = np.setdiff1d(np.arange(len(p)), bnd)[0]
    cell = t[np.flatnonzero((t == k).any(axis=1))[0]]
    a, b = (v for v in cell if v != k)
    mid = 0.5 * (p[a] + p[b])
    p[k] = mid + 1.5 * (mid - p[k])
    reports = [fold_report(p, tt) for tt in (t, np.ascontiguousarray(t, dtype=np.int64),
                                              t.astype(np.int64).tolist())]
    for r in reports:
        assert not r["valid"] and len(r["folded"]) > 0 and r["folded"].dtype == np.int64
        for key in ("flat", "folded", "overlap"):
            np.testing.assert_array_equal(r[key], reports[0][key])
    facets = mesh_entities(m)[0]
    bf = m.boundary_facets()
    rows = facets[:, bf].T[:, ::-1]  # each boundary edge, its vertices in descending order
    np.testing.assert_array_equal(facet_index(m, rows, facets), bf)
    far = np.array([[bnd[0], bnd[len(bnd) // 2]]])  # two boundary vertices far apart
    assert facet_index(m, far, facets)[0] == -1
