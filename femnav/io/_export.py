"""Exports for robot stacks: V, ∇V and u* sampled on a grid; costmaps ROS reads as meant.

``grid_of(field, resolution)`` samples a 2D or 3D field on the cell centres of a
regular grid (NaN outside the free space); ``write_grid`` stores that as
``.npz``. ``value_costmap`` grades V onto the cells of a :class:`~femnav.MapFrame`
in occupancy semantics, and ``write_costmap`` writes it as the PGM + YAML pair
that map servers read:

* ``mode="raw"`` (the costmap): free cells ``round(99 (V − v_min) / (v_max −
  v_min))`` clipped to 0–99, obstacles and cells outside the domain 100, cells
  that are free but where the field has no value 255 (unknown). Nav2's
  ``map_io`` keeps raw pixels 0–100 as they are and makes every other value
  unknown (−1); its static layer with ``trinary_costmap: false`` and
  ``lethal_cost_threshold: 100`` then gives cost ``floor(2.54 c)``: 0–251 for
  the free cells (strictly increasing in c, below costmap_2d's "inscribed" 253)
  and 254 (lethal) for the obstacles. ``tests/test_nav2_decoding.py`` checks this
  against the decoding rules of the Nav2 and ROS 1 sources.
* ``mode="trinary"``: the free space alone, as a ROS 1 ``map_server`` map
  (free 254, occupied 0, unknown 205 with thresholds 0.196 / 0.65).

The V mapping and its range go into the YAML as a comment line
``# femnav: {...}`` (JSON) that :func:`read_costmap_scale` reads back.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validate import positive_number
from ..errors import FemnavError, InputError
from ..field import MAX_GRID_POINTS, sample_grid
from ..geometry import MapFrame
from ._files import atomic_path, check_output_path

__all__ = ["grid_of", "write_grid", "write_costmap", "value_costmap", "costmap_frame",
           "decode_costmap", "read_costmap_scale", "LETHAL", "UNKNOWN", "FREE_LEVELS",
           "COSTMAP_MODES", "MAX_GRID_POINTS"]

#: the grid sampling of :meth:`Field.to_grid` under its former name
grid_of = sample_grid

FREE_LEVELS = 99  # free cells are graded onto 0..FREE_LEVELS
LETHAL = 100  # occupancy value of an obstacle (costmap_2d: >= lethal_cost_threshold is lethal)
UNKNOWN = 255  # pixel / unsigned cell value of "no information" (int8 -1)
COSTMAP_MODES = ("raw", "trinary")
#: ROS 1 map_server / map_saver's trinary pixels and thresholds
_TRINARY_FREE, _TRINARY_OCCUPIED, _TRINARY_UNKNOWN = 254, 0, 205
_FREE_THRESH, _OCCUPIED_THRESH = 0.196, 0.65
_MAX_CELLS = 50_000_000


def write_grid(field, path, resolution: float, bounds=None) -> Path:
    """:func:`grid_of` written to ``path`` (``.npz``), atomically; returns the path."""
    path = check_output_path(path, (".npz",), "grid file")
    grid = grid_of(field, resolution, bounds)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **{k: np.asarray(v) for k, v in grid.items() if k != "axes"},
                                **{f"axis_{k}": a for k, a in enumerate(grid["axes"])})
    return path


def costmap_frame(field, resolution: float | None = None, bounds=None,
                  frame: MapFrame | None = None) -> MapFrame:
    """The cells a costmap of ``field`` covers.

    ``frame`` if given; else a grid of ``resolution`` over ``bounds`` (default the
    field's bounds) from their lower-left corner; else, when the field's world was
    built from a map (it has a ``frame``), exactly that map's cells, so that the
    costmap overlays the input map cell for cell.

    Raises
    ------
    InputError
        No way to place the cells; bad ``frame``, ``resolution`` or ``bounds``.
    """
    if frame is not None:
        if not isinstance(frame, MapFrame):
            raise InputError(f"frame must be a femnav.MapFrame, got {type(frame).__name__}")
        return frame
    if resolution is None:
        world_frame = getattr(getattr(getattr(field, "problem", None), "world", None), "frame", None)
        if isinstance(world_frame, MapFrame):
            return world_frame
        raise InputError("give a costmap resolution (cell size) or a frame=MapFrame(...): "
                         "this field's world has no map frame of its own")
    res = positive_number("resolution", resolution, InputError)
    b = np.asarray(field.bounds if bounds is None else bounds, dtype=float)
    if b.shape != (2, 2) or not np.all(np.isfinite(b)) or np.any(b[:, 1] <= b[:, 0]):
        raise InputError(f"bounds={bounds!r} must be 2 pairs (lo, hi) with lo < hi")
    cols, rows = (int(max(1, math.ceil((hi - lo) / res - 1e-9))) for lo, hi in b)
    return MapFrame(res, (rows, cols), (float(b[0, 0]), float(b[1, 0]), 0.0))


def value_costmap(field, frame: MapFrame, v_max: float | None = None
                  ) -> tuple[NDArray[np.uint8], dict[str, Any]]:
    """V graded onto the cells of ``frame`` in occupancy semantics.

    Parameters
    ----------
    field : NavigationField
        A 2D field.
    frame : MapFrame
        The cells, sampled at their centres.
    v_max : float, optional
        V given the top free level 99 (larger V saturates); default the largest V
        on the cells.

    Returns
    -------
    codes : (rows, cols) uint8
        Row 0 = the frame's origin row (``OccupancyGrid.data`` order): 0–99 free
        (monotone in V), :data:`LETHAL` (100) obstacles and outside the domain,
        :data:`UNKNOWN` (255) free cells where the field has no value.
    scale : dict
        ``v_min``, ``v_max``, ``levels`` (99), ``obstacle``, ``unknown`` and the
        ``formula``; :func:`decode_costmap` inverts it.
    """
    if field.dim != 2:
        raise FemnavError("a costmap is a 2D image; this field is "
                          f"{field.dim}D (use write_grid for a 3D grid)")
    rows, cols = frame.shape
    if rows * cols > _MAX_CELLS:
        raise InputError(f"frame of {rows} x {cols} cells: more than {_MAX_CELLS} cells; "
                         "use a coarser resolution")
    pts = frame.cell_centres().reshape(-1, 2)
    V = np.asarray(field.value(pts), dtype=float)
    free = np.isfinite(V)
    vmin = float(V[free].min()) if free.any() else 0.0
    if v_max is None:
        top = float(V[free].max()) if free.any() else 1.0
    else:
        top = positive_number("v_max", v_max, InputError)
        if not top > vmin:
            raise InputError(f"v_max={v_max!r} must be above the smallest V on the map "
                             f"({vmin:.6g})")
    span = max(top - vmin, 1e-300)
    codes = np.full(V.shape, LETHAL, dtype=np.uint8)
    codes[free] = np.clip(np.rint(FREE_LEVELS * (V[free] - vmin) / span), 0,
                          FREE_LEVELS).astype(np.uint8)
    off = np.flatnonzero(~free)
    world = getattr(getattr(field, "problem", None), "world", None)
    if off.size and world is not None and hasattr(world, "part_at"):
        codes[off[world.part_at(pts[off]) == -1]] = UNKNOWN  # free, but no value there
    scale = {"v_min": vmin, "v_max": vmin + span, "levels": FREE_LEVELS, "obstacle": LETHAL,
             "unknown": UNKNOWN,
             "formula": "cell = round(99 * (V - v_min) / (v_max - v_min)), clipped to 0..99"}
    return codes.reshape(rows, cols), scale


def decode_costmap(codes, scale: dict[str, Any]) -> NDArray[np.float64]:
    """V at the cells of a value costmap: the centre of each level's V interval
    (within ``(v_max − v_min) / 198`` of the V encoded), NaN for obstacles and unknown.

    ``codes`` : array of cell values, as uint8 (0–255) or as ``OccupancyGrid.data``
    int8 (−1 unknown); ``scale`` : the dict :func:`value_costmap` returned or
    :func:`read_costmap_scale` read.
    """
    c = np.asarray(codes).astype(np.int64) % 256
    lv = int(scale.get("levels", FREE_LEVELS))
    v0, v1 = float(scale["v_min"]), float(scale["v_max"])
    out = v0 + c * (v1 - v0) / lv
    return np.where(c <= lv, out, np.nan)


def read_costmap_scale(yaml_path) -> dict[str, Any]:
    """The V mapping stored in a costmap YAML by :func:`write_costmap` (its ``# femnav:`` line)."""
    for line in Path(yaml_path).read_text(encoding="utf-8").splitlines():
        if line.startswith("# femnav: {"):
            return json.loads(line[len("# femnav: "):])
    raise InputError(f"{yaml_path}: no '# femnav: {{...}}' line (not a femnav value costmap)")


def write_costmap(field, yaml_path, resolution: float | None = None, *,
                  frame: MapFrame | None = None, mode: str = "raw", v_max: float | None = None,
                  bounds=None) -> tuple[Path, Path]:
    """Write a 2D field as a map-server map: ``NAME.pgm`` (8-bit, P5) and ``NAME.yaml`` beside it.

    Parameters
    ----------
    field : NavigationField
        A 2D field.
    yaml_path : str or Path
        Ends in ``.yaml``; the image gets the same name with ``.pgm``.
    resolution : float, optional
        Metres (world units) per cell, over ``bounds`` (default the field's).
    frame : MapFrame, optional
        The cells instead (origin, resolution, yaw and shape). Default, when no
        resolution is given and the world was built from a map: that map's frame.
    mode : {"raw", "trinary"}
        ``"raw"``: the value costmap of :func:`value_costmap` (for Nav2 with
        ``trinary_costmap: false``, ``lethal_cost_threshold: 100``);
        ``"trinary"``: the free space alone (free 254, occupied 0, unknown 205).
    v_max : float, optional
        V given the top free level 99 (raw mode).

    Returns
    -------
    (yaml_path, pgm_path)

    Notes
    -----
    The YAML has the keys map servers read (``image``, ``mode``, ``resolution``,
    ``origin`` = ``[x, y, yaw]`` of the frame, ``negate: 0``, ``occupied_thresh``,
    ``free_thresh``) and the V mapping as a ``# femnav: {...}`` comment. The
    image's top row is the frame's last row (map servers flip it back).
    costmap_2d places a map by its origin position only: a frame with a yaw is
    written as given, for map_server and RViz, but Nav2's costmaps ignore the yaw.
    """
    if mode not in COSTMAP_MODES:
        raise InputError(f"mode={mode!r} must be one of {COSTMAP_MODES}")
    yaml_path = check_output_path(yaml_path, (".yaml", ".yml"), "costmap")
    pgm_path = yaml_path.with_suffix(".pgm")
    if field.dim != 2:
        raise FemnavError("a costmap is a 2D image; this field is "
                          f"{field.dim}D (use write_grid for a 3D grid)")
    fr = costmap_frame(field, resolution, bounds, frame)
    codes, scale = value_costmap(field, fr, v_max)
    if mode == "trinary":
        pix = np.full(codes.shape, _TRINARY_UNKNOWN, dtype=np.uint8)
        pix[codes <= FREE_LEVELS] = _TRINARY_FREE
        pix[codes == LETHAL] = _TRINARY_OCCUPIED
        note = {"mode": "trinary", "free": _TRINARY_FREE, "occupied": _TRINARY_OCCUPIED,
                "unknown": _TRINARY_UNKNOWN}
    else:
        pix = codes
        note = dict(scale, mode="raw")
    img = pix[::-1]  # image row 0 = the map's last row
    header = f"P5\n{img.shape[1]} {img.shape[0]}\n255\n".encode("ascii")
    ox, oy, yaw = fr.origin
    text = (f"image: {pgm_path.name}\nmode: {mode}\nresolution: {fr.resolution:.12g}\n"
            f"origin: [{ox:.12g}, {oy:.12g}, {yaw:.12g}]\nnegate: 0\n"
            f"occupied_thresh: {_OCCUPIED_THRESH}\nfree_thresh: {_FREE_THRESH}\n")
    if mode == "raw":
        text += ("# femnav value costmap: free cells 0-99 graded in V, 100 obstacle, 255 unknown.\n"
                 "# Nav2: static layer with trinary_costmap: false, lethal_cost_threshold: 100\n")
    text += f"# femnav: {json.dumps(note)}\n"
    with atomic_path(pgm_path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(header + img.tobytes())
    with atomic_path(yaml_path) as tmp:
        Path(tmp).write_text(text, encoding="utf-8")
    return yaml_path, pgm_path
