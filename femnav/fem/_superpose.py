"""Superposition of boundary costs: one solve per boundary part, any constant costs after.

Ψ solves a PDE that is linear in its Dirichlet data ``g = exp(−φ/λ)``. With the
operator fixed (Σ, λ, q or α, drift, the mesh and the order), a solve per
*group* of boundary DOFs (data 1 on the group, 0 on every other boundary DOF)
gives basis functions Ψ_g, and for constant costs ``c_p`` on the basis parts

    Ψ = Σ_g exp(−c_g/λ) Ψ_g,        c_g = min over the parts a group's DOFs touch,

so a field for new costs needs no linear solve. A group is the set of boundary
DOFs that touch the same basis parts (a DOF shared by a dock and the wall is a
group of its own: :func:`~femnav.fem.dirichlet_data` gives it the smaller
cost, which is not linear in the costs; its own basis function keeps the
combination exact). Parts that are not in the basis keep the problem's costs
(callables too) and form one more basis function with coefficient 1.

Representation: log space, no underflow (chosen over detecting the underflow
and refusing, which would refuse exactly the cases — strong screening, minimum
time — where a re-solve is most expensive). Each basis function is stored as
``V_g = −λ log |Ψ_g|`` (+inf where Ψ_g = 0: on the other groups' DOFs) and its
sign, computed by the scaled sweeps of :func:`~femnav.fem.solve`
(:func:`~femnav.linalg.sweep_solve`, unknowns ``Ψ_g = exp(−W_g/λ) Φ_g``), so a Ψ_g
far below 1e−308 keeps full relative accuracy (the underflow test: Ψ_g down to
e^{−856}, wall data e^{−2000}). The field for costs c is the log-sum-exp

    V = −λ log Σ_g exp(−(c_g + V_g)/λ),

evaluated as one product ``wᵀU`` with the per-DOF shift ``min_g V_g`` taken out
of U (:attr:`SuperpositionBasis._table`) and the costs' minimum out of w, and
as an explicit log-sum-exp at the DOFs where that product underflows (cost
spreads of hundreds of λ). P2 has no maximum principle: a basis function
(data 1 next to data 0) undershoots below 0 near the jump, so P2 basis
functions are signed and the composition checks that the sum is positive.

Probabilities. ``exp(−(c_g + V_g − V)/λ)`` is the probability that the
optimally controlled robot leaves through group g (for Laplace: the harmonic
measure; with q > 0 its cost-weighted analogue, conditioned on the robot's
survival of the killing rate q/λ). A junction group counts for the part of
smallest cost among its parts (ties: shared equally).

What is exact. With ``fitted=True`` and a state cost with κh > ``fit_kh``
(P1), :func:`~femnav.fem.solve` re-assembles the reaction along ∇V of its own
solution, so its operator depends on the costs. The basis freezes it at the
reference solve's V (the problem's own costs): the combination is exact for
that operator, and it differs from a re-solve with other costs by the change of
the fitted reaction (measured in ``tests/test_superposition.py`` and the
benchmark). Without a fitted reaction (Laplace, κh ≤ ``fit_kh``,
``fitted=False``, P2) it equals :func:`~femnav.fem.solve` to solver accuracy.
A P1 matrix that needed a local repair of the maximum principle is refused
(each group's repair would differ): pass ``monotone=True``.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from .._validate import finite, points
from ..errors import ProblemError, SolverError
from ..problem._problem import MAX_COST, NO_CONDITION, Condition, NavigationProblem

if TYPE_CHECKING:
    from ._field import NavigationField

__all__ = ["SuperpositionBasis"]

#: entries of U and w below this are set to 0, so that no product w_g U_g is subnormal
#: (subnormal arithmetic made wᵀU 50× slower): a dropped term < _FLUSH changes a
#: column sum ≥ _TINY by < 1e-20 relative, and smaller sums take the log-sum-exp path
_FLUSH = 1e-150
_TINY = 1e-130


@dataclass(frozen=True, eq=False)
class SuperpositionBasis:
    """Basis functions of a navigation problem, one per group of boundary DOFs.

    Made by :func:`solve_basis`; :meth:`field` composes a field for any
    constant costs of the basis parts without a linear solve.

    Attributes
    ----------
    problem : NavigationProblem
        The problem solved (its costs are the defaults of :meth:`field`).
    parts : tuple of str
        The basis parts (their costs may change).
    reference : NavigationField
        The full solve with the problem's own costs (its mesh and basis are shared).
    groups : tuple of frozenset of str
        The basis parts each basis function's DOFs touch (empty: the fixed parts).
    rest_cost : (G,) float
        Per group, the smallest fixed-part cost its DOFs touch (+inf if none;
        0 for the fixed-parts group, whose data carries those costs itself).
    values : (G, n_dofs) float
        ``V_g = −λ log |Ψ_g|`` (+inf where Ψ_g = 0).
    signs : (G, n_dofs) float
        The sign of Ψ_g (+1, or 0 where it is 0; P2 basis functions also −1
        where they undershoot, see :func:`_signed_sweeps`).
    info : dict
        ``seconds`` (``reference``: the full solve, ``basis``: the basis solves),
        ``groups`` (per basis function: ``dofs``, ``sweeps``, ``solver``,
        ``retry``, ``residual``, ``negative`` DOFs) and ``fitted`` (whether the
        operator carries a frozen fitted reaction, see the module notes).
    """

    problem: NavigationProblem
    parts: tuple
    reference: object
    groups: tuple
    rest_cost: np.ndarray
    values: np.ndarray
    signs: np.ndarray
    info: dict

    def costs_of(self, costs: Mapping | None = None) -> dict:
        """The costs of the basis parts: ``costs`` over the problem's.

        Parameters
        ----------
        costs : dict of str to float, optional
            Constant costs of some or all basis parts.

        Returns
        -------
        dict of str to float

        Raises
        ------
        ProblemError
            A key that is not a basis part, a callable or non-finite value, or a
            basis part left at a callable cost of the problem.
        """
        costs = {} if costs is None else costs
        if not isinstance(costs, Mapping):
            raise ProblemError(f"costs must be a dict part -> float, got {costs!r}")
        out = {}
        for k, v in costs.items():
            if k not in self.parts:
                fixed = k in self.problem.world.part_names
                raise ProblemError(
                    f"costs names {k!r}, which is " + (
                        "a part fixed by this basis (its cost is the problem's); pass it in "
                        "solve_basis(parts=...) to vary it" if fixed else "no part of the world")
                    + f"; accepted: {list(self.parts)}")
            if callable(v) or v is NO_CONDITION or isinstance(v, Condition):
                raise ProblemError(
                    f"costs[{k!r}]={v!r}: superposition composes constant costs only; for a "
                    "cost that varies along the part use femnav.solve")
            out[k] = finite(f"costs[{k!r}]", v)
            if abs(out[k]) > MAX_COST * self.problem.lam:
                raise ProblemError(f"costs[{k!r}]={v!r} is too large: |cost| must be <= "
                                   f"{MAX_COST:g}·lam (lam={self.problem.lam:g})")
        for p in self.parts:
            if p not in out:
                c = self.problem.cost_of(p)
                if callable(c):
                    raise ProblemError(f"costs: give a constant cost for {p!r} (the problem's "
                                       f"is a callable, which superposition cannot compose)")
                out[p] = float(c)
        return out

    def _coefficients(self, c):
        """``c_g`` per group: the smallest cost among its parts (0 for the fixed group)."""
        return np.array([min([c[p] for p in g] + [r]) for g, r in
                         zip(self.groups, self.rest_cost)])

    @cached_property
    def _table(self):
        """``shift = min_g V_g : (n,)`` and ``U = sign_g · exp(−(V_g − shift)/λ) : (G, n)``.

        Every column of U has an entry 1, so for costs ``c`` (shifted by
        their minimum, weights ``w_g = exp(−(c_g − c_min)/λ) ≤ 1``) the composed
        ``Ψ = exp(−(shift + c_min)/λ) · wᵀU`` is one matrix-vector product, exact
        unless ``wᵀU`` falls below :data:`_TINY` (cost spreads of hundreds of λ
        over DOFs where the cheap groups' Ψ_g is also tiny); :meth:`_compose`
        takes those columns through the log-sum-exp instead.
        """
        shift = self.values.min(axis=0)
        with np.errstate(under="ignore"):
            U = self.signs * np.exp(-(self.values - shift) / self.problem.lam)
        U[np.abs(U) < _FLUSH] = 0.0
        return shift, U

    def _compose(self, c):
        """Weights ``w : (G,)``, the column sums ``s = wᵀU : (n,)`` and the field's V ``(n,)``."""
        lam = self.problem.lam
        shift, U = self._table
        cg = self._coefficients(c)
        cmin = cg.min()
        with np.errstate(under="ignore"):
            w = np.exp(-(cg - cmin) / lam)
        w[w < _FLUSH] = 0.0
        s = np.einsum("g,gn->n", w, U)  # not BLAS: its threads cost 10× more on a busy machine
        with np.errstate(divide="ignore", invalid="ignore"):
            V = np.log(s)
        V *= -lam
        V += shift
        V += cmin
        bad = np.flatnonzero(s <= _TINY)
        if bad.size:  # underflow of wᵀU (or a P2 Ψ_h ≤ 0): signed log-sum-exp there
            z = -(cg[:, None] + self.values[:, bad]) / lam
            m = z.max(axis=0)
            total = np.einsum("gn,gn->n", self.signs[:, bad], np.exp(z - m))
            if not np.all(total > 0):
                raise SolverError(
                    f"costs={c}: the composed Ψ is not positive at {int(np.sum(~(total > 0)))} "
                    "DOFs (P2 has no maximum principle; femnav.solve would lose positivity "
                    "too): use order=1 or refine the mesh")
            V[bad] = -lam * (m + np.log(total))
        return w, s, V

    def field(self, costs: Mapping | None = None) -> NavigationField:
        """The field for constant ``costs`` of the basis parts, with no linear solve.

        Parameters
        ----------
        costs : dict of str to float, optional
            Missing basis parts keep the problem's cost.

        Returns
        -------
        NavigationField
            An ordinary field; its ``problem`` carries the new costs (so
            rollouts pay them), and it shares the reference's point locator.
        """
        t0 = time.perf_counter()
        c = self.costs_of(costs)
        V = self._compose(c)[2]
        # the problem with the new costs: costs_of checked them as __post_init__ would, and
        # re-validating Σ, R, G (~1 ms) for each dispatcher state is what this avoids
        problem = copy.copy(self.problem)
        object.__setattr__(problem, "costs", {**self.problem.costs, **c})
        ref = self.reference
        info = {"solver": "superposition", "unknowns": ref.info.get("unknowns"),
                "mesh": ref.info.get("mesh", {}), "seconds": {"compose": time.perf_counter() - t0},
                "superposition": {"costs": c, "basis_functions": len(self.groups)}}
        return ref.with_values(V, problem, info)

    def probabilities(self, x: np.ndarray, costs: Mapping | None = None) -> dict:
        """Probability that the optimally controlled robot from ``x`` ends at each part.

        Ψ-weighted P1 interpolation (on the mesh vertices) of the nodal
        probabilities ``exp(−(c_g + V_g − V)/λ)``, i.e. the share of group g in
        the finite-element Ψ_h; they sum to 1 at every point of the mesh.

        Parameters
        ----------
        x : (N, d) or (d,) float
        costs : dict of str to float, optional
            As in :meth:`field`.

        Returns
        -------
        dict of str to (N,) float
            One entry per basis part and, when the basis has fixed parts, one for
            them together under the key ``"fixed"``; NaN outside the mesh (floats
            for one ``(d,)`` point).
        """
        c = self.costs_of(costs)
        w, s, V = self._compose(c)
        nv = self.reference.mesh.nvertices
        lam = self.problem.lam
        U = self._table[1]
        with np.errstate(under="ignore", over="ignore", invalid="ignore"):
            P = w[:, None] * U[:, :nv] / s[:nv]  # Σ_g = 1
            bad = ~(s[:nv] > _TINY)
            if bad.any():  # underflow of wᵀU: from the log terms
                z = -(self._coefficients(c)[:, None] + self.values[:, :nv][:, bad]) / lam
                P[:, bad] = self.signs[:, :nv][:, bad] * np.exp(z + V[:nv][bad] / lam)
        keys = list(self.parts) + (["fixed"] if any(not g for g in self.groups) else [])
        nodal = np.zeros((len(keys), nv))
        for gi, share in enumerate(self._owners(c)):
            for name, frac in share.items():
                nodal[keys.index(name)] += frac * P[gi]
        x, single = points(x, self.reference.dim)
        cells, bary = self.reference.locator.locate(x)
        ok = cells >= 0
        out = np.full((len(keys), len(x)), np.nan)
        if ok.any():  # Ψ-weights of the vertices: b_k Ψ_k / Σ b Ψ (no underflow)
            nodes = self.reference.mesh.t.T[cells[ok]]
            Vn = V[nodes]
            wt = np.maximum(bary[ok], 0.0) * np.exp(-(Vn - Vn.min(axis=1)[:, None]) / lam)
            wt /= wt.sum(axis=1)[:, None]
            out[:, ok] = np.einsum("kc,pkc->pk", wt, nodal[:, nodes])
        return {k: (float(out[i, 0]) if single else out[i]) for i, k in enumerate(keys)}

    def _owners(self, c):
        """Per group, ``{part or "fixed": share}``: the group's exits counted for its
        cheapest part (ties shared equally)."""
        out = []
        for g, r in zip(self.groups, self.rest_cost):
            if not g:
                out.append({"fixed": 1.0})
                continue
            cand = {p: c[p] for p in g}
            if np.isfinite(r):
                cand["fixed"] = r
            low = min(cand.values())
            win = [k for k, v in cand.items() if v == low]
            out.append({k: 1.0 / len(win) for k in win})
        return out
