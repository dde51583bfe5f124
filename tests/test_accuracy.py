"""V and ∇V between the nodes and inside the wall layer, against the exact annulus.

Annulus 0.5 < r < 3 (goal inside, cost 0; wall outside, cost 5), Laplace,
Σ = 1.5 I, λ = 0.7: Ψ is nearly linear in the wall layer while V = −λ log Ψ is
logarithmic, so an interpolant of V is far off between nodes (0.65 at P1
h = 0.08, 345× the nodal error). The field evaluates Ψ_h in log space: the
error at random points, 0.01-wide bands at both circles included, stays within
~20× the nodal error. The elliptic annulus (Σ anisotropic, the image of the
circular one under Σ^{1/2}) checks the same with a Delaunay mesh in the Σ⁻¹ metric.
"""

import numpy as np
import pytest
from exact import annulus_log_psi

import femnav as fn

A, B, LAM, S2, PHI_B = 0.5, 3.0, 0.7, 1.5, 5.0


def _exact(r):
    return -LAM * annulus_log_psi(np.clip(r, A, B), A, B, 0.0, PHI_B, LAM, 0.0)


def _points(n, rng):
    r = np.r_[np.sqrt(rng.uniform(A**2, B**2, n)), rng.uniform(B - 0.01, B, n),
              rng.uniform(A, A + 0.01, n // 4)]
    t = rng.uniform(0, 2 * np.pi, r.size)
    return np.c_[r * np.cos(t), r * np.sin(t)]


def _errors(field, x, r_of):
    """Max nodal |V error|, max point |V error| and max |∇V error| / max |∇V| at x."""
    rd = r_of(field.basis.doflocs.T)
    nodal = np.max(np.abs(field.V - _exact(rd)))
    v, g = field.value_and_gradient(x)
    ok = np.isfinite(v)
    x, v, g = x[ok], v[ok], g[ok]
    r = r_of(x)
    eps = 1e-6
    gex = np.column_stack([(_exact(r_of(x + eps * e)) - _exact(r_of(x - eps * e))) / (2 * eps)
                           for e in np.eye(2)])
    ge = np.linalg.norm(g - gex, axis=1).max() / np.linalg.norm(gex, axis=1).max()
    return nodal, np.abs(v - _exact(r)).max(), ge, ok.sum()


@pytest.mark.parametrize("order,h,ratio,grad", [(1, 0.08, 25.0, 0.1), (2, 0.16, 20.0, 0.01)])
def test_annulus_between_nodes_and_in_the_wall_layer(order, h, ratio, grad):
    world = fn.World(fn.disc((0, 0), B), goals={"goal": fn.disc((0, 0), A)})
    problem = fn.NavigationProblem(world, sigma=S2, lam=LAM, costs={"goal": 0.0, "wall": PHI_B})
    field = fn.solve(problem, h=h, order=order)
    x = _points(20000, np.random.default_rng(1))
    nodal, pts, ge, n = _errors(field, x, lambda y: np.linalg.norm(y, axis=1))
    assert n > 40000  # the wall band is in the mesh (not all outside the chords)
    assert pts <= ratio * nodal, (pts, nodal)
    assert ge <= grad, ge
    # the interpolant of V (the old evaluation) is far worse at the same points: the
    # check above can fail
    Vlin = field.locator.interpolate(x, field.V) if order == 1 else None
    if Vlin is not None:
        r = np.linalg.norm(x, axis=1)
        ok = np.isfinite(field.value(x))
        assert np.nanmax(np.abs(Vlin[ok] - _exact(r[ok]))) > 10 * pts


def test_elliptic_annulus():
    """Σ = D (1.5 I) D with D = diag(1.6, 0.7): the annulus mapped by D."""
    D = np.diag([1.6, 0.7])
    world = fn.World(fn.ellipse((0, 0), (B * 1.6, B * 0.7)),
                     goals={"goal": fn.ellipse((0, 0), (A * 1.6, A * 0.7))})
    problem = fn.NavigationProblem(world, sigma=S2 * D @ D, lam=LAM,
                                   costs={"goal": 0.0, "wall": PHI_B})
    field = fn.solve(problem, h=0.08)
    x = _points(10000, np.random.default_rng(2)) @ D
    nodal, pts, ge, _ = _errors(field, x, lambda y: np.linalg.norm(y @ np.linalg.inv(D), axis=1))
    assert pts <= 25 * nodal, (pts, nodal)
    assert ge <= 0.15, ge
