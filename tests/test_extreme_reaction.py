"""Extreme κh on the exact annulus: V within 2 % of the exact value, or an error naming the cause.

The screened annulus 0.5 < r < 2 (goal inside, cost 0; wall outside) has the
exact radial solution Ψ = A I₀(κr) + B K₀(κr) (tests/exact.py, scaled Bessel
functions, no under- or overflow). The wall cost 2200 ≥ λκ(b − a) keeps V
increasing outwards for α = 1e6 (no ridge where two exponentials meet).
"""

import warnings

import numpy as np
import pytest
from exact import annulus_log_psi

import femnav as fn
from femnav.errors import ProblemError

A, B, LAM, PHI_B = 0.5, 2.0, 1.0, 2200.0
WORLD = fn.World(fn.disc((0, 0), B), goals={"goal": fn.disc((0, 0), A)})
H, GOAL_H = 0.05, 0.01


def problem(alpha=0.0, q=None):
    kw = {"alpha": alpha} if q is None else {"q": q}
    return fn.NavigationProblem(WORLD, sigma=1.0, lam=LAM, costs={"goal": 0.0, "wall": PHI_B},
                                **kw)


def test_alpha_1e6_within_two_percent_of_exact():
    """κ = √(2α/λ) ≈ 1414, κh ≈ 70 away from the goal: V spans 0 … 2200 and Ψ
    goes down to e^{−2200}; relative error of V at every interior node ≤ 2 %."""
    alpha = 1e6
    f = fn.solve(problem(alpha), h=H, goal_h=GOAL_H)
    x = f.basis.doflocs.T
    r = np.hypot(x[:, 0], x[:, 1])
    inner = (r > A + 1e-9) & (r < B - 1e-9)
    Ve = -LAM * annulus_log_psi(r[inner], A, B, 0.0, PHI_B, LAM, np.sqrt(2 * alpha / LAM))
    assert np.all(np.isfinite(f.V))
    assert Ve.max() > 2000  # the dynamic range is real: Ψ < 1e-868 at the wall
    rel = np.abs(f.V[inner] - Ve) / Ve
    assert rel.max() <= 0.02, rel.max()


@pytest.mark.parametrize("kw,name", [({"alpha": 1e8}, "alpha"),
                                     ({"q": lambda x: np.full(len(x), 1e300)}, "q")])
def test_too_large_a_state_cost_names_the_parameter_and_its_range(kw, name):
    """α = 1e8 on this mesh is κh ≈ 950, q ≡ 1e300 is κh ≈ 1e149: beyond double
    range for the scaled system. A ProblemError names the parameter and the
    largest value (and the mesh size) that is accepted, before any solve."""
    with pytest.raises(ProblemError, match=rf"^{name}.*too large.*accepted: "
                                           rf"{'alpha' if name == 'alpha' else 'max q'} ≤ "
                                           r".*refine the mesh to h ≤ "):
        fn.solve(problem(**kw), h=H, goal_h=GOAL_H)


def test_largest_accepted_alpha_solves():
    """The bound the error message gives is one the solve accepts, and V there is close
    to the exact value (at κh ≈ 300 V has a ridge where the goal's and the wall's
    exponentials meet, so the fitted sweeps may stop early with a warning)."""
    with pytest.raises(ProblemError) as exc:
        fn.solve(problem(1e8), h=H, goal_h=GOAL_H)
    largest = float(str(exc.value).split("accepted: alpha ≤ ")[1].split(" ")[0])
    assert 1e6 < largest < 1e8
    alpha = 0.99 * largest
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fn.FemnavWarning)
        f = fn.solve(problem(alpha), h=H, goal_h=GOAL_H)
    x = f.basis.doflocs.T
    r = np.hypot(x[:, 0], x[:, 1])
    inner = (r > A + 1e-9) & (r < B - 1e-9)
    Ve = -LAM * annulus_log_psi(r[inner], A, B, 0.0, PHI_B, LAM, np.sqrt(2 * alpha / LAM))
    rel = np.abs(f.V[inner] - Ve) / Ve
    assert np.all(np.isfinite(f.V))
    assert np.median(rel) <= 0.01 and rel.max() <= 0.05, (np.median(rel), rel.max())
