"""Tests of femnav.field gradient recovery: patch recovery and averaged nodal gradients."""

import numpy as np
import pytest
import skfem
from skfem.quadrature import get_quadrature
from skfem.refdom import RefTet, RefTri

from femnav.errors import GeometryError
from femnav.fem import average_gradient, p1_cell_gradients, recover_gradient

MESHES = {
    "square": lambda k: skfem.MeshTri().refined(k),
    "circle": lambda k: skfem.MeshTri.init_circle(k),
    "tet": lambda k: skfem.MeshTet().refined(k),
    "tensor": lambda k: skfem.MeshTet.init_tensor(*[np.linspace(0, 1, 2 ** k + 1)] * 3),
}


def _u(x):
    """Smooth test field and its exact gradient."""
    if x.shape[-1] == 2:
        s, c = np.sin(x[..., 0]), np.cos(x[..., 1])
        return s * c, np.stack([np.cos(x[..., 0]) * c, -s * np.sin(x[..., 1])], axis=-1)
    e = np.exp(x[..., 2])
    s, c = np.sin(x[..., 0]), np.cos(x[..., 1])
    return s * c * e, np.stack([np.cos(x[..., 0]) * c * e, -s * np.sin(x[..., 1]) * e,
                                s * c * e], axis=-1)


def _errors(m):
    """Errors of the recovered gradient and of the raw element gradients.

    Returns max-norm at interior nodes, L2 norm and max-norm over the quadrature
    points of cells without a boundary vertex, for recovery and raw gradients.
    """
    p, t = m.p.T, m.t.T
    d = p.shape[1]
    u, exact = _u(p)
    rec, raw = recover_gradient(p, t, u), p1_cell_gradients(p, t, u)
    interior = np.ones(len(p), bool)
    interior[m.boundary_nodes()] = False
    X, W = get_quadrature(RefTri if d == 2 else RefTet, 4)
    lam = np.vstack([1 - X.sum(0), X])
    xs = p[t]
    xq = np.einsum("kq,mkd->mqd", lam, xs)
    w = np.abs(np.linalg.det(xs[:, 1:] - xs[:, :1]))[:, None] * W
    gq = _u(xq)[1]
    e_rec = np.linalg.norm(np.einsum("kq,mkd->mqd", lam, rec[t]) - gq, axis=-1)
    e_raw = np.linalg.norm(raw[:, None] - gq, axis=-1)
    inner = interior[t].all(axis=1)
    return dict(node_max=np.abs(rec - exact)[interior].max(),
                l2=np.sqrt((w * e_rec ** 2).sum()), raw_l2=np.sqrt((w * e_raw ** 2).sum()),
                max=e_rec[inner].max(), raw_max=e_raw[inner].max())


def _slope(levels, errors):
    h = 2.0 ** -np.asarray(levels, float)
    return np.polyfit(np.log(h), np.log(errors), 1)[0]


@pytest.mark.parametrize("kind, levels, max_rate", [
    ("square", [3, 4, 5, 6], 1.8),   # translation-invariant mesh: superconvergent
    ("tensor", [2, 3, 4], 1.7),
    ("circle", [3, 4, 5, 6], 0.8),   # re-projected boundary: less regular patches
    ("tet", [2, 3, 4], None),        # red refinement, varying diagonals: no max-norm rate
])
def test_recovered_gradient_converges_faster_than_raw(kind, levels, max_rate):
    errs = [_errors(MESHES[kind](k)) for k in levels]
    get = lambda key: np.array([e[key] for e in errs])  # noqa: E731
    assert _slope(levels, get("l2")) >= 1.5
    assert _slope(levels, get("raw_l2")) < 1.2  # the raw gradient is only O(h)
    assert (get("l2") < get("raw_l2")).all()
    assert (get("max") < get("raw_max")).all()
    if max_rate is not None:
        assert _slope(levels, get("node_max")) >= max_rate
        assert _slope(levels, get("max")) >= max(max_rate, 1.0) - 0.2
        margin = 0.5 if max_rate > 1 else 0.0  # superconvergent vs merely O(h)
        assert _slope(levels, get("max")) > _slope(levels, get("raw_max")) + margin


@pytest.mark.parametrize("kind, k", [("square", 3), ("circle", 3), ("tet", 2), ("tensor", 2)])
@pytest.mark.parametrize("fn", [recover_gradient, average_gradient])
def test_linear_field_is_exact_everywhere(kind, k, fn):
    m = MESHES[kind](k)
    p, t = m.p.T.copy(), m.t.T
    d = p.shape[1]
    inner = np.ones(len(p), bool)
    inner[m.boundary_nodes()] = False
    rng = np.random.default_rng(0)
    p[inner] += 0.1 * 2.0 ** -k * (rng.random((inner.sum(), d)) - 0.5)  # irregular patches
    coef = np.array([2.0, -3.0, 0.5])[:d]
    g = fn(p, t, 1.0 + p @ coef)
    assert g.shape == (len(p), d)
    np.testing.assert_allclose(g, np.broadcast_to(coef, g.shape), atol=1e-10, rtol=0)


@pytest.mark.parametrize("kind, levels", [("square", [4, 5, 6]), ("tensor", [2, 3, 4])])
def test_boundary_nodes_converge_and_beat_averaging(kind, levels):
    """Boundary nodes (corners included) use the polynomials of their neighbours."""
    e_rec, e_avg = [], []
    for k in levels:
        m = MESHES[kind](k)
        p, t = m.p.T, m.t.T
        u, exact = _u(p)
        b = m.boundary_nodes()
        e_rec.append(np.abs(recover_gradient(p, t, u) - exact)[b].max())
        e_avg.append(np.abs(average_gradient(p, t, u) - exact)[b].max())
    assert _slope(levels, e_rec) >= 1.5
    assert (np.array(e_rec) < 0.5 * np.array(e_avg)).all()


def test_average_gradient_is_volume_weighted():
    p = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [2.0, 2.0]])
    t = np.array([[0, 1, 2], [1, 3, 2]])
    u = np.array([0.0, 1.0, 0.0, 5.0])
    g = p1_cell_gradients(p, t, u)
    area = np.array([0.5, 1.5])
    got = average_gradient(p, t, u)
    np.testing.assert_allclose(got[0], g[0])
    np.testing.assert_allclose(got[1], (area[:, None] * g).sum(0) / area.sum())
    np.testing.assert_allclose(got[3], g[1])


def test_few_cells_fall_back_gracefully():
    """A single triangle / tetrahedron: no interior node, no well-posed patch."""
    for p in (np.array([[0.0, 0.0], [1.0, 0.2], [0.3, 1.0]]),
              np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0.2, 0.1, 1]])):
        t = np.arange(len(p))[None]
        u = np.sin(p).sum(axis=1)
        np.testing.assert_allclose(recover_gradient(p, t, u),
                                   np.repeat(p1_cell_gradients(p, t, u), len(p), axis=0))


def test_unreferenced_nodes_give_nan():
    m = MESHES["square"](2)
    p = np.vstack([m.p.T, [[5.0, 5.0]]])
    u = p[:, 0] + 2 * p[:, 1]
    for fn in (recover_gradient, average_gradient):
        g = fn(p, m.t.T, u)
        assert np.isnan(g[-1]).all()
        np.testing.assert_allclose(g[:-1], np.broadcast_to([1.0, 2.0], g[:-1].shape), atol=1e-12)


def test_bad_input_raises():
    m = MESHES["square"](2)
    p, t = m.p.T, m.t.T
    u = p[:, 0].copy()
    for fn in (recover_gradient, average_gradient):
        with pytest.raises(GeometryError, match="u:"):
            fn(p, t, u[:-1])
        u_nan = u.copy()
        u_nan[3] = np.nan
        with pytest.raises(GeometryError, match="finite"):
            fn(p, t, u_nan)
        with pytest.raises(GeometryError, match="t:"):
            fn(p, t[:, :2], u)
        flat = np.vstack([p, [[2.0, 0.0], [3.0, 0.0], [4.0, 0.0]]])
        n = len(flat)
        with pytest.raises(GeometryError, match="zero volume"):
            fn(flat, np.vstack([t, [[n - 3, n - 2, n - 1]]]), np.zeros(n))


def test_psi_gradient_is_finite_across_many_bands():
    """V spanning 1e4 λ (minimum-time regime on a fine mesh): the banded patch recovery of Ψ
    stays finite (it overflowed to NaN with Ψ up to e^700), and |∇V| along the corridor is
    the eikonal's √(2αλ)/σ (the physical minimum-time limit)."""
    import warnings

    import femnav as fn

    world = fn.World(fn.box((0, 0), (4, 1)), goals={"g": fn.disc((0.3, 0.5), 0.2)})
    lam, alpha = 0.01, 100.0
    problem = fn.NavigationProblem(world, sigma=1.0, lam=lam, alpha=alpha,
                                   costs={"g": 0.0, "wall": 100.0})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fn.FemnavWarning)  # fitted sweeps at κh ≈ 2.8
        f = fn.solve(problem, h=0.02)
    assert np.ptp(f.V) / lam > 1200  # several 600 λ bands
    assert np.all(np.isfinite(f.psi_gradient))
    x = np.c_[np.linspace(1.0, 3.0, 50), np.full(50, 0.5)]
    speed = np.linalg.norm(f.gradient(x), axis=1)
    np.testing.assert_allclose(speed, np.sqrt(2 * alpha * lam), rtol=0.02)
