"""The compiled rollout steps (femnav.fem._compiled) against the numpy steps they replace.

Correctness, not timing (tests/benchmarks/rollouts.py times them). The compiled
steps draw the same random numbers in the same order as the numpy steps, so from
one seed the two give the same paths up to rounding: the checks compare path by
path (outcome and cost), and the statistics against V / the exact hitting
probability where these are known.
"""

import warnings

import numpy as np
import pytest

import femnav as fn
import femnav.geometry as g3
import femnav.fem._compiled as compiled
from femnav.fem._compiled_eval import AVAILABLE, grad_p1, grad_p2, walk



def test_numba_is_there():
    """numba is a dependency (pyproject): rollouts run compiled wherever a user installs femnav."""
    assert AVAILABLE

README = fn.World(fn.box((0, 0), (10, 10)),
                  obstacles={"pillar": fn.disc((3, 4), 1.0), "wall_a": fn.rectangle((5, 0), (6, 6))},
                  goals={"dock": fn.disc((9, 9), 0.3)})
COSTS = {"dock": 0.0, "obstacle": 20.0, "wall": 20.0}


@pytest.fixture(scope="module")
def fields():
    out = {}
    for order in (1, 2):
        problem = fn.NavigationProblem(README, sigma=2.0, lam=1.0, costs=COSTS)
        out[order] = fn.solve(problem, h=0.25, order=order)
    screened = fn.NavigationProblem(README, sigma=2.0, lam=1.0, alpha=1.0, costs=COSTS)
    out["alpha"] = fn.solve(screened, h=0.25)  # θ > 0: P1's ∇V blends two recoveries
    assert out["alpha"]._layer.wall.any()  # the layer rule and its wall cells are compiled too
    return out


def both(field, x0, monkeypatch, **kw):
    """The same rollouts through the compiled and through the numpy steps."""
    assert compiled.tables(field.rollout_domain, field.problem, field, kw.get("controlled", True),
                           None) is not None
    a = field.simulate(x0, **kw)
    with monkeypatch.context() as m:
        m.setattr(compiled, "tables", lambda *args: None)
        b = field.simulate(x0, **kw)
    return a, b


def agree(a, b, share=0.98):
    """Path by path: the same outcome and the same cost (to rounding) for nearly all."""
    same = (a.outcome == b.outcome) & np.isclose(a.cost, b.cost, rtol=1e-8, atol=1e-8,
                                                  equal_nan=True)
    assert same.mean() >= share, (same.mean(), a.mean_cost, b.mean_cost)
    assert np.array_equal(a.start, b.start)
    return same


@pytest.mark.parametrize("key", [1, 2, "alpha"])
def test_compiled_paths_are_the_numpy_paths(fields, key, monkeypatch):
    f = fields[key]
    a, b = both(f, [(1.0, 1.0), (2.0, 8.0)], monkeypatch, n_paths=40, seed=3, record=5)
    same = agree(a, b)
    kept = np.r_[0:5, 40:45]  # record=5: the first five paths of each start
    assert len(a.paths) == len(b.paths) == 10
    for p, q, s in zip(a.paths, b.paths, same[kept]):
        if s:
            assert p.shape == q.shape and np.allclose(p, q, atol=1e-9)
    np.testing.assert_allclose(a.length[same], b.length[same], rtol=1e-8)
    np.testing.assert_allclose(a.min_clearance[same], b.min_clearance[same], rtol=1e-8)
    np.testing.assert_allclose(a.exit_time[same], b.exit_time[same], rtol=1e-12)


def test_compiled_passive_anisotropic_and_control_matrix(fields, monkeypatch):
    """Passive paths (the bridge with nᵀΣn from the table: Σ not a multiple of I), and u*
    through a constant control matrix G with its own R."""
    sigma = np.array([[2.0, 0.6], [0.6, 1.0]])
    problem = fn.NavigationProblem(README, sigma=sigma, lam=1.0, costs=COSTS)
    f = fn.solve(problem, h=0.3)
    agree(*both(f, (1.0, 1.0), monkeypatch, n_paths=60, seed=1, controlled=False, t_max=4.0))
    G = np.array([[1.0, 0.2], [0.0, 1.0]])
    fg = fields[1].with_control_matrix(G, R=0.5 * G.T @ G)  # λ G R⁻¹ Gᵀ = Σ = 2I
    agree(*both(fg, (1.0, 1.0), monkeypatch, n_paths=30, seed=2))


@pytest.mark.parametrize("order", [1, 2])
def test_compiled_3d(order, monkeypatch):
    room = g3.World3D(g3.box3((0, 0, 0), (4, 3, 2.5)),
                      obstacles={"block": g3.box3((1.5, 0, 0), (2.5, 2, 2.5))},
                      goals={"goal": g3.ball((3.5, 0.5, 1.25), 0.4)})
    problem = fn.NavigationProblem(room, sigma=1.0, lam=1.0,
                                   costs={"goal": 0.0, "obstacle": 20.0, "wall": 20.0})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fn.FemnavWarning)  # 3D: no M-matrix guarantee
        f = fn.solve(problem, h=0.35, order=order)
    agree(*both(f, (0.5, 0.5, 1.25), monkeypatch, n_paths=20, seed=0))
    x = np.random.default_rng(0).uniform((0, 0, 0), (4, 3, 2.5), (500, 3))
    c, b = f.locator.locate(x)
    ok = c >= 0
    assert_compiled_gradient(f, c[ok], b[ok])


@pytest.mark.slow
def test_compiled_hits_as_often_as_the_exact_annulus():
    """Statistics of the compiled steps against exact facts: passive exits from an
    annulus a < r < b hit the inner circle with probability ln(b/r)/ln(b/a) (within
    3 binomial SE, plus the O(h) mesh bias of the chorded circles)."""
    a, b, r0 = 0.5, 2.0, 1.0
    world = fn.World(fn.disc((0, 0), b), goals={"goal": fn.disc((0, 0), a)})
    problem = fn.NavigationProblem(world, sigma=1.0, lam=1.0, costs={"goal": 0.0, "wall": 5.0})
    f = fn.solve(problem, h=0.05)
    assert compiled.tables(f.rollout_domain, problem, f, False, None) is not None
    n = 4000
    r = f.simulate((r0, 0.0), n_paths=n, seed=0, controlled=False)
    p = np.log(b / r0) / np.log(b / a)
    se = np.sqrt(p * (1 - p) / n)
    assert abs(float(r.success) - p) <= 3 * se + 0.01, (float(r.success), p, se)


@pytest.mark.slow
def test_compiled_closed_loop_cost_is_v(fields):
    """Under u* the mean cost is V(x0) (README world, P2 at h = 0.25: within 3 SE + the
    dt-bias measured by halving dt, as tests/test_certificates.py)."""
    f = fields[2]
    x0 = np.array([[1.0, 1.0]])
    V0 = float(f.value(x0)[0])
    dt = f.rollout_domain.h ** 2 / 8
    m = [f.simulate(x0, n_paths=800, seed=k, dt=s) for k, s in enumerate((dt, dt / 2))]
    m1, (m2, s2) = float(m[0].mean_cost[0]), (float(m[1].mean_cost[0]), float(m[1].cost_stderr[0]))
    assert abs(m2 - V0) <= 3 * s2 + abs(m1 - m2), (V0, m1, m2, s2)


def test_walk_finds_the_locators_cell(fields):
    rng = np.random.default_rng(0)
    for f in (fields[1], fields[2]):
        dom = f.rollout_domain
        x = rng.uniform(0, 10, (4000, 2))
        c0, b0 = dom.locate(x)
        ok = np.flatnonzero(c0 >= 0)
        y = x[ok] + rng.normal(scale=dom.h, size=(ok.size, 2))  # about one element away
        cy, by = dom.locate(y)
        found = 0
        out = np.empty(3)
        nbr = np.ascontiguousarray(dom.nbr, dtype=np.int64)
        for i, j in enumerate(ok):
            c = walk(dom.geo, nbr, c0[j], y[i], out)
            if c >= 0:  # a walk that arrives is in the locator's cell (or a neighbour
                found += 1  # sharing the face / node the point lies on)
                assert cy[i] >= 0
                if c != cy[i]:
                    assert np.min(by[i]) < 1e-9 and np.min(out) < 1e-9
                else:
                    np.testing.assert_allclose(out, by[i], atol=1e-12)
        assert found > 0.9 * ok.size


def assert_compiled_gradient(f, c, b):
    """grad_p1 / grad_p2 at located points equal ``f.evaluate_located`` to rounding (P1:
    its numpy formulas, layer rule included)."""
    tab = f.compiled_tables()
    g_ref = f._eval_p1_numpy(c, b, True, True)[1] if f.order == 1 else f.evaluate_located(c, b)[1]
    g = np.empty_like(g_ref)
    d = f.dim
    nv, nl = d + 1, (d + 1) * (d + 2) // 2
    if tab["order"] == 1:
        s = (np.empty(nv), np.empty(nv), np.empty(d), np.empty(2 * d + 2 * nv))
        for i in range(len(c)):
            grad_p1(tab["t"], tab["V"], tab["theta"], tab["psi_gradient"], tab["nodal_gradient"],
                    tab["layer"], tab["lam"], c[i], b[i], g[i], *s)
    else:
        s = (np.empty(nv), np.empty((nv, d)), np.empty(nl), np.empty((nl, nv)), np.empty(nl),
             np.empty(nl), np.empty((d, d)), np.empty((d, d)), np.empty(d), np.empty(nl),
             np.empty(nv))
        for i in range(len(c)):
            grad_p2(tab["t"], tab["dofs"], tab["V"], tab["lambda_grad"], tab["curved"],
                    tab["doflocs"], tab["p"], tab["sub_maps"], tab["sub_simplices"], tab["edges"],
                    tab["lam"], tab["floor"], c[i], b[i], g[i], *s)
    err = np.abs(g - g_ref) / (1 + np.abs(g_ref))
    assert np.all(err <= 1e-9), np.max(err)


@pytest.mark.parametrize("key", [1, 2, "alpha"])
def test_compiled_gradient_is_eval_located(fields, key):
    f = fields[key]
    rng = np.random.default_rng(1)
    x = rng.uniform(0, 10, (3000, 2))
    # and points very near the walls and the curved boundaries (P2: Newton, the fallback)
    x = np.vstack([x, f.mesh.p.T[:2000] + rng.normal(scale=1e-3, size=(2000, 2))])
    c, b = f.locator.locate(x)
    ok = c >= 0
    if key == 2:
        assert f.compiled_tables()["curved"][c[ok]].any()
    assert_compiled_gradient(f, c[ok], b[ok])
