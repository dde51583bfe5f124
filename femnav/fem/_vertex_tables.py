"""Per-vertex tables of a mesh field: recovered gradients of V and of Ψ, the blend θ
of the V interpolant, q and the drift, and the wall vertices.

Each is a function of plain arrays (and the problem), cached by
:class:`~femnav.fem.NavigationField`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._simplex import longest_edges
from ._recover import recover_gradient

__all__ = ["Z_CAP", "recovered_v_gradient", "psi_gradient", "vertex_blend", "vertex_rates",
           "wall_vertices"]

#: |V − c|/λ cap of the scaled Ψ in :func:`psi_gradient`: a band spans ±300 (600 λ wide),
#: its neighbours up to ±600, so Ψ ≤ e^600 ≈ 1e260 leaves the patch recovery (gradients
#: ~Ψ/h, slopes ~Ψ/h²) 1e48 of headroom; e^700 overflowed to NaN ∇V where a patch
#: straddled two bands on a fine mesh
Z_CAP = 600.0


def recovered_v_gradient(p: np.ndarray, t: np.ndarray, V: np.ndarray, live: np.ndarray,
                         wall: np.ndarray | None = None) -> np.ndarray:
    """Patch recovery of the P1 interpolant of V at the vertices, ``(n_vertices, d)``.

    Of V, not of Ψ: ``−λ∇Ψ/Ψ`` loses accuracy where Ψ is tiny. The cells ``wall``
    (the layer rule's wall cells, where V climbs to the wall's cost in a layer
    thinner than the cell) are left out of the patches of the vertices that have
    other cells: they put ∇V ≈ (φ − V)/h into the next cells' interpolant (200
    where the exact |∇V| was 4 on the floor plan at h = 0.1).

    Parameters
    ----------
    p : (n_vertices, d) float
    t : (n_cells, d+1) int
    V : (n_vertices,) float
    live : (n_cells,) bool
        Cells with volume (zero-volume simplices carry no data).
    wall : (n_cells,) bool, optional

    Returns
    -------
    (n_vertices, d) float, C-contiguous
    """
    full = recover_gradient(p, t[live], V)
    if wall is not None and wall.any():
        with np.errstate(invalid="ignore", divide="ignore"):
            off = recover_gradient(p, t[live & ~wall], V)
        keep = np.isfinite(off).all(axis=1)  # the wall's own vertices keep the full patch
        full[keep] = off[keep]
    return np.ascontiguousarray(full)


def psi_gradient(p: np.ndarray, t: np.ndarray, V: np.ndarray, lam: float) -> np.ndarray:
    """``−λ ∇Ψ_rec / Ψ`` at the vertices ``(n_vertices, d)``: patch recovery of ∇Ψ_h, in
    bands of V of width 600 λ (Ψ scaled per band, no underflow).

    Parameters
    ----------
    p : (n_vertices, d) float
    t : (n_cells, d+1) int
        Cells with volume.
    V : (n_vertices,) float
    lam : float
    """
    out = np.empty(p.shape)
    lo = V.min()
    band = np.floor((V - lo) / (600 * lam)).astype(int)
    for j in np.unique(band):
        c = lo + (j + 0.5) * 600 * lam
        z = np.clip((V - c) / lam, -Z_CAP, Z_CAP)
        g = recover_gradient(p, t, np.exp(-z))
        sel = band == j
        out[sel] = -lam * g[sel] * np.exp(z[sel])[:, None]
    return np.ascontiguousarray(out)


def vertex_blend(problem: Any, p: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``(n_vertices,)`` in [0, 1]: how far V, rather than Ψ, is linear near a vertex.

    From the local ``κh + |f|h/σ²_min`` (κ = √(2q/(λσ²_min)), h the vertex's mean
    cell size): 0 below 0.1 (Ψ smooth on the mesh: wall layers, Laplace), 1 above
    0.5 (Ψ far from linear across a cell, the plane waves the fitted reaction is
    exact for: V is linear); 1 everywhere for singular noise.

    Parameters
    ----------
    problem : NavigationProblem
    p : (n_vertices, d) float
    t : (n_cells, d+1) int
    """
    nv, pr = len(p), problem
    if pr.singular:
        return np.ones(nv)  # degenerate noise: the V interpolant
    if pr.drift is None and pr.q is None and pr.alpha == 0:
        return np.zeros(nv)
    ev = np.linalg.eigvalsh(pr.sigma)
    smin = ev[ev > 1e-12 * ev[-1]][0]
    rate = np.sqrt(2 * pr.state_cost(p) / (pr.lam * smin))
    if pr.drift is not None:
        rate = rate + np.linalg.norm(pr.drift_at(p), axis=1) / smin
    size = longest_edges(p, t)
    hn = np.bincount(t.ravel(), np.repeat(size, t.shape[1]), nv) / np.maximum(
        np.bincount(t.ravel(), minlength=nv), 1)
    return np.clip((rate * hn - 0.1) / 0.4, 0.0, 1.0)


def vertex_rates(problem: Any, p: np.ndarray) -> np.ndarray | None:
    """``(n_vertices, 1 + d)``: the state cost q (α included, clipped at 0) and the drift
    f at the vertices ``p : (n_vertices, d)``, or None for Laplace without drift."""
    pr = problem
    if pr.drift is None and pr.q is None and pr.alpha == 0:
        return None
    q = np.maximum(pr.state_cost(p), 0.0) if (pr.q is not None or pr.alpha) else np.zeros(len(p))
    f = pr.drift_at(p) if pr.drift is not None else np.zeros_like(p)
    return np.ascontiguousarray(np.c_[q, f], dtype=float)


def wall_vertices(wmesh: Any) -> np.ndarray:
    """``(n_vertices,) bool``: the vertices of ``wmesh`` (:class:`~femnav.mesh.WorldMesh`)
    on a wall or obstacle part (not a goal)."""
    mesh = wmesh.mesh
    out = np.zeros(mesh.nvertices, bool)
    for name, facets in (mesh.boundaries or {}).items():
        if wmesh.part_class.get(name, "obstacle") != "goal":
            out[wmesh.facets[:, facets].ravel()] = True
    return out
