"""Fields sampled on regular grids: the arrays of :meth:`Field.to_grid` (exports, plots, costmaps)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import positive_number
from ..errors import InputError

if TYPE_CHECKING:
    from ._protocol import Field

__all__ = ["sample_grid", "MAX_GRID_POINTS", "MAX_GRID_BYTES"]

#: the memory the grid's own arrays may take (V, ∇V, u*, the mask: 8(1 + d + m) + 1
#: bytes per point); the field is evaluated in chunks of :data:`CHUNK` points, so this is
#: the real cost (before: every point at once, ~391 bytes per point in 2D)
MAX_GRID_BYTES = 4 << 30
CHUNK = 1 << 20
#: the most points any field's grid may have (2D, m = 2: 41 bytes a point)
MAX_GRID_POINTS = MAX_GRID_BYTES // 41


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

    Raises
    ------
    InputError
        Bad ``resolution`` or ``bounds``; a grid whose arrays would take more than
        :data:`MAX_GRID_BYTES` (checked before any work); bounds that hold no point
        of the field's free space.
    """
    res = positive_number("resolution", resolution, InputError)
    d = field.dim
    b = np.asarray(field.bounds if bounds is None else bounds, dtype=float)
    if b.shape != (d, 2) or not np.all(np.isfinite(b)) or np.any(b[:, 1] <= b[:, 0]):
        raise InputError(f"bounds={bounds!r} must be {d} pairs (lo, hi) with lo < hi")
    lo, hi = b[:, 0], b[:, 1]
    n = np.maximum(1, np.ceil((hi - lo) / res - 1e-9))
    total = float(np.prod(n))
    m = np.shape(field.control_cost)[0]
    need = total * (8 * (1 + d + m) + 1)
    if need > MAX_GRID_BYTES:
        raise InputError(f"resolution={res:g} gives {total:.3g} grid points, whose arrays "
                         f"would take {need / 2**30:.3g} GiB, more than "
                         f"{MAX_GRID_BYTES / 2**30:g} GiB; use a coarser resolution or "
                         "smaller bounds")
    n = n.astype(int)
    axes = [lo[k] + res * (np.arange(n[k]) + 0.5) for k in range(d)]
    shape = tuple(int(k) for k in n[::-1])  # [iz,] iy, ix order
    N = int(np.prod(n))
    V = np.full(N, np.nan)
    g: NDArray[np.float64] = np.full((N, d), np.nan)
    u: NDArray[np.float64] = np.full((N, m), np.nan)
    for s0 in range(0, N, CHUNK):
        idx = np.arange(s0, min(N, s0 + CHUNK))
        sub = np.unravel_index(idx, shape)  # [iz,] iy, ix
        pts = np.column_stack([axes[k][sub[d - 1 - k]] for k in range(d)])
        v, gr = field.value_and_gradient(pts)  # one location pass for both
        ok = np.isfinite(v)
        V[idx] = v
        g[idx[ok]] = gr[ok]
        if ok.any():
            u[idx[ok]] = field.control(pts[ok])
    free = np.isfinite(V)
    if not free.any():
        raise InputError(f"bounds={b.tolist()} hold no point of the field's free space "
                         f"(its box is {np.round(np.asarray(field.bounds), 6).tolist()})")
    out: dict[str, Any] = {name: a for name, a in zip("xyz", axes)}
    out["axes"] = axes
    out.update(V=V.reshape(shape), grad_V=g.reshape(shape + (d,)),
               control=u.reshape(shape + (m,)), free=free.reshape(shape),
               resolution=res, origin=lo.copy())
    return out
