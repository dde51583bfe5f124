"""field.error_estimate(): recovery-based indicators of V's error, against the exact annulus.

Measured (h = 0.16 / 0.08 / 0.04; max norm; 300k random points, a third of
them within 0.01 of a circle): effectivity (estimate / true max error) 1.3 /
1.8 / 2.5 for Laplace, 2.3 / 4.9 / 5.3 screened at α = 2, 3.3 / 2.8 / 3.5 at
α = 50 (κh = 1.6 / 0.8 / 0.4); the cell of the largest true error is always
among the 10 % largest indicators.
"""

import numpy as np
import pytest
from exact import annulus_log_psi

import femnav as fn

A, B, LAM, S2, PHI_B = 0.5, 3.0, 0.7, 1.5, 5.0
WORLD = fn.World(fn.disc((0, 0), B), goals={"goal": fn.disc((0, 0), A)})


def true_errors(field, kappa, h, n=60000, seed=0):
    """Max |V − V_exact| over random points, and per cell ``(n_cells,)``; off the band
    within h/4 of the outer wall, where the straight chords dominate (see below)."""
    rng = np.random.default_rng(seed)
    r = np.r_[np.sqrt(rng.uniform(A**2, (B - h / 4) ** 2, n)),
              rng.uniform(B - h / 4 - 0.01, B - h / 4, n // 4), rng.uniform(A, A + 0.01, n // 4)]
    t = rng.uniform(0, 2 * np.pi, r.size)
    x = np.c_[r * np.cos(t), r * np.sin(t)]
    v = field.value(x)
    ok = np.isfinite(v)
    rr = np.linalg.norm(x[ok], axis=1)
    err = np.abs(v[ok] - (-LAM * annulus_log_psi(np.clip(rr, A, B), A, B, 0.0, PHI_B, LAM, kappa)))
    cells = field.locator.locate(x[ok])[0]
    per_cell = np.zeros(field.mesh.nelements)
    np.maximum.at(per_cell, cells, err)
    return err.max(), per_cell


@pytest.mark.parametrize("alpha", [0.0, 50.0])
def test_effectivity_and_localisation_on_the_annulus(alpha):
    kappa = np.sqrt(2 * alpha / (LAM * S2))
    problem = fn.NavigationProblem(WORLD, sigma=S2, lam=LAM, alpha=alpha,
                                   costs={"goal": 0.0, "wall": PHI_B})
    est, true = [], []
    for h in (0.16, 0.08):
        field = fn.solve(problem, h=h)
        e = field.error_estimate()
        err, per_cell = true_errors(field, kappa, h)
        assert 0.5 <= e["estimate"] / err <= 8.0, (h, e["estimate"], err)
        top = np.argsort(e["cells"])[-len(e["cells"]) // 10:]
        assert np.argmax(per_cell) in set(top)  # the worst cell is flagged
        est.append(e["estimate"])
        true.append(err)
    # both fall with h, at comparable rates (the estimate may lag: measured 1.4 vs 1.9)
    assert est[1] < 0.6 * est[0] and true[1] < 0.6 * true[0]
    assert np.log2(est[0] / est[1]) > 0.5 * np.log2(true[0] / true[1])


def test_energy_norm_and_errors():
    problem = fn.NavigationProblem(WORLD, sigma=S2, lam=LAM, costs={"goal": 0.0, "wall": PHI_B})
    f1 = fn.solve(problem, h=0.16)
    e = f1.error_estimate("energy")
    assert e["norm"] == "energy" and e["cells"].shape == (f1.mesh.nelements,)
    assert np.isclose(e["estimate"], np.sqrt(np.sum(e["cells"] ** 2)))
    assert np.all(e["cells"] >= 0)
    with pytest.raises(fn.ProblemError, match="norm"):
        f1.error_estimate("L1")
    with pytest.raises(fn.ProblemError, match="P1 fields only"):
        fn.solve(problem, h=0.3, order=2).error_estimate()
