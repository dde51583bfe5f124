"""Exports for robot stacks: V, ∇V and u* sampled on a grid; a ROS-style costmap.

``grid_of(field, resolution)`` samples a 2D or 3D field on the cell centres of a
regular grid (NaN outside the free space); ``write_grid`` stores that as
``.npz``; ``write_costmap`` writes the PGM + YAML pair that ROS map servers read
(``mode: raw``): V scaled linearly onto the costmap range 0–253 over
``[min V, v_max]`` in the free space and the goals, everything else (obstacles,
outside the domain) lethal (254).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._validate import positive_number
from ..errors import FemnavError
from ._files import atomic_path, check_output_path

__all__ = ["grid_of", "write_grid", "write_costmap", "LETHAL", "MAX_GRID_POINTS"]

LETHAL = 254  # costmap_2d's lethal obstacle value; 0–253 are graded costs
MAX_GRID_POINTS = 50_000_000


def grid_of(field, resolution: float, bounds=None) -> dict:
    """Sample ``field`` at the cell centres of a regular grid.

    Parameters
    ----------
    field : NavigationField
    resolution : float
        Cell size (the same along every axis).
    bounds : (d, 2) float, optional
        ``[(lo, hi), ...]`` per axis; default the mesh's bounding box.

    Returns
    -------
    dict
        ``x``, ``y`` (and ``z``): ``(n_axis,)`` cell-centre coordinates; ``V``:
        ``(ny, nx)`` (or ``(nz, ny, nx)``); ``grad_V`` and ``control``: the same
        with a trailing axis of length d; ``free``: bool, True in the free space
        and inside goals (where V is the goal's cost and u* = 0); NaN elsewhere
        (obstacles, outside the domain). Arrays are indexed ``[iy, ix]`` (row = y),
        as images are.
    """
    res = positive_number("resolution", resolution)
    d = field.dim
    if bounds is None:
        lo, hi = field.mesh.p.min(axis=1), field.mesh.p.max(axis=1)
    else:
        b = np.asarray(bounds, dtype=float)
        if b.shape != (d, 2) or not np.all(np.isfinite(b)) or np.any(b[:, 1] <= b[:, 0]):
            raise FemnavError(f"bounds={bounds!r} must be {d} pairs (lo, hi) with lo < hi")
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
    u = np.full(pts.shape, np.nan)
    if free.any():
        c = field.control(pts[free])
        u = np.full((len(pts), c.shape[1]), np.nan)
        u[free] = c
    out = {name: a for name, a in zip("xyz", axes)}
    out.update(V=V.reshape(shape), grad_V=g.reshape(shape + (d,)),
               control=u.reshape(shape + (u.shape[1],)), free=free.reshape(shape),
               resolution=res, origin=lo.copy())
    return out


def write_grid(field, path, resolution: float, bounds=None) -> Path:
    """:func:`grid_of` written to ``path`` (``.npz``), atomically; returns the path."""
    path = check_output_path(path, (".npz",), "grid file")
    grid = grid_of(field, resolution, bounds)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **{k: np.asarray(v) for k, v in grid.items()})
    return path


def write_costmap(field, yaml_path, resolution: float, *, v_max: float | None = None,
                  bounds=None) -> tuple[Path, Path]:
    """Write a 2D field as a costmap: ``NAME.pgm`` (8-bit, P5) and ``NAME.yaml`` beside it.

    Parameters
    ----------
    field : NavigationField
        A 2D field.
    yaml_path : str or Path
        Ends in ``.yaml``; the image gets the same name with ``.pgm``.
    resolution : float
        Metres (world units) per pixel.
    v_max : float, optional
        V mapped to cost 253 (larger V saturates); default the largest V of the field.

    Returns
    -------
    (yaml_path, pgm_path)

    Notes
    -----
    The YAML follows the ROS ``map_server`` format (``image``, ``resolution``,
    ``origin`` of the lower-left pixel, ``negate``, thresholds, ``mode: raw``), so
    the pixel values reach the map unchanged: cost = round(253 (V − V_min) /
    (v_max − V_min)) in free space, 254 elsewhere. Row 0 of the image is the top
    (largest y).
    """
    if field.dim != 2:
        raise FemnavError("a costmap is a 2D image; this field is "
                          f"{field.dim}D (use write_grid for a 3D grid)")
    yaml_path = check_output_path(yaml_path, (".yaml", ".yml"), "costmap")
    pgm_path = yaml_path.with_suffix(".pgm")
    grid = grid_of(field, resolution, bounds)
    V, free = grid["V"], grid["free"]
    vmin = float(np.nanmin(V)) if free.any() else 0.0
    top = float(np.nanmax(field.V)) if v_max is None else positive_number("v_max", v_max)
    span = max(top - vmin, 1e-300)
    cost = np.full(V.shape, LETHAL, dtype=np.uint8)
    cost[free] = np.clip(np.rint(253 * (V[free] - vmin) / span), 0, 253).astype(np.uint8)
    img = cost[::-1]  # row 0 = top
    header = f"P5\n{img.shape[1]} {img.shape[0]}\n255\n".encode("ascii")
    with atomic_path(pgm_path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(header + img.tobytes())
    ox, oy = grid["origin"]
    text = (f"image: {pgm_path.name}\nresolution: {grid['resolution']:.9g}\n"
            f"origin: [{ox:.9g}, {oy:.9g}, 0.0]\nnegate: 0\noccupied_thresh: 0.65\n"
            f"free_thresh: 0.196\nmode: raw\n"
            f"# femnav: cost = round(253 (V - {vmin:.9g}) / {span:.9g}) in free space, "
            f"{LETHAL} elsewhere\n")
    with atomic_path(yaml_path) as tmp:
        Path(tmp).write_text(text, encoding="utf-8")
    return yaml_path, pgm_path
