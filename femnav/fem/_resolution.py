"""How thin are the wall layers of V against the mesh?

Near a wall of cost φ that is well above V nearby, Ψ is linear across a thin
layer and V = −λ log Ψ drops by λ within ``w = λ / |∇V|_wall`` of the wall,
with ``∇V_wall = −λ ∇Ψ_h / Ψ_wall`` (finite even where Ψ underflows: computed
as ``Σₖ ∇λₖ exp(−(Vₖ − V_wall)/λ)`` in the cell on the wall). Where w ≪ h the
repulsion that keeps the controlled robot off the wall lives inside one cell.

What that costs depends on how the field is read. V and u* come from Ψ_h in
log space, which is exact for a Ψ that is linear across the cell, so a layer far
thinner than h costs nothing where Ψ is linear there (Laplace walls; screened
walls with κh small): README world, σ² = 2, λ = 1, P1, h = 0.2, w/h ≈ 1e−8,
mean closed-loop cost 12.70 ± 0.08 against V = 12.60 (tests/test_certificates.py).
It did cost before (the linear interpolant of V and fixed Euler steps: 16.2 ± 0.2).
Where Ψ is not linear over the wall cells (κh ≳ 1, strong drift) or in 3D (no
maximum principle on the mesh; a 3D room at h = 0.25: 16.4 ± 0.15 against V =
15.2, closing as h → 0: 0.51 at 0.18, 0.30 at 0.125), ``ratio`` is the number
to refine by. Rollouts remain the check.
"""

from __future__ import annotations

import numpy as np

from .._simplex import lambda_gradients

__all__ = ["check_resolution"]


def check_resolution(field, layer: float = 1.0) -> dict:
    """Wall-layer width against the mesh size on the costly walls of ``field``.

    Parameters
    ----------
    field : NavigationField
    layer : float
        A wall facet counts as costly when its V exceeds the smallest V of its
        cell by more than ``layer · λ`` (a layer of V exists there).

    Returns
    -------
    dict
        ``layer_width`` (the smallest w, see the module notes), ``h`` (the
        longest edge of that cell), ``ratio`` = layer_width / h, ``part`` (its
        boundary part), ``costly_facets`` (how many), ``fraction_resolved``
        (share of costly facets with w ≥ their h) and ``resolved``
        (``ratio ≥ 1``; True when no wall is costly): a statement about the
        layer, not a verdict on the closed loop (see the module notes). Vertex
        values only (P2: the straight cells through the vertices).
    """
    wm, lam = field.wmesh, field.lam
    mesh = wm.mesh
    nv = mesh.nvertices
    p, t = mesh.p.T, np.ascontiguousarray(mesh.t.T)
    V = field.V[:nv]
    widths, hs, parts = [], [], []
    for name, facets in mesh.boundaries.items():
        if wm.part_class.get(name) == "goal" or len(facets) == 0:
            continue
        cells = wm.f2t[0, facets]
        fnodes = wm.facets[:, facets].T  # (k, d)
        Vw = V[fnodes].min(axis=1)
        tc = t[cells]
        Vc = V[tc]
        costly = Vw - Vc.min(axis=1) > layer * lam
        if not costly.any():
            continue
        tc, Vc, Vw = tc[costly], Vc[costly], Vw[costly]
        lg = lambda_gradients(p, tc)  # (k, d+1, d)
        z = np.clip(-(Vc - Vw[:, None]) / lam, -700, 700)
        g = np.einsum("nk,nkd->nd", np.exp(z), lg)  # ∇Ψ_h / Ψ_wall
        gn = np.linalg.norm(g, axis=1)
        with np.errstate(divide="ignore"):
            w = np.where(gn > 0, 1.0 / gn, np.inf)  # λ / |∇V| = Ψ_wall / |∇Ψ_h|
        xs = p[tc]
        h = np.max(np.linalg.norm(xs[:, :, None] - xs[:, None], axis=-1), axis=(1, 2))
        ok = np.isfinite(lg[:, 0, 0])
        widths.append(w[ok])
        hs.append(h[ok])
        parts += [name] * int(ok.sum())
    if not widths:
        return {"layer_width": np.inf, "h": np.nan, "ratio": np.inf, "part": None,
                "costly_facets": 0, "fraction_resolved": 1.0, "resolved": True}
    w, h = np.concatenate(widths), np.concatenate(hs)
    k = int(np.argmin(w / h))
    return {"layer_width": float(w[k]), "h": float(h[k]), "ratio": float(w[k] / h[k]),
            "part": parts[k], "costly_facets": int(len(w)),
            "fraction_resolved": float(np.mean(w >= h)), "resolved": bool(w[k] >= h[k])}
