"""V between nodes next to a costly curved wall (annulus, goal inside).

0.5 < r < 3, the disc r < 0.5 the goal (cost 0), the outer wall r = 3 costing
5, 30 or 100; Σ = 1.5 I, λ = 0.7; Laplace and α = 2 (κh = 0.31 at h = 0.16).
The P1 (and P2) field's value at 4000 random points (1000 within one element of the
wall) must be within 20× the nodal error of the exact solution. Before the
layer rule and the curved-wall shift (:mod:`femnav.fem._layer_eval`) it
missed by 1.45 (Laplace, 380×) and by 12.8 / 50.5 (α = 2, walls 30 / 100).
"""

import numpy as np
import pytest
from exact import annulus_log_psi

import femnav as fn

A, B, LAM, S2, H = 0.5, 3.0, 0.7, 1.5, 0.16
WORLD = fn.World(fn.disc((0, 0), B), goals={"goal": fn.disc((0, 0), A)})


def exact_v(r, phi, alpha):
    kappa = np.sqrt(2 * alpha / (LAM * S2))
    return -LAM * annulus_log_psi(np.clip(r, A, B), A, B, 0.0, phi, LAM, kappa)


def points(seed=0):
    rng = np.random.default_rng(seed)
    r = np.r_[np.sqrt(rng.uniform(A ** 2, B ** 2, 3000)), rng.uniform(B - H, B, 1000)]
    t = rng.uniform(0, 2 * np.pi, r.size)
    return np.c_[r * np.cos(t), r * np.sin(t)], r


@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("alpha", [0.0, 2.0])
@pytest.mark.parametrize("phi", [5.0, 30.0, 100.0])
def test_wall_layer_values(phi, alpha, order):
    problem = fn.NavigationProblem(WORLD, sigma=S2 * np.eye(2), lam=LAM, alpha=alpha,
                                   costs={"goal": 0.0, "wall": phi})
    field = fn.solve(problem, h=H, order=order).with_wall_layer_eval()
    X = field.basis.doflocs
    rn = np.hypot(*X)
    inner = (rn > A + 1e-9) & (rn < B - 1e-9)  # boundary nodes carry their cost exactly
    nodal = np.max(np.abs(field.V[inner] - exact_v(rn[inner], phi, alpha)))
    x, r = points()
    v = field.value(x)
    inside = np.isfinite(v)
    # only points between the wall's chords and the circle are outside the mesh
    assert inside.mean() > 0.995 and np.all(r[~inside] > B - H)
    err = np.abs(v - exact_v(r, phi, alpha))[inside]
    assert err.max() <= 20 * nodal, (err.max(), nodal)
    if order == 1:  # off (the default before 0.3) it missed by 380–9000× the nodal error at walls 30, 100
        off = np.abs(field.with_wall_layer_eval(False).value(x) - exact_v(r, phi, alpha))[inside]
        assert phi == 5 or off.max() > 100 * nodal
    # the nodes keep their values
    assert np.allclose(field.value(X.T[inner]), field.V[inner], rtol=0, atol=1e-9)


@pytest.mark.parametrize("alpha", [0.0, 2.0])
@pytest.mark.parametrize("phi", [5.0, 30.0, 100.0])
def test_error_estimate_effectivity(phi, alpha):
    """error_estimate (max norm) / max |V − V_h| at the random points: in [1, 10] at
    h = 0.16, 0.08, 0.04 (0.16–0.69 when V between the nodes missed the wall layer;
    up to 58 with the layer rule but θ's blend of the V-interpolant recovery)."""
    problem = fn.NavigationProblem(WORLD, sigma=S2 * np.eye(2), lam=LAM, alpha=alpha,
                                   costs={"goal": 0.0, "wall": phi})
    x, r = points(1)
    for h in (0.16, 0.08, 0.04):
        field = fn.solve(problem, h=h, order=1).with_wall_layer_eval()
        v = field.value(x)
        ok = np.isfinite(v)
        true = np.max(np.abs(v - exact_v(r, phi, alpha))[ok])
        eff = field.error_estimate()["estimate"] / true
        assert 1.0 <= eff <= 10.0, (h, eff)
