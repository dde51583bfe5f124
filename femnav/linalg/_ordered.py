"""Gauss–Seidel in the order of increasing W: the preconditioner of the nearly triangular case.

Where κh ≫ 1 the row-scaled system of :func:`~._linear.scaled_solve` is nearly
lower triangular in the order of increasing W (row i is dominated by its
neighbours closer to the goal: ``ãᵢⱼ = (aᵢⱼ/aᵢᵢ) e^{(Wᵢ−Wⱼ)/λ}`` is
``O(e^{−κh})`` for ``Wⱼ > Wᵢ``), and one forward Gauss–Seidel sweep in that
order is close to an exact solve. :func:`upper_weight` measures how far from
triangular the system is; :func:`ordered_gauss_seidel` is the sweep as a
preconditioner (no setup beyond one permutation).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

__all__ = ["ordered_gauss_seidel", "upper_weight", "TRIANGULAR_WEIGHT"]

TRIANGULAR_WEIGHT = 0.1  # max upper row weight at which "auto" takes the ordered sweep


def _permuted(At: sp.csr_matrix, W: np.ndarray):
    perm = np.argsort(W, kind="stable")
    return perm, sp.csr_matrix(At[perm][:, perm])


def upper_weight(At: sp.csr_matrix, W: np.ndarray) -> float:
    """Largest row sum of ``|ãᵢⱼ|`` over ``Wⱼ > Wᵢ`` (the part a forward sweep lags).

    Parameters
    ----------
    At : (n, n) csr_matrix
        Row-scaled system (unit diagonal).
    W : (n,) float
        The scaling's estimate of V at the unknowns.

    Returns
    -------
    float
        0 for a system triangular in increasing-W order; ≥ 1 for one that is not
        diagonally dominant in that order.
    """
    C = At.tocoo()
    up = W[C.col] > W[C.row]
    if not up.any():
        return 0.0
    return float(np.bincount(C.row[up], np.abs(C.data[up]), minlength=At.shape[0]).max())


def ordered_gauss_seidel(At: sp.csr_matrix, W: np.ndarray, sweeps: int = 1) -> spla.LinearOperator:
    """``sweeps`` forward Gauss–Seidel sweeps from zero, in increasing-W order, as an operator.

    Parameters
    ----------
    At : (n, n) csr_matrix
    W : (n,) float
    sweeps : int

    Returns
    -------
    LinearOperator
        ``M v ≈ At⁻¹ v`` (exact when ``At`` is lower triangular in that order).
    """
    from pyamg.relaxation.relaxation import gauss_seidel

    perm, P = _permuted(At, W)
    P.sort_indices()

    def apply(v):
        v = np.asarray(v, dtype=float).ravel()
        z = np.zeros_like(v)
        gauss_seidel(P, z, np.ascontiguousarray(v[perm]), iterations=sweeps, sweep="forward")
        out = np.empty_like(z)
        out[perm] = z
        return out

    return spla.LinearOperator(At.shape, matvec=apply, dtype=float)
