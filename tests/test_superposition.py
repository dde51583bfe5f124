"""Superposition of boundary costs (``fn.solve_basis``): exact against re-solves, probabilities.

The facts checked: Ψ is linear in its Dirichlet data, so a field composed from
the basis equals :func:`femnav.solve` with the same costs on the same mesh to
solver accuracy (P1 and P2, Laplace and screened, a case where the basis
functions underflow far below 1e−308, parts sharing a DOF, fixed parts with a
callable cost); the exit probabilities sum to 1 and agree with the exit
frequencies of closed-loop Monte-Carlo rollouts (3 standard errors).
"""

import numpy as np
import pytest

import femnav as fn

# three docks, one of them (dock_c) in the corner of the wall: DOFs shared by two parts
WORLD = fn.World(domain=fn.rectangle((0, 0), (4, 3)),
                 obstacles={"shelf": fn.rectangle((1.5, 1), (2.5, 2))},
                 goals={"dock_a": fn.disc((0.5, 0.5), 0.2), "dock_b": fn.disc((3.5, 2.5), 0.2),
                        "dock_c": fn.rectangle((3.6, 0), (4, 0.4))})
BASE = {"wall": 20.0, "obstacle": 20.0}
COSTS = [{"dock_a": 0.0, "dock_b": 2.5, "dock_c": 1.0},
         {"dock_a": 5.0, "dock_b": 0.0, "dock_c": 3.0, "wall": 15.0},
         {"dock_a": 0.0, "dock_b": 0.0, "dock_c": 0.0, "shelf": 4.0, "wall": 8.0}]


def problem(alpha=0.0, world=WORLD, lam=1.0, sigma=0.5, **costs):
    return fn.NavigationProblem(world, sigma=sigma, lam=lam, alpha=alpha,
                                costs={**BASE, **costs})


def close(f, g, rtol=1e-8):
    """Nodal V equal to solver accuracy, relative to the range of V (and λ)."""
    assert f.V.shape == g.V.shape
    err = np.max(np.abs(f.V - g.V))
    assert err <= rtol * max(np.ptp(g.V), g.lam), err


@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("alpha", [0.0, 1.0])
def test_field_equals_solve(order, alpha):
    basis = fn.solve_basis(problem(alpha), h=0.15, order=order, fitted=False)
    assert any(len(g) > 1 for g in basis.groups)  # dock_c and the wall share DOFs
    mesh = basis.reference.wmesh
    for costs in COSTS:
        f = basis.field(costs)
        g = fn.solve(problem(alpha, **costs), mesh=mesh, order=order, fitted=False)
        assert isinstance(f, fn.NavigationField) and f.order == order
        close(f, g)
        assert f.problem.cost_of("dock_b") == costs["dock_b"]  # rollouts pay the new costs
        x = np.array([[1.0, 2.5], [3.0, 1.0], [0.2, 2.8]])
        assert np.allclose(f.value(x), g.value(x), rtol=1e-8, atol=1e-10)
        assert np.allclose(f.control(x), g.control(x), rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("order,alpha", [(1, 50.0), (2, 2.0)])
def test_underflow(order, alpha):
    """Basis functions far below 1e−308 (and wall data e^{−2000}): exact in log space."""
    length = 16 if order == 1 else 40
    world = fn.World(domain=fn.rectangle((0, 0), (length, 1)),
                     goals={"a": fn.disc((0.5, 0.5), 0.2), "b": fn.disc((length - 0.5, 0.5), 0.2)})
    lam = 0.01
    basis = fn.solve_basis(problem(alpha, world, lam=lam, sigma=1.0), h=0.1, order=order,
                           fitted=False)
    reached = np.isfinite(basis.values).all(axis=0)
    with np.errstate(under="ignore"):
        psi = np.exp(-basis.values[:, reached] / lam)
    assert (psi == 0).mean(axis=1).max() > 0.04  # a basis function underflows at ≥ 4 % of DOFs
    # b = 8: exp(−800) weights, the composition falls back to log-sum-exp near b
    for costs in ({"a": 0.0, "b": 0.0}, {"a": 0.0, "b": 1.0}, {"a": 3.0, "b": 0.0, "wall": 10.0},
                  {"a": 0.0, "b": 8.0}):
        f = basis.field(costs)
        g = fn.solve(problem(alpha, world, lam=lam, sigma=1.0, **costs), mesh=basis.reference.wmesh,
                     order=order, fitted=False)
        close(f, g)
        assert np.all(np.isfinite(f.V))


def test_fixed_parts_with_callable_cost():
    """Parts outside the basis keep the problem's costs, a callable one too (junction DOFs:
    one basis function each)."""
    wall = lambda x: 10.0 + x[:, 0]  # noqa: E731
    pr = problem(0.0, wall=wall)
    basis = fn.solve_basis(pr, h=0.15, parts=["dock_a", "dock_b", "dock_c"])
    assert frozenset() in basis.groups  # the fixed parts' basis function
    for costs in COSTS[:1] + [{"dock_a": 2.0, "dock_c": 0.5}]:
        f = basis.field(costs)
        g = fn.solve(problem(0.0, wall=wall, **costs), mesh=basis.reference.wmesh)
        close(f, g)
    P = basis.probabilities(np.array([[1.0, 2.5], [3.0, 1.0]]), COSTS[0])
    assert set(P) == {"dock_a", "dock_b", "dock_c", "fixed"}


def test_fitted_reaction_frozen():
    """With the fitted reaction the operator depends on V: the basis freezes it at the
    reference solve. Exact for that operator; against re-solves the difference is measured."""
    pr = problem(1.0)
    basis = fn.solve_basis(pr, h=0.15)
    assert basis.info["fitted"]
    close(basis.field(), basis.reference, rtol=1e-6)  # its own costs: measured 5e-8
    for costs in COSTS:
        f = basis.field(costs)
        g = fn.solve(problem(1.0, **costs), mesh=basis.reference.wmesh)
        err = np.max(np.abs(f.V - g.V)) / np.ptp(g.V)
        assert err < 0.005, (costs, err)  # measured: 2.6e-4 ... 8.4e-4 of the range of V


def test_probabilities_sum_to_one():
    basis = fn.solve_basis(problem(1.0), h=0.15, order=2)
    rng = np.random.default_rng(0)
    x = rng.uniform((0, 0), (4, 3), size=(400, 2))
    for costs in COSTS:
        P = basis.probabilities(x, costs)
        assert set(P) == set(WORLD.part_names)
        total = sum(P.values())
        inside = basis.reference.contains(x)
        assert np.allclose(total[inside], 1.0, atol=1e-12)
        assert np.all(np.isnan(total[~inside]))
    # a start at the edge of the free dock ends there; at the dock's boundary of a costly one not
    near = np.array([0.5, 0.5 + 0.2 + 1e-3])
    assert basis.probabilities(near, {"dock_a": 0.0, "dock_b": 0.0, "dock_c": 0.0})["dock_a"] > 0.95
    assert isinstance(basis.probabilities(near)["dock_b"], float)


@pytest.mark.parametrize("alpha", [0.0, 1.0])
def test_probabilities_monte_carlo(alpha):
    """The exit frequencies of the optimally controlled robot (``field.simulate``)."""
    world = fn.World(domain=fn.rectangle((0, 0), (3, 2)), obstacles={"post": fn.disc((1.5, 1), 0.3)},
                     goals={"a": fn.disc((0.5, 1.0), 0.25), "b": fn.disc((2.5, 1.0), 0.25)})
    pr = fn.NavigationProblem(world, sigma=0.5, lam=1.0, alpha=alpha,
                              costs={"wall": 3.0, "obstacle": 3.0})
    basis = fn.solve_basis(pr, h=0.05)
    costs = {"a": 0.0, "b": 0.7, "wall": 2.0, "post": 2.5}
    x0 = np.array([1.5, 1.6])
    P = basis.probabilities(x0, costs)
    r = basis.field(costs).simulate(x0, n_paths=4000)
    n = len(r.part)
    assert np.all(r.part >= 0)  # no timeouts
    for i, name in enumerate(r.part_names):
        freq = np.mean(r.part == i)
        se = np.sqrt(P[name] * (1 - P[name]) / n)
        assert P[name] > 0.05
        assert abs(freq - P[name]) <= 3 * se, (name, freq, P[name], se)


def test_errors():
    basis = fn.solve_basis(problem(0.0), h=0.3)
    with pytest.raises(fn.ProblemError, match="constant costs only"):
        basis.field({"dock_a": lambda x: x[:, 0]})
    with pytest.raises(fn.ProblemError, match="no part of the world"):
        basis.field({"dock_z": 1.0})
    with pytest.raises(fn.ProblemError, match="must be finite"):
        basis.field({"dock_a": float("nan")})
    fixed = fn.solve_basis(problem(0.0), h=0.3, parts=["dock_a"])
    with pytest.raises(fn.ProblemError, match="fixed by this basis"):
        fixed.field({"wall": 3.0})
    for parts in ("dock_a", ["dock_a", "dock_a"], ["nope"], []):
        with pytest.raises(fn.ProblemError, match="parts"):
            fn.solve_basis(problem(0.0), h=0.3, parts=parts)
    wavy = problem(0.0, dock_a=lambda x: 1.0 + 0 * x[:, 0])
    with pytest.raises(fn.ProblemError, match="constant cost for 'dock_a'"):
        fn.solve_basis(wavy, h=0.3).field()


def test_3d():
    world = fn.World3D(fn.box3((0, 0, 0), (2, 1, 1)),
                       goals={"a": fn.ball((0.3, 0.5, 0.5), 0.15), "b": fn.ball((1.7, 0.5, 0.5), 0.15)})
    pr = fn.NavigationProblem(world, sigma=0.5, lam=1.0, alpha=1.0, costs={"wall": 10.0})
    basis = fn.solve_basis(pr, h=0.15, fitted=False, monotone=True)
    for costs in ({"a": 0.0, "b": 1.0}, {"a": 2.0, "b": 0.0, "wall": 5.0}):
        g = fn.solve(fn.NavigationProblem(world, sigma=0.5, lam=1.0, alpha=1.0,
                                          costs={"wall": 10.0, **costs}),
                     mesh=basis.reference.wmesh, fitted=False, monotone=True)
        close(basis.field(costs), g)
        assert sum(basis.probabilities(np.array([1.0, 0.5, 0.5]), costs).values()) == \
            pytest.approx(1.0, abs=1e-12)


def test_degenerate_exit_rule():
    """A double integrator (singular Σ, φ imposed only where the process can exit)."""
    from femnav.mesh import grid_mesh

    world = fn.World(fn.box((-1, -2), (5, 2)),
                     obstacles={"left": fn.rectangle((-1, -3), (0, 3)),
                                "right": fn.rectangle((4, -3), (5, 3))},
                     goals={"goal": fn.rectangle((2.9, -0.1), (3.1, 0.1))})

    def make(**costs):
        return fn.NavigationProblem.from_dynamics(
            world, f=lambda x: np.c_[x[:, 1], np.zeros(len(x))], G=[[0.0], [1.0]],
            B=[[0.0], [1.0]], noise_cov=0.25, R=1.0, q=1.0,
            costs={"goal": 0.0, "obstacle": 10.0, "wall": 10.0, **costs})

    mesh = grid_mesh(world, (0.05, 0.1))
    basis = fn.solve_basis(make(), mesh=mesh, parts=["goal", "left", "right"], fitted=False)
    for costs in ({"goal": 0.0, "left": 5.0}, {"goal": 1.0, "right": 3.0}):
        close(basis.field(costs), fn.solve(make(**costs), mesh=mesh, fitted=False))


@pytest.mark.parametrize("order", [1, 2])
def test_amg_basis_solves(order):
    """AMG basis solves (the unscaled symmetric path first, then scaled by V_g) are as exact
    as the iterative path promises — every Ψ to a relative POINTWISE_ERROR, so V to
    λ·POINTWISE_ERROR — although a basis function decays much faster than its graph
    estimate (Ψ_g = 0 on every other part): sweep_solve sweeps again where V spans more
    than the unscaled path's pointwise accuracy covers (measured ≤ 5e-8)."""
    from femnav.linalg._krylov import POINTWISE_ERROR

    basis = fn.solve_basis(problem(0.1), h=0.1 * order, order=order, solver="amg")
    assert any("unscaled" in str(g["solver"]) or g["retry"] for g in basis.info["groups"])
    for costs in COSTS:
        f = basis.field(costs)
        g = fn.solve(problem(0.1, **costs), mesh=basis.reference.wmesh, order=order,
                     solver="direct")
        assert f.V.shape == g.V.shape
        assert np.max(np.abs(f.V - g.V)) <= POINTWISE_ERROR * g.lam
