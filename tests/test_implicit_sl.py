"""The semi-Lagrangian grid chain (``scheme="semi-lagrangian"``, :mod:`femnav.grid._sl`)."""

import sys
from pathlib import Path

import numpy as np
import pytest

import femnav as fn
from femnav.errors import ProblemError
from femnav.grid import solve_implicit
from femnav.grid._solve import _classify
from femnav.grid._sl import sl_rows, sl_steps
from femnav.grid._stencil import grid_axes

sys.path.insert(0, str(Path(__file__).parent))
from test_implicit_boundary import _front_problem  # noqa: E402

# a goal at a corner node (a world needs one, and a declared goal must hold a node), with
# the exact solution as its cost: the walls carry the exact solution
FAR = {"corner": lambda X: np.hypot(X[:, 0], X[:, 1]) - 0.01}


def _exponential(lam=0.5, s2=0.5, c=1.0, a=(1.0, 1.0)):
    """Drift c along x, noise s2 on y only, q such that Ψ = exp(a·x − 2) solves
    ``c Ψ_x + ½ s2 Ψ_yy = (q/λ) Ψ``: V = λ(2 − a·x) exactly, imposed on the walls."""
    a = np.asarray(a)
    q = lam * (c * a[0] + 0.5 * s2 * a[1] ** 2)
    world = fn.ImplicitWorld(bounds=[(0, 1), (0, 1)], goals=FAR)
    phi = lambda X: lam * (2 - X @ a)  # noqa: E731
    prob = fn.NavigationProblem(
        world, sigma=np.diag([0.0, s2]), lam=lam, alpha=q, degenerate=True,
        drift=lambda X: np.c_[np.full(len(X), c), np.zeros(len(X))],
        costs={"wall": phi, "corner": phi})
    return prob, phi


def test_an_exponential_solution_converges_at_first_order():
    """Transport in x, noise in y: the nodal error halves with h (measured 0.021, 0.011,
    0.0060: rates 0.90, 0.92; the upwind rows: 0.010, 0.0054, 0.0027). With the noise
    step interpolated between nodes (1.5 cells) instead of landing on them, the variance
    was 11 % too large at every h: 0.019, 0.011, 0.0074, 0.0065 down to h = 0.0125
    (rates 0.78 → 0.2)."""
    prob, phi = _exponential()
    err = []
    for h in (0.1, 0.05, 0.025):
        f = solve_implicit(prob, h, scheme="semi-lagrangian")
        X = f.origin + np.argwhere(f.free) * f.h
        err.append(np.max(np.abs(f.V[f.free] - phi(X))))
    rates = np.log2(np.array(err[:-1]) / np.array(err[1:]))
    assert np.all(rates > 0.7), (err, rates)
    assert err[-1] < 0.008, err


@pytest.mark.parametrize("seed", range(6))
def test_rows_are_an_m_matrix_with_the_moments_of_the_step(seed):
    """Random drifts in 3D, noise on one axis: every weight is ≥ 0; with q = 0 the weights
    of a row sum to 1; at rows whose step stays inside, the first moment is fΔt and the
    noise axis's second moment Σ_kk Δt exactly (the multilinear weights reproduce
    linear functions; the noise lands on nodes)."""
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(3, 3)) * rng.uniform(0.2, 5.0)
    M[2] = 0.0  # no drift along the noisy axis
    world = fn.ImplicitWorld(bounds=[(-1, 1)] * 3, goals={"g": lambda X: np.linalg.norm(
        X - 0.5, axis=1) - 0.2})
    s2 = rng.uniform(0.05, 2.0)
    prob = fn.NavigationProblem(world, sigma=np.diag([0.0, 0.0, s2]), lam=0.3,
                                degenerate=True, drift=lambda X: X @ M.T,
                                costs={"g": 0.0, "wall": 2.0})
    origin, hs, shape = grid_axes(world, 0.1)
    free, phi_node = _classify(prob, origin, hs, shape, exit_costs=True)
    A, x, _, _ = sl_rows(prob, origin, hs, shape, free, phi_node)
    nf = int(free.sum())
    X = x[:nf]
    dt, _, _ = sl_steps(prob.drift_at(X), prob.sigma, hs)
    W = -A[:nf].tocsr().multiply(dt[:, None])  # step probabilities (diagonal: own − 1)
    W = W.tolil()
    W.setdiag(W.diagonal() + 1.0)
    W = W.tocsr()
    assert W.data.min() >= -1e-15
    assert np.allclose(np.asarray(W.sum(axis=1)).ravel(), 1.0, atol=1e-12)
    inner = np.asarray(W[:, nf:].sum(axis=1)).ravel() == 0  # no boundary value touched
    assert inner.sum() > 1000
    Wi = W[inner]
    m1 = Wi @ x - X[inner]
    assert np.allclose(m1, prob.drift_at(X[inner]) * dt[inner, None], atol=1e-12)
    m2 = Wi @ x[:, 2] ** 2 - X[inner, 2] ** 2  # E[(x + ξ)²] − x² = Σ_kk Δt
    assert np.allclose(m2, s2 * dt[inner], rtol=1e-10, atol=1e-14)


def _front_nodes(deg):
    """The semi-Lagrangian solve of the front at ``deg``: per free node (x, y) its V, the
    exact V, the distance across the drift to the characteristics through the goal's
    corners, and whether it lies in the goal."""
    prob, exact = _front_problem(np.deg2rad(deg))
    fld = solve_implicit(prob, (0.05, 0.05, 0.25), scheme="semi-lagrangian")
    i, j = np.nonzero(fld.free[:, :, 0])
    P = fld.origin[:2] + np.c_[i, j] * fld.h[:2]
    c, s = np.cos(np.deg2rad(deg)), np.sin(np.deg2rad(deg))
    corners = np.array([[0.8, 1.6], [0.8, 2.0], [1.6, 1.6], [1.6, 2.0]])
    d = np.min(np.abs((P[:, None, :] - corners[None]) @ np.array([-s, c])), axis=1)
    in_goal = (np.abs(P[:, 0] - 1.2) <= 0.4 + 1e-9) & (np.abs(P[:, 1] - 1.8) <= 0.2 + 1e-9)
    return fld.V[i, j, 0], exact(P), d, in_goal


@pytest.mark.parametrize("deg", [45.0, 135.0])
def test_transport_along_a_diagonal_is_exact(deg):
    """The front of :func:`test_implicit_boundary._front_problem`: steps of two cells along
    a lattice diagonal land on nodes, so V at the nodes is exact (the upwind rows: 0.30
    and 0.33 below it on the costly side, the first-order error along the drift)."""
    V, Ve, d, _ = _front_nodes(deg)
    off = d > 1e-9  # not on a characteristic that grazes a corner of the goal
    assert off.sum() > 1000
    # (exact() samples the characteristic every 1e−4)
    assert np.max(np.abs(V - Ve)[off]) < 1e-3


def test_bad_schemes_are_refused():
    prob, _ = _exponential()
    with pytest.raises(ProblemError, match="scheme='upwind'"):
        fn.solve(fn.NavigationProblem(prob.world, sigma=[[0.5, 0.1], [0.1, 0.5]], lam=0.5,
                                      costs={"wall": 1.0}), 0.1, scheme="semi-lagrangian")
    with pytest.raises(ProblemError, match="is not one of"):
        fn.solve(prob, 0.1, scheme="lagrange")
    world = fn.World(fn.box((0, 0), (2, 2)), goals={"g": fn.disc((1, 1), 0.3)})
    with pytest.raises(ProblemError, match="only an ImplicitWorld"):
        fn.solve(fn.NavigationProblem(world), 0.5, scheme="semi-lagrangian")
    with pytest.raises(ProblemError, match="is not one of"):
        fn.solve(fn.NavigationProblem(world), 0.5, scheme="lagrange")
    free = fn.NavigationProblem(prob.world, sigma=np.diag([0.0, 0.5]), lam=0.5,
                                degenerate=True, drift=prob.drift,
                                costs={"wall": fn.NO_CONDITION})
    with pytest.raises(ProblemError, match="no cost"):
        fn.solve(free, 0.1, scheme="semi-lagrangian")


def test_a_front_between_lattice_directions():
    """At 30° the steps end between nodes. On the cheap side (V = the travel time to the
    goal) the error is that of the interpolation only: measured 0.033 (upwind rows 0.23).
    On the costly side the interpolant still mixes in the goal side: with λ = 0.25 a weight
    w of it lowers V by up to φ − λ log(1/w); measured mean 1.21 below the exact V over the
    nodes two cells or more from the front (upwind 1.91), the largest 9.8 (upwind 10.4)."""
    V, Ve, d, in_goal = _front_nodes(30.0)
    far = (d >= 0.1) & ~in_goal
    cheap, costly = far & (Ve < 10), far & (Ve > 10)
    assert cheap.sum() > 100 and costly.sum() > 100
    assert np.max(np.abs(V - Ve)[cheap]) < 0.1
    assert np.mean((Ve - V)[costly]) < 1.5


def _double_integrator():
    """A planar double integrator (noise and control on the velocity only, λ = 0.25, q = 1)
    with one disc |p − (2, 2)| < 0.5 (φ = 10) and a goal at rest near (3.3, 3.4)."""
    disc = lambda X: np.hypot(X[:, 0] - 2.0, X[:, 1] - 2.0) - 0.5  # noqa: E731

    def goal(X):
        dp = np.hypot(X[:, 0] - 3.3, X[:, 1] - 3.4) - 0.3
        dv = np.hypot(X[:, 2], X[:, 3]) - 0.3
        return np.hypot(np.maximum(dp, 0), np.maximum(dv, 0)) + np.minimum(np.maximum(dp, dv), 0)

    world = fn.ImplicitWorld(bounds=[(0, 4), (0, 4), (-1.5, 1.5), (-1.5, 1.5)],
                             obstacles={"disc": disc}, goals={"goal": goal})
    G = np.r_[np.zeros((2, 2)), np.eye(2)]
    return fn.NavigationProblem.from_dynamics(
        world, f=lambda X: np.c_[X[:, 2:], np.zeros((len(X), 2))], G=G, B=G, noise_cov=0.25,
        R=1.0, q=1.0, costs={"goal": 0.0, "obstacle": 10.0, "wall": 10.0})


def test_a_double_integrator_on_a_disc_moving_in_has_the_cost_of_the_disc():
    """At 10⁻³ from the disc and moving into it at 0.5–1.2 the robot cannot brake (that
    costs w³/4d ≥ 30) and hits at once: V = φ = 10 up to the running cost. The fixed
    steps give it (median over 400 states: measured 10.04, 10th percentile 7.8); the
    upwind rows' chain hops at random times and brakes in its model: median 4.88 on this
    grid (on ex11's grid, h_p = 0.1: 10.02 against 6.40; its upwind closed loop hit the
    discs in 27 % of the paths)."""
    prob = _double_integrator()
    rng = np.random.default_rng(0)
    a = rng.uniform(0, 2 * np.pi, 400)
    nrm = np.c_[np.cos(a), np.sin(a)]
    w, t = rng.uniform(0.5, 1.2, 400), rng.uniform(-0.5, 0.5, 400)
    X = np.c_[2.0 + 0.501 * nrm, -w[:, None] * nrm + t[:, None] * np.c_[-nrm[:, 1], nrm[:, 0]]]
    fld = fn.solve(prob, (0.2, 0.2, 0.3, 0.3), scheme="semi-lagrangian")
    med = np.median(fld.value(X))
    assert abs(med - 10.0) < 0.25, med


def test_a_grid_over_the_entry_budget_is_refused(monkeypatch):
    import femnav.grid._sl as sl

    prob, _ = _exponential()
    monkeypatch.setattr(sl, "_MAX_ENTRIES", 1000)
    with pytest.raises(ProblemError, match="use a larger h or scheme='upwind'"):
        fn.solve(prob, 0.05, scheme="semi-lagrangian")
