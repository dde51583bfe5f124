"""The full Navigation HJB from a control model: drift, control matrix, noise.

Model. ``dx = (f(x) + G(x) u) dt + B(x) L dω`` with cost ``q(x) + ½ uᵀRu`` per
unit time and φ at the first exit from Ω. :func:`from_dynamics` forms
``Σ = B Σ_ε Bᵀ`` (``Σ_ε = LLᵀ``) and the least-squares λ of the matched-noise
condition ``λ G R⁻¹ Gᵀ = Σ``,

    λ = Σₖ ⟨Aₖ, Σₖ⟩ / Σₖ ⟨Aₖ, Aₖ⟩,   Aₖ = G(xₖ) R⁻¹ G(xₖ)ᵀ,

over sample points xₖ of the free space (one point when G and B are constant),
and rejects the model (:class:`~femnav.ProblemError`) when the largest relative
mismatch ``‖λAₖ − Σₖ‖/‖Σₖ‖`` exceeds ``tol``. State-dependent G(x), B(x) are
accepted when the condition holds pointwise with one λ *and* Σ(x) is constant
(e.g. a rotating actuator frame, G(x) = B(x) = Rot(x)). A varying Σ(x) is
rejected: it would need the non-divergence form ``½Tr(Σ∇²Ψ) = ½∇·(Σ∇Ψ) −
½(∇·Σ)·∇Ψ`` (a per-cell diffusion plus the drift ``−½∇·Σ``) and a mesh that
is Delaunay in a varying metric, which the assembly does not do. The model's G
and R are stored on the problem; :func:`femnav.solve` hands G to the field, so
``field.control(x) = −R⁻¹G(x)ᵀ∇V(x)``.

Degenerate noise (singular Σ, e.g. the double integrator ``x = (p, v)``,
``f = (v, 0)``, ``G = B = (0, 1)ᵀ``, ``Σ = diag(0, σ²)``). The PDE is elliptic
only in v, hyperbolic (transport by v) in p. Boundary data are imposed where the
process can leave Ω (Fichera): at a boundary point with outward normal n iff
``nᵀΣn > 0`` (diffusion acts across the boundary) or ``f·n ≥ 0`` (the drift
does not point inward; the control cannot change that, since range G = range Σ).
On the (p, v) box this means

* ``v = ±v_max`` edges (n = ±e_v, nᵀΣn = σ² > 0): φ everywhere;
* ``p = p_min`` edge (n = −e_p, f·n = −v): φ where v ≤ 0 (moving out);
  no condition where v > 0 (the flow enters);
* ``p = p_max`` edge: φ where v ≥ 0, no condition where v < 0;
* the goal box ``|p − p_g| ≤ a, |v| ≤ b``: φ on its v-faces, on its left face
  where v ≥ 0 and on its right face where v ≤ 0 (entering the goal).

At v = 0 on a p-edge (f·n = 0) φ is imposed: started there, the position (an
integrated Brownian motion) leaves at once.

"No condition" leaves the DOFs as unknowns: their rows are the upwinded P1
equations, the natural (outflow) condition of the scheme, so information is
taken only from downstream. ``from_dynamics`` sets ``degenerate=True`` and
``dirichlet="exit"`` (this rule, per vertex and adjacent boundary facet) for a
singular Σ; explicit :data:`~femnav.NO_CONDITION` / :class:`~femnav.Condition`
costs do the same per part by hand.
Stabilisation: on a generic triangulation the P1 matrix of the degenerate
diffusion has positive off-diagonal entries that no consistent upwinding
removes, so :func:`femnav.solve` meshes a rectilinear world with
:func:`grid_mesh` (right triangles with axis-parallel legs: the diffusion's
off-diagonals are ≤ 0 for a diagonal Σ); the drift's algebraic upwinding then
removes every positive entry of the convection (it is capped by the
convection's size), so the matrix is an M-matrix with zero row sums
(``solve`` warns otherwise). The upwinding makes the scheme first order in h.
Measured on the double integrator of ``examples/ex08_double_integrator.py``: a
Triangle mesh (h = 0.05) kept 16 763 positive off-diagonal entries (up to 0.41
of the diagonal) after upwinding and Ψ went negative at 764 DOFs; on the grid
V(1, 0) = 4.075, 4.197, 4.267, 4.311 for (h_p, h_v) = (0.05, 0.1) halved three
times (order ≈ 0.75; h_p matters most: the transport in p has no diffusion).

Certificates. :func:`certify` runs closed-loop Euler–Maruyama rollouts under
the model's own dynamics and noise (:func:`rollouts`: vectorised, any PSD Σ,
Brownian-bridge exits where ``nᵀΣn > 0``) and reports the mean total cost
± standard error next to V(x0), and the Feynman–Kac estimate of Ψ(x0) from
uncontrolled rollouts next to ``field.desirability(x0)``.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping

import numpy as np

from .._validate import MATCHED_NOISE_TOL, matched_noise_residual
from .._validate import finite as _finite
from .._validate import psd as _psd
from .._validate import spd as _spd
from ..errors import FemnavWarning, ProblemError

__all__ = ["problem_from_dynamics"]


def _matrices(name, value, pts, rows):
    """A constant ``(rows, k)`` matrix or a callable's values, as ``(N, rows, k)`` at ``pts``."""
    if callable(value):
        try:
            out = np.asarray(value(pts), dtype=float)
        except Exception as exc:
            raise ProblemError(f"{name} raised {type(exc).__name__}: {exc}") from exc
        if out.ndim != 3 or out.shape[:2] != (len(pts), rows):
            raise ProblemError(f"{name} returned shape {out.shape}; expected "
                               f"({len(pts)}, {rows}, k) for {len(pts)} points")
    else:
        out = np.asarray(value, dtype=float)
        out = out[:, None] if out.ndim == 1 and len(out) == rows else out
        if out.ndim != 2 or out.shape[0] != rows:
            raise ProblemError(f"{name} must be a ({rows}, k) matrix or a callable, "
                               f"got shape {out.shape}")
        out = np.broadcast_to(out, (len(pts),) + out.shape)
    if not np.all(np.isfinite(out)):
        raise ProblemError(f"{name} has non-finite entries (NaN or inf)")
    return out


def _samples(world, n, seed):
    """Up to ``n`` points ``(k, d)`` of the free space (uniform in its bounding box)."""
    if hasattr(world, "domain"):  # a World / World3D: the domain's bounding box
        b = np.asarray(world.domain.section(world.scale / 200).bounds(), float).reshape(2, -1)
    else:  # an ImplicitWorld: its box [(lo, hi), ...]
        b = np.asarray(world.bounds, float).T
    x = np.random.default_rng(seed).uniform(b[0], b[1], (8 * n, len(b[0])))
    x = x[np.asarray(world.part_at(x)) == -1][:n]
    return x if len(x) else b.mean(axis=0)[None]


def _check_scale(Gx, Bx, Se, Rm, A, S, aa, lam):
    """ProblemError when ``G R⁻¹ Gᵀ``, ``B Σ_ε Bᵀ`` or λ is not a finite, nonzero
    double: say which factor is out of range and how to rescale it."""
    def mag(M):
        m = float(np.max(np.abs(M))) if np.size(M) else 0.0
        return f"{m:.3g}"

    sizes = f"(|G| up to {mag(Gx)}, |B| up to {mag(Bx)}, |Σ_ε| up to {mag(Se)}, |R| up to " \
            f"{mag(Rm)})"
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(S)) and np.isfinite(aa)):
        which = "G R⁻¹ Gᵀ" if not np.all(np.isfinite(A)) or not np.isfinite(aa) else "B Σ_ε Bᵀ"
        raise ProblemError(
            f"G, B, noise_cov, R: {which} overflows floating point {sizes}; rescale the "
            "model: a control unit c times larger (G → G/c, R → c² R) or a noise unit "
            "(B → B/c, noise_cov → c² noise_cov) leaves the navigation function unchanged")
    if not aa > 0:
        raise ProblemError("G: G R⁻¹ Gᵀ vanishes, so no λ satisfies λ G R⁻¹ Gᵀ = B Σ_ε Bᵀ "
                           f"{sizes}; G must be nonzero, and if it underflows rescale the "
                           "control: G → c G with R → R / c²")
    if not (np.isfinite(lam) and abs(lam) > 1e-300) and np.any(S != 0):
        raise ProblemError(
            f"G, B, noise_cov, R: λ = |B Σ_ε Bᵀ| / |G R⁻¹ Gᵀ| is outside floating point "
            f"{sizes}; rescale the control: G → G/c with R → c² R for a c near |G|")


def problem_from_dynamics(problem_class: type, world, f: Callable | None = None, G=None, B=None,
                          noise_cov=1.0, R=1.0, q=None, costs: Mapping | None = None,
                          tol: float = MATCHED_NOISE_TOL, *, n_samples: int = 64, seed: int = 0,
                          dirichlet: str | None = None):
    """A ``problem_class`` (:class:`~femnav.NavigationProblem`) from ``dx = (f + G u) dt + B L dω``.

    Parameters
    ----------
    world : World
    f : callable, optional
        Drift ``f(x : (N, d)) -> (N, d)``; None is 0.
    G : (d, m) float or callable, optional
        Control matrix (callable: ``(N, d) -> (N, d, m)``); None is the identity.
    B : (d, k) float or callable, optional
        Noise matrix (callable: ``(N, d) -> (N, d, k)``); None is the identity.
    noise_cov : float or (k, k) float
        ``Σ_ε = LLᵀ`` (positive semi-definite).
    R : float or (m, m) float
        SPD control cost.
    q : float or callable, optional
        State cost: a constant α ≥ 0 or ``q(x : (N, d)) -> (N,)``.
    costs : dict, optional
        Boundary costs as for :class:`~femnav.NavigationProblem`.
    tol : float
        Largest accepted relative mismatch ``‖λGR⁻¹Gᵀ − BΣ_εBᵀ‖/‖BΣ_εBᵀ‖`` (and
        relative variation of Σ over the samples).
    n_samples, seed : int
        Free-space sample points where state-dependent G, B are checked.
    dirichlet : {"all", "exit"}, optional
        Default "exit" when Σ is singular (module notes), else "all".

    Returns
    -------
    NavigationProblem
        ``sigma = Σ``, ``lam = λ``, the model's ``G`` and ``R``, ``degenerate`` if Σ is singular.

    Raises
    ------
    ProblemError
        Unmatched noise (the message gives λ, the mismatch and both matrices at the
        worst sample), a varying Σ(x), or malformed inputs.
    """
    d = int(getattr(world, "dim", 2))
    pts = _samples(world, n_samples, seed) if callable(G) or callable(B) else np.zeros((1, d))
    Gx = _matrices("G", np.eye(d) if G is None else G, pts, d)
    Bx = _matrices("B", np.eye(d) if B is None else B, pts, d)
    Se, Rm = _psd("noise_cov", noise_cov, Bx.shape[2]), _spd("R", R, Gx.shape[2])
    with np.errstate(all="ignore"):  # overflow is reported below, with what to rescale
        A = np.einsum("nim,mj,nkj->nik", Gx, np.linalg.inv(Rm), Gx)
        S = np.einsum("nik,kl,njl->nij", Bx, Se, Bx)
        aa = np.einsum("nij,nij->", A, A)
        lam = float(np.einsum("nij,nij->", A, S) / aa)
    _check_scale(Gx, Bx, Se, Rm, A, S, aa, lam)
    mis = np.array([matched_noise_residual(Gk, Rm, lam, Sk) for Gk, Sk in zip(Gx, S)])
    w = int(np.argmax(mis))
    if not lam > 0 or mis[w] > tol:
        raise ProblemError(
            f"G, B, noise_cov, R: the matched-noise condition λ G R⁻¹ Gᵀ = B Σ_ε Bᵀ fails: "
            f"best λ = {lam:.6g}, relative mismatch {mis[w]:.3g} > tol={tol:g} (at x = "
            f"{np.round(pts[w], 4).tolist()}: λ G R⁻¹ Gᵀ = {np.round(lam * A[w], 6).tolist()}, "
            f"B Σ_ε Bᵀ = {np.round(S[w], 6).tolist()})")
    Sig = 0.5 * (S.mean(axis=0) + S.mean(axis=0).T)
    var = np.max(np.linalg.norm(S - Sig, axis=(1, 2))) / np.linalg.norm(Sig)
    if var > tol:
        raise ProblemError(
            f"B: Σ(x) = B Σ_ε Bᵀ varies over the domain (relative variation {var:.3g} > "
            f"tol={tol:g}); femnav needs a constant Σ (a varying one needs ½∇·(Σ∇Ψ) − "
            "½(∇·Σ)·∇Ψ with a per-cell diffusion, which is not implemented)")
    ev = np.linalg.eigvalsh(Sig)
    singular = bool(ev[0] <= 1e-12 * ev[-1])
    if q is not None and not callable(q):
        q = _finite("q", q, 0.0)  # a constant state cost α ≥ 0 (a ProblemError naming q)
    kw = {"alpha": float(q)} if q is not None and not callable(q) else {"q": q}
    with warnings.catch_warnings():  # the mismatch was checked above against tol
        warnings.simplefilter("ignore", FemnavWarning)
        return problem_class(world, sigma=Sig, lam=lam, drift=f, costs=costs or {}, R=Rm,
                                 G=G if callable(G) else Gx[0].copy(), degenerate=singular,
                                 dirichlet=dirichlet or ("exit" if singular else "all"), **kw)
