"""Warm start: ``solve(problem, initial=field)`` and the adaptive loop's use of it.

The warm estimate (a previous field's V at the new DOFs) only sets the scaling
of the solve and the fitted sweeps' first plane-wave directions, so the
answer must be the cold solve's to the solve's tolerances: the linear
tolerance without fitting, ``fit_rtol`` with it. That it is used at all is
checked by the first sweep's change (max |V − W| of its input W), which a
coarse solution of the same problem makes several times smaller than the
graph estimate does (against the discrete solution, not femnav's printout).
"""

import numpy as np
import pytest
from exact import annulus_log_psi

import femnav as fn
from femnav.fem import solve_adaptive

A, B, LAM, S2, PHI = 0.3, 3.0, 0.7, 1.5, 3.0
ANNULUS = fn.World(fn.disc((0, 0), B), goals={"goal": fn.disc((0, 0), A)})


def annulus(alpha=0.0, phi=PHI):
    return fn.NavigationProblem(ANNULUS, sigma=S2, lam=LAM, alpha=alpha,
                                costs={"goal": 0.0, "wall": phi})


@pytest.mark.parametrize("solver", ["direct", "amg"])
def test_laplace_warm_equals_cold_and_the_exact_solution(solver):
    p = annulus()
    coarse = fn.solve(p, h=0.4)
    cold = fn.solve(p, h=0.1, solver=solver)
    warm = fn.solve(p, mesh=cold.wmesh, solver=solver, initial=coarse)
    assert warm.info["warm"] and not cold.info["warm"]
    assert np.abs(warm.V - cold.V).max() <= 1e-8 * np.ptp(cold.V)
    # the warm W is the coarse V: its first sweep changes V by its error (the goal's
    # coarse polygon), far less than the graph estimate's, which for q = 0 is flat
    # at the goal's cost (a change of the whole range of V; measured 0.85 against 2.8)
    assert cold.info["sweep_change"][0] > 0.9 * np.ptp(cold.V[cold.V < PHI])
    assert warm.info["sweep_change"][0] < 0.5 * cold.info["sweep_change"][0]
    # and the answer is the exact one to the mesh's accuracy
    r = np.clip(np.linalg.norm(cold.mesh.p, axis=0), A, B)
    exact = -LAM * annulus_log_psi(r, A, B, 0.0, PHI, LAM, 0.0)
    assert np.abs(warm.V[: cold.mesh.nvertices] - exact).max() < 0.02
    if solver == "amg":  # the symmetric SA + CG path, started from the coarse Ψ
        assert "symmetric" in warm.info["method"]
        assert warm.info["iterations"] <= cold.info["iterations"]


def test_fitted_sweeps_warm_equal_cold_to_fit_rtol():
    """κh ≈ 5 (fitted reaction): the warm sweeps converge to the cold ones' V.

    (Whether they need fewer sweeps depends on the coarse field's error against the
    graph estimate's: measured 3 against 4 here, 6 against 5 at λ = 0.7, κh = 2.3.)"""
    p = fn.NavigationProblem(ANNULUS, sigma=S2, lam=0.05, alpha=100.0,
                             costs={"goal": 0.0, "wall": 10.0})
    coarse = fn.solve(p, h=0.2)
    cold = fn.solve(p, h=0.1)
    warm = fn.solve(p, mesh=cold.wmesh, initial=coarse)
    assert cold.info["sweeps"] >= 2 and warm.info["sweeps"] >= 2  # the fitted sweeps ran
    tol = 1e-4 * np.ptp(cold.V)  # fit_rtol × range of V, per solve
    assert np.abs(warm.V - cold.V).max() <= 3 * tol


def test_drift_nonsymmetric_path_warm_equals_cold():
    """A drift makes the scaled system nonsymmetric (AIR / ordered GS with BiCGStab)."""
    p = fn.NavigationProblem(ANNULUS, sigma=S2, lam=LAM, alpha=1.0,
                             drift=lambda x: np.c_[0.8 + 0 * x[:, 0], 0 * x[:, 1]],
                             costs={"goal": 0.0, "wall": PHI})
    coarse = fn.solve(p, h=0.4)
    cold = fn.solve(p, h=0.1, solver="amg")
    warm = fn.solve(p, mesh=cold.wmesh, solver="amg", initial=coarse)
    assert "scaled" in warm.info["method"]
    assert np.abs(warm.V - cold.V).max() <= 1e-6 * np.ptp(cold.V)


def test_p2_from_a_p1_field():
    p = annulus()
    coarse = fn.solve(p, h=0.4)
    cold = fn.solve(p, h=0.2, order=2)
    warm = fn.solve(p, mesh=cold.wmesh, order=2, initial=coarse)
    assert np.abs(warm.V - cold.V).max() <= 1e-8 * np.ptp(cold.V)


def test_a_field_of_another_world_or_no_field_is_refused():
    p = annulus()
    other = fn.World(fn.box((0, 0), (4, 3)), goals={"g": fn.disc((1, 1), 0.3)})
    f_other = fn.solve(fn.NavigationProblem(other, sigma=1.0, lam=1.0), h=0.5)
    with pytest.raises(fn.ProblemError, match="world"):
        fn.solve(p, h=0.4, initial=f_other)
    with pytest.raises(fn.ProblemError, match="NavigationField"):
        fn.solve(p, h=0.4, initial=np.zeros(10))
    # the same world rebuilt (another object with the same parts) is accepted
    again = fn.World(fn.disc((0, 0), B), goals={"goal": fn.disc((0, 0), A)})
    q = fn.NavigationProblem(again, sigma=S2, lam=LAM, costs={"goal": 0.0, "wall": PHI})
    f = fn.solve(q, h=0.4, initial=fn.solve(p, h=0.5))
    assert f.info["warm"]


def test_adaptive_warm_and_cold_give_the_same_sequence():
    p = annulus(phi=20.0)
    hist = {}
    for warm in (True, False):
        f = solve_adaptive(p, 0.4, tol=0.02, max_steps=3, warm=warm)
        hist[warm] = (f, f.info["adapt"]["history"])
    (fw, hw), (fc, hc) = hist[True], hist[False]
    assert [s["unknowns"] for s in hw] == [s["unknowns"] for s in hc]
    assert [s["warm"] for s in hw] == [False] + [True] * (len(hw) - 1)
    assert not any(s["warm"] for s in hc)
    assert np.abs(fw.V - fc.V).max() <= 1e-8 * np.ptp(fc.V)
