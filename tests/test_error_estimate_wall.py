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


def test_unresolved_wall_climbs_at_large_kappa_h_are_excluded():
    """Minimum time (κh = 5–10): a channel 4 × 1 with the goal at its left end, walls cost
    20, V = c·(x − 0.2) to e^{−2κy} (a plane wave; c = √(2αλ/σ²) = 1, κ = 100). At the walls
    V climbs from c·d to 20 inside one cell, a layer 1/κ = 0.01 thick: those cells are
    excluded, and the estimate is no longer their cap λκh = c·h (measured before: 0.126 /
    0.063 at h = 0.1 / 0.05, = 1.26 c·h; now 0.055 / 0.021 against a true error 0.043 /
    0.0033 at ≥ 0.2 from the walls)."""
    from femnav.fem import error_estimate

    box = fn.box((0, 0), (4, 1))
    w = fn.World(box, goals={"goal": fn.rectangle((-1, -1), (0.2, 2)) & box})
    lam, alpha = 0.01, 50.0
    c = np.sqrt(2 * alpha * lam)
    pr = fn.NavigationProblem(w, sigma=1.0, lam=lam, alpha=alpha, costs={"goal": 0.0, "wall": 20.0})
    rng = np.random.default_rng(0)
    x = np.c_[rng.uniform(0.2, 3.9, 50000), rng.uniform(0, 1, 50000)]
    far = np.minimum.reduce([x[:, 1], 1 - x[:, 1], 4 - x[:, 0]]) >= 0.2
    est, err = [], []
    for h in (0.1, 0.05):
        f = fn.solve(pr, h=h)
        e = error_estimate(f)
        t = f.mesh.t.T
        wall = np.isin(t, f.mesh.boundary_nodes()).any(axis=1) & (f.V[t].max(axis=1) >= 19.99)
        assert e["excluded"][wall].mean() > 0.9
        est.append(e["estimate"])
        err.append(np.nanmax(np.abs(f.value(x[far]) - c * (x[far, 0] - 0.2))))
        assert est[-1] < 0.6 * c * h and est[-1] > 0.5 * err[-1], (h, est[-1], err[-1])
    assert est[1] < 0.5 * est[0] and err[1] < 0.5 * err[0]
