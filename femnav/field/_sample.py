"""Fields sampled on regular grids: the arrays of :meth:`Field.to_grid` (exports, plots, costmaps)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import positive_number
from ..errors import FemnavError, InputError

if TYPE_CHECKING:
    from ._protocol import Field

__all__ = ["sample_grid", "MAX_GRID_POINTS"]

MAX_GRID_POINTS = 50_000_000


def sample_grid(field: Field, resolution: float, bounds: ArrayLike | None = None
                ) -> dict[str, Any]:
    """Sample ``field`` at the cell centres of a regular grid.

    Parameters
    ----------
    field : Field
    resolution : float
        Cell size (the same along every axis).
    bounds : (d, 2) float, optional
        ``[(lo, hi), ...]`` per axis; default ``field.bounds``.

    Returns
    -------
    dict
        ``x``, ``y`` (and ``z``): ``(n_axis,)`` cell-centre coordinates (``axes``:
        all d of them, for any d); ``V``: ``(ny, nx)`` (or ``(nz, ny, nx)``, the
        last axis first in any d); ``grad_V`` and ``control``: the same
        with a trailing axis of length d; ``free``: bool, True in the free space
        and inside goals (where V is the goal's cost and u* = 0); NaN elsewhere
        (obstacles, outside the domain). Arrays are indexed ``[iy, ix]`` (row = y),
        as images are.
    """
    res = positive_number("resolution", resolution)
    d = field.dim
    b = np.asarray(field.bounds if bounds is None else bounds, dtype=float)
    if b.shape != (d, 2) or not np.all(np.isfinite(b)) or np.any(b[:, 1] <= b[:, 0]):
        raise InputError(f"bounds={bounds!r} must be {d} pairs (lo, hi) with lo < hi")
    lo, hi = b[:, 0], b[:, 1]
    n = np.maximum(1, np.ceil((hi - lo) / res - 1e-9)).astype(int)
    if np.prod(n.astype(float)) > MAX_GRID_POINTS:
        raise FemnavError(f"resolution={res:g} gives {int(np.prod(n.astype(float))):,} grid "
                          f"points, more than {MAX_GRID_POINTS:,}; use a coarser resolution")
    axes = [lo[k] + res * (np.arange(n[k]) + 0.5) for k in range(d)]
    mesh = np.meshgrid(*axes[::-1], indexing="ij")[::-1]  # [iz,] iy, ix order
    pts = np.column_stack([m.ravel() for m in mesh])
    shape = mesh[0].shape
    V, g = field.value_and_gradient(pts)  # one location pass for both
    free = np.isfinite(V)
    g[~free] = np.nan
    u: NDArray[np.float64] = np.full(pts.shape, np.nan)
    if free.any():
        c = field.control(pts[free])
        u = np.full((len(pts), c.shape[1]), np.nan)
        u[free] = c
    out: dict[str, Any] = {name: a for name, a in zip("xyz", axes)}
    out["axes"] = axes
    out.update(V=V.reshape(shape), grad_V=g.reshape(shape + (d,)),
               control=u.reshape(shape + (u.shape[1],)), free=free.reshape(shape),
               resolution=res, origin=lo.copy())
    return out
