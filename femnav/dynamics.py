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

import math
import warnings
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .errors import FemnavWarning, MeshError, ProblemError
from .problem import NavigationProblem, _psd, _spd
from .rollout_domain import boundary_crossing

__all__ = ["from_dynamics", "grid_mesh", "noise_factor", "rollouts", "certify", "trajectory",
           "RolloutResult", "Certificate", "Track"]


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
    b = np.asarray(world.domain.section(world.scale / 200).bounds(), float).reshape(2, -1)
    x = np.random.default_rng(seed).uniform(b[0], b[1], (8 * n, len(b[0])))
    x = x[np.asarray(world.part_at(x)) == -1][:n]
    return x if len(x) else b.mean(axis=0)[None]


def from_dynamics(world, f=None, G=None, B=None, noise_cov=1.0, R=1.0, q=None, costs=None,
                  tol=1e-6, *, n_samples=64, seed=0, dirichlet=None):
    """A :class:`~femnav.NavigationProblem` from ``dx = (f + G u) dt + B L dω``.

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
    A = np.einsum("nim,mj,nkj->nik", Gx, np.linalg.inv(Rm), Gx)
    S = np.einsum("nik,kl,njl->nij", Bx, Se, Bx)
    aa = np.einsum("nij,nij->", A, A)
    if not aa > 0:
        raise ProblemError("G: G R⁻¹ Gᵀ vanishes, so no λ satisfies λ G R⁻¹ Gᵀ = B Σ_ε Bᵀ")
    lam = float(np.einsum("nij,nij->", A, S) / aa)
    mis = (np.linalg.norm(lam * A - S, axis=(1, 2))
           / np.maximum(np.linalg.norm(S, axis=(1, 2)), 1e-300))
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
    kw = {"alpha": float(q)} if q is not None and not callable(q) else {"q": q}
    with warnings.catch_warnings():  # the mismatch was checked above against tol
        warnings.simplefilter("ignore", FemnavWarning)
        return NavigationProblem(world, sigma=Sig, lam=lam, drift=f, costs=costs or {}, R=Rm,
                                 G=G if callable(G) else Gx[0].copy(), degenerate=singular,
                                 dirichlet=dirichlet or ("exit" if singular else "all"), **kw)


def grid_mesh(world, h):
    """Structured right-triangle mesh of a rectilinear 2D world, boundaries named.

    Grid lines pass through every vertex coordinate of the free-space outline,
    each interval split into pieces ≤ h; each grid cell in the free space is cut
    into two right triangles with axis-parallel legs.

    Parameters
    ----------
    world : World
        Its free space must have axis-parallel edges only.
    h : float or (2,) float
        Largest grid spacing (or one per axis).

    Returns
    -------
    WorldMesh

    Raises
    ------
    MeshError
        When ``h`` is not > 0 or the free space has an oblique edge.
    """
    from .assemble import outward_normals
    from .mesh import WorldMesh, simplex_mesh, with_named_boundaries

    hh = np.asarray(h, dtype=float) if np.size(h) in (1, 2) else np.array([np.nan])
    if not np.all(np.isfinite(hh) & (hh > 0)):
        raise MeshError(f"h={h!r} must be a finite number > 0 or two of them (hx, hy)")
    polys = [np.asarray(p, float) for p in world.free_space(world.scale / 200).to_polygons()]
    tol = 1e-9 * world.scale
    for p in polys:
        e = np.roll(p, -1, axis=0) - p
        if not np.all((np.abs(e[:, 0]) <= tol) | (np.abs(e[:, 1]) <= tol)):
            raise MeshError("grid_mesh: the free space has edges that are not axis-parallel; "
                            "use mesh_world")

    def lines(c, step):
        c = np.unique(np.round(c / tol) * tol)
        c = c[np.r_[True, np.diff(c) > 10 * tol]]
        return np.r_[np.concatenate([np.linspace(a, b, max(1, math.ceil((b - a) / step - 1e-9))
                                                 + 1)[:-1] for a, b in zip(c[:-1], c[1:])]),
                     c[-1]]

    allp = np.vstack(polys)
    hx, hy = np.broadcast_to(hh, (2,))
    gx, gy = lines(allp[:, 0], hx), lines(allp[:, 1], hy)
    ny = len(gy)
    cx, cy = np.meshgrid(0.5 * (gx[1:] + gx[:-1]), 0.5 * (gy[1:] + gy[:-1]), indexing="ij")
    centres = np.c_[cx.ravel(), cy.ravel()]
    from matplotlib.path import Path  # heavy: imported where used

    count = sum(Path(p, closed=False).contains_points(centres).astype(int) for p in polys)
    i, j = np.divmod(np.flatnonzero(count % 2 == 1), ny - 1)
    a, b, c, e = i * ny + j, (i + 1) * ny + j, (i + 1) * ny + j + 1, i * ny + j + 1
    used, t = np.unique(np.r_[np.c_[a, b, c], np.c_[a, c, e]], return_inverse=True)
    X, Y = np.meshgrid(gx, gy, indexing="ij")
    mesh = simplex_mesh(np.c_[X.ravel(), Y.ravel()][used], t.reshape(-1, 3))
    bnd = np.flatnonzero(np.bincount(mesh.t2f.ravel(), minlength=mesh.facets.shape[1]) == 1)
    mid = mesh.p[:, mesh.facets[:, bnd]].mean(axis=1).T
    probe = mid + 1e-3 * min(np.diff(gx).min(), np.diff(gy).min()) * outward_normals(mesh, bnd)
    part = np.asarray(world.part_at(probe), int)  # the part just outside each facet
    if np.any(part < 0):
        raise MeshError(f"grid_mesh: {np.sum(part < 0)} boundary facets border no part")
    boundaries = {world.part_names[k]: bnd[part == k] for k in np.unique(part)}
    mesh = with_named_boundaries(mesh, boundaries)
    return WorldMesh(mesh, {n: world.part_class(n) for n in boundaries},
                     stats={"n_elements": mesh.nelements, "n_vertices": mesh.nvertices,
                            "grid": (len(gx), ny)})


def noise_factor(sigma):
    """``F : (d, r)`` with ``F Fᵀ = Σ`` for a positive semi-definite Σ of rank r."""
    w, Q = np.linalg.eigh(np.asarray(sigma, float))
    keep = w > 1e-12 * w[-1]
    return Q[:, keep] * np.sqrt(w[keep])


@dataclass(frozen=True, eq=False)
class RolloutResult:
    """Per-path results of :func:`rollouts`, arrays of length n = K · n_paths.

    Attributes
    ----------
    start : (n,) int
        Index of each path's start.
    outcome : (n,) str
        ``"goal"``, ``"collision"`` or ``"timeout"``.
    part : (n,) object
        Exit part name (None on timeout).
    exit_time, running_cost, boundary_cost : (n,) float
        τ, ``∫(q + ½uᵀRu) dt`` and φ(X_τ) (NaN on timeout).
    dt : float
    """

    start: np.ndarray
    outcome: np.ndarray
    part: np.ndarray
    exit_time: np.ndarray
    running_cost: np.ndarray
    boundary_cost: np.ndarray
    dt: float

    @property
    def cost(self):
        """Total cost ``(n,)``."""
        return self.running_cost + self.boundary_cost

    def per_start(self, values, mask=None):
        """Mean and standard error of ``values : (n,)`` (where ``mask``) per start: two ``(K,)``."""
        mask = np.ones(len(values), bool) if mask is None else mask
        K = int(self.start.max()) + 1
        s, v = self.start[mask], values[mask]
        cnt = np.bincount(s, minlength=K).astype(float)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = np.bincount(s, v, K) / cnt
            return mean, np.sqrt(np.bincount(s, (v - mean[s]) ** 2, K) / (cnt - 1) / cnt)


def _apply_G(G, x, u):
    if G is None:
        return u
    return np.einsum("ndm,nm->nd", np.asarray(G(x)), u) if callable(G) else u @ np.asarray(G).T


def rollouts(field, x0, n_paths=1000, dt=None, seed=0, t_max=None, policy="optimal",
             bridge=True, drift_step=0.5):
    """Euler–Maruyama rollouts of the model ``dx = (f + G u) dt + F dW`` (``FFᵀ = Σ``).

    Parameters
    ----------
    field : NavigationField
        Its problem gives f, q, Σ and φ; the field gives u*, G and R.
    x0 : (K, d) or (d,) float
    n_paths : int
        Paths per start.
    dt : float, optional
        Default ``h²/(4 σ²_max)`` (h the mean mesh edge); a step is shortened so
        that ``|f + G u| dt ≤ drift_step · h``.
    seed : int
    t_max : float, optional
        Default ``10 · size² / tr Σ``.
    policy : "optimal", None or callable
        u* of the field, no control, or ``policy(x : (N, d)) -> (N, m)``.
    bridge : bool
        Brownian-bridge exit test between steps, where ``nᵀΣn > 0``.

    Returns
    -------
    RolloutResult
    """
    prob, dom = field.problem, field.rollout_domain
    X0 = np.atleast_2d(np.asarray(x0, float))
    if X0.ndim != 2 or X0.shape[1] != prob.dim:
        raise ProblemError(f"x0: expected shape (K, {prob.dim}) or ({prob.dim},), "
                           f"got {np.shape(x0)}")
    if int(n_paths) != n_paths or n_paths < 1:
        raise ProblemError(f"n_paths={n_paths!r} must be an integer >= 1")
    if not (policy is None or callable(policy) or policy == "optimal"):
        raise ProblemError(f"policy={policy!r} must be 'optimal', None or a callable")
    S, F, R = prob.sigma, noise_factor(prob.sigma), field.control_cost
    dt = float(dt) if dt is not None else dom.h ** 2 / (4 * np.linalg.eigvalsh(S)[-1])
    t_max = float(t_max) if t_max is not None else 10 * dom.world.scale ** 2 / np.trace(S)
    if not (dt > 0 and t_max > 0):
        raise ProblemError(f"dt={dt!r} and t_max={t_max!r} must be > 0")
    has_q = prob.q is not None or prob.alpha > 0
    table = dom.noise_table(S)[:, [0, 3]]  # distance to the boundary, nᵀΣn
    rng = np.random.default_rng(seed)
    n, d = len(X0) * int(n_paths), prob.dim
    start = np.repeat(np.arange(len(X0)), int(n_paths))
    run, tau = np.zeros(n), np.full(n, np.nan)
    a_pt, b_pt = np.full((n, d), np.nan), np.full((n, d), np.nan)
    how = np.zeros(n, np.int8)  # 0 timeout, 1 crossed in a step, 2 bridge, 3 started outside
    X = X0[start]
    cells, bary = dom.locator.locate(X)
    out = cells < 0
    how[out], b_pt[out], tau[out] = 3, X[out], 0.0
    idx = np.flatnonzero(~out)
    X, cells, bary, t = X[idx], cells[idx], bary[idx], np.zeros(idx.size)
    dist = dom.interpolate(table, cells, bary)[:, 0]
    for _ in range(int(50 * math.ceil(t_max / dt))):
        if idx.size == 0:
            break
        vel = prob.drift_at(X) if prob.drift is not None else np.zeros_like(X)
        rate = prob.state_cost(X) if has_q else np.zeros(len(X))
        if policy is not None:
            u = (field._control_from_gradient(X, field._eval_located(cells, bary)[1])
                 if policy == "optimal" else np.asarray(policy(X), float).reshape(len(X), -1))
            vel = vel + _apply_G(field.G, X, u)
            rate = rate + 0.5 * np.einsum("nm,mk,nk->n", u, R, u)
        step = np.minimum(dt, t_max - t)
        if drift_step is not None:
            with np.errstate(divide="ignore"):
                step = np.minimum(step, drift_step * dom.h / np.linalg.norm(vel, axis=1))
        Xn = X + vel * step[:, None] + (rng.standard_normal((len(X), F.shape[1]))
                                        * np.sqrt(step)[:, None]) @ F.T
        run[idx] += rate * step
        t = t + step
        cells, bary = dom.relocate(Xn, cells)[:2]  # (newer versions add a third item)
        keep = cells >= 0
        g = idx[~keep]
        how[g], a_pt[g], b_pt[g], tau[g] = 1, X[~keep], Xn[~keep], t[~keep]
        info = np.zeros((len(Xn), 2))
        info[keep] = dom.interpolate(table, cells[keep], bary[keep])
        if bridge:  # P(crossed and came back) = exp(−2 d₀d₁/(nᵀΣn dt))
            with np.errstate(divide="ignore", invalid="ignore"):
                expo = 2 * dist * info[:, 0] / (info[:, 1] * step)
            kill = keep & (info[:, 1] > 0) & (rng.random(len(Xn)) < np.exp(-expo))
            how[idx[kill]], b_pt[idx[kill]], tau[idx[kill]] = 2, Xn[kill], t[kill]
            keep &= ~kill
        keep &= t < t_max * (1 - 1e-12)
        idx, X, cells, bary, t, dist = (v[keep] for v in (idx, Xn, cells, bary, t, info[:, 0]))
    part, ex = np.full(n, -1), np.full((n, d), np.nan)
    for code in (1, 2, 3):
        j = np.flatnonzero(how == code)
        if j.size and code == 2:
            ex[j], part[j] = dom.project(b_pt[j])  # crossed between steps: nearest point
        elif j.size:
            ex[j] = boundary_crossing(dom.locator, a_pt[j], b_pt[j], n=14) if code == 1 else b_pt[j]
            part[j] = dom.classify(b_pt[j])
    phi = np.full(n, np.nan)
    for pi in np.unique(part[part >= 0]):
        j = np.flatnonzero(part == pi)
        phi[j] = prob.boundary_cost(dom.part_names[pi], ex[j])
    cls = np.array(dom.part_classes + ("timeout",), dtype=object)[part]
    outcome = np.where(cls == "goal", "goal", np.where(cls == "timeout", "timeout", "collision"))
    run[part < 0] = np.nan
    names = np.array(dom.part_names + (None,), dtype=object)
    return RolloutResult(start, outcome, names[part], tau, run, phi, dt)


@dataclass(frozen=True, eq=False)
class Certificate:
    """Closed-loop cost against V, Feynman–Kac Ψ against Ψ_h; arrays of length K.

    Attributes
    ----------
    x0 : (K, d) float
    value, mean_cost, cost_stderr : (K,) float
        V(x0); mean and standard error of the closed-loop total cost under u*.
    success, timeout : (K,) float
        Fractions of closed-loop paths reaching a goal / still running at t_max.
    psi, psi_mc, psi_stderr : (K,) float
        ``field.desirability(x0)``; the Feynman–Kac estimate from uncontrolled
        rollouts (timeouts count 0) and its standard error.
    n_paths : int
    dt : float
    """

    x0: np.ndarray
    value: np.ndarray
    mean_cost: np.ndarray
    cost_stderr: np.ndarray
    success: np.ndarray
    timeout: np.ndarray
    psi: np.ndarray
    psi_mc: np.ndarray
    psi_stderr: np.ndarray
    n_paths: int
    dt: float

    @property
    def gap(self):
        """``mean_cost − V(x0)`` ``(K,)``."""
        return self.mean_cost - self.value

    def holds(self, tol=0.0):
        """``(K,) bool``: ``|mean_cost − V| ≤ 3 SE + tol`` (tol: the discretisation error)."""
        return np.abs(self.gap) <= 3 * self.cost_stderr + tol

    def __str__(self):
        head = f"{'x0':>16} {'V(x0)':>8} {'E[cost]':>8} {'±SE':>7} {'succ.':>6} " \
               f"{'Ψ_h':>9} {'Ψ_FK':>9} {'±SE':>8}"
        return "\n".join([head] + [
            f"{str(np.round(x, 3).tolist()):>16} {v:8.4f} {m:8.4f} {s:7.4f} {p:6.3f} "
            f"{a:9.4g} {b:9.4g} {c:8.2g}" for x, v, m, s, p, a, b, c in zip(
                self.x0, self.value, self.mean_cost, self.cost_stderr, self.success, self.psi,
                self.psi_mc, self.psi_stderr)])


def certify(field, x0, n_paths=2000, seed=0, dt=None, *, t_max=None, feynman_kac=True):
    """Optimality certificate of a field under its model's own dynamics and noise.

    Parameters
    ----------
    field : NavigationField
    x0 : (K, d) or (d,) float
    n_paths : int
        Paths per start (closed loop, and again uncontrolled for Feynman–Kac).
    seed : int
        The uncontrolled rollouts use ``seed + 1``.
    dt, t_max : float, optional
        See :func:`rollouts`.
    feynman_kac : bool
        Also estimate Ψ(x0) (NaN when False).

    Returns
    -------
    Certificate
    """
    X0 = np.atleast_2d(np.asarray(x0, float))
    r = rollouts(field, X0, n_paths, dt, seed, t_max)
    done = r.outcome != "timeout"
    mean, se = r.per_start(r.cost, done)
    pm = ps = np.full(len(X0), np.nan)
    if feynman_kac:
        u = rollouts(field, X0, n_paths, dt, seed + 1, t_max, policy=None)
        late = u.outcome == "timeout"
        if late.any():
            warnings.warn(f"{late.sum()} uncontrolled paths did not exit by t_max; they "
                          "count as 0 in Ψ_FK", FemnavWarning, stacklevel=2)
        pm, ps = u.per_start(np.where(late, 0.0, np.exp(-u.cost / field.lam)))
    return Certificate(X0, np.asarray(field.value(X0)), mean, se,
                       r.per_start((r.outcome == "goal").astype(float))[0],
                       r.per_start((~done).astype(float))[0],
                       np.asarray(field.desirability(X0)), pm, ps, int(n_paths), r.dt)


class Track(NamedTuple):
    """A noise-free closed-loop trajectory: points ``(k, d)``, times ``(k,)``, exit part."""

    path: np.ndarray
    time: np.ndarray
    part: str | None


def trajectory(field, x0, dt=None, t_max=None, max_steps=20_000):
    """Noise-free closed loop ``ẋ = f(x) + G u*(x)`` (Heun steps) until the exit.

    Parameters
    ----------
    field : NavigationField
    x0 : (K, d) or (d,) float
    dt : float, optional
        Largest step (default h/4); a step also moves at most h/4.
    t_max : float, optional
        Default 10 · size.
    max_steps : int

    Returns
    -------
    list of Track (one per start), or a Track for one ``(d,)`` start
    """
    prob, dom = field.problem, field.rollout_domain
    dt = float(dt) if dt is not None else dom.h / 4
    t_max = float(t_max) if t_max is not None else 10 * dom.world.scale

    def vel(x):
        f = prob.drift_at(x) if prob.drift is not None else 0.0
        return (f + _apply_G(field.G, x, field.control(x)))[0]

    tracks = []
    for x in np.atleast_2d(np.asarray(x0, float)):
        pts, ts, t, part = [x], [0.0], 0.0, None
        for _ in range(max_steps):
            k1 = vel(x[None])
            if not np.all(np.isfinite(k1)) or t >= t_max:
                break
            s = min(dt, 0.25 * dom.h / max(np.linalg.norm(k1), 1e-300), t_max - t)
            y = x + s * k1
            k2 = vel(y[None])
            y, t = (x + 0.5 * s * (k1 + k2) if np.all(np.isfinite(k2)) else y), t + s
            if not field.contains(y):
                part = dom.part_names[dom.classify(y[None])[0]]
                y = boundary_crossing(dom.locator, x[None], y[None], n=14)[0]
            x = y
            pts.append(x)
            ts.append(t)
            if part is not None:
                break
        tracks.append(Track(np.array(pts), np.array(ts), part))
    return tracks[0] if np.ndim(x0) == 1 else tracks
