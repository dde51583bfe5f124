"""The paper's grid finite-difference method (femnav.baselines)."""

import importlib

import numpy as np
import pytest
from exact import annulus_log_psi

import femnav as fn
from femnav.baselines import GridField, grid_parts, solve_grid

A, B = 0.5, 2.0
ANNULUS = fn.World(fn.disc((0, 0), B), goals={"goal": fn.disc((0, 0), A)})
BOXES = fn.World(fn.box((0, 0), (4, 4)), obstacles={"block": fn.rectangle((1, 1), (2, 3))},
                 goals={"dock": fn.rectangle((3, 3), (3.5, 3.5))})


def _annulus_error(alpha, h, phi_b=1.0, lam=1.0):
    p = fn.NavigationProblem(ANNULUS, sigma=1.0, lam=lam, alpha=alpha,
                             costs={"goal": 0.0, "wall": phi_b})
    g = solve_grid(p, h)
    X, Y = np.meshgrid(g.xs, g.ys)
    r = np.hypot(X, Y)
    m = g.free & (r > A + 0.1)
    ex = -lam * annulus_log_psi(r[m], A, B, 0.0, phi_b, lam, np.sqrt(2 * alpha / lam))
    return np.max(np.abs(g.V[m] - ex)) / np.max(np.abs(ex))


@pytest.mark.parametrize("alpha", [0.0, 2.0])
def test_annulus_staircase_rate(alpha):
    """Curved boundaries become staircases: first-order convergence of V."""
    hs = (0.1, 0.05, 0.025, 0.0125)
    errs = [_annulus_error(alpha, h) for h in hs]
    rate = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    assert 0.75 <= rate <= 1.4, (errs, rate)
    assert errs[-1] < 2e-2, errs


@pytest.mark.parametrize("sigma,alpha", [(1.0, 1.0), ([[2.0, 0.8], [0.8, 1.0]], 0.5)])
def test_box_world_matches_femnav(sigma, alpha):
    """Grid-aligned rectangles: no staircase error, so the grid Ψ approaches
    femnav's P2 Ψ faster than first order (corner singularities limit it)."""
    p = fn.NavigationProblem(BOXES, sigma=sigma, lam=1.0, alpha=alpha,
                             costs={"goal": 0.0, "obstacle": 5.0, "wall": 5.0})
    ref = fn.solve(p, h=0.05, order=2)
    rms = []
    for h in (0.1, 0.05, 0.025):
        g = solve_grid(p, h)
        X, Y = np.meshgrid(g.xs, g.ys)
        pts = np.c_[X[g.free], Y[g.free]]
        d = np.exp(-g.V[g.free]) - ref.desirability(pts)
        rms.append(np.sqrt(np.mean(d ** 2)))
    rate = np.log(rms[0] / rms[-1]) / np.log(4)
    assert rate >= 1.25, (rms, rate)
    assert rms[-1] < 1e-3, rms


def test_drift_and_state_cost_match_femnav():
    """Upwinded drift and a variable q: first-order convergence to femnav's Ψ."""
    p = fn.NavigationProblem(BOXES, lam=1.0, drift=lambda x: np.tile([0.8, -0.5], (len(x), 1)),
                             q=lambda x: 0.5 + 0.1 * x[:, 0],
                             costs={"goal": 0.0, "obstacle": 5.0, "wall": 5.0})
    ref = fn.solve(p, h=0.05, order=2)
    rms = []
    for h in (0.1, 0.025):
        g = solve_grid(p, h)
        X, Y = np.meshgrid(g.xs, g.ys)
        d = np.exp(-g.V[g.free]) - ref.desirability(np.c_[X[g.free], Y[g.free]])
        rms.append(np.sqrt(np.mean(d ** 2)))
    assert rms[1] < 2e-3 and rms[0] / rms[1] > 3, rms


def test_boundary_nodes_take_the_part_they_touch():
    """Nodes on a part's edge are Dirichlet nodes of that part; elsewhere the
    classification agrees with World.part_at."""
    p = fn.NavigationProblem(BOXES, costs={"dock": 0.0, "block": 7.0, "wall": 3.0})
    xs = ys = np.arange(0, 4.0001, 0.25)
    free, phi, label = grid_parts(p, xs, ys, 0.25)
    names = BOXES.part_names
    X, Y = np.meshgrid(xs, ys)
    on_block = (np.isclose(X, 1) | np.isclose(X, 2)) & (Y >= 1) & (Y <= 3)
    assert np.all(phi[on_block] == 7.0) and np.all(label[on_block] == names.index("block"))
    assert np.all(phi[0] == 3.0) and np.all(phi[:, -1] == 3.0)
    assert np.all(phi[np.isclose(X, 3) & np.isclose(Y, 3)] == 0.0)
    rng = np.random.default_rng(1)
    xs2 = np.sort(rng.uniform(-0.5, 4.5, 60))
    ys2 = np.sort(rng.uniform(-0.5, 4.5, 60))
    free2, _, label2 = grid_parts(p, xs2, ys2, 0.01)
    X2, Y2 = np.meshgrid(xs2, ys2)
    ref = BOXES.part_at(np.c_[X2.ravel(), Y2.ravel()]).reshape(X2.shape)
    inner = (X2 > 0) & (X2 < 4) & (Y2 > 0) & (Y2 < 4)  # grid edge nodes are always walls
    assert np.array_equal(label2[inner], ref[inner])
    assert np.array_equal(free2[inner], ref[inner] == -1)


def test_field_interface_and_no_nan_inside():
    p = fn.NavigationProblem(ANNULUS, sigma=0.5, lam=0.05, alpha=1.0,
                             costs={"goal": 0.0, "wall": 20.0})
    g = solve_grid(p, 0.05)
    assert isinstance(g, GridField) and g.info["unknowns"] == g.free.sum()
    assert set(g.info["seconds"]) >= {"classify", "assemble", "solve"}
    # Ψ spans e^-400: V stays finite and positive at every free node
    assert np.all(np.isfinite(g.V)) and g.V[g.free].min() > 0 and g.V.max() > 15
    x = np.array([[1.0, 0.3], [0.0, -1.5], [5.0, 5.0]])
    v, grad, u = g.value(x), g.gradient(x), g.control(x)
    assert v.shape == (3,) and grad.shape == (3, 2) and u.shape == (3, 2)
    assert np.all(np.isfinite(v[:2])) and np.isnan(v[2]) and np.all(np.isnan(grad[2]))
    assert list(g.contains(x)) == [True, True, False]
    # V grows outward; the control points inward (toward the goal)
    assert np.all(np.einsum("nd,nd->n", grad[:2], x[:2]) > 0)
    assert np.all(np.einsum("nd,nd->n", u[:2], x[:2]) < 0)
    np.testing.assert_allclose(u[:2], -grad[:2] @ np.linalg.inv(p.control_cost).T)
    assert np.isscalar(g.value(x[0])) and g.gradient(x[0]).shape == (2,)


def test_errors_name_the_field():
    p = fn.NavigationProblem(ANNULUS)
    with pytest.raises(fn.ProblemError, match="h="):
        solve_grid(p, -1.0)
    with pytest.raises(fn.ProblemError, match="max_nodes"):
        solve_grid(p, 1e-4)
    with pytest.raises(fn.ProblemError, match="cross="):
        solve_grid(p, 0.1, cross="diagonal")
    skew = fn.NavigationProblem(ANNULUS, sigma=[[2.0, 0.9], [0.9, 0.5]])
    with pytest.raises(fn.ProblemError, match="diagonally dominant"):
        solve_grid(skew, 0.1, cross="monotone")
    # the central cross stencil has no maximum principle: with Ψ down to e^-20
    # at the wall it goes negative there, and that is an error, never a NaN V
    with pytest.warns(fn.FemnavWarning, match="central"), \
            pytest.raises(fn.SolverError, match="positivity"):
        solve_grid(skew, 0.1)
    mild = fn.NavigationProblem(ANNULUS, sigma=[[2.0, 0.9], [0.9, 0.5]], costs={"wall": 1.0})
    with pytest.warns(fn.FemnavWarning, match="central"):
        g = solve_grid(mild, 0.1)
    assert g.info["cross"] == "central" and np.all(np.isfinite(g.V))
    with pytest.raises(fn.SolverError, match="no free node"):
        solve_grid(p, 10.0)


def test_estimate_is_the_taxicab_eikonal_distance(monkeypatch):
    """The scaling W comes from femnav.linalg.estimate_value on the grid matrix: with
    Σ = I (a 4-neighbour stencil), q = α and every φ = 0 it is √(2αλ)·h times the
    taxicab distance to the nearest Dirichlet node (scipy's distance transform)."""
    from scipy.ndimage import distance_transform_cdt

    grid_mod = importlib.import_module("femnav.grid._fdm")
    seen = {}
    real = grid_mod.sweep_solve

    def spy(A, interior, bdofs, phi, W, lam, **kw):
        seen["W"] = np.array(W)
        return real(A, interior, bdofs, phi, W, lam, **kw)

    monkeypatch.setattr(grid_mod, "sweep_solve", spy)
    world = fn.World(fn.box((0, 0), (4, 3)), obstacles={"block": fn.rectangle((1, 1), (2, 2))},
                     goals={"dock": fn.rectangle((3, 2), (3.5, 2.5))})
    lam, alpha, h = 0.5, 3.0, 0.1
    p = fn.NavigationProblem(world, sigma=1.0, lam=lam, alpha=alpha,
                             costs={"goal": 0.0, "obstacle": 0.0, "wall": 0.0})
    g = solve_grid(p, h)
    steps = distance_transform_cdt(g.free, metric="taxicab")[g.free]
    W = seen["W"][: g.free.sum()]  # the unknowns come first, in np.nonzero(free) order
    assert steps.max() >= 8
    np.testing.assert_allclose(W, np.sqrt(2 * alpha * lam) * h * steps, rtol=1e-9)


def test_max_sweeps_is_checked():
    p = fn.NavigationProblem(ANNULUS)
    for bad in (0, -1, 2.5, "3"):
        with pytest.raises(fn.ProblemError, match="max_sweeps"):
            solve_grid(p, 0.2, max_sweeps=bad)
