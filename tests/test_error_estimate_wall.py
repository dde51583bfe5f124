"""error_estimate() in a costly wall's log layer, against the exact annulus.

Annulus 0.5 < r < 3, wall cost 20 (φ/λ ≈ 29, Ψ ≈ 4e−13 at the wall), Laplace.
There Ψ_h → 0 at the wall and V's error λ|Ψ − Ψ_h|/Ψ falls only like h; the
plain recovery difference |∇V_rec − ∇V_h| ~ λ/d blew the indicators of the
first wall cells up to a constant ≈ 40× the true error. The layer weight
(see femnav/field/_error.py) must keep them within a band of the true error
there and make them fall with h.

Closer to the wall than ~h/4 the straight chords dominate (V off by λ·gap/d,
gap = h²/(8R) — the same first order as the layer error in the first cells,
and unbounded as d → gap), which no estimator of the discrete solution sees.
"""

import numpy as np
from exact import annulus_log_psi

import femnav as fn

A, B, LAM, S2, PHI = 0.5, 3.0, 0.7, 1.5, 20.0
WORLD = fn.World(fn.disc((0, 0), B), goals={"goal": fn.disc((0, 0), A)})


def wall_layer(h):
    """Max indicator and max true error over the cells touching the wall (r ≥ B − h)."""
    problem = fn.NavigationProblem(WORLD, sigma=S2, lam=LAM, costs={"goal": 0.0, "wall": PHI})
    f = fn.solve(problem, h=h)
    eta = f.error_estimate()["cells"]
    rng = np.random.default_rng(0)
    r = B - rng.uniform(h / 4, h, 200_000)  # the first cells, off the chord band (see below)
    t = rng.uniform(0, 2 * np.pi, r.size)
    x = np.c_[r * np.cos(t), r * np.sin(t)]
    v = f.value(x)
    cells = f.locator.locate(x)[0]
    ok = np.isfinite(v) & (cells >= 0)
    err = np.abs(v[ok] + LAM * annulus_log_psi(r[ok], A, B, 0.0, PHI, LAM, 0.0))
    sel = np.flatnonzero(np.linalg.norm(f.mesh.p.T[f.mesh.t.T].mean(axis=1), axis=1) > B - h)
    return eta[sel].max(), err.max()


def test_wall_layer_indicators_track_the_true_error():
    out = [wall_layer(h) for h in (0.16, 0.08)]
    for eta, err in out:
        assert 0.3 <= eta / err <= 5.0, (eta, err)
    # both fall with h (about first order: the relative error of Ψ at a zero of Ψ)
    assert out[1][0] < 0.7 * out[0][0] and out[1][1] < 0.7 * out[0][1], out
