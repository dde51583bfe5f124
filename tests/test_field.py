"""Point queries of a NavigationField: outside points, shapes, recovered gradient, control."""

import warnings

import numpy as np
import pytest
import skfem
from exact import annulus_log_psi

import femnav as fn
from femnav.fem import NavigationField
from femnav.mesh import WorldMesh

A, B = 0.5, 2.0
ANNULUS = fn.World(fn.disc((0, 0), B), goals={"goal": fn.disc((0, 0), A)})
BOX = fn.World(fn.box((0, 0), (4, 4)), obstacles={"rock": fn.disc((2, 2), 0.6)},
               goals={"dock": fn.disc((3.4, 3.4), 0.3)})


@pytest.fixture(scope="module", params=[1, 2])
def box_field(request):
    problem = fn.NavigationProblem(BOX, sigma=1.0, lam=1.0, alpha=0.5,
                                   costs={"goal": 0.0, "obstacle": 5.0, "wall": 5.0})
    return fn.solve(problem, h=0.2, order=request.param)


def test_outside_points_give_nan_and_never_raise(box_field):
    f = box_field
    bad = np.array([[100.0, 100.0], [-1.0, 2.0], [2.0, 2.0],
                    [np.nan, 1.0], [np.inf, 0.0], [np.nan, np.nan]])
    good = np.array([[0.5, 0.5], [3.0, 1.0]])
    x = np.vstack([bad, good])
    inside = f.contains(x)
    assert inside.dtype == bool and inside.tolist() == [False] * len(bad) + [True] * 2
    v, g, u = f.value(x), f.gradient(x), f.control(x)
    assert v.shape == (len(x),) and g.shape == u.shape == (len(x), 2)
    assert np.isnan(v[:len(bad)]).all() and np.isnan(g[:len(bad)]).all()
    assert np.isnan(u[:len(bad)]).all() and np.isnan(f.desirability(bad)).all()
    assert np.isfinite(v[len(bad):]).all() and np.isfinite(u[len(bad):]).all()
    for p in bad:  # one point at a time: the fast path
        assert f.contains(p) is False
        assert np.isnan(f.value(p)) and np.isnan(f.gradient(p)).all()
        assert np.isnan(f.control(p)).all() and f.control(p).shape == (2,)


def test_points_inside_a_goal_get_its_cost_and_no_control(box_field):
    """Inside the dock (not meshed): V is the goal's boundary cost, ∇V and u* are 0."""
    f = box_field
    x = np.array([[3.4, 3.4], [3.5, 3.3], [0.5, 0.5], [2.0, 2.0]])  # goal, goal, free, rock
    assert f.contains(x).tolist() == [False, False, True, False]
    v, g, u = f.value(x), f.gradient(x), f.control(x)
    assert v[:2].tolist() == [0.0, 0.0] and (g[:2] == 0).all() and (u[:2] == 0).all()
    assert v[2] > 0 and np.isnan(v[3]) and np.isnan(u[3]).all()
    assert f.value(x[0]) == 0.0 and (f.control(x[0]) == 0).all()
    g2 = f.problem.__class__(BOX, sigma=1.0, lam=1.0, alpha=0.5,
                             costs={"goal": 2.5, "obstacle": 5.0, "wall": 5.0})
    f2 = NavigationField(g2, f.wmesh, f.basis, V=f.V + 2.5)
    assert f2.value(x[0]) == 2.5 and f2.value(x[:1])[0] == 2.5


def test_single_point_matches_batch(box_field):
    f = box_field
    x = np.array([[0.5, 0.5], [3.0, 1.0], [1.0, 3.2]])
    v, g = f.value_and_gradient(x)
    for i, p in enumerate(x):
        vi, gi, ui = f.value(p), f.gradient(p), f.control(p)
        assert np.ndim(vi) == 0 and gi.shape == ui.shape == (2,)
        assert f.contains(list(p)) is True
        assert np.isclose(vi, v[i], rtol=1e-13) and np.allclose(gi, g[i], rtol=1e-12)
        assert np.allclose(ui, -np.linalg.solve(f.problem.control_cost, g[i]))
    assert np.allclose(f.value(x), v) and np.allclose(f.gradient(x), g)
    assert f.locator is f.locator  # built once


def test_bad_point_shapes_raise_naming_x(box_field):
    for x in (np.zeros(3), np.zeros((4, 3)), np.zeros((2, 2, 2))):
        with pytest.raises(fn.FemnavError, match="x"):
            box_field.value(x)


def test_control_matrix_constant_and_callable(box_field):
    f = box_field
    x = np.array([[0.5, 0.5], [3.0, 1.0], [50.0, 0.0]])
    g = f.gradient(x)
    G = np.array([[1.0], [2.0]])  # one input pushing along (1, 2)
    with pytest.warns(fn.FemnavWarning, match="matched noise"):
        fg = f.with_control_matrix(G, R=[[3.0]])
    u = fg.control(x)
    assert u.shape == (3, 1) and np.isnan(u[2]).all()
    assert np.allclose(u[:2, 0], -(g[:2] @ G[:, 0]) / 3.0)
    assert fg.locator is f.locator and fg.V is f.V  # caches shared
    assert np.allclose(fg.control(x[0]), u[0])
    # a callable G(x) -> (N, d, m): here the identity scaled by 2
    fc = f.with_control_matrix(lambda y: 2.0 * np.broadcast_to(np.eye(2), (len(y), 2, 2)))
    Rinv = np.linalg.inv(f.problem.control_cost)
    assert np.allclose(fc.control(x[:2]), -2.0 * g[:2] @ Rinv.T)
    assert np.allclose(fc.control(x[1]), -2.0 * Rinv @ g[1])
    assert np.isnan(fc.control(x)[2]).all()
    # matched noise lam G R^-1 G^T = Sigma holds: no warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        f.with_control_matrix(np.eye(2) * 2.0, R=4.0 * f.problem.control_cost)
    with pytest.raises(fn.ProblemError, match="R"):
        f.with_control_matrix(G)  # m = 1 needs its own R
    with pytest.raises(fn.ProblemError, match="G"):
        f.with_control_matrix(np.ones((3, 2)))
    with pytest.raises(fn.ProblemError, match="G returned shape"):
        f.with_control_matrix(lambda y: np.ones((len(y), 2))).control(x)


def _annulus_field(h):
    problem = fn.NavigationProblem(ANNULUS, sigma=1.0, lam=1.0, alpha=0.0,
                                   costs={"goal": 0.0, "wall": 2.0})
    return fn.solve(problem, h=h)


def _exact_gradient(x):
    r = np.linalg.norm(x, axis=1)
    dr = 1e-6
    dV = -(annulus_log_psi(r + dr, A, B, 0.0, 2.0, 1.0, 0)
           - annulus_log_psi(r - dr, A, B, 0.0, 2.0, 1.0, 0)) / (2 * dr)
    return dV[:, None] * x / r[:, None]


def test_recovered_gradient_converges_on_annulus():
    """RMS error of the recovered P1 gradient at random points: rate >= 1 over three
    meshes, and below the raw (piecewise constant) gradient's error."""
    rng = np.random.default_rng(0)
    r, th = rng.uniform(0.55, 1.95, 3000), rng.uniform(0, 2 * np.pi, 3000)
    x = np.c_[r * np.cos(th), r * np.sin(th)]
    gex = _exact_gradient(x)
    hs = (0.2, 0.1, 0.05)
    rec, raw = [], []
    for h in hs:
        f = _annulus_field(h)
        rec.append(np.sqrt(np.mean(np.sum((f.gradient(x) - gex) ** 2, axis=1))))
        raw.append(np.sqrt(np.mean(np.sum((f.gradient(x, smooth=False) - gex) ** 2, axis=1))))
    rate = np.polyfit(np.log(hs), np.log(rec), 1)[0]
    assert rate >= 1.0, (rec, rate)
    assert all(a < 0.5 * b for a, b in zip(rec, raw)), (rec, raw)


def test_recovered_gradient_is_continuous_across_edges():
    f = _annulus_field(0.1)
    m = f.mesh
    p = m.p.T
    interior = np.setdiff1d(np.arange(m.facets.shape[1]), m.boundary_facets())
    e = m.facets.T[np.random.default_rng(1).choice(interior, 400, replace=False)]
    a, b = p[e[:, 0]], p[e[:, 1]]
    mid, tan = 0.5 * (a + b), b - a
    nrm = np.c_[-tan[:, 1], tan[:, 0]] / np.linalg.norm(tan, axis=1, keepdims=True)
    eps = 1e-7
    cl, cr = f.locator.locate(mid - eps * nrm)[0], f.locator.locate(mid + eps * nrm)[0]
    assert np.all(cl != cr) and np.all(cl >= 0) and np.all(cr >= 0)  # both sides of each edge
    jump = np.linalg.norm(f.gradient(mid + eps * nrm) - f.gradient(mid - eps * nrm), axis=1)
    raw = np.linalg.norm(f.gradient(mid + eps * nrm, smooth=False)
                         - f.gradient(mid - eps * nrm, smooth=False), axis=1)
    assert jump.max() < 1e-5, jump.max()
    assert np.median(raw) > 1e-3  # the test can see a jump: the raw P1 gradient has one


def test_gradient_is_from_V_not_psi():
    """Where Ψ underflows to 0 the recovered gradient of V is still finite and right."""
    lam, phi_a, phi_b = 0.01, 10.0, 12.0  # Ψ ~ e^-1000: 0 in double precision
    problem = fn.NavigationProblem(ANNULUS, sigma=1.0, lam=lam, alpha=0.0,
                                   costs={"goal": phi_a, "wall": phi_b})
    f = fn.solve(problem, h=0.05)
    x = np.array([[0.8, 0.0], [0.0, -1.2], [0.7, 0.7]])
    r = np.linalg.norm(x, axis=1)
    assert np.all(f.desirability(x) == 0.0)
    dr = 1e-6
    dV = -lam * (annulus_log_psi(r + dr, A, B, phi_a, phi_b, lam, 0)
                 - annulus_log_psi(r - dr, A, B, phi_a, phi_b, lam, 0)) / (2 * dr)
    g = f.gradient(x)
    assert np.all(np.isfinite(g))
    err = np.linalg.norm(g - dV[:, None] * x / r[:, None], axis=1)
    assert np.all(err < 0.05 * np.abs(dV)), (g, dV)


def test_three_d_queries_on_a_tet_mesh():
    """Queries are dimension-agnostic: a linear Ψ on a tet mesh is reproduced exactly
    (V = −λ log Ψ_h and ∇V = −λ∇Ψ/Ψ between the nodes)."""
    from femnav.geometry import World3D, ball, box3

    world = World3D(box3((0, 0, 0), (1, 1, 1)), goals={"g": ball((0.8, 0.8, 0.8), 0.1)})
    problem = fn.NavigationProblem(world, sigma=1.0, lam=1.0)
    mesh = skfem.MeshTet.init_tensor(*(np.linspace(0, 1, 6),) * 3)
    mesh = mesh.with_boundaries({"wall": mesh.boundary_facets()})
    basis = skfem.CellBasis(mesh, skfem.ElementTetP1())
    c = np.array([1.0, -2.0, 0.5])
    field = NavigationField(problem, WorldMesh(mesh, {"wall": "wall"}), basis,
                            V=-np.log(3.0 + mesh.p.T @ c))
    # (in cells with a free vertex: a bare cell, every vertex on the wall, takes ∇V of the
    # V recovery, see test_bare_corner_cells_have_bounded_controls)
    x = np.array([[0.3, 0.4, 0.5], [0.7, 0.3, 0.3], [2.0, 0.5, 0.5], [np.nan, 0, 0]])
    v, g = field.value_and_gradient(x)
    psi = 3.0 + x[:2] @ c
    assert np.allclose(v[:2], -np.log(psi)) and np.isnan(v[2:]).all()
    assert np.allclose(g[:2], -c / psi[:, None]) and np.isnan(g[2:]).all()
    assert np.allclose(field.gradient(x[:2], smooth=False), -c / psi[:, None])
    assert field.control(x[0]).shape == (3,)
    assert np.allclose(field.control(x[0]), c / psi[0])  # R = λΣ⁻¹ = I
    assert field.contains(x).tolist() == [True, True, False, False]


@pytest.mark.parametrize("alpha", [0.0, 1.0])
def test_bare_corner_cells_have_bounded_controls(alpha):
    """A cell whose every vertex is on a wall (the corner of a box) has Ψ_h = e^{−φ/λ}
    at each vertex; the Ψ-weighted recovered gradient there was −λ∇Ψ_rec/e^{−φ/λ}, and
    u* reached 1.5e20 at φ/λ = 50. Now ∇V there is the V recovery: no larger than the
    steepest ∇V met anywhere else in the free space, and u* points away from the corner;
    the one-point, batch and numpy paths agree."""
    w = fn.World(fn.box((0, 0), (3, 1)), goals={"dock": fn.disc((2.7, 0.5), 0.15)})
    pr = fn.NavigationProblem(w, sigma=0.2, lam=0.2, alpha=alpha, costs={"dock": 0.0, "wall": 10.0})
    f = fn.solve(pr, h=0.05)
    assert f._bare.any()
    rng = np.random.default_rng(0)
    X = np.c_[rng.uniform(0, 3, 200_000), rng.uniform(0, 1, 200_000)]
    cells = f.locator.locate(X)[0]
    bare = (cells >= 0) & f._bare[np.maximum(cells, 0)]
    assert bare.sum() > 10
    u = f.control(X)
    rest = np.nanmax(np.linalg.norm(u[~bare], axis=1))
    ub = u[bare]
    assert np.all(np.isfinite(ub)) and np.linalg.norm(ub, axis=1).max() <= rest
    corner = np.round(X[bare])  # the box corner each point is next to
    assert np.all(np.einsum("nd,nd->n", ub, X[bare] - corner) >= 0)
    one = np.array([f.control(x) for x in X[bare][:5]])
    assert np.array_equal(one, ub[:5])
    import femnav.fem._field_tables as ft

    old, ft.AVAILABLE = ft.AVAILABLE, False
    try:
        f2 = fn.solve(pr, h=0.05)
        np.testing.assert_allclose(f2.control(X[bare]), ub, rtol=1e-12, atol=1e-12)
    finally:
        ft.AVAILABLE = old
