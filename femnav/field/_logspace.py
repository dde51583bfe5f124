"""The finite-element solution Ψ_h evaluated in log space: V = −λ log Ψ_h and ∇V.

A field stores V at its DOFs, but the finite-element solution is Ψ_h = Σₖ Nₖ Ψₖ
with Ψₖ = exp(−Vₖ/λ). Inside a wall layer Ψ is nearly linear while V = −λ log Ψ
is logarithmic, so an interpolant of V is far from the solution between nodes
(450× the nodal error on the annulus); an interpolant of Ψ is not. Ψ itself
underflows (Vₖ/λ > 745), so the sums are taken relative to the element's
smallest V: with ``m = minₖ Vₖ`` and ``eₖ = exp(−(Vₖ − m)/λ) ∈ (0, 1]``

    V(x) = m − λ log Σₖ Nₖ(x) eₖ,       ∇V(x) = −λ Σₖ ∇Nₖ(x) eₖ / Σₖ Nₖ(x) eₖ.

P1: the barycentrics are ≥ 0 and the node with ``eₖ = 1`` carries weight, so the
sum is positive except at points on the face opposite it; there the sum is taken
as a log-sum-exp of ``log bₖ − Vₖ/λ`` instead (exact, no underflow).

P2: shape functions go negative, and where Ψ varies by large factors over an
element the quadratic Ψ_h can approach or cross zero. Where
``Σ Nₖ eₖ ≤ P2_FLOOR · Σ |Nₖ| eₖ`` (Ψ_h is not resolved by the element there),
:func:`log_p2` says so and the caller (:func:`femnav.fem._p2.eval_p2`) takes the
log-space P1 interpolant on the element's red refinement (its DOFs as the
vertices of 4 triangles / 8 tetrahedra): Ψ > 0 there by construction. The
quadratic interpolant of V, used before, overshoots in a wall layer and turned
u* towards the wall at the far side of the wall element (P2 robots collided 20 %
in the README world).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = ["PSI_FLOOR", "P2_FLOOR", "log_p1", "log_p1_one", "log_p2", "psi_weights"]

#: floor of an interpolated Ψ sum before its log: the smallest normal double is 2.2e-308,
#: so V stays finite (at most the cell's min V + 690 λ) where a sum rounds to 0 or below
PSI_FLOOR = 1e-300
P2_FLOOR = 1e-3  # P2: Ψ_h below this share of Σ|Nₖ|Ψₖ falls back to the V interpolant
_EXP_MAX = 700.0  # exponent cap of the gradient weights (never overflows)


def psi_weights(Vn: NDArray[np.float64], b: NDArray[np.float64], lam: float
                ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Log-space P1 value and the Ψ-weights of the nodes.

    Parameters
    ----------
    Vn : (K, n) float
        V at the element nodes.
    b : (K, n) float
        Barycentrics (slightly negative values, within the locator's
        tolerance, count as 0).
    lam : float

    Returns
    -------
    V : (K,) float
        ``−λ log Σₖ bₖ exp(−Vₖ/λ)``.
    w : (K, n) float
        ``exp((V − Vₖ)/λ)``: ``Σₖ bₖ wₖ = 1``, and ``∇Ψ_h/Ψ_h = Σₖ ∇bₖ wₖ``.
    """
    b = np.maximum(b, 0.0)
    m = Vn.min(axis=1)
    s = np.einsum("nk,nk->n", b, np.exp(-(Vn - m[:, None]) / lam))
    V = m - lam * np.log(np.maximum(s, PSI_FLOOR))
    tiny = ~(s > 1e-250)  # on the face opposite the smallest V: log-sum-exp
    if tiny.any():
        with np.errstate(divide="ignore"):
            z = np.log(b[tiny]) - Vn[tiny] / lam
        zmax = z.max(axis=1)
        V[tiny] = -lam * (zmax + np.log(np.exp(z - zmax[:, None]).sum(axis=1)))
    w = np.exp(np.minimum((V[:, None] - Vn) / lam, _EXP_MAX))
    return V, w


def log_p1(Vn: NDArray[np.float64], b: NDArray[np.float64], lam: float,
           grad_b: NDArray[np.float64] | None = None
           ) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """P1 ``V : (K,)`` and, with ``grad_b : (K, n, d)`` (∇ of the barycentrics),
    ``∇V = −λ ∇Ψ_h/Ψ_h : (K, d)`` (else None); see :func:`psi_weights`."""
    V, w = psi_weights(Vn, b, lam)
    if grad_b is None:
        return V, None
    return V, -lam * np.einsum("nk,nkd->nd", w, grad_b)


def log_p1_one(Vn: Sequence[float], b: Sequence[float], lam: float) -> tuple[float, list[float]]:
    """:func:`psi_weights` for one point in Python floats: V and the weights (lists)."""
    m = min(Vn)
    s = sum(max(bk, 0.0) * math.exp(-(vk - m) / lam) for bk, vk in zip(b, Vn))
    if not s > 1e-250:
        V = psi_weights(np.array([Vn]), np.array([b]), lam)[0][0]
    else:
        V = m - lam * math.log(s)
    return V, [math.exp(min((V - vk) / lam, _EXP_MAX)) for vk in Vn]


def log_p2(Vd: NDArray[np.float64], N: NDArray[np.float64], dN: NDArray[np.float64] | None,
           lam: float, want_grad: bool = True
           ) -> tuple[NDArray[np.float64], NDArray[np.float64] | None, NDArray[np.bool_]]:
    """P2 (or any Lagrange) ``V : (K,)`` and ``∇V : (K, d)`` from shape values.

    Parameters
    ----------
    Vd : (K, n) float
        V at the element DOFs.
    N : (K, n) float
        Shape function values at the points (may be negative).
    dN : (K, n, d) float or None
        Their gradients (None when ``want_grad`` is False).
    lam : float
    want_grad : bool

    Returns
    -------
    V : (K,) float
    grad : (K, d) float or None
    ok : (K,) bool
        False where Ψ_h is not positive enough (``Σ Nₖ eₖ ≤ P2_FLOOR · Σ |Nₖ| eₖ``):
        V and ∇V are not meaningful there (the caller evaluates another way).
    """
    m = Vd.min(axis=1)
    e = np.exp(-(Vd - m[:, None]) / lam)
    s = np.einsum("nk,nk->n", N, e)
    ok = s > P2_FLOOR * np.einsum("nk,nk->n", np.abs(N), e)
    sd = np.where(ok, s, 1.0)
    V = m - lam * np.log(sd)
    if not want_grad:
        return V, None, ok
    assert dN is not None, "log_p2: want_grad needs the shape gradients dN"
    return V, -lam * np.einsum("nk,nkd->nd", e, dN) / sd[:, None], ok
