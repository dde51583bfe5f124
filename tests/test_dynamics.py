"""The Navigation HJB from a control model (femnav.from_dynamics, femnav.certify) against theory.

* from_dynamics: λ from ``λ G R⁻¹ Gᵀ = B Σ_ε Bᵀ`` (scalar, matrix, state-dependent
  and degenerate models); unmatched models and a varying Σ(x) are rejected.
* River, 1D-reducible: a channel 0 ≤ y ≤ L with a uniform current c along y,
  a wall at y = 0 (φ₀) and the goal line y = L (φ = 0); the banks carry the exact
  V(y) as a callable cost, so V depends on y only. With Σ = σ²I, q = α:

      ½σ² Ψ'' + c Ψ' − (α/λ) Ψ = 0,   Ψ(0) = e^{−φ₀/λ},  Ψ(L) = 1,

  Ψ = A e^{m₊(y−L)} + B e^{m₋ y}, ``m± = (−c ± √(c² + 2σ²α/λ))/σ²`` — for α = 0
  ``Ψ'' + (2c/σ²)Ψ' = 0``, Ψ = A + B e^{−2cy/σ²}.
* Double integrator (Σ = diag(0, σ²)): boundary conditions per edge, M-matrix,
  convergence under refinement, and the optimality certificate at three starts.
"""

import numpy as np
import pytest

import femnav as fn
from femnav.mesh import grid_mesh
from femnav.paths import certify, rollouts
from femnav.problem import NO_CONDITION, Condition, from_dynamics
from femnav.fem import assemble, assemble_parts, dirichlet_data, make_basis

BOX = fn.World(fn.box((0, 0), (2, 2)), goals={"goal": fn.disc((1.5, 1.5), 0.2)})


# -- from_dynamics -----------------------------------------------------------------
def test_from_dynamics_scalar_and_matrix():
    p = from_dynamics(BOX, noise_cov=0.3, R=2.0)
    assert p.lam == pytest.approx(0.6, rel=1e-12) and np.allclose(p.sigma, 0.3 * np.eye(2))
    p = from_dynamics(BOX, G=2 * np.eye(2), noise_cov=0.3, R=1.0)  # 4λ = 0.3
    assert p.lam == pytest.approx(0.075, rel=1e-12)
    G = np.array([[1.0, 0.5], [0.0, 1.0]])
    R = np.array([[2.0, 0.3], [0.3, 1.0]])
    S = 0.7 * G @ np.linalg.solve(R, G.T)
    p = fn.NavigationProblem.from_dynamics(BOX, G=G, B=np.linalg.cholesky(S), noise_cov=1.0, R=R)
    assert p.lam == pytest.approx(0.7, rel=1e-10) and np.allclose(p.sigma, S)
    assert np.allclose(p.control_cost, R) and np.allclose(p.G, G) and not p.degenerate
    # degenerate: the double integrator, one control, noise on v only
    p = from_dynamics(BOX, f=lambda x: np.c_[x[:, 1], 0 * x[:, 0]], G=[[0.0], [1.0]],
                      B=[[0.0], [1.0]], noise_cov=0.25, R=4.0)
    assert p.lam == pytest.approx(1.0) and np.allclose(p.sigma, np.diag([0, 0.25]))
    assert p.degenerate and p.dirichlet == "exit" and p.control_cost.shape == (1, 1)


def test_from_dynamics_rejects_unmatched_and_varying():
    with pytest.raises(fn.ProblemError, match=r"mismatch 0\.514") as e:
        from_dynamics(BOX, B=np.diag([1.0, 2.0]), noise_cov=1.0, R=1.0)
    assert "λ = 2.5" in str(e.value)
    # matched pointwise (λ = 1) but Σ(x) = B Bᵀ varies: not supported, said so
    B = lambda x: np.stack([np.diag([1.0, 1.0 + xi[0]]) for xi in x])  # noqa: E731
    with pytest.raises(fn.ProblemError, match="varies over the domain"):
        from_dynamics(BOX, G=B, B=B, noise_cov=1.0, R=1.0)
    # a rotating actuator frame: G(x) = B(x) = Rot(θ(x)) keeps Σ constant -> accepted
    rot = lambda x: np.stack([[[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]  # noqa: E731
                              for a in 0.7 * x[:, 0]])
    p = from_dynamics(BOX, G=rot, B=rot, noise_cov=0.5, R=2.0, q=0.5,
                      costs={"goal": 0.0, "wall": 3.0})
    assert p.lam == pytest.approx(1.0) and callable(p.G)
    field = fn.solve(p, h=0.1)
    x = np.array([[0.5, 0.5], [1.2, 0.3]])
    u = -np.einsum("ndm,nd->nm", rot(x), field.gradient(x)) / 2.0
    assert np.allclose(field.control(x), u)
    # singular sigma and partial conditions only for degenerate problems
    with pytest.raises(fn.ProblemError, match="positive definite"):
        fn.NavigationProblem(BOX, sigma=np.diag([0.0, 1.0]))
    with pytest.raises(fn.ProblemError, match="without a condition"):
        fn.NavigationProblem(BOX, costs={"wall": NO_CONDITION})


# -- river, 1D-reducible -----------------------------------------------------------
L, PHI0 = 2.0, 2.0
CHANNEL = fn.World(fn.box((0, 0), (1, L + 0.5)), goals={"gate": fn.rectangle((0, L), (1, L + 0.5))})


def channel_value(y, c, s2, lam, alpha):
    """Exact V(y) = −λ log Ψ(y) of the 1D channel (module docstring)."""
    root = np.sqrt(c * c + 2 * s2 * alpha / lam)
    mp, mm = (-c + root) / s2, (-c - root) / s2
    A, B = np.linalg.solve([[np.exp(-mp * L), 1.0], [1.0, np.exp(mm * L)]],
                           [np.exp(-PHI0 / lam), 1.0])
    return -lam * np.log(A * np.exp(mp * (y - L)) + B * np.exp(mm * y))


@pytest.mark.parametrize("c,alpha", [(1.0, 0.0), (-1.0, 0.0), (2.0, 0.5)])
def test_river_channel_exact(c, alpha):
    s2, lam = 0.5, 0.5
    exact = lambda x: channel_value(x[:, 1], c, s2, lam, alpha)  # noqa: E731
    prob = from_dynamics(CHANNEL, f=lambda x: np.c_[0 * x[:, 0], np.full(len(x), c)],
                         noise_cov=s2, R=1.0, q=alpha, costs={"gate": 0.0, "wall": exact})
    hs, errs = (0.1, 0.05, 0.025), []
    for h in hs:
        field = fn.solve(prob, h=h)
        p = field.mesh.p.T
        errs.append(np.max(np.abs(field.psi - np.exp(-exact(p) / lam))))
    rate = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    assert rate >= 1.2 and errs[-1] < 1e-3, (errs, rate)
    # the current matters: the solution with the current reversed is far off
    assert np.max(np.abs(field.V - channel_value(p[:, 1], -c, s2, lam, alpha))) > 0.5


# -- double integrator -------------------------------------------------------------
VM, XG, GH = 2.0, 3.0, 0.1
RAIL = fn.World(fn.box((-1, -VM), (5, VM)),
                obstacles={"left": fn.rectangle((-1, -VM - 1), (0, VM + 1)),
                           "right": fn.rectangle((4, -VM - 1), (5, VM + 1))},
                goals={"goal": fn.rectangle((XG - GH, -GH), (XG + GH, GH))})
STARTS = np.array([[1.0, 0.0], [2.0, 1.0], [3.5, -1.0]])


def rail_problem(**costs):
    return from_dynamics(RAIL, f=lambda x: np.c_[x[:, 1], 0 * x[:, 1]], G=[[0.0], [1.0]],
                         B=[[0.0], [1.0]], noise_cov=0.25, R=1.0, q=1.0,
                         costs={"goal": 0.0, "obstacle": 10.0, "wall": 10.0, **costs})


def test_double_integrator_boundary_conditions_and_m_matrix():
    prob = rail_problem()
    wm = grid_mesh(RAIL, 0.1)
    basis = make_basis(wm, 1)
    dofs, _ = dirichlet_data(prob, wm, basis)
    x = wm.mesh.p.T
    fixed = np.zeros(len(x), bool)
    fixed[dofs] = True
    on = lambda name: np.unique(wm.mesh.facets[:, wm.mesh.boundaries[name]])  # noqa: E731
    left, right, speed, goal = on("left"), on("right"), on("wall"), on("goal")
    left, right = np.setdiff1d(left, speed), np.setdiff1d(right, speed)  # corners: on v = ±2
    assert np.array_equal(fixed[left], x[left, 1] <= 0)      # p = 0: only moving out
    assert np.array_equal(fixed[right], x[right, 1] >= 0)    # p = 4: only moving out
    assert fixed[speed].all()                                # v = ±v_max: diffusion acts
    gx, gv = x[goal].T
    face_v = np.isclose(np.abs(gv), GH)
    expect = face_v | (np.isclose(gx, XG - GH) & (gv >= 0)) | (np.isclose(gx, XG + GH) & (gv <= 0))
    assert np.array_equal(fixed[goal], expect)
    # interior rows: an M-matrix with zero row sums (upwinded drift, aligned mesh)
    A = assemble(prob, basis, parts=assemble_parts(prob, basis)).tocsr()
    inner = np.setdiff1d(np.arange(len(x)), dofs)
    Ai = A[inner]
    off = Ai.copy()
    off[np.arange(len(inner)), inner] = 0
    diag = A.diagonal()[inner]
    assert off.max() <= 1e-12 * diag.max()
    assert np.all(np.asarray(Ai.sum(axis=1)).ravel() >= np.full(len(inner), -1e-10) * diag)
    # the same conditions by hand (Condition / NO_CONDITION) give the same V
    goal_where = lambda y: (np.isclose(np.abs(y[:, 1]), GH) | (np.isclose(y[:, 0], XG - GH)  # noqa
                            & (y[:, 1] >= 0)) | (np.isclose(y[:, 0], XG + GH) & (y[:, 1] <= 0)))
    hand = rail_problem(left=Condition(10.0, lambda y: y[:, 1] <= 0),
                        right=Condition(10.0, lambda y: y[:, 1] >= 0),
                        goal=Condition(0.0, goal_where))
    hand = fn.NavigationProblem(RAIL, sigma=hand.sigma, lam=hand.lam, alpha=1.0,
                                drift=hand.drift, costs=hand.costs, R=hand.R, G=hand.G,
                                degenerate=True)  # dirichlet="all": only the masks decide
    V1, V2 = fn.solve(prob, mesh=wm).V, fn.solve(hand, mesh=wm).V
    assert np.max(np.abs(V1 - V2)) < 1e-9
    # a NaN from a user cost is still an error, and a generic mesh is flagged
    with pytest.raises(fn.ProblemError, match="non-finite"):
        fn.solve(rail_problem(left=lambda y: np.full(len(y), np.nan)), mesh=wm)
    with pytest.warns(fn.FemnavWarning, match="positive off-diagonal"):
        try:
            fn.solve(prob, mesh=fn.mesh_world(RAIL, 0.1))
        except fn.SolverError:
            pass  # lost positivity: the reason for the aligned grid


def test_double_integrator_converges():
    prob = rail_problem()
    V = [fn.solve(prob, h=h).value(STARTS) for h in (0.1, 0.05, 0.025)]
    d1, d2 = np.abs(V[1] - V[0]), np.abs(V[2] - V[1])
    assert np.all(d2 < 0.75 * d1) and np.all(d2 < 0.12), (V, d1, d2)
    f = fn.solve(prob, h=0.1)
    assert np.allclose(f.control(STARTS), -f.gradient(STARTS)[:, 1:])  # u* = −R⁻¹Gᵀ∇V


@pytest.mark.slow
def test_double_integrator_certificate():
    """E[∫(q + ½u*²)dt + φ] = V(x0) within 3 SE + 2|V_h − V_2h| (the discretisation
    error estimate of a scheme of order ≥ 0.6; measured order ≈ 0.75, and dt = 4e-3
    moved the mean cost by < 0.02 against dt = 1e-3)."""
    prob = rail_problem()
    field = fn.solve(prob, mesh=grid_mesh(RAIL, (0.0125, 0.025)))
    coarse = fn.solve(prob, mesh=grid_mesh(RAIL, (0.025, 0.05)))
    tol = 2 * np.abs(field.value(STARTS) - coarse.value(STARTS))
    cert = certify(field, STARTS, n_paths=3000, seed=0, dt=0.004, feynman_kac=False)
    assert np.all(cert.timeout == 0) and np.all(cert.success > 0.99)
    assert np.all(cert.holds(tol)), (str(cert), tol)
    assert np.all(tol < 0.06 * cert.value)
    # the test can fail: a half-strength feedback costs clearly more
    half = rollouts(field, STARTS[:2], 1000, dt=0.004, seed=3,
                    policy=lambda x: 0.5 * field.control(x))
    m, se = half.per_start(half.cost, half.outcome != "timeout")
    assert np.all(m > cert.mean_cost[:2] + 3 * np.hypot(se, cert.cost_stderr[:2]) + tol[:2])
    # Feynman–Kac near the goal (Ψ not tiny): V_FK = −λ log Ψ_FK against V_h
    fk = certify(field, [2.7, 0.3], n_paths=3000, seed=4, dt=0.004)
    V_fk = -prob.lam * np.log(fk.psi_mc[0])
    se_v = prob.lam * fk.psi_stderr[0] / fk.psi_mc[0]
    tol_fk = 2 * abs(fk.value[0] - coarse.value([2.7, 0.3]))
    assert abs(V_fk - fk.value[0]) <= 3 * se_v + tol_fk, (str(fk), tol_fk)


