"""Manufactured solution: anisotropic Σ, non-constant drift and a reaction term
on a CSG world with a star-shaped hole.

With ``u = log Ψ`` chosen, the homogeneous PDE holds when
``q/λ = f·∇u + ½ Tr(Σ(∇²u + ∇u∇uᵀ))``; q ≥ 0 by the choice of u. The
boundary cost is ``φ = −λ u`` on every part (a callable cost).
"""

import numpy as np
import pytest
from skfem import Functional

import femnav as fn

LAM = 0.7
ROT = np.array([[np.cos(0.4), -np.sin(0.4)], [np.sin(0.4), np.cos(0.4)]])
SIGMA = ROT @ np.diag([2.5, 0.4]) @ ROT.T  # eigenvalue ratio 6.25
K = np.array([1.5, -1.0])
EPS = 0.3


def u(x):
    return -x @ K + EPS * np.sin(x[:, 0]) * np.cos(x[:, 1])


def grad_u(x):
    return -K + EPS * np.c_[np.cos(x[:, 0]) * np.cos(x[:, 1]), -np.sin(x[:, 0]) * np.sin(x[:, 1])]


def hess_u(x):
    s, c = np.sin(x[:, 0]) * np.cos(x[:, 1]), np.cos(x[:, 0]) * np.sin(x[:, 1])
    H = np.empty((len(x), 2, 2))
    H[:, 0, 0], H[:, 1, 1] = -EPS * s, -EPS * s
    H[:, 0, 1] = H[:, 1, 0] = -EPS * c
    return H


def drift(x):
    return np.c_[0.4 * np.sin(x[:, 1]), 0.4 * np.cos(x[:, 0]) - 0.2]


def q(x):
    g = grad_u(x)
    M = hess_u(x) + g[:, :, None] * g[:, None, :]
    return LAM * (np.einsum("nk,nk->n", drift(x), g) + 0.5 * np.einsum("ab,nba->n", SIGMA, M))


def world():
    dom = fn.box((0, 0), (4, 3)) - fn.disc((4, 3), 0.8)
    return fn.World(dom, obstacles={"star": fn.star((1.5, 1.5), 0.8, 0.4, 5, angle=10)},
                    goals={"goal": fn.ellipse((3.2, 0.8), (0.35, 0.2), angle=30)})


def test_q_nonnegative():
    x = np.random.default_rng(1).uniform([0, 0], [4, 3], (20000, 2))
    assert q(x).min() > 0


@pytest.mark.parametrize("order,rate", [(1, 2.0), (2, 3.0)])
def test_manufactured_rate(order, rate):
    w = world()
    phi = lambda x: -LAM * u(x)  # noqa: E731
    problem = fn.NavigationProblem(w, sigma=SIGMA, lam=LAM, q=q, drift=drift,
                                   costs={"goal": phi, "obstacle": phi, "wall": phi})
    assert problem.level == "hjb"
    hs = (0.2, 0.1, 0.05)
    errs = []
    for h in hs:
        field = fn.solve(problem, h=h, order=order)
        basis = field.basis
        X = np.asarray(basis.global_coordinates())
        ex = np.exp(u(X.reshape(2, -1).T)).reshape(X.shape[1:])
        uh = basis.interpolate(field.psi)
        errs.append(np.sqrt(Functional(lambda w: (w.u - w.ex) ** 2).assemble(basis, u=uh, ex=ex)))
    fitted = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    assert fitted >= rate - 0.2, (errs, fitted)
    assert errs[-1] < 1e-2 * (0.5 ** (order - 1))
