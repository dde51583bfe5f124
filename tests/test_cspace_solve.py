"""The C-space solve on femnav's one solve driver: the problem's arguments (or a
problem built by the user), the θ-circle embedding of the shortest-path estimate,
the 3D solver choice, and its validators."""

import numpy as np
import pytest
import scipy.sparse as sp

import femnav as fn
import femnav.linalg as pde
from femnav.cspace import DIRECT_LIMIT_3D, TWO_PI, CSpace, RigidRobot, solve_cspace

A_IN, B_OUT = 0.5, 2.0
WORLD = fn.World(fn.disc((0, 0), B_OUT), goals={"goal": fn.disc((0, 0), A_IN)})
SPACE = CSpace(RigidRobot([fn.rectangle((-0.2, -0.1), (0.3, 0.1))]), WORLD)
PARAMS = dict(sigma=1.0, lam=0.5, alpha=0.3, costs={"goal": 0.0, "wall": 2.0})
MESH = dict(h=0.3, n_theta=6)


@pytest.fixture(scope="module")
def base():
    return solve_cspace(SPACE, **PARAMS, **MESH)


def test_problem_argument_is_the_keyword_form(base):
    problem = fn.NavigationProblem(SPACE, **PARAMS)
    f = solve_cspace(SPACE, problem=problem, mesh=base.mesh)
    assert f.problem is problem
    np.testing.assert_array_equal(f.V, base.V)
    with pytest.raises(fn.ProblemError, match="not both"):
        solve_cspace(SPACE, problem=problem, sigma=2.0, **MESH)
    with pytest.raises(fn.ProblemError, match="world must be this cspace"):
        solve_cspace(SPACE, problem=fn.NavigationProblem(WORLD), **MESH)


def test_control_matrix_reaches_the_field(base):
    """G = 2I, R = 4λΣ⁻¹ keeps the noise matched (λGR⁻¹Gᵀ = Σ), so V is the same and
    u* = −R⁻¹Gᵀ∇V is half the G = I control."""
    lam = PARAMS["lam"]
    f = solve_cspace(SPACE, G=2 * np.eye(3), R=4 * lam * np.eye(3), mesh=base.mesh, **PARAMS)
    np.testing.assert_array_equal(f.V, base.V)
    rng = np.random.default_rng(3)
    r, phi = rng.uniform(A_IN + 0.2, B_OUT - 0.2, 50), rng.uniform(0, TWO_PI, 50)
    P = np.c_[r * np.cos(phi), r * np.sin(phi), rng.uniform(0, TWO_PI, 50)]
    u0 = base.control(P)
    assert np.all(np.linalg.norm(u0[:, :2], axis=1) > 1e-3)
    np.testing.assert_allclose(f.control(P), 0.5 * u0, rtol=1e-12, atol=1e-14)
    with pytest.warns(fn.FemnavWarning, match="matched noise"):
        solve_cspace(SPACE, G=np.eye(3), R=np.eye(3), mesh=base.mesh, **PARAMS)


def test_exit_rule_with_positive_definite_sigma_imposes_every_boundary_value(base):
    """With Σ SPD the diffusion exits everywhere (nᵀΣn > 0): dirichlet="exit" on a
    degenerate=True problem is the plain Dirichlet problem."""
    f = solve_cspace(SPACE, degenerate=True, dirichlet="exit", mesh=base.mesh, **PARAMS)
    np.testing.assert_allclose(f.V, base.V, rtol=1e-12, atol=1e-12)
    assert f.info["unknowns"] == base.info["unknowns"]


def test_theta_embedding_of_the_estimate():
    """A ring of n nodes θ_k = 2πk/n: embedded on the circle of radius ℓ, every edge
    (the seam's too) is the chord 2ℓ sin(π/n), and q is taken at the angular midpoint
    (θ_{n-1} + 2π)/2 across the seam; without the embedding the seam is 2π(n−1)/n long."""
    n, ell, lam, phi0 = 12, 0.7, 0.5, 0.25
    world = fn.World(fn.box((0, 0), (7, 1)), goals={"goal": fn.disc((6, 0.5), 0.2)})
    problem = fn.NavigationProblem(world, lam=lam, q=lambda x: 1.0 + np.cos(x[:, 0]))
    th = TWO_PI * np.arange(n) / n
    i = np.arange(n)
    A = sp.csr_matrix((-np.ones(n), (i, (i + 1) % n)), shape=(n, n))  # the ring
    x4 = np.c_[ell * np.cos(th), ell * np.sin(th)]

    def back(z):
        return np.c_[np.mod(np.arctan2(z[:, 1], z[:, 0]), TWO_PI), np.zeros(len(z))]

    W = pde.estimate_value(problem, A, x4, np.array([0]), np.array([phi0]), sigma=np.eye(2),
                           to_x=back)
    # by hand: edge k joins θ_k and θ_{k+1}, midpoint angle π(2k + 1)/n (also for the seam)
    mid = np.pi * (2 * i + 1) / n
    w = np.sqrt(2 * lam * (1 + np.cos(mid))) * 2 * ell * np.sin(np.pi / n)
    forward = np.r_[0.0, np.cumsum(w[:-1])]  # 0 → 1 → … → k
    backward = np.r_[0.0, np.cumsum(w[::-1])[:-1][::-1]]  # 0 → n−1 → … → k
    expect = phi0 + np.minimum(forward, backward)
    np.testing.assert_allclose(W, expect, rtol=1e-9, atol=1e-9)
    # the seam matters: in θ itself (no embedding) node n−1 is far from node 0
    flat = pde.estimate_value(problem, A, np.c_[th, np.zeros(n)], np.array([0]),
                              np.array([phi0]), sigma=np.eye(2))
    assert flat[-1] - phi0 > 2 * (W[-1] - phi0)


def test_solver_choice_is_the_3d_one(base):
    """One DIRECT_LIMIT_3D (femnav.pde's); "auto" multigrid in 3D is Ruge–Stüben,
    and the AMG solve agrees with the direct one."""
    assert DIRECT_LIMIT_3D == pde.DIRECT_LIMIT_3D
    assert base.info["unknowns"] <= DIRECT_LIMIT_3D and base.info["solver"] == "direct"
    drift = dict(drift=lambda z: np.c_[0.3 + 0 * z[:, 0], 0 * z[:, 1], 0.2 + 0 * z[:, 2]])
    d = solve_cspace(SPACE, mesh=base.mesh, **PARAMS, **drift)
    a = solve_cspace(SPACE, mesh=base.mesh, solver="amg", tol=1e-12, **PARAMS, **drift)
    assert a.info["solver"] == "amg" and a.info["method"].startswith("rs-")
    np.testing.assert_allclose(a.V, d.V, rtol=1e-8, atol=1e-8)
    assert np.max(np.abs(d.V - base.V)) > 1e-3  # the drift does change V


def test_validators(base):
    f = solve_cspace(SPACE, **PARAMS, h=np.float32(0.3), n_theta=6)  # numpy scalars are numbers
    g = solve_cspace(SPACE, **PARAMS, h=float(np.float32(0.3)), n_theta=6)
    np.testing.assert_array_equal(f.V, g.V)
    with pytest.raises(fn.ProblemError, match="h="):
        solve_cspace(SPACE, **PARAMS, h=0.0, n_theta=6)
    with pytest.raises(fn.ProblemError, match="max_sweeps"):
        solve_cspace(SPACE, **PARAMS, mesh=base.mesh, max_sweeps=0)
