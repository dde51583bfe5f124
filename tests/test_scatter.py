"""The compiled assembly pieces against scipy/scikit-fem doing the same thing slowly.

* :func:`femnav.linalg._scatter.cells_to_csr` (cell matrices → one CSR matrix with
  duplicates summed) equals ``coo_matrix(...).tocsr()`` for full cell matrices,
  symmetric pair lists with a diagonal, several value arrays at once, repeated
  DOFs within a cell and rows with no entry; its rows are sorted.
* :func:`femnav.mesh.simplex_entities` on the edges of tetrahedra equals
  scikit-fem's ``edges``/``t2e``.
"""

import numpy as np
import pytest
import scipy.sparse as sp

from femnav.mesh import simplex_entities
from femnav.linalg._scatter import cells_to_csr


def _coo(dofs, vals, n, li, lj):
    r, c = dofs[:, li].ravel(), dofs[:, lj].ravel()
    return sp.coo_matrix((vals.ravel(), (r, c)), shape=(n, n)).tocsr()


@pytest.mark.parametrize("nl", [3, 6, 10])
def test_full_cell_matrices_equal_coo(nl):
    rng = np.random.default_rng(nl)
    n, nc = 400, 900  # vertices 390..399 appear in no cell: empty rows
    dofs = np.array([rng.choice(390, nl, replace=False) for _ in range(nc)])
    dofs[::7, 1] = dofs[::7, 0]  # a DOF twice in a cell: its entries add up
    K, M = rng.standard_normal((2, nc, nl * nl))
    A, B = cells_to_csr(dofs, [K, M], n)
    li, lj = np.divmod(np.arange(nl * nl), nl)
    for got, vals in ((A, K), (B, M)):
        ref = _coo(dofs, vals, n, li, lj)
        assert got.shape == (n, n) and got.nnz == ref.nnz
        assert abs(got - ref).max() <= 1e-13 * abs(ref).max()
        for i in (0, 5, 389):
            row = got.indices[got.indptr[i]:got.indptr[i + 1]]
            assert np.all(np.diff(row) > 0)
    assert np.all(np.diff(A.indptr)[390:] == 0)


def test_symmetric_pairs_with_a_diagonal():
    rng = np.random.default_rng(1)
    n, nc, nl = 300, 700, 4
    dofs = np.array([rng.choice(n, nl, replace=False) for _ in range(nc)])
    li, lj = np.triu_indices(nl, 1)
    P = rng.standard_normal((nc, len(li)))
    diag = rng.standard_normal(n)
    S, = cells_to_csr(dofs, P, n, pairs=(li, lj), symmetric=True, diagonal=diag)
    ar = np.arange(n)
    ref = sp.coo_matrix((np.r_[P.ravel(), P.ravel(), diag],
                         (np.r_[dofs[:, li].ravel(), dofs[:, lj].ravel(), ar],
                          np.r_[dofs[:, lj].ravel(), dofs[:, li].ravel(), ar])),
                        shape=(n, n)).tocsr()
    assert S.nnz == ref.nnz and abs(S - ref).max() <= 1e-13 * abs(ref).max()
    assert abs(S - S.T).max() == 0.0
    zeros, = cells_to_csr(dofs, np.zeros_like(P), n, pairs=(li, lj), symmetric=True)
    assert zeros.nnz == ref.nnz - n and zeros.data.max() == 0.0  # explicit zeros are kept


def test_tet_edges_equal_scikit_fem():
    import skfem

    m = skfem.MeshTet().refined(3)
    m = skfem.MeshTet(m.p, m.t[:, np.random.default_rng(2).permutation(m.nelements)])
    edges, t2e, _ = simplex_entities(m.t.T, m.elem.refdom.edges, m.nvertices)
    np.testing.assert_array_equal(edges, m.edges)
    np.testing.assert_array_equal(t2e, m.t2e)


def test_row_signs_and_longest_edge():
    """The driver's M-matrix test and κh's longest edge against plain numpy."""
    from femnav._simplex import longest_edge
    from femnav.linalg._scatter import row_signs

    rng = np.random.default_rng(3)
    A = sp.random(200, 200, density=0.05, random_state=4, format="csr")
    A = A - A.T * 0.5 + sp.diags(rng.uniform(1, 2, 200))  # mixed signs
    interior = rng.random(200) < 0.7
    n_pos, n_neg, worst = row_signs(A, interior)
    C = A.tocoo()
    d = np.abs(A.diagonal())
    sel = (C.row != C.col) & interior[C.row]
    rel = C.data[sel] / d[C.row[sel]]
    rows = np.asarray(A.sum(axis=1)).ravel()
    assert n_pos == np.sum(rel > 1e-10) > 0 and np.isclose(worst, rel.max())
    assert n_neg == np.sum(interior & (rows < -1e-10 * d))
    assert row_signs(sp.diags(np.ones(5)).tocsr() - sp.eye(5, k=1) * 0.3, np.ones(5, bool)) \
        == (0, 0, 0.0)
    import skfem

    m = skfem.MeshTet().refined(2)
    p = m.p.T * [1.0, 2.0, 3.0]
    e = np.concatenate([np.linalg.norm(p[m.t[a]] - p[m.t[b]], axis=1)
                        for a in range(4) for b in range(a + 1, 4)])
    assert longest_edge(p, m.t.T) == pytest.approx(e.max(), rel=1e-15)
    from femnav._simplex import longest_edges

    per = np.max(np.stack([np.linalg.norm(p[m.t[a]] - p[m.t[b]], axis=1)
                           for a in range(4) for b in range(a + 1, 4)]), axis=0)
    np.testing.assert_allclose(longest_edges(p, m.t.T), per, rtol=1e-15)


@pytest.mark.parametrize("d", [2, 3])
def test_signed_volumes_equal_the_determinants(d):
    from femnav._simplex import signed_volumes

    rng = np.random.default_rng(d)
    p = rng.standard_normal((50, d))
    t = np.array([rng.choice(50, d + 1, replace=False) for _ in range(200)])
    J = np.stack([p[t[:, k + 1]] - p[t[:, 0]] for k in range(d)], axis=1)
    np.testing.assert_allclose(signed_volumes(p, t), np.linalg.det(J), rtol=1e-12, atol=1e-12)


def test_undirected_edges_are_the_pattern_union():
    from femnav.linalg._estimate import undirected_edges

    A = sp.random(300, 300, density=0.03, random_state=7, format="csr")
    A.data[::5] = 0.0  # stored zeros are edges too
    i, j = undirected_edges(A)
    C = sp.triu(abs(A) + abs(A).T, k=1)
    S = (sp.csr_matrix((np.ones(A.nnz), A.indices, A.indptr), shape=A.shape) != 0)
    U = sp.triu(S + S.T, k=1).tocoo()
    assert np.all(i < j)
    assert set(zip(i.tolist(), j.tolist())) == set(zip(U.row.tolist(), U.col.tolist()))
    assert len(i) == U.nnz >= C.nnz


def test_asymmetry_without_the_transpose():
    from femnav.linalg._scatter import asymmetry

    A = sp.random(200, 200, density=0.05, random_state=9, format="csr")
    S = (A + A.T).tocsr()
    assert asymmetry(S) == (0.0, abs(S).max())
    worst, big = asymmetry(A)
    assert worst == abs(A - A.T).max() and big == abs(A).max()


def test_asymmetry_lower_entry_without_mirror_and_index_types():
    # the fast pass compares upper entries with their mirrors; a lower entry with
    # no upper mirror must still count, with int32 and int64 indices alike
    from femnav.linalg._scatter import asymmetry

    A = sp.random(100, 100, density=0.05, random_state=3, format="csr")
    S = (A + A.T).tolil()
    S[5, 70] = 0.0  # (lil: a zero removes the entry) an unmatched lower entry
    S[70, 5] = 7.5
    S = S.tocsr()
    for dtype in (np.int32, np.int64):
        M = sp.csr_matrix((S.data, S.indices.astype(dtype), S.indptr.astype(dtype)), S.shape)
        assert asymmetry(M) == (7.5, abs(S).max())
