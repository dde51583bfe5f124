"""Closed-loop certificates: what rollouts under u* must give, given V.

* Cost: the mean closed-loop cost under u* equals V(x0) within 3 standard errors
  plus the time-step bias, measured by halving dt (README world, corridor world,
  a 3D room; P1 and P2).
* Collisions: under u* (q ≥ 0) the probability of leaving through a set B of
  cost ≥ φ_B is ``E_passive[e^{−S/λ}; B] / Ψ(x0) ≤ e^{−(φ_B − V(x0))/λ}``: a
  bound from V alone, checked with the binomial standard error.
* Wall layers: ``field.check_resolution()`` measures the layer width
  ``λ/|∇V|`` on costly walls; checked against the exact Laplace annulus, and it
  flags the README world, whose layer (≈ 2e−9 at wall cost 20) no mesh resolves.
"""

import warnings

import numpy as np
import pytest
from exact import annulus_log_psi

import femnav as fn
import femnav.geometry as g3

README = fn.World(fn.box((0, 0), (10, 10)),
                  obstacles={"pillar": fn.disc((3, 4), 1.0), "wall_a": fn.rectangle((5, 0), (6, 6))},
                  goals={"dock": fn.disc((9, 9), 0.3)})
COSTS = {"dock": 0.0, "obstacle": 20.0, "wall": 20.0}
X0 = (1.0, 1.0)
CORRIDOR = fn.World(fn.box((0, 0), (10, 10)),
                    obstacles={"west": fn.rectangle((3, 4), (6.5, 6)),
                               "east": fn.rectangle((8, 4), (11, 6))},
                    goals={"dock": fn.disc((9, 9), 0.5)})
ROOM = g3.World3D(g3.box3((0, 0, 0), (4, 3, 2.5)),
                  obstacles={"block": g3.box3((1.5, 0, 0), (2.5, 2, 2.5))},
                  goals={"goal": g3.ball((3.5, 0.5, 1.25), 0.3)})


def closed_loop(field, x0, n_paths=1500, **kw):
    """Mean cost and SE at the default dt and at dt/2, V(x0), collisions at dt/2."""
    x0 = np.atleast_2d(x0)
    dt = field.rollout_domain.h ** 2 / (4 * np.linalg.eigvalsh(field.problem.sigma)[-1])
    out = []
    for k, step in enumerate((dt, dt / 2)):
        r = field.simulate(x0, n_paths=n_paths, seed=k, dt=step, **kw)
        out.append((float(r.mean_cost[0]), float(r.cost_stderr[0]), float(r.collision[0])))
    return float(field.value(x0)[0]), out


def cost_holds(V0, out):
    """At dt/2: |E cost − V| ≤ 3 SE + the dt-bias estimate |m(dt) − m(dt/2)|."""
    (m1, s1, _), (m2, s2, _) = out
    return abs(m2 - V0) <= 3 * s2 + abs(m1 - m2), (V0, out)


@pytest.mark.slow
@pytest.mark.parametrize("world,order,alpha", [(README, 1, 0.0), (README, 2, 0.0),
                                               (CORRIDOR, 1, 0.0), (CORRIDOR, 2, 0.0),
                                               (README, 1, 1.0), (README, 2, 1.0)])
def test_closed_loop_cost_is_v_in_2d(world, order, alpha):
    """Laplace and screened (κh = 0.2, where P1's ∇V blends two recoveries)."""
    problem = fn.NavigationProblem(world, sigma=2.0, lam=1.0, alpha=alpha, costs=COSTS)
    field = fn.solve(problem, h=0.2, order=order)
    V0, out = closed_loop(field, X0)
    ok, why = cost_holds(V0, out)
    assert ok, why  # measured gaps −0.02 … 0.23 against 3 SE ≈ 0.33
    p, n = out[1][2], 1500  # collisions: P(B) ≤ e^{−(φ_B − V)/λ} (+ 3 binomial SE)
    assert p <= np.exp(-(20.0 - V0)) + 3 * np.sqrt(max(p, 1 / n) / n), (p, V0)


@pytest.mark.slow
def test_the_certificate_can_fail():
    """Fixed Euler steps cannot follow u* ~ λ/d next to a costly wall (wall_step=None,
    wall_noise=None): robots hit walls far more often than V allows and pay for it.
    (Either limit alone suffices here: with the noise limit only, 0.1 % and 0.0 %
    collisions and a cost of 12.67 ± 0.17 and 12.65 ± 0.16 at V = 12.6.)"""
    problem = fn.NavigationProblem(README, sigma=2.0, lam=1.0, costs=COSTS)
    field = fn.solve(problem, h=0.2)
    V0, out = closed_loop(field, X0, n_paths=1000, wall_step=None, wall_noise=None)
    # measured 16-20 % collisions against a bound of 0.06 %, and a mean cost 1.4-2.3 above V
    # at both dt (beyond 3 SE; the dt-bias estimate itself is then large, 0.3-0.9)
    assert out[0][2] > 0.05 and out[1][2] > 0.05, out
    assert all(m > V0 + 3 * se for m, se, _ in out), (V0, out)


@pytest.mark.slow
def test_closed_loop_cost_is_v_in_a_3d_room():
    """3D P1: the gap closes with h (measured 1.20 / 0.51 / 0.30 at h = 0.25 / 0.18 /
    0.125, 3 SE ≈ 0.4): at h = 0.125 it is within the certificate."""
    problem = fn.NavigationProblem(ROOM, sigma=1.0, lam=1.0,
                                   costs={"goal": 0.0, "obstacle": 20.0, "wall": 20.0})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fn.FemnavWarning)  # 3D: no M-matrix guarantee
        field = fn.solve(problem, h=0.125)
    V0, out = closed_loop(field, (0.5, 0.5, 1.25))
    ok, why = cost_holds(V0, out)
    assert ok, why


def collision_bound_holds(field, n_paths=1000):
    V0 = float(field.value(np.array([X0]))[0])
    r = field.simulate(X0, n_paths=n_paths, seed=1)
    p = float(np.ravel(r.collision)[0])
    bound = np.exp(-(20.0 - V0) / field.lam)
    se = np.sqrt(max(p, 1.0 / n_paths) * (1 - p) / n_paths)
    return p <= bound + 3 * se, (p, bound, se)


def test_p1_collisions_consistent_with_v():
    problem = fn.NavigationProblem(README, sigma=2.0, lam=1.0, costs=COSTS)
    ok, why = collision_bound_holds(fn.solve(problem, h=0.2))
    assert ok, why  # measured 0.002 against a bound 6e-4 (+ 3 SE = 4.2e-3)


def test_layer_width_matches_the_exact_annulus():
    """Laplace annulus a < r < b, φ(a) = 0, φ(b) = 6λ: Ψ = g_a + (g_b − g_a) ln(r/a)/ln(b/a),
    so at r = b the layer is w = Ψ_b/|Ψ'(b)| = g_b b ln(b/a)/(g_a − g_b)."""
    a, b, lam, wall = 0.5, 2.0, 1.0, 6.0
    world = fn.World(fn.disc((0, 0), b), goals={"goal": fn.disc((0, 0), a)})
    problem = fn.NavigationProblem(world, sigma=1.0, lam=lam, costs={"goal": 0.0, "wall": wall})
    gb = np.exp(-wall / lam)
    w_exact = gb * b * np.log(b / a) / (1 - gb)
    for h in (0.1, 0.05):
        res = fn.solve(problem, h=h).check_resolution()
        assert res["part"] == "wall" and res["costly_facets"] > 0
        assert abs(res["layer_width"] - w_exact) <= 0.05 * w_exact, (h, res, w_exact)
        assert res["resolved"] is False  # w = 0.0069 ≪ h (measured 0.00674, 0.00681)
        assert res["ratio"] == pytest.approx(res["layer_width"] / res["h"])
    # a cheap wall (φ − V below λ next to it) has no layer to resolve
    cheap = fn.NavigationProblem(world, sigma=1.0, lam=lam, costs={"goal": 0.0, "wall": 0.5})
    assert fn.solve(cheap, h=0.1).check_resolution()["resolved"] is True
    # V itself is right there (so the width is a statement about the exact field)
    f = fn.solve(problem, h=0.05)
    r = np.linalg.norm(f.mesh.p.T, axis=1)
    Vex = -lam * annulus_log_psi(np.clip(r, a, b), a, b, 0.0, wall, lam, 0.0)
    assert np.max(np.abs(f.V[: len(r)] - Vex)) < 0.05


def test_readme_world_is_flagged():
    problem = fn.NavigationProblem(README, sigma=2.0, lam=1.0, costs=COSTS)
    res = fn.solve(problem, h=0.2).check_resolution()
    assert not res["resolved"] and res["layer_width"] < 1e-6 and res["fraction_resolved"] == 0.0
