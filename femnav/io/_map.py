"""ROS map files (``map.yaml`` + PGM/PNG) as femnav worlds, places files, and the writer.

Reading follows ``nav2_map_server``'s ``map_io`` exactly:

- keys ``image``, ``resolution``, ``origin: [x, y, yaw]``, ``negate``,
  ``occupied_thresh``, ``free_thresh`` are required, ``mode`` ∈ {trinary, scale,
  raw} is optional (trinary); ``image`` is relative to the YAML's folder unless
  absolute;
- a pixel's shade is the mean of its R, G, B (and, in trinary mode, its alpha)
  over the full scale (an 8-bit PGM: /255; a 16-bit one: /maxval);
  ``occ = shade`` if ``negate`` else ``1 − shade``;
- trinary: ``occ > occupied_thresh`` → 100, ``occ < free_thresh`` → 0, else −1;
  scale: a pixel that is not opaque → −1, then the same thresholds, values between
  them ``rint((occ − free)/(occupied − free)·100)``; raw: ``round(shade·255)`` if in
  0…100, else −1 (``negate`` does not apply);
- the image's top row is the map's last row (row 0 is the origin row).

The world then reads that ``OccupancyGrid`` as Nav2's static layer does by default
(``trinary_costmap: true``, ``lethal_cost_threshold: 100``): 100 is an obstacle, −1
unknown, every other value free.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import FemnavError, InputError
from ..geometry import MapFrame, World, implicit_twin, occupancy_classes, occupancy_world

__all__ = ["MapFile", "MAX_MAP_CELLS", "read_map_yaml", "read_map_image", "read_map",
           "read_places", "load_map", "MAP_MODES"]

#: images with more cells are refused before their pixels are decoded
MAX_MAP_CELLS = 100_000_000
MAP_MODES = ("trinary", "scale", "raw")
_REQUIRED = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")


@dataclass(frozen=True)
class MapFile:
    """The checked contents of a map YAML.

    Attributes
    ----------
    yaml : Path
    image : Path
        Resolved against the YAML's folder.
    resolution : float
    origin : (float, float, float)
    negate : bool
    occupied_thresh, free_thresh : float
    mode : str
    """

    yaml: Path
    image: Path
    resolution: float
    origin: tuple
    negate: bool
    occupied_thresh: float
    free_thresh: float
    mode: str = "trinary"


def _load_text(path, what):
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise FemnavError(f"{what} {str(p)!r} does not exist") from None
    except OSError as exc:
        raise FemnavError(f"cannot read {what} {str(p)!r} ({exc.strerror or exc})") from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise FemnavError(f"{what} {str(p)!r} is not UTF-8 text (byte {exc.start}: "
                          f"{raw[exc.start:exc.start + 1]!r})") from None


def _parse_yaml(text, path, what):
    import yaml

    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise FemnavError(f"{what} {str(path)!r} is not valid YAML{where}: "
                          f"{getattr(exc, 'problem', None) or exc}") from None
    if not isinstance(doc, dict):
        raise FemnavError(f"{what} {str(path)!r} must be a YAML mapping of keys, got "
                          f"{type(doc).__name__}")
    return doc


def _number(doc, key, path, lo=None, hi=None, strict_lo=False):
    v = doc[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise FemnavError(f"{str(path)!r}: key {key!r} = {v!r} must be a finite number")
    bad = (lo is not None and (v <= lo if strict_lo else v < lo)) or (hi is not None and v > hi)
    if bad:
        rng = f"{'>' if strict_lo else '>='} {lo}" + (f" and <= {hi}" if hi is not None else "")
        raise FemnavError(f"{str(path)!r}: key {key!r} = {v!r} must be {rng}")
    return float(v)


def read_map_yaml(path: str | os.PathLike) -> MapFile:
    """Read and check a map YAML (see the module notes for the keys).

    Raises
    ------
    FemnavError
        Naming the file and the missing or bad key.
    """
    path = Path(path)
    doc = _parse_yaml(_load_text(path, "map file"), path, "map file")
    for key in _REQUIRED:
        if key not in doc:
            raise FemnavError(f"{str(path)!r}: key {key!r} is missing (a map YAML needs "
                              f"{', '.join(_REQUIRED)})")
    image = doc["image"]
    if not isinstance(image, str) or not image:
        raise FemnavError(f"{str(path)!r}: key 'image' = {image!r} must be a file name")
    img = Path(image) if os.path.isabs(image) else path.parent / image
    if not img.is_file():
        raise FemnavError(f"{str(path)!r}: key 'image' names {str(img)!r}, which does not exist")
    res = _number(doc, "resolution", path, 0.0, strict_lo=True)
    origin = doc["origin"]
    if not isinstance(origin, (list, tuple)) or len(origin) != 3 or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            for v in origin):
        raise FemnavError(f"{str(path)!r}: key 'origin' = {origin!r} must be [x, y, yaw], "
                          "three finite numbers")
    neg = doc["negate"]
    if not isinstance(neg, (bool, int)):
        raise FemnavError(f"{str(path)!r}: key 'negate' = {neg!r} must be 0, 1, true or false")
    occ = _number(doc, "occupied_thresh", path, 0.0, 1.0)
    free = _number(doc, "free_thresh", path, 0.0, 1.0)
    if not free < occ:
        raise FemnavError(f"{str(path)!r}: free_thresh = {free!r} must be smaller than "
                          f"occupied_thresh = {occ!r}")
    mode = doc.get("mode", "trinary")
    if mode not in MAP_MODES:
        raise FemnavError(f"{str(path)!r}: key 'mode' = {mode!r} is not one of {MAP_MODES}")
    return MapFile(path, img, res, tuple(float(v) for v in origin), bool(neg), occ, free, mode)


def _header_size(path):
    """``(width, height)`` from a PNG's IHDR or a PGM's header, None if neither."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(512)
    except OSError:
        return None
    if head[:8] == b"\x89PNG\r\n\x1a\n" and len(head) >= 24 and head[12:16] == b"IHDR":
        return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")
    if head[:2] in (b"P2", b"P5"):
        text = b"\n".join(line.split(b"#")[0] for line in head[2:].split(b"\n"))
        tokens = text.split()
        if len(tokens) >= 2 and tokens[0].isdigit() and tokens[1].isdigit():
            return int(tokens[0]), int(tokens[1])
    return None


def _pixels(meta: MapFile):
    """``shade (rows, cols)`` in [0, 1] of the image rows as stored (top first), and
    ``opaque (rows, cols) bool``, checked against the size budget before decoding."""
    from PIL import Image, UnidentifiedImageError

    src = str(meta.image)
    size = _header_size(meta.image)
    if size is not None and size[0] * size[1] > MAX_MAP_CELLS:
        w, h = size
        raise FemnavError(f"image {src!r} has {w} x {h} = {w * h} cells, more than the "
                          f"budget of {MAX_MAP_CELLS:.0e}; crop or downsample the map")
    try:
        with warnings.catch_warnings():  # the budget above stands for Pillow's bomb check
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            im = Image.open(meta.image)
    except Image.DecompressionBombError as exc:
        raise FemnavError(f"image {src!r} has more cells than the budget of "
                          f"{MAX_MAP_CELLS:.0e} ({exc})") from None
    except (UnidentifiedImageError, ValueError, SyntaxError, OSError) as exc:
        raise FemnavError(f"image {src!r} is not a readable PGM/PNG ({exc})") from None
    with im:
        w, h = im.size
        if w * h > MAX_MAP_CELLS:
            raise FemnavError(f"image {src!r} has {w} x {h} = {w * h} cells, more than the "
                              f"budget of {MAX_MAP_CELLS:.0e}; crop or downsample the map")
        if w < 1 or h < 1:
            raise FemnavError(f"image {src!r} has no pixels ({w} x {h})")
        try:
            mode = im.mode
            if mode == "P":
                im = im.convert("RGBA" if "transparency" in im.info else "RGB")
            elif mode in ("1", "CMYK", "YCbCr", "HSV", "LAB"):
                im = im.convert("RGB")
            elif mode == "PA":
                im = im.convert("RGBA")
            a = np.asarray(im)
        except (OSError, ValueError, SyntaxError, Image.DecompressionBombError) as exc:
            raise FemnavError(f"image {src!r} is damaged or truncated ({exc})") from None
    mode = im.mode
    if mode in ("L", "RGB", "RGBA", "LA", "RGBX"):
        full = 255.0
    elif mode.startswith("I"):
        full = 65535.0  # Pillow scales a PGM's maxval to 0…65535 (16 bit) or 0…255
    else:
        raise FemnavError(f"image {src!r} has pixel mode {mode!r}; use an 8- or 16-bit grey "
                          "PGM or a grey/RGB(A) PNG")
    a = a.astype(float)
    if a.ndim == 2:
        a = a[..., None]
    alpha = mode in ("LA", "RGBA")
    colour = a[..., :-1] if alpha else a
    if colour.shape[-1] == 1:
        colour = np.repeat(colour, 3, axis=-1)  # a grey pixel is R = G = B
    colour = colour[..., :3]
    opaque = a[..., -1] >= full if alpha else np.ones(a.shape[:2], bool)
    chans = [colour] + ([a[..., -1:]] if alpha and meta.mode == "trinary" else [])
    shade = np.concatenate(chans, axis=-1).mean(axis=-1) / full
    return shade, opaque


def read_map_image(meta: MapFile) -> np.ndarray:
    """The ``OccupancyGrid.data`` ``(rows, cols) int8`` that map_server publishes for
    ``meta`` (row 0 = the origin row: the image's bottom row)."""
    shade, opaque = _pixels(meta)
    occ = shade if meta.negate else 1.0 - shade
    out = np.full(shade.shape, -1, np.int8)
    if meta.mode == "raw":
        v = np.round(shade * 255.0)
        ok = (v >= 0) & (v <= 100)
        out[ok] = v[ok].astype(np.int8)
    else:
        o, f = meta.occupied_thresh, meta.free_thresh
        out[occ > o] = 100
        out[occ < f] = 0
        if meta.mode == "scale":
            mid = (occ >= f) & (occ <= o)
            out[mid] = np.rint((occ[mid] - f) / (o - f) * 100.0).astype(np.int8)
            out[~opaque] = -1
    return np.ascontiguousarray(out[::-1])


def read_map(path: str | os.PathLike) -> tuple[np.ndarray, MapFrame, MapFile]:
    """A map YAML's ``OccupancyGrid`` data ``(rows, cols) int8``, its :class:`MapFrame`
    and the checked YAML."""
    meta = read_map_yaml(path)
    data = read_map_image(meta)
    return data, MapFrame(meta.resolution, data.shape, meta.origin), meta


def read_places(places) -> dict:
    """Named places ``{name: (x, y, radius[, yaw])}`` from a YAML/TOML file or a mapping.

    A file holds ``name: {x: …, y: …, radius: …, yaw: …}`` (yaw optional, radians); a
    mapping may also give ``(x, y, radius[, yaw])`` tuples.
    """
    if isinstance(places, Mapping):
        doc, src = places, "places"
    else:
        p = Path(places)
        text = _load_text(p, "places file")
        if p.suffix.lower() == ".toml":
            try:
                import tomllib
            except ImportError:  # pragma: no cover - Python 3.10
                import tomli as tomllib
            try:
                doc = tomllib.loads(text)
            except tomllib.TOMLDecodeError as exc:
                raise FemnavError(f"places file {str(p)!r} is not valid TOML: {exc}") from None
        else:
            doc = _parse_yaml(text, p, "places file")
        src = repr(str(p))
    out = {}
    for name, spec in doc.items():
        if isinstance(spec, (tuple, list)) and len(spec) in (3, 4):  # already (x, y, r[, yaw])
            spec = dict(zip(("x", "y", "radius", "yaw"), spec))
        if not isinstance(spec, Mapping):
            raise FemnavError(f"{src}: place {name!r} must be a mapping {{x, y, radius[, yaw]}}, "
                              f"got {spec!r}")
        extra = set(spec) - {"x", "y", "radius", "yaw"}
        if extra:
            raise FemnavError(f"{src}: place {name!r} has unknown key {sorted(extra)[0]!r}; "
                              "accepted: x, y, radius, yaw")
        vals = []
        for key in ("x", "y", "radius", "yaw"):
            if key not in spec:
                if key == "yaw":
                    continue
                raise FemnavError(f"{src}: place {name!r} lacks key {key!r}")
            _number(spec, key, f"{src} place {name}", 0.0 if key == "radius" else None,
                    strict_lo=True)
            vals.append(float(spec[key]))
        out[str(name)] = tuple(vals)
    if not out:
        raise FemnavError(f"{src}: no place is defined")
    return out


def _goals(goals, places):
    table = read_places(places) if places is not None else {}
    if goals is None:
        if not table:
            raise InputError("load_map needs goals={'dock': (x, y, radius)} or a places file")
        return table
    if isinstance(goals, str):
        goals = [goals]
    if isinstance(goals, Mapping):
        return dict(goals)
    out = {}
    for name in goals:
        if name not in table:
            raise InputError(f"goal {name!r} is no place of the places file; known: "
                             f"{sorted(table) or 'none (give places=...)'}")
        out[name] = table[name]
    return out


def load_map(path: str | os.PathLike, *, goals=None, places=None, inflate: float = 0.0,
             unknown: str | float = "obstacle", route: str = "mesh"):
    """A ROS map (``map.yaml`` + its PGM/PNG) as a femnav world in the map's frame.

    Parameters
    ----------
    path : str or Path
        The map YAML (see the module notes for map_server's semantics).
    goals : dict of str to (x, y, radius), str or list of str, optional
        Goal regions; or names of places. Default: every place.
    places : str, Path or dict, optional
        A places file (YAML or TOML, ``name: {x, y, radius[, yaw]}``) or its mapping.
    inflate : float
        Robot radius: every obstacle grows by it (metres).
    unknown : "obstacle", "free" or float
        As in :meth:`femnav.World.from_occupancy`.
    route : {"mesh", "grid"}
        ``"mesh"``: a :class:`~femnav.World` (body-fitted meshes); ``"grid"``: an
        :class:`~femnav.ImplicitWorld` on the map's cells whose parts are the signed
        distances to the same outlines (solve with ``h = resolution``; yaw 0 only).

    Returns
    -------
    World or ImplicitWorld
        With ``frame`` the map's :class:`~femnav.MapFrame`.

    Raises
    ------
    FemnavError
        Naming the key, the file or the cell.
    """
    if route not in ("mesh", "grid"):
        raise InputError(f"route={route!r} must be 'mesh' or 'grid'")
    data, frame, _ = read_map(path)
    classes = occupancy_classes(data, occupied=1.0, free=0.99)
    world = occupancy_world(World, classes, frame, unknown=unknown, inflate=inflate,
                            goals=_goals(goals, places))
    return world if route == "mesh" else implicit_twin(world, frame.resolution / 4)
