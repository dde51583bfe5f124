"""Implicit worlds: Shortley–Weller boundary nodes and degenerate noise on the grid."""

import numpy as np
import pytest

import femnav as fn
from femnav.mesh import grid_mesh
from femnav.grid import solve_implicit
from test_implicit import shell, shell_error


def test_shortley_weller_shell_is_second_order_and_the_staircase_first():
    """3D shell, exact Ψ = A + B/r: mean error at points ≥ 0.05 from the spheres
    (measured: signed distances 0.0056 → 0.0014, rate 2.03; predicates 0.131 →
    0.0665, rate 0.98)."""
    rate = {}
    for pred in (False, True):
        e = [shell_error(fn.solve(shell(3, predicate=pred), h), 3, margin=0.05)[1]
             for h in (0.1, 0.05)]
        rate[pred] = np.log2(e[0] / e[1])
        if not pred:
            assert e[1] < 0.003, e
    assert rate[False] > 1.7 and 0.7 < rate[True] < 1.3, rate


def test_shortley_weller_in_four_dimensions():
    """4D shell at h = 0.1 (measured mean error 0.0084 with signed distances,
    0.154 with predicates; max 0.065 against 0.34)."""
    sdf, pred = (shell_error(fn.solve(shell(4, predicate=p), 0.1), 4, margin=0.05)
                 for p in (False, True))
    assert sdf[1] < 0.02 and sdf[0] < 0.15, sdf
    assert pred[1] > 5 * sdf[1], (sdf, pred)


def test_four_dimensional_collisions_stay_within_the_exit_bound():
    """P(collision) ≤ e^{−(φ−V)/λ} (V of the obstacle exit; here within 3 SE of
    the binomial), and the closed-loop cost is V within 3 SE + the bias of the same
    rollouts under the exact control (Ψ = A + B r⁻², same seed and dt) + the
    grid's |V_h − V_1.5h|. Measured at h = 0.1 (Brownian bridge on the grid's
    domain, wall layer of the cut cells): collisions 0.15 % and 0.20 % against a
    bound of 0.19 % (the staircase: 3.4 %); V 0.858 (exact 0.868); cost − V_exact
    0.059 and 0.063 ± 0.015 at dt and dt/2 (the exact control: 0.04–0.07 over
    four seeds; without the bridge 0.18 and 0.15)."""
    world = fn.ImplicitWorld(bounds=[(-1.05, 1.05)] * 4,
                             obstacles={"outside": lambda X: 1.0 - np.linalg.norm(X, axis=1)},
                             goals={"goal": lambda X: np.linalg.norm(X, axis=1) - 0.3})
    problem = fn.NavigationProblem(world, sigma=0.5, lam=0.5,
                                   costs={"goal": 0.0, "outside": 4.0, "wall": 4.0})
    x0 = np.array([0.6, 0.0, 0.0, 0.0])
    fine = fn.solve(problem, 0.1)
    V0 = float(fine.value(x0))
    disc = abs(V0 - float(fn.solve(problem, 0.15).value(x0)))
    n = 4000
    r1 = fine.simulate(x0, n_paths=n, seed=0)
    r2 = fine.simulate(x0, n_paths=n, seed=1, dt=r1.dt / 2)
    bound = np.exp(-(4.0 - V0) / 0.5)
    for r in (r1, r2):
        coll = np.mean(r.outcome == "collision")
        assert coll <= bound + 3 * np.sqrt(bound * (1 - bound) / n), (coll, bound)
    gb = np.exp(-4.0 / 0.5)
    B = (1 - gb) / (0.3 ** -2 - 1.0)
    A = 1 - B * 0.3 ** -2

    def exact_u(X):  # u* = λ∇Ψ/Ψ (R = λΣ⁻¹ = I)
        r = np.linalg.norm(X, axis=1, keepdims=True)
        return 0.5 * (-2 * B * r ** -4 * X) / (A + B * r ** -2)

    v_exact = -0.5 * np.log(A + B * 0.6 ** -2)
    rx = fine.simulate(x0, n_paths=n, seed=1, dt=r1.dt / 2, policy=exact_u)
    bias = abs(rx.mean_cost - v_exact)
    assert abs(r2.mean_cost - V0) <= 3 * r2.cost_stderr + bias + abs(V0 - v_exact) + disc


def test_degenerate_transport_has_no_inflow_condition():
    """Σ = diag(0, s), drift (c, 0), q = α: Ψ = e^{μ(x−1)}(1 + v), μ = α/(λc), is
    exact. φ = −λ log Ψ on the walls except the inflow face x = 0, where a
    wrong φ (0 or 50) must not matter. The upwinded transport is first order
    (measured max error 0.0057, 0.0029 at h = 0.05, 0.025)."""
    lam, s, c, alpha = 0.5, 0.5, 1.0, 0.5
    mu = alpha / (lam * c)

    def psi(X):
        return np.exp(mu * (X[:, 0] - 1.0)) * (1.0 + X[:, 1])

    # a goal at the outflow corner node, costing the exact solution (a world needs a goal,
    # and a declared goal must hold a node)
    world = fn.ImplicitWorld(bounds=[(0, 1), (0, 1)],
                             goals={"corner": lambda X: np.hypot(X[:, 0] - 1, X[:, 1] - 1) - 0.01})

    def problem(inflow):
        return fn.NavigationProblem(
            world, sigma=np.diag([0.0, s]), lam=lam, alpha=alpha, degenerate=True,
            dirichlet="exit", drift=lambda X: np.c_[np.full(len(X), c), np.zeros(len(X))],
            costs={"wall": lambda X: np.where(X[:, 0] <= 1e-12, inflow, -lam * np.log(psi(X))),
                   "corner": lambda X: -lam * np.log(psi(X))})

    X = np.random.default_rng(0).uniform(0.05, 0.95, (2000, 2))
    err = []
    for h in (0.05, 0.025):
        f, g = fn.solve(problem(50.0), h), fn.solve(problem(0.0), h)
        assert np.array_equal(f.V[f.free], g.V[g.free])
        err.append(np.abs(f.value(X) + lam * np.log(psi(X))).max())
    assert err[1] < 0.004 and 0.8 < np.log2(err[0] / err[1]) < 1.3, err


def test_degenerate_double_integrator_agrees_with_the_finite_elements():
    """ex08's rail (p, v), noise on v only: the grid and the P1 solution on the
    right-triangle grid agree within the sum of their h-vs-2h differences
    (measured at (0.025, 0.05): V(1, 0) = 4.197 P1, 4.241 grid)."""
    P, VM, PG, GH, WALL = 4.0, 2.0, 3.0, 0.1, 10.0
    starts = np.array([[1.0, 0.0], [2.0, 1.0], [3.5, -1.0], [2.7, 0.3], [3.3, 1.2]])
    fem_world = fn.World(
        fn.box((-1, -VM), (P + 1, VM)),
        obstacles={"left": fn.rectangle((-1, -VM - 1), (0, VM + 1)),
                   "right": fn.rectangle((P, -VM - 1), (P + 1, VM + 1))},
        goals={"goal": fn.rectangle((PG - GH, -GH), (PG + GH, GH))})

    def box_sdf(X):
        q = np.abs(X - [PG, 0.0]) - GH
        return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)

    grid_world = fn.ImplicitWorld(bounds=[(0, P), (-VM, VM)], goals={"goal": box_sdf})
    kw = dict(f=lambda x: np.c_[x[:, 1], np.zeros(len(x))], G=[[0.0], [1.0]], B=[[0.0], [1.0]],
              noise_cov=0.25, R=1.0, q=1.0, costs={"goal": 0.0, "obstacle": WALL, "wall": WALL})
    pf = fn.NavigationProblem.from_dynamics(fem_world, **kw)
    pg = fn.NavigationProblem.from_dynamics(grid_world, **kw)
    assert pg.degenerate and pg.dirichlet == "exit"
    vf, vg = {}, {}
    for g in ((0.05, 0.1), (0.025, 0.05)):
        vf[g] = fn.solve(pf, mesh=grid_mesh(fem_world, g)).value(starts)
        vg[g] = solve_implicit(pg, g).value(starts)
    a, b = (0.025, 0.05), (0.05, 0.1)
    tol = np.abs(vf[a] - vf[b]) + np.abs(vg[a] - vg[b])
    assert np.all(np.abs(vf[a] - vg[a]) <= tol), (vf, vg)


def test_general_sigma_on_the_diagonal_stencil_converges_to_the_exact_solution():
    """3D shell between the Σ-ellipsoids ρ = 0.25 and ρ = 1, ρ = |x|_{Σ⁻¹}, with a
    full Σ: Ψ = A + B/ρ solves Tr(Σ∇²Ψ) = 0. The stencil takes face diagonals
    (Σ = Σ w_e e eᵀ, w ≥ 0). Measured: max error 0.029 → 0.0071, mean 0.0051 →
    0.0012 from h = 0.1 to 0.05 (the parts are level sets of ρ, not distances:
    the crossings need only their zeros)."""
    lam, phi_b, a, b = 1.0, 3.0, 0.25, 1.0
    S = np.array([[1, .3, .2], [.3, 1, .25], [.2, .25, 1]])
    Si = np.linalg.inv(S)

    def rho(X):
        return np.sqrt(np.einsum("ni,ij,nj->n", X, Si, X))

    ext = 1 / np.sqrt(np.linalg.eigvalsh(Si).min()) + 0.05
    world = fn.ImplicitWorld(bounds=[(-ext, ext)] * 3, obstacles={"out": lambda X: b - rho(X)},
                             goals={"g": lambda X: rho(X) - a})
    problem = fn.NavigationProblem(world, sigma=S, lam=lam,
                                   costs={"g": 0.0, "out": phi_b, "wall": phi_b})
    gb = np.exp(-phi_b / lam)
    B = (1 - gb) / (1 / a - 1 / b)
    A = 1 - B / a
    rng = np.random.default_rng(0)
    Y = rng.normal(size=(4000, 3))
    r = rng.uniform(a + 0.05, b - 0.05, len(Y))
    X = (Y * (r / np.linalg.norm(Y, axis=1))[:, None]) @ np.linalg.cholesky(S).T  # ρ(X) = r
    err = [np.abs(fn.solve(problem, h).value(X) + lam * np.log(A + B / r)) for h in (0.1, 0.05)]
    assert err[1].max() < 0.015 and np.log2(err[0].mean() / err[1].mean()) > 1.7, \
        [(e.max(), e.mean()) for e in err]
    bad = [[1, .6, .6], [.6, 1, 0], [.6, 0, 1]]  # positive definite, not diagonally dominant
    with pytest.raises(fn.ProblemError, match="diagonally dominant"):
        fn.solve(fn.NavigationProblem(world, sigma=bad), 0.1)


def test_from_dynamics_with_callable_matrices_on_an_implicit_world():
    """A state-dependent G and B are sampled in the ImplicitWorld's box (it has no CSG domain)."""
    w = fn.ImplicitWorld(bounds=[(0, 1), (0, 1), (-1, 1), (-1, 1)],
                         obstacles={"o": lambda X: np.linalg.norm(X[:, :2] - 0.5, axis=1) - 0.1},
                         goals={"g": lambda X: np.linalg.norm(X[:, :2] - 0.9, axis=1) - 0.05})
    Gc = np.array([[0, 0], [0, 0], [1, 0], [0, 1.0]])
    problem = fn.NavigationProblem.from_dynamics(
        w, f=lambda x: np.c_[x[:, 2], x[:, 3], 0 * x[:, :2]],
        G=lambda x: np.tile(Gc, (len(x), 1, 1)), B=lambda x: np.tile(Gc, (len(x), 1, 1)),
        noise_cov=0.5, R=1.0)
    assert problem.lam == pytest.approx(0.5) and problem.degenerate


def _front_problem(angle):
    """State (x, y, w): x, y drift at unit speed along ``angle`` (no noise there), noise
    and control on w only, which x and y do not see. Goal [0.8, 1.6] × [1.6, 2.0]
    (φ = 0), the box faces φ = 10, q = 1. Along the straight characteristics
    V = τ + φ(exit): a jump of φ across the characteristics through the goal's corners."""
    c, s = np.cos(angle), np.sin(angle)

    def goal(X):
        q = np.abs(X[:, :2] - [1.2, 1.8]) - [0.4, 0.2]
        return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)

    world = fn.ImplicitWorld(bounds=[(0, 2), (0, 2), (-1, 1)], periodic=[False, False, True],
                             goals={"goal": goal})
    prob = fn.NavigationProblem.from_dynamics(
        world, f=lambda X: np.c_[np.full(len(X), c), np.full(len(X), s), np.zeros(len(X))],
        G=[[0.0], [0.0], [1.0]], B=[[0.0], [0.0], [1.0]], noise_cov=0.25, R=1.0, q=1.0,
        costs={"goal": 0.0, "wall": 10.0})

    def exact(P):
        """V at points ``P : (K, 2)`` (the exit along the characteristic, sampled)."""
        t = np.linspace(0, 3, 30001)
        X = P[:, None, :] + t[None, :, None] * np.array([c, s])
        inside_goal = (np.abs(X[..., 0] - 1.2) < 0.4) & (np.abs(X[..., 1] - 1.8) < 0.2)
        out = (X < 0).any(axis=2) | (X > 2).any(axis=2)
        hit_goal = np.where(inside_goal.any(axis=1), inside_goal.argmax(axis=1), t.size)
        hit_wall = np.where(out.any(axis=1), out.argmax(axis=1), t.size)
        return np.where(hit_goal < hit_wall, t[np.minimum(hit_goal, t.size - 1)],
                        t[np.minimum(hit_wall, t.size - 1)] + 10.0)

    return prob, exact


@pytest.mark.parametrize("deg", [45.0, 135.0])
def test_transport_along_a_diagonal_keeps_a_sharp_front(deg):
    """Pure transport in (x, y) along a lattice diagonal with a jump of φ = 10 across
    it: V at the nodes two cells or more from the jump stays within 1.5 of the exact
    value on the costly side. Upwinding axis by axis spreads the chain across the
    drift by ~√(h·|f|·t), and the soft minimum V = −λ log E e^{−C/λ} turns any such
    spread into V far below the exact value (the axis split: 10.5 below at h = 0.05;
    a double integrator among discs, noise on the velocity only, slid around them in
    the discrete model and into them in the closed loop: ex11). The lattice-direction
    upwinding (:func:`~femnav.grid._stencil.drift_rates`) moves along the
    diagonal itself (measured 0.30 and 0.33: the first-order error along the drift). Between
    an axis and a diagonal it still spreads (at 30°: √(h|f| t (cos − sin) sin cos),
    half the axis split's), and V next to such a front stays low."""
    prob, exact = _front_problem(np.deg2rad(deg))
    fld = solve_implicit(prob, (0.05, 0.05, 0.25))
    # the nodal values (between nodes next to the jump the interpolated Ψ mixes both
    # sides: a weight of 1e−15 of the goal side outweighs the costly side's e^{−40})
    i, j = np.nonzero(fld.free[:, :, 0])
    P = fld.origin[:2] + np.c_[i, j] * fld.h[:2]
    V = fld.V[i, j, 0]
    Ve = exact(P)
    # the distance across the drift to the characteristics through the goal's corners
    c, s = np.cos(np.deg2rad(deg)), np.sin(np.deg2rad(deg))
    corners = np.array([[0.8, 1.6], [0.8, 2.0], [1.6, 1.6], [1.6, 2.0]])
    d = np.min(np.abs((P[:, None, :] - corners[None]) @ np.array([-s, c])), axis=1)
    in_goal = (np.abs(P[:, 0] - 1.2) <= 0.4 + 1e-9) & (np.abs(P[:, 1] - 1.8) <= 0.2 + 1e-9)
    far = (d >= 0.1) & ~in_goal & (Ve > 10)
    assert far.sum() > 100
    err = np.max(Ve[far] - V[far])
    assert err < 1.5, err


def test_a_front_between_lattice_directions_solves_at_the_solver_noise_level():
    """At 30° the graph estimate W takes the goal side of the front for nodes on the
    costly side, so Φ = e^{−(V−W)/λ} ≈ e^{−40} there and the first (multigrid,
    BiCGStab) sweep returned Φ ≈ −1e−13 at 509 nodes: the solve raised "lost
    positivity". Values within the solver's noise are floored and re-solved at the
    new scale (:data:`femnav.linalg._sweeps._NOISE`); V is then nowhere above the exact
    solution by more than the first-order error along the drift (measured 0.11)."""
    prob, exact = _front_problem(np.deg2rad(30.0))
    fld = solve_implicit(prob, (0.05, 0.05, 0.25))
    i, j = np.nonzero(fld.free[:, :, 0])
    V = fld.V[i, j, 0]
    assert np.all(np.isfinite(V))
    assert np.max(V - exact(fld.origin[:2] + np.c_[i, j] * fld.h[:2])) < 0.25
