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
from ..field import MAX_GRID_POINTS, sample_grid
from ._files import atomic_path, check_output_path

__all__ = ["grid_of", "write_grid", "write_costmap", "LETHAL", "MAX_GRID_POINTS"]

#: the grid sampling of :meth:`Field.to_grid` under its former name
grid_of = sample_grid

LETHAL = 254  # costmap_2d's lethal obstacle value; 0–253 are graded costs


def write_grid(field, path, resolution: float, bounds=None) -> Path:
    """:func:`grid_of` written to ``path`` (``.npz``), atomically; returns the path."""
    path = check_output_path(path, (".npz",), "grid file")
    grid = grid_of(field, resolution, bounds)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **{k: np.asarray(v) for k, v in grid.items() if k != "axes"},
                                **{f"axis_{k}": a for k, a in enumerate(grid["axes"])})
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
