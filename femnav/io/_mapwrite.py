"""Rasterising a 2D world into a ROS map (``map.yaml`` + PGM/PNG), as map_saver writes one."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..geometry import MapFrame
from ._files import atomic_path
from ._map import MAP_MODES

__all__ = ["write_map"]

_PIXELS = {"trinary": (254, 0, 205), "scale": (255, 0, None), "raw": (0, 100, 255)}


def write_map(world, path: str | os.PathLike, resolution: float, *, origin=None, shape=None,
              mode: str = "trinary", negate: bool = False, image: str = "pgm",
              occupied_thresh: float = 0.65, free_thresh: float = 0.196) -> MapFrame:
    """Rasterise a 2D world into ``path`` (a map YAML) and its image beside it.

    A cell is occupied when its centre lies in an obstacle or outside the domain,
    unknown in a part named ``"unknown"``, free otherwise (goals included); pixels as
    map_saver writes them (trinary 254 / 0 / 205; scale grey ``(100 − v)/100``,
    unknown transparent; raw the value, unknown 255), inverted for ``negate``
    except in raw mode.

    Parameters
    ----------
    world : World
    path : str or Path
        Ends in ``.yaml``.
    resolution : float
    origin : (x, y, yaw), optional
        Default: the domain's lower-left corner, yaw 0.
    shape : (rows, cols), optional
        Default: enough cells to cover the domain.
    mode, negate, occupied_thresh, free_thresh
        Written into the YAML.
    image : {"pgm", "png"}

    Returns
    -------
    MapFrame
    """
    from PIL import Image

    if mode not in MAP_MODES:
        raise InputError(f"mode={mode!r} must be one of {MAP_MODES}")
    if image not in ("pgm", "png"):
        raise InputError(f"image={image!r} must be 'pgm' or 'png'")
    if mode == "scale" and image != "png":
        raise InputError("mode='scale' writes unknown cells as transparent pixels: use "
                         "image='png'")
    b = world.domain.bounds()
    origin = (b[0], b[1], 0.0) if origin is None else tuple(float(v) for v in origin)
    if shape is None:
        probe = MapFrame(resolution, (1, 1), origin)
        loc = probe.to_local([[b[0], b[1]], [b[2], b[1]], [b[2], b[3]], [b[0], b[3]]])
        hi = loc.max(axis=0) / float(resolution)
        shape = (max(1, int(math.ceil(hi[1] - 1e-9))), max(1, int(math.ceil(hi[0] - 1e-9))))
    frame = MapFrame(resolution, shape, origin)
    part = world.part_at(frame.cell_centres().reshape(-1, 2)).reshape(frame.shape)
    names = world.part_names
    cls = np.array([world.part_class(n) for n in names] + ["free"])
    kind = cls[part]  # part −1 → "free"
    is_unknown = part == (names.index("unknown") if "unknown" in names else -2)
    occupied = ((kind == "obstacle") | (kind == "wall")) & ~is_unknown
    free_px, occ_px, unk_px = _PIXELS[mode]
    if mode == "raw":
        px = np.where(occupied, occ_px, free_px).astype(np.uint8)
        px[is_unknown] = unk_px
    else:
        px = np.where(occupied, occ_px, free_px).astype(np.uint8)
        if mode == "trinary":
            px[is_unknown] = unk_px
        if negate:
            px = 255 - px
    px = px[::-1]  # the image's top row is the map's last row
    path = Path(path)
    img_path = path.with_suffix("." + image)
    if mode == "scale":
        alpha = np.where(is_unknown[::-1], 0, 255).astype(np.uint8)
        pil = Image.fromarray(np.stack([px, alpha], axis=-1), "LA")
    else:
        pil = Image.fromarray(px, "L")
    text = (f"image: {img_path.name}\nmode: {mode}\nresolution: {float(resolution)!r}\n"
            f"origin: [{origin[0]!r}, {origin[1]!r}, {origin[2]!r}]\nnegate: {int(bool(negate))}\n"
            f"occupied_thresh: {float(occupied_thresh)!r}\nfree_thresh: {float(free_thresh)!r}\n")
    with atomic_path(img_path) as tmp:
        pil.save(tmp, format="PPM" if image == "pgm" else "PNG")
    with atomic_path(path) as tmp:
        Path(tmp).write_text(text, encoding="utf-8")
    return frame
