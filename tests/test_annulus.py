"""Annulus (goal circle inside, wall circle outside) against the exact solution.

L2 error of Ψ on three meshes; the fitted rate must be ≈ 2 (P1) and ≈ 3 (P2).
P2 reaching 3 shows the curved boundary is handled (isoparametric edges):
straight-sided P2 would stall at 2 (geometry error O(h²)).
"""

import numpy as np
import pytest
from exact import annulus_log_psi
from skfem import Functional

import femnav as fn

A, B = 0.5, 2.0
WORLD = fn.World(fn.disc((0, 0), B), goals={"goal": fn.disc((0, 0), A)})
HS = (0.2, 0.1, 0.05)


def l2_error(field, kappa, phi_b):
    basis = field.basis
    X = np.asarray(basis.global_coordinates())
    r = np.sqrt(X[0] ** 2 + X[1] ** 2)
    ex = np.exp(annulus_log_psi(np.clip(r, A, B), A, B, 0.0, phi_b, field.lam, kappa))
    uh = basis.interpolate(field.psi)
    return np.sqrt(Functional(lambda w: (w.u - w.ex) ** 2).assemble(basis, u=uh, ex=ex))


@pytest.mark.parametrize("alpha", [0.0, 2.0])
@pytest.mark.parametrize("order,rate", [(1, 2.0), (2, 3.0)])
def test_annulus_rate(alpha, order, rate):
    lam, s2, phi_b = 1.0, 1.0, 1.0
    kappa = np.sqrt(2 * alpha / (lam * s2))
    problem = fn.NavigationProblem(WORLD, sigma=s2, lam=lam, alpha=alpha,
                                   costs={"goal": 0.0, "wall": phi_b})
    errs = [l2_error(fn.solve(problem, h=h, order=order), kappa, phi_b) for h in HS]
    fitted = np.polyfit(np.log(HS), np.log(errs), 1)[0]
    assert abs(fitted - rate) <= 0.2, (errs, fitted)
    # the finest error keeps falling at the rate (no stall from the curved edge)
    assert errs[-1] < errs[-2] / 2 ** (rate - 0.3)


def test_value_and_gradient_pointwise():
    """V at points and the P2 gradient against the exact radial solution."""
    lam = 0.5
    problem = fn.NavigationProblem(WORLD, sigma=1.0, lam=lam, alpha=1.0,
                                   costs={"goal": 0.0, "wall": 3.0})
    field = fn.solve(problem, h=0.05, order=2)
    kappa = np.sqrt(2 * 1.0 / lam)
    rng = np.random.default_rng(0)
    r = rng.uniform(0.6, 1.9, 200)
    t = rng.uniform(0, 2 * np.pi, 200)
    x = np.c_[r * np.cos(t), r * np.sin(t)]
    Vex = -lam * annulus_log_psi(r, A, B, 0.0, 3.0, lam, kappa)
    assert np.max(np.abs(field.value(x) - Vex)) < 2e-3 * np.max(Vex)
    dr = 1e-6
    dV = -lam * (annulus_log_psi(r + dr, A, B, 0.0, 3.0, lam, kappa)
                 - annulus_log_psi(r - dr, A, B, 0.0, 3.0, lam, kappa)) / (2 * dr)
    g = field.gradient(x)
    gex = dV[:, None] * x / r[:, None]
    assert np.max(np.linalg.norm(g - gex, axis=1)) < 0.03 * np.max(np.abs(dV))
