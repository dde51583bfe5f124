"""The solve pipeline's compiled pieces: nested-dissection LU, mesh validity, fitted reaction."""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from femnav.linalg import nested_dissection, ordered_splu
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
