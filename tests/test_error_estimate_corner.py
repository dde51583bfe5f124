"""error_estimate() next to a reentrant corner of a costly wall, against an exact solution.

The 3/4 disc of radius 1 (a 270° corner at the origin), walls on its two straight
edges (cost 20, Ψ ≈ 0), the arc r = 1 a goal with cost −λ log(r^{2/3} sin(2θ/3)),
λ = σ² = 1, α = 0: Ψ = r^{2/3} sin(2θ/3) exactly. Ψ ~ r^{2/3} at the corner, so the
relative error of Ψ_h on the cells k rings from it, and V's error there (λ times
it), is the same at every h: measured max |V − V_h| up to the walls 1.60 / 1.12 /
0.98 at h = 0.1 / 0.05 / 0.025. At least 0.1 from the walls it falls (0.080 /
0.023 / 0.008), and ``margin=0.1`` estimates it (0.164 / 0.041 / 0.010,
effectivity 2.0 / 1.8 / 1.3).
"""

import numpy as np
import pytest

import femnav as fn
from femnav.fem import error_estimate

LAM = 1.0
CUT = fn.box((0, -2), (2, 0))  # the quadrant x > 0, y < 0 is not free


def exact(x):
    r = np.linalg.norm(x, axis=1)
    th = np.mod(np.arctan2(x[:, 1], x[:, 0]), 2 * np.pi)
    with np.errstate(divide="ignore", invalid="ignore"):
        v = -LAM * np.log(r ** (2 / 3) * np.sin(2 * th / 3))
    return np.where(np.isfinite(v), np.minimum(v, 20.0), 20.0)


def problem():
    world = fn.World(fn.disc((0, 0), 1.3) - CUT,
                     goals={"arc": fn.disc((0, 0), 1.3) - fn.disc((0, 0), 1.0) - CUT})
    return fn.NavigationProblem(world, sigma=1.0, lam=LAM, costs={"arc": exact, "wall": 20.0})


def points(n=100_000, seed=0):
    """Random points of the 3/4 disc ``(N, 2)`` and their distance to the walls ``(N,)``."""
    rng = np.random.default_rng(seed)
    r, th = np.sqrt(rng.uniform(0, 1, n)), rng.uniform(0, 1.5 * np.pi, n)
    x = np.c_[r * np.cos(th), r * np.sin(th)]
    rr = np.linalg.norm(x, axis=1)
    d1 = np.where(x[:, 0] >= 0, np.abs(x[:, 1]), rr)  # the edge y = 0, x ≥ 0
    d2 = np.where(x[:, 1] <= 0, np.abs(x[:, 0]), rr)  # the edge x = 0, y ≤ 0
    return x, np.minimum(d1, d2)


def test_corner_error_is_scale_invariant_and_the_margin_estimate_tracks_the_rest():
    pr = problem()
    x, dw = points()
    r = np.linalg.norm(x, axis=1)
    ve = exact(x)
    near, far, est = [], [], []
    for h in (0.1, 0.05):
        f = fn.solve(pr, h=h)
        err = np.abs(f.value(x) - ve)
        inside = np.isfinite(err) & (r < 1 - h)  # off the goal's chords
        near.append(err[inside].max())
        far.append(err[inside & (dw >= 0.1)].max())
        e = error_estimate(f, "max", margin=0.1)
        est.append(e["estimate"])
        assert 1.0 <= est[-1] / far[-1] <= 10.0, (h, est[-1], far[-1])  # effectivity in [1, 10]
        # the cells at the corner vertex are excluded (also without a margin)
        e0 = error_estimate(f, "max")
        p, t = f.mesh.p.T, f.mesh.t.T
        at_corner = np.any(np.linalg.norm(p[t], axis=2) < 1e-9, axis=1)
        assert at_corner.any() and e0["excluded"][at_corner].all()
        assert np.all(e0["cells"][at_corner] == 0)
    # up to the walls V's error stays λ·O(1) (scale invariance at the corner) ...
    assert min(near) > 0.5 * LAM
    # ... at 0.1 from them both the error and its estimate fall with h
    assert far[1] < 0.5 * far[0] and est[1] < 0.5 * est[0]


def test_margin_is_validated():
    f = fn.solve(problem(), h=0.2)
    with pytest.raises(fn.ProblemError, match="margin"):
        error_estimate(f, margin=-1.0)
    e = error_estimate(f, "mean", margin=0.0)
    assert np.isclose(e["estimate"], e["cells"].sum()) and np.all(e["cells"] >= 0)
