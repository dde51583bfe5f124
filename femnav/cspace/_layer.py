"""Can the C-space mesh resolve its collision costs? The wall-layer check of a solve.

C-obstacles are imposed at the nodes the exact pose test labels, so the discrete
obstacle boundary lies anywhere within the labelling resolution ``ρ = h_xy + r h_θ``
(:attr:`~femnav.cspace.CSpaceMesh.resolution`) of the true one. Next to it V rises
from the free value ``V_f`` to the collision cost φ. Across an edge of length ℓ from
a free node to a labelled obstacle node the layer over which V rises by λ has width
``w = λ ℓ / (φ − V_f)`` (λ/|∇V| of the edge's gradient). When ``w < ρ`` the rise
happens inside the band of possibly wrong labels: the closed loop, pushed away from
the *mesh* obstacle, meets the true one and pays φ that V did not count (the
gripper-and-nut world at φ = 10, λ = 0.1, h = 0.25, n_θ = 18: 48 % collisions,
24 % timeouts, mean cost 199 ± 13 of the exited paths against V = 0.34).
Measured on that world: the median of ``w/ρ`` over the obstacle–free edges is ≥ 1
where :func:`femnav.certify` holds (φ = 0.15, 0.3 at h = 0.5, n_θ = 8) and ≤ 0.2 where
it fails (φ = 1, 10 at h = 0.5, n_θ = 8 and at h = 0.25, n_θ = 18; also ex06's own
world at φ = 1: cost 0.82 ± 0.06 against V = 0.26). The measured width hardly moves
with the mesh (φ = 1: 0.178 at h = 0.25, 0.196 at h = 0.1; φ = 10: 0.0076, 0.0074, both
n_θ = 18), so ``h_needed`` and ``n_theta_needed`` (ρ scaled down to the width) are a
fair estimate of the mesh that resolves it — a necessary one, not a promise.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from ..errors import FemnavWarning

__all__ = ["wall_layer", "check_wall_layer"]


def _obstacle_edges(cmesh, V):
    """Edges ``(free, obstacle)`` of reduced DOFs and their scaled lengths."""
    nr = len(V)
    t = cmesh.wmesh.mesh.t.T % nr
    e = np.vstack([t[:, [i, j]] for i in range(4) for j in range(i + 1, 4)])
    e = np.unique(np.sort(e, axis=1), axis=0)
    free = cmesh.labels < 0
    obst = ~free & (V > 0)  # labelled, with a positive value: an obstacle or wall cost
    m = (free[e[:, 0]] & obst[e[:, 1]]) | (free[e[:, 1]] & obst[e[:, 0]])
    e = e[m]
    fi = np.where(free[e[:, 0]], e[:, 0], e[:, 1])
    oi = e[:, 0] + e[:, 1] - fi
    z = cmesh.nodes
    period = cmesh.cspace.ell * 2 * np.pi
    d = z[oi] - z[fi]
    d[:, 2] = (d[:, 2] + period / 2) % period - period / 2  # across the seam
    return fi, oi, np.linalg.norm(d, axis=1)


def wall_layer(cmesh, V: np.ndarray, lam: float, h: float | None = None) -> dict[str, Any]:
    """The wall-layer width next to C-obstacles against the labelling resolution.

    Parameters
    ----------
    cmesh : CSpaceMesh
    V : (n_red,) float
        The solved V at the reduced DOFs (labelled nodes carry their φ).
    lam : float
    h : float, optional
        The mesh size asked for (default ``cmesh.h_xy``), for ``h_needed``.

    Returns
    -------
    dict
        ``width``: the median over the edges from a free node to an obstacle node of
        ``λ ℓ / (φ − V_f)`` (inf without such edges or where V_f ≥ φ everywhere);
        ``resolution``: ρ; ``ratio``: width/ρ; ``resolved``: ratio ≥ 1; ``edges``:
        their number; ``h_needed`` and ``n_theta_needed``: the mesh that makes ρ
        equal to the width (a necessary condition, not a sufficient one: on a finer
        mesh the free node is closer to the wall and the width is measured again);
        ``cost_resolved``: the collision cost this mesh resolves, ``median(V_f + λ ℓ/ρ)``
        over those edges (the cost at which the median width is ρ with V_f as solved; V_f
        falls with the cost, so it is an upper estimate; inf without such edges).
    """
    fi, oi, ell = _obstacle_edges(cmesh, V)
    rho = float(cmesh.resolution)
    width = cost_ok = np.inf
    if fi.size:
        cost_ok = float(np.median(V[fi] + lam * ell / rho))
        rise = V[oi] - V[fi]
        w = np.where(rise > 0, lam * ell / np.where(rise > 0, rise, 1.0), np.inf)
        width = float(np.median(w))
    ratio = width / rho
    h = float(cmesh.h_xy if h is None else h)
    f = min(ratio, 1.0)
    return dict(width=width, resolution=rho, ratio=ratio, resolved=bool(ratio >= 1.0),
                edges=int(fi.size), h_needed=h * f, cost_resolved=cost_ok,
                n_theta_needed=int(np.ceil(cmesh.n_theta / f)) if f > 0 else None)


def check_wall_layer(layer: dict[str, Any], costs: str = "") -> None:
    """Warn (:class:`~femnav.FemnavWarning`) when ``layer`` (:func:`wall_layer`) is not resolved.

    A warning, not an error: V, ∇V and the gradient descent of the field are the
    correct discrete solution; only closed-loop rollouts under noise meet the true
    C-obstacle within ρ of the labelled one, so their cost exceeds V. Escalate with
    ``warnings.filterwarnings("error", category=femnav.FemnavWarning)``.
    """
    if layer["resolved"]:
        return
    n = layer["n_theta_needed"]
    far = layer["ratio"] < 0.1  # a mesh 10× finer in x, y and θ: lower the cost instead
    warnings.warn(
        f"the C-space mesh cannot resolve the collision cost{costs}: the wall layer next to "
        f"the C-obstacles is {layer['width']:.3g} wide (λ ℓ/(φ − V) over {layer['edges']} "
        f"obstacle edges, median) but node labels are only right to within ρ = "
        f"{layer['resolution']:.3g}; closed-loop rollouts will collide more and cost more "
        f"than V says. Needs at least h ≈ {layer['h_needed']:.2g} and n_theta ≈ {n} "
        "(ρ ≤ width; the layer is measured again on the finer mesh), or a collision cost "
        f"below ≈ {layer['cost_resolved']:.2g} on this mesh (an upper estimate from this "
        "solve: solve again to check)"
        + (" (the finer mesh is beyond reach: lower the cost)" if far else "")
        + "; field.info['wall_layer'] has the numbers", FemnavWarning, stacklevel=4)
