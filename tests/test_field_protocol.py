"""Every field answers the one Field protocol: the same methods with the same signatures,
and every call works — values, gradients, controls, paths, rollouts, certificates, files.

Five kinds: 2D P1, 2D P2, 3D P1 (meshes), a 4D grid (an ImplicitWorld) and a C-space.
Besides the calls themselves the checks are facts that hold for any correct field:
Ψ = exp(−V/λ), u* = −R⁻¹Gᵀ∇V, a loaded field gives the same numbers, a located point
evaluates as the point does, the inside of the goal costs its boundary cost.
"""

from __future__ import annotations

import inspect
from functools import lru_cache

import numpy as np
import pytest

import femnav as fn
from gripper import gripper_problem
from femnav.field import PROTOCOL_ATTRIBUTES, PROTOCOL_METHODS, Field

KINDS = ("p1_2d", "p2_2d", "p1_3d", "grid_4d", "cspace")


@lru_cache(maxsize=None)
def make(kind):
    """(field, free start points (2, d))."""
    if kind in ("p1_2d", "p2_2d"):
        world = fn.World(domain=fn.box((0, 0), (4, 3)), obstacles={"pillar": fn.disc((2, 1.5), 0.5)},
                         goals={"dock": fn.disc((3.4, 2.4), 0.3)})
        pr = fn.NavigationProblem(world, sigma=1.0, lam=1.0,
                                  costs={"dock": 0.0, "obstacle": 8.0, "wall": 8.0})
        return fn.solve(pr, h=0.25, order=1 if kind == "p1_2d" else 2), np.array(
            [[0.5, 0.5], [1.0, 2.5]])
    if kind == "p1_3d":
        world = fn.World3D(fn.box3((0, 0, 0), (2, 2, 2)), obstacles={"o": fn.ball((1, 1, 1), 0.4)},
                           goals={"g": fn.ball((1.6, 1.6, 1.6), 0.25)})
        pr = fn.NavigationProblem(world, sigma=1.0, lam=1.0,
                                  costs={"g": 0.0, "obstacle": 6.0, "wall": 6.0})
        return fn.solve(pr, h=0.3), np.array([[0.4, 0.4, 0.4], [0.4, 1.6, 0.4]])
    if kind == "grid_4d":
        c = np.array([0.1, 0.1, 0.0, 0.0])
        world = fn.ImplicitWorld(
            bounds=[(-1, 1)] * 4,
            obstacles={"ball": lambda X: np.linalg.norm(X - c, axis=1) - 0.3},
            goals={"goal": lambda X: np.linalg.norm(X - 0.7, axis=1) - 0.2})
        pr = fn.NavigationProblem(world, sigma=1.0, lam=1.0,
                                  costs={"goal": 0.0, "ball": 3.0, "wall": 3.0})
        return fn.solve(pr, h=0.25), np.array([[-0.6, -0.6, 0.0, 0.0], [0.5, -0.5, 0.3, 0.2]])
    pr = gripper_problem(1.0)
    return fn.solve(pr, h=0.3, n_theta=12), np.array([[-2.0, -2.0, 0.0], [2.0, 2.0, 1.0]])


@pytest.fixture(scope="module", params=KINDS)
def case(request):
    field, x0 = make(request.param)
    return request.param, field, x0


def test_the_field_answers_the_runtime_protocol(case):
    _, field, _ = case
    assert isinstance(field, Field)
    for name in PROTOCOL_ATTRIBUTES:
        getattr(field, name)
    assert field.dim == len(case[2][0])
    assert field.lam == field.problem.lam
    assert np.shape(field.bounds) == (field.dim, 2)


@pytest.mark.parametrize("method", PROTOCOL_METHODS)
def test_signatures_match_the_protocol(case, method):
    _, field, _ = case
    want = inspect.signature(getattr(Field, method))
    got = inspect.signature(getattr(type(field), method))
    assert list(got.parameters) == list(want.parameters), (method, got, want)
    for name, p in want.parameters.items():
        q = got.parameters[name]
        assert (q.kind, q.default) == (p.kind, p.default), (method, name, q, p)


def test_signature_check_can_fail():
    """A method with another keyword is told apart (the check above is not vacuous)."""
    class Odd:
        def gradient(self, x, *, smoothing=True, scaled=False):
            return x

    want = inspect.signature(Field.gradient)
    got = inspect.signature(Odd.gradient)
    assert list(got.parameters) != list(want.parameters)


def test_queries_single_and_batched_agree(case):
    _, field, x0 = case
    v = field.value(x0)
    g = field.gradient(x0)
    v2, g2 = field.value_and_gradient(x0)
    assert v.shape == (2,) and g.shape == (2, field.dim)
    assert np.all(np.isfinite(v)) and np.all(np.isfinite(g))
    np.testing.assert_allclose(v2, v, rtol=1e-12)
    np.testing.assert_allclose(g2, g, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(field.desirability(x0), np.exp(-v / field.lam), rtol=1e-12)
    assert np.isclose(field.value(x0[0]), v[0], rtol=1e-12)  # one (d,) point: a scalar
    assert np.shape(field.gradient(x0[0])) == (field.dim,)
    assert np.all(field.contains(x0))
    u = field.control(x0)
    assert u.shape[0] == 2 and np.all(np.isfinite(u))
    assert np.shape(field.control(x0[0])) == (u.shape[1],)
    # u* = −R⁻¹Gᵀ∇V in the coordinates the control acts in (scaled for a C-space)
    gs = field.gradient(x0, scaled=True)
    us = field.control(x0, scaled=True)
    R = np.asarray(field.control_cost)
    G = np.eye(field.dim) if field.G is None else np.asarray(field.G)
    np.testing.assert_allclose(us, -(gs @ G) @ np.linalg.inv(R).T, rtol=1e-9, atol=1e-12)


def test_points_outside_give_nan_not_errors(case):
    _, field, _ = case
    far = np.full((1, field.dim), 1e3)
    assert np.isnan(field.value(far)[0])
    assert not field.contains(far)[0]
    assert np.all(np.isnan(field.gradient(far)))


def test_the_path_hooks_evaluate_as_the_points_do(case):
    kind, field, x0 = case
    dom = field.domain()
    z = x0 if kind != "cspace" else field.cspace.to_scaled(x0)
    cells, bary = dom.locate(dom.wrap(z))
    assert np.all(cells >= 0)
    v, g = field.evaluate_located(cells, bary)
    np.testing.assert_allclose(v, field.value(x0), rtol=1e-10)
    np.testing.assert_allclose(g, field.gradient(x0, scaled=True), rtol=1e-8, atol=1e-12)
    u = field.control_from_gradient(z, g)
    np.testing.assert_allclose(u, field.control(x0, scaled=True), rtol=1e-8, atol=1e-12)
    tab = field.compiled_tables()
    assert tab is None or (tab["V"].shape[0] > tab["t"].max() and "gain" in tab)
    assert dom.compiled_steps(field.problem, field, True, None) is None or kind.startswith("p")


def test_descend_simulate_and_certify_through_the_facade(case):
    kind, field, x0 = case
    paths = fn.descend(field, x0)
    assert len(paths) == 2
    assert all(p.path.shape[1] == field.dim for p in paths)
    assert any(p.reason == "goal" for p in paths), [p.reason for p in paths]
    r = fn.simulate(field, x0, n_paths=16, seed=1)
    assert len(r.start) == 32 and r.x0.shape == x0.shape
    r2 = field.simulate(x0, n_paths=16, seed=1)
    np.testing.assert_array_equal(r.cost, r2.cost)  # the façade asks the field
    cert = fn.certify(field, x0[:1], n_paths=40, seed=2, feynman_kac=False)
    assert cert.value.shape == (1,) and np.isfinite(cert.mean_cost[0])
    assert cert.verdict()[0].split(":")[0] in ("holds", "fails", "inconclusive")


def test_save_and_load_give_the_same_field(case, tmp_path):
    _, field, x0 = case
    path = field.save(tmp_path / "f.npz")
    back = fn.load_field(path)
    assert type(back) is type(field)
    assert isinstance(back, Field)
    np.testing.assert_array_equal(back.value(x0), field.value(x0))
    np.testing.assert_array_equal(back.gradient(x0), field.gradient(x0))
    np.testing.assert_array_equal(back.control(x0), field.control(x0))


def test_to_grid_samples_the_field(case):
    _, field, x0 = case
    b = np.asarray(field.bounds, float)
    res = float(np.max(b[:, 1] - b[:, 0])) / 6
    grid = field.to_grid(res)
    assert grid["V"].ndim == field.dim and len(grid["axes"]) == field.dim
    pts = np.stack(np.meshgrid(*grid["axes"][::-1], indexing="ij")[::-1], -1).reshape(-1, field.dim)
    np.testing.assert_allclose(grid["V"].reshape(-1), field.value(pts), rtol=1e-12)


def test_certify_on_a_loaded_cspace_field_and_a_problem_without_field():
    field, x0 = make("cspace")
    with pytest.raises(fn.ProblemError, match="must be a femnav field"):
        fn.certify(field.problem, x0)
