"""A posteriori error indicators for V: recovery-based (Zienkiewicz–Zhu).

Per cell T the indicator compares the field's two gradients of V at the cell's
quadrature points: the finite-element one, ``−λ∇Ψ_h/Ψ_h`` taken in log space
(``gradient(smooth=False)``, piecewise smooth, discontinuous across cells), and
the recovered continuous one (``gradient()``, superconvergent patch recovery).
Their difference is an estimate of the gradient error, so

    η_T = h_T · max_T |∇V_rec − ∇V_h|          (norm="max": V's error on T)
    η_T = |T|^{1/2} · rms_T |∇V_rec − ∇V_h|    (norm="energy")
    η_T = (|T|/|Ω_h|) · h_T · mean_T |∇V_rec − ∇V_h|   (norm="mean": T's share of
                                                  the mean of |V − V_h| over Ω_h)

with ``h_T`` the longest edge. Why recovery and not a residual: V = −λ log Ψ is
not the solution of a linear problem, and the residual of the scaled linear
system measures Φ, whose scale changes by e^{±600} across the domain; the
gradient of V is what the robot reads, and its recovery is already built for
every field. In a wall layer, where Ψ is linear across a cell, both gradients
are the exact one and η_T is small, as is the true error of the log-space
evaluation; where V is curved on the mesh scale (goals, corners, κh ≳ 1) η_T
is large. Effectivity (estimate / true error) is measured in
``tests/test_error_estimate.py`` and docs/validation/error_estimates.md. P1 only: the patch recovery of
a P2 field is not of higher order than its own gradient.

Excluded cells (η_T = 0, returned as ``excluded``), where V_h's error is that
of a layer no refinement short of resolving it removes:

* cells with every vertex on the boundary and one value there (a wall's corner);
* unresolved climbs to a costly wall where κh ≥ 0.5 (θ = 1: the field
  interpolates V linearly): V goes from c·d to the wall's cost within one cell,
  a layer 1/κ thick. Their indicator was λρ_T = c·h_T whatever the error
  elsewhere, so the max norm refined strips of small cells along every wall; at
  κh ≫ 1 the fitted scheme then carried V too fast along them (maze, λ = 0.0025:
  V 10 % low over the whole bottom corridor, against 0.6 % on the uniform mesh).
  The recovered gradient of V at κh ≥ 0.5 also leaves these cells out: their
  gradient tilted the recovery of every vertex beside them;
* climbs in cells at a corner of the boundary (turning by > π/4): Ψ ~ r^γ at
  the corner (γ = 2/3 at a reentrant right angle, 2 at a convex one), the
  relative error of Ψ_h on the cells k rings from it is the same at every h, and
  so is V's error there, λ·g(k): measured on the exact 3/4 disc
  (``tests/test_error_estimate_corner.py``) max |V − V_h| 1.60 / 1.12 / 0.98 at
  h = 0.1 / 0.05 / 0.025 up to the walls, 0.080 / 0.023 / 0.008 at ≥ 0.1 from
  them. The first ring is excluded; the further rings (g(2) ≈ 0.5 in the
  corridor world) stay, so a max-norm target below ≈ λ/2 needs ``margin``;
* with ``margin`` > 0, cells whose centroid is within ``margin`` of a wall or
  obstacle: the estimate is then of V's error at least that far from them
  (effectivity 2.0 / 1.8 / 1.3 on the 3/4 disc, margin 0.1).
"""

from __future__ import annotations

import numpy as np

from .._simplex import longest_edges, volumes
from .._validate import finite
from ..errors import ProblemError
from ..field import psi_weights

__all__ = ["error_estimate"]

_NORMS = ("max", "energy", "mean")

# interior points of a triangle / tetrahedron (barycentrics): centroid and the
# midpoints between it and each vertex
_POINTS = {
    nv: np.vstack([np.full(nv, 1.0 / nv)] + [0.5 * (np.eye(nv)[i] + np.full(nv, 1.0 / nv))
                                             for i in range(nv)])
    for nv in (3, 4)
}


def _rho(field, t, h):
    """``(n_cells,)`` ρ_T = max(1, κ_T h_T): the change of V over a cell (in units of λ)
    that the PDE itself makes, κ_T = √(2q/(λσ²_min)) + |f|/σ²_min at the centroid."""
    pr = field.problem
    if pr.q is None and pr.alpha == 0 and pr.drift is None:
        return np.ones(len(t))
    ev = np.linalg.eigvalsh(pr.sigma)
    smin = ev[ev > 1e-12 * ev[-1]][0]
    xc = field.mesh.p.T[t].mean(axis=1)
    rate = np.sqrt(2 * pr.state_cost(xc) / (field.lam * smin))
    if pr.drift is not None:
        rate = rate + np.linalg.norm(pr.drift_at(xc), axis=1) / smin
    return np.maximum(1.0, rate * h)


def _layer_weight(lam, rho, h, g):
    """``(n_live, n_points)`` factors ``min(1, λ ρ_T/(h_T |∇V_h|))`` of the gradient
    differences, ρ_T from :func:`_rho`.

    Where V changes by ≤ λρ_T over the cell the factor is 1 and η_T is V's error.
    In a costly wall's log layer V changes by far more: Ψ_h → 0 at the wall and
    V's true error is λ|Ψ − Ψ_h|/Ψ ≈ λ h|∇²Ψ|/(2|∇Ψ|) ≈ λ|∇Ψ_rec − ∇Ψ_h|/|∇Ψ_h|,
    while ``|∇V_rec − ∇V_h| = λ|∇Ψ_rec − ∇Ψ_h|/Ψ_h`` (θ = 0): the factor turns
    the one into the other. Without it the indicators of the first wall cells
    stayed at ~20× the true error and did not fall with h (annulus, wall cost 20,
    λ = 0.7, see tests/test_error_estimate_wall.py), which drew every adaptive
    step into the wall. With κh ≫ 1 (minimum time) V is linear, ρ_T = κh, and only
    the cells where V climbs to a wall's cost far faster than the travel cost
    λκ are damped: there the field's V is that of an unresolved layer whatever
    the mesh away from it. ``g`` is the larger of |∇V_h| and |∇V_rec|: on a cell
    whose vertices all lie on one costly wall (a corner) ∇V_h = 0 while the
    recovered gradient grows like 1/h (seen: η = 20 → 1e5 on one refinement of a
    box corner), and such a cell's η stays ≤ λρ_T.
    """
    with np.errstate(divide="ignore"):
        return np.minimum(1.0, lam * rho[:, None] / (h[:, None] * g))


def _climb_cells(field, t, rho, on_b):
    """``(n_cells,) bool``: cells where V climbs to a wall's cost unresolved, i.e. some
    boundary vertex's V exceeds the cell's other vertices by more than 2λρ_T (ρ_T
    from :func:`_rho`: the change over a cell the PDE itself makes); ``on_b`` marks
    the boundary vertices."""
    Vt = field.V[: field.mesh.nvertices][t]
    b = on_b[t]
    inner = np.where(b, -np.inf, Vt).max(axis=1)
    inner = np.where(np.isfinite(inner), inner, Vt.min(axis=1))
    return np.where(b, Vt, -np.inf).max(axis=1) - inner > 2 * field.lam * rho


def _corner_vertices(mesh, angle=np.pi / 4) -> np.ndarray:
    """``(n_vertices,) bool``: boundary vertices where the boundary turns by more than
    ``angle`` (a polygon's corner; a circle's chords turn by h/R, below π/4 for h < 0.78 R)
    or where more or fewer than two boundary edges meet. 2D; all False in 3D."""
    out = np.zeros(mesh.nvertices, bool)
    if mesh.p.shape[0] != 2:
        return out
    e = mesh.facets[:, mesh.boundary_facets()].T  # (n_edges, 2)
    n = np.bincount(e.ravel(), minlength=mesh.nvertices)
    p = mesh.p.T
    d = p[e[:, 1]] - p[e[:, 0]]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    # per vertex the sum of its two edges' directions away from it: |Σ| = 2 sin(turn/2)
    s = np.zeros((mesh.nvertices, 2))
    np.add.at(s, e[:, 0], d)
    np.add.at(s, e[:, 1], -d)
    two = n == 2
    out[two] = np.linalg.norm(s[two], axis=1) > 2 * np.sin(angle / 2)
    out[(n > 0) & ~two] = True
    return out


def _linear_recovery(field, t, live, climb):
    """Nodal ∇V ``(n_vertices, d)``: the patch recovery of V's interpolant over the live
    cells that are not climbs (a wall's unresolved climb, V from c·d to the wall's
    cost in one cell, would tilt the recovered gradient of every vertex beside it);
    the field's own :attr:`~NavigationField.nodal_gradient` where no such cell is left."""
    from ._recover import recover_gradient

    nv = field.mesh.nvertices
    keep = live & ~climb
    g = recover_gradient(field.mesh.p.T[:nv], t[keep], field.V[:nv])
    bad = ~np.all(np.isfinite(g), axis=1)
    g[bad] = field.nodal_gradient[bad]
    return g


def _wall_distance(field, x) -> np.ndarray:
    """Distance ``(N,)`` of points ``x : (N, d)`` to the nearest vertex of a wall or
    obstacle (not goal) facet of the field's mesh (within h/2 of the distance to the
    facet itself); inf when there is none."""
    from scipy.spatial import cKDTree

    wm = field.wmesh
    walls = [f for name, f in wm.mesh.boundaries.items() if wm.part_class[name] != "goal"]
    if not walls:
        return np.full(len(x), np.inf)
    nodes = np.unique(wm.facets[:, np.concatenate(walls)])
    return cKDTree(wm.mesh.p.T[nodes]).query(x)[0]


def error_estimate(field, norm: str = "max", margin: float = 0.0) -> dict:
    """Per-cell error indicators of V and a global estimate.

    Parameters
    ----------
    field : NavigationField
        A P1 field (2D or 3D).
    norm : {"max", "energy", "mean"}
        ``max``: η_T estimates max_T |V − V_h| and the estimate is max_T η_T;
        ``energy``: η_T estimates ‖∇(V − V_h)‖_{L²(T)} and the estimate is
        (Σ η_T²)^{1/2}; ``mean``: η_T estimates ∫_T |V − V_h| / |Ω_h| and the
        estimate, Σ η_T, the mean error of V over the mesh.
    margin : float
        Cells whose centroid lies closer than this to a wall or obstacle (not a
        goal) are excluded (η_T = 0, in ``excluded``): the estimate is then V's
        error at least ``margin`` from the walls. Near a corner of a costly wall
        V's error on the cells k rings from it is λ·g(k) at every h (Ψ ~ r^γ there,
        and the relative error of its interpolant is scale-invariant), so the max
        norm up to the walls cannot fall with h; at a fixed distance it does.

    Returns
    -------
    dict
        ``cells`` ``(n_cells,)`` the indicators (0 on zero-volume cells and on
        the ``excluded`` ones), ``excluded`` ``(n_cells,) bool`` (cells whose
        vertices all lie on the boundary with one value; unresolved climbs to a
        costly wall's value where κh ≥ 0.5 or at a corner of the boundary; cells
        within ``margin`` of a wall: see the notes),
        ``estimate`` float, ``norm``, ``fallback_cells`` (cells where the
        recovered gradient of the field was not finite and the patch recovery of
        V's interpolant stood in: :attr:`~NavigationField.psi_gradient` can
        overflow where V spans many bands of 600 λ, seen in the maze at λ = 0.01).

    Raises
    ------
    ProblemError
        For a P2 field, an unknown norm or a negative margin.
    """
    if norm not in _NORMS:
        raise ProblemError(f"norm={norm!r} must be one of {', '.join(map(repr, _NORMS))}")
    margin = finite("margin", margin, 0)
    if field.order != 1:
        raise ProblemError("error_estimate: P1 fields only (the patch recovery of a P2 field "
                           "is not of higher order than its own gradient); solve with order=1")
    t = field._t
    nc, nv = t.shape
    pts = _POINTS[nv]
    live = np.isfinite(field._lambda_grad[:, 0, 0])
    # a cell with every vertex on the boundary and one value there (a corner of a
    # wall) carries that value: its V_h says nothing about its error, which is
    # λ·O(1) next to a costly wall at every h (refining only shrinks the cell)
    on_b = np.zeros(field.mesh.nvertices, bool)
    on_b[field.mesh.boundary_nodes()] = True
    Vt = field.V[: field.mesh.nvertices][t]
    flat = on_b[t].all(axis=1) & (np.ptp(Vt, axis=1) == 0)
    live &= ~flat
    cells = np.repeat(np.flatnonzero(live), len(pts))
    bary = np.tile(pts, (int(live.sum()), 1))
    g_h = field.evaluate_located(cells, bary, smooth=False)[1]
    with np.errstate(over="ignore", invalid="ignore"):
        g_r = field.evaluate_located(cells, bary, smooth=True)[1]
    rule = field._layer
    if rule is not None:  # layer-rule cells: the Ψ-weighted recovery alone (θ's blend of the
        # recovered V-interpolant gradient misses the wall layer, which the rule resolves)
        sel = np.flatnonzero(rule.use[cells] & (field.vertex_blend[t[cells]].min(axis=1) < 1.0))
        if sel.size:
            nodes = t[cells[sel]]
            _, w = psi_weights(field.V[nodes], bary[sel], field.lam)
            with np.errstate(over="ignore", invalid="ignore"):
                g_r[sel] = np.einsum("nk,nkd->nd", w * np.maximum(bary[sel], 0.0),
                                     field.psi_gradient[nodes])
    bad = ~np.all(np.isfinite(g_r), axis=1)
    if bad.any():  # psi_gradient overflowed (see the notes): the recovery of V instead
        nodes = t[cells[bad]]
        g_r[bad] = np.einsum("nk,nkd->nd", bary[bad], field.nodal_gradient[nodes])
    p = field.mesh.p.T
    h_all = longest_edges(p, t)
    rho = _rho(field, t, h_all)
    # κh not small (θ = 1: V, not Ψ, is linear across a cell, the field interpolates V):
    # the recovery of V without the walls' unresolved climbs (see _linear_recovery)
    lin = field.vertex_blend[t].min(axis=1) >= 1.0
    climb = _climb_cells(field, t, rho, on_b)
    if (lin & live).any() and climb.any():
        G = _linear_recovery(field, t, live, climb)
        sel = lin[cells]
        g_r[sel] = np.einsum("nk,nkd->nd", np.maximum(bary[sel], 0.0), G[t[cells[sel]]])
    corner = _corner_vertices(field.mesh)[t].any(axis=1)
    excluded = ((lin | corner) & climb & live) | flat
    if margin > 0:
        excluded |= _wall_distance(field, p[t].mean(axis=1)) < margin
    h = h_all[live]
    steep = np.maximum(np.linalg.norm(g_h, axis=1), np.linalg.norm(g_r, axis=1))
    diff = np.linalg.norm(g_r - g_h, axis=1).reshape(-1, len(pts)) * _layer_weight(
        field.lam, rho[live], h, steep.reshape(-1, len(pts)))
    eta = np.zeros(nc)
    if norm == "max":
        eta[live] = h * diff.max(axis=1)
    elif norm == "energy":
        eta[live] = np.sqrt(volumes(p, t[live]) * np.mean(diff ** 2, axis=1))
    else:
        eta[live] = volumes(p, t[live]) * h * diff.mean(axis=1) / volumes(p, t).sum()
    eta[excluded] = 0.0
    estimate = {"max": eta.max(initial=0.0), "energy": np.sqrt(np.sum(eta ** 2)),
                "mean": np.sum(eta)}[norm]
    return {"cells": eta, "estimate": float(estimate), "norm": norm, "excluded": excluded,
            "fallback_cells": int(np.unique(cells[bad]).size)}
