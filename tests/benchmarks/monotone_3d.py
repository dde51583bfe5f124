"""3D P1 and the maximum principle: which ``SolverOptions(monotone=...)`` to use by default.

Run:  python tests/benchmarks/monotone_3d.py [--h 0.4 0.2 0.1] [--alpha 0 2] [--cost 5 30]

TetGen meshes are not non-obtuse, so the P1 stiffness matrix has positive
off-diagonal entries (it is not an M-matrix) and the discrete maximum principle
can fail. The three answers femnav has:

* ``False``  — the Galerkin matrix as it is (second order, may overshoot);
* ``"auto"`` — the same matrix, repaired locally (first order there) only at the
  DOFs where a solve loses positivity (the default);
* ``True``   — every positive off-diagonal entry moved onto the diagonal (the
  low-order operator of algebraic flux correction, without its limiter): an
  M-matrix on every mesh, first order everywhere.

The test case has an exact solution: the spherical shell ``a < r < b`` with the
goal ball ``r ≤ a`` (φ = 0), the outer wall at cost φ_w, Σ = σ I and a constant
state cost α. ``Ψ(r) = (A e^{κr} + B e^{−κr}) / r`` with ``κ² = 2α/(λσ)``
(``Ψ = A + B/r`` for α = 0), fitted to ``Ψ(a) = 1``, ``Ψ(b) = e^{−φ_w/λ}``.

For each h and option it prints: unknowns, positive off-diagonals per row,
seconds of the solve, max |V − V_exact| at the nodes, the number of nodes with
V below the smallest boundary cost or above the largest (the maximum principle)
and the repaired DOFs. Not collected by pytest.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

import femnav as fn

A_R, B_R, LAM, SIGMA = 0.5, 2.0, 0.5, 1.0


def exact_psi(r, alpha, cost):
    """Ψ(r) of the shell; ``r : (N,)``."""
    w = np.exp(-cost / LAM)
    if alpha == 0:
        # A + B/r with Ψ(a) = 1, Ψ(b) = w
        B = (1 - w) / (1 / A_R - 1 / B_R)
        return (w - B / B_R) + B / r
    k = np.sqrt(2 * alpha / (LAM * SIGMA))
    M = np.array([[np.exp(k * A_R), np.exp(-k * A_R)], [np.exp(k * B_R), np.exp(-k * B_R)]])
    cA, cB = np.linalg.solve(M, [A_R * 1.0, B_R * w])
    return (cA * np.exp(k * r) + cB * np.exp(-k * r)) / r


def run(h, alpha, cost, monotone):
    world = fn.World(fn.ball((0, 0, 0), B_R), {}, {"goal": fn.ball((0, 0, 0), A_R)})
    prob = fn.NavigationProblem(world, sigma=SIGMA, lam=LAM, alpha=alpha,
                                costs={"goal": 0.0, "wall": cost})
    mesh = fn.mesh_world3d(world, h)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        t0 = time.perf_counter()
        field = fn.solve(prob, mesh=mesh, options=fn.SolverOptions(monotone=monotone))
        sec = time.perf_counter() - t0
    p = mesh.mesh.p.T
    r = np.linalg.norm(p, axis=1)
    V = field.value(p)
    Vx = -LAM * np.log(np.clip(exact_psi(np.clip(r, A_R, B_R), alpha, cost), 1e-300, None))
    interior = np.setdiff1d(np.arange(len(p)), mesh.mesh.boundary_nodes())
    err = np.abs(V - Vx)[interior]  # boundary nodes carry φ (the faceted sphere's own)
    tol = 1e-9 * max(cost, 1)
    below, above = int((V < -tol).sum()), int((V > cost + tol).sum())
    A = fn.fem.assemble(prob, field.basis, lumped=True, upwind=True) if hasattr(fn, "fem") else None
    pos = np.nan
    if A is not None:
        C = A.tocoo()
        off = (C.row != C.col) & (C.data > 1e-14 * abs(C.data).max())
        pos = off.sum() / A.shape[0]
    return dict(n=len(p), pos=pos, sec=sec, err=err.max(), below=below, above=above,
                repaired=field.info.get("monotone_repaired", 0),
                warned=sum("M-matrix" in str(w.message) for w in caught))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--h", type=float, nargs="+", default=[0.4, 0.2, 0.1])
    ap.add_argument("--alpha", type=float, nargs="+", default=[0.0, 2.0])
    ap.add_argument("--cost", type=float, nargs="+", default=[5.0, 30.0])
    args = ap.parse_args()
    import femnav.fem  # noqa: F401  (assemble, for the sign count)
    print(f"{'alpha':>5} {'cost':>5} {'h':>5} {'monotone':>8} {'unknowns':>9} {'pos/row':>7} "
          f"{'s':>6} {'max|dV|':>9} {'V<min':>6} {'V>max':>6} {'repaired':>8} {'warned':>6}")
    for alpha in args.alpha:
        for cost in args.cost:
            for h in args.h:
                for mono in (False, "auto", True):
                    r = run(h, alpha, cost, mono)
                    print(f"{alpha:5g} {cost:5g} {h:5g} {str(mono):>8} {r['n']:9d} {r['pos']:7.2f} "
                          f"{r['sec']:6.2f} {r['err']:9.2e} {r['below']:6d} {r['above']:6d} "
                          f"{r['repaired']:8d} {r['warned']:6d}", flush=True)


if __name__ == "__main__":
    main()
