"""The costmaps femnav writes, read the way ROS reads them.

The decoders below re-implement, from their sources, how a map-server YAML + image
becomes a ``nav_msgs/OccupancyGrid`` and how Nav2's static layer turns that into
costs:

* Nav2 ``nav2_map_server/src/map_io.cpp``, ``loadMapFromFile``:
  - Humble (branch ``humble``, 3c3db59): per pixel ``shade`` = mean of the RGB
    quanta scaled to [0, 1] (l. 244), ``occ = negate ? shade : 1 − shade``
    (l. 249); *trinary* (l. 253–261) ``occ > occupied_thresh`` → 100, ``occ <
    free_thresh`` → 0, else −1; *scale* (l. 262–274) alpha not opaque → −1,
    then the same thresholds, between them ``rint((occ − free) / (occupied −
    free) · 100)``; *raw* (l. 275–283) ``round(shade · 255)`` kept if in 0–100,
    else −1; the image's row y goes to map row ``height − y − 1`` (l. 289).
  - Jazzy and Kilted (branch ``kilted``, 71a1d84), rewritten with Eigen: gray /
    255 as float, ``1 −`` that unless ``negate`` (l. 256–264); occupied where ``≥
    occupied_thresh`` (l. 267–268), free where ``≤ free_thresh`` (l. 270–271),
    else −1 (l. 274–278); *scale* rounds the in-between values to 0–100 (l.
    281–297); any alpha < 255 → −1 in trinary and scale (l. 300–312); *raw*
    (l. 314–322) the gray byte cast to ``int8``, anything outside [0, 100] → −1;
    rows flipped (l. 329–332).
* ROS 1 ``map_server/src/image_loader.cpp`` (noetic-devel, 9ad6441): *trinary*
  ``occ = (255 − mean) / 255``, ``occ > occ_th`` → 100, ``occ < free_th`` → 0,
  else −1 (l. 142–152); *raw*: the mean as the cell value (l. 133–137).
* Nav2 ``nav2_costmap_2d/plugins/static_layer.cpp`` ``interpretValue`` (kilted,
  l. 265–280; the same at l. 263 on humble), applied to the cell as ``unsigned
  char`` (l. 235–236): ``value == unknown_cost_value`` (255) → NO_INFORMATION
  (255) if ``track_unknown_space`` else FREE (0); ``value ≥ lethal_threshold`` →
  LETHAL (254); ``trinary_costmap`` → FREE; else ``value / lethal_threshold ·
  254`` truncated to ``unsigned char``. ``lethal_threshold`` is
  ``lethal_cost_threshold`` clamped to [0, 100] (l. 167); defaults
  ``lethal_cost_threshold`` 100, ``trinary_costmap`` true, ``unknown_cost_value``
  255, ``track_unknown_space`` false (``src/costmap_2d_ros.cpp`` l. 110, 121,
  124, 125); costs: 253 INSCRIBED (a collision to the planners), 254 LETHAL, 255
  NO_INFORMATION (``include/nav2_costmap_2d/cost_values.hpp`` l. 70–74).

The image is read with Pillow and the YAML line by line here, not with femnav.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from PIL import Image

import femnav as fn
from femnav.io import read_costmap_scale, write_costmap

WORLD = fn.World(fn.box((0, 0), (6, 4)), obstacles={"pillar": fn.disc((3, 2), 0.8)},
                 goals={"dock": fn.disc((5.2, 3.2), 0.4)})
INSCRIBED, LETHAL_COST, NO_INFORMATION = 253, 254, 255


@pytest.fixture(scope="module")
def field():
    problem = fn.NavigationProblem(WORLD, sigma=1.0, lam=1.0,
                                   costs={"dock": 0.0, "pillar": 20.0, "wall": 20.0})
    return fn.solve(problem, h=0.25)


# -- the decoders ---------------------------------------------------------------------------
def _load(yaml_path):
    """The YAML keys map_io reads (flat ``key: value`` lines) and the image as (H, W[, C])."""
    meta = {}
    for line in yaml_path.read_text().splitlines():
        if ":" in line and not line.lstrip().startswith("#"):
            k, v = line.split(":", 1)
            meta[k.strip()] = v.strip()
    meta["origin"] = json.loads(meta["origin"])
    img = np.asarray(Image.open(yaml_path.parent / meta["image"]))
    return meta, img


def _channels(img):
    """Gray (H, W) as float 0–255 (the mean of the colour channels) and alpha (or None)."""
    if img.ndim == 2:
        return img.astype(float), None
    colour = img[..., :3] if img.shape[2] >= 3 else img[..., :1]
    alpha = img[..., -1] if img.shape[2] in (2, 4) else None
    return colour.astype(float).mean(axis=2), alpha


def map_io_humble(meta, img):
    """Nav2 Humble ``loadMapFromFile``: OccupancyGrid.data as (rows, cols) int, row 0 = origin row."""
    gray, alpha = _channels(img)
    mode, neg = meta.get("mode", "trinary"), int(meta["negate"])
    occ_t, free_t = float(meta["occupied_thresh"]), float(meta["free_thresh"])
    if mode == "trinary" and alpha is not None:
        gray = (gray * 3 + alpha.astype(float)) / 4  # MaxRGB - alphaQuantum averaged in (l. 232-238)
    shade = gray / 255.0
    occ = shade if neg else 1.0 - shade
    out = np.full(gray.shape, -1, dtype=int)
    if mode == "raw":
        p = np.round(shade * 255)
        keep = (p >= 0) & (p <= 100)
        out[keep] = p[keep]
    else:
        out[occ > occ_t] = 100
        out[occ < free_t] = 0
        if mode == "scale":
            mid = ~(occ > occ_t) & ~(occ < free_t)
            out[mid] = np.rint((occ[mid] - free_t) / (occ_t - free_t) * 100.0)
            if alpha is not None:
                out[alpha != 255] = -1
    return out[::-1]


def map_io_kilted(meta, img):
    """Nav2 Jazzy / Kilted ``loadMapFromFile`` (float32 arithmetic as Eigen does it)."""
    gray, alpha = _channels(img)
    gray = np.rint(gray)  # Magick's grayscale conversion gives bytes
    mode, neg = meta.get("mode", "trinary"), int(meta["negate"])
    occ_t, free_t = np.float32(meta["occupied_thresh"]), np.float32(meta["free_thresh"])
    if mode == "raw":
        v = gray.astype(np.uint8).astype(np.int8).astype(int)
        out = np.where((v < 0) | (v > 100), -1, v)
        return out[::-1]
    n = gray.astype(np.float32) / np.float32(255.0)
    if not neg:
        n = np.float32(1.0) - n
    out = np.full(gray.shape, -1, dtype=int)
    out[n >= occ_t] = 100
    out[n <= free_t] = 0
    if mode == "scale":
        mid = (n > free_t) & (n < occ_t)
        scaled = (n - free_t) / (occ_t - free_t) * np.float32(100.0)
        out[mid] = np.sign(scaled[mid]) * np.floor(np.abs(scaled[mid]) + 0.5)  # Eigen round()
    if alpha is not None:
        out[alpha < 255] = -1
    return out[::-1]


def map_server_ros1(meta, img):
    """ROS 1 map_server ``loadMapFromFile`` (trinary and raw)."""
    gray, _ = _channels(img)
    if int(meta["negate"]):
        gray = 255 - gray
    mode = meta.get("mode", "trinary")
    if mode == "raw":
        return gray.astype(np.uint8).astype(np.int8).astype(int)[::-1]
    assert mode == "trinary", mode
    occ = (255 - gray) / 255.0
    out = np.full(gray.shape, -1, dtype=int)
    out[occ > float(meta["occupied_thresh"])] = 100
    out[(occ < float(meta["free_thresh"])) & ~(occ > float(meta["occupied_thresh"]))] = 0
    return out[::-1]


DECODERS = {"nav2-humble": map_io_humble, "nav2-kilted": map_io_kilted, "ros1": map_server_ros1}


def interpret_value(data, *, lethal_cost_threshold=100, trinary_costmap=True,
                    track_unknown_space=False, unknown_cost_value=255):
    """costmap_2d StaticLayer::interpretValue on OccupancyGrid cells (int8, read as unsigned)."""
    value = np.asarray(data).astype(np.int64) % 256
    lethal = max(min(lethal_cost_threshold, 100), 0)
    cost = np.floor(value / lethal * LETHAL_COST).astype(np.int64) if lethal else \
        np.full(value.shape, LETHAL_COST)
    if trinary_costmap:
        cost[:] = 0
    cost[value >= lethal] = LETHAL_COST
    cost[value == unknown_cost_value] = NO_INFORMATION if track_unknown_space else 0
    return cost


# -- the checks -----------------------------------------------------------------------------
def _cells(field, meta, shape):
    """V and the world's part at the centre of every map cell, placed as OccupancyGrid.info
    places them (origin corner, resolution, yaw; row 0 = origin row)."""
    rows, cols = shape
    res = float(meta["resolution"])
    ox, oy, yaw = meta["origin"]
    jj, ii = np.meshgrid(np.arange(cols) + 0.5, np.arange(rows) + 0.5)
    lx, ly = jj.ravel() * res, ii.ravel() * res
    c, s = math.cos(yaw), math.sin(yaw)
    pts = np.c_[ox + c * lx - s * ly, oy + s * lx + c * ly]
    return field.value(pts).reshape(shape), WORLD.part_at(pts).reshape(shape)


def nav2_reads_as_meant(V, part, cost):
    """The failures of a value costmap read by Nav2 (empty: as meant): every free cell's cost
    monotone in V and neither unknown nor a collision (≥ 253); every obstacle lethal."""
    free = np.isfinite(V)
    obstacle = (part >= 1) & ~free
    bad = []
    order = np.argsort(V[free], kind="stable")
    c = cost[free][order]
    if np.any(np.diff(c) < 0):
        bad.append(f"cost not monotone in V ({np.sum(np.diff(c) < 0)} descents)")
    if np.any(c == NO_INFORMATION):
        bad.append(f"{np.sum(c == NO_INFORMATION)} free cells unknown")
    if np.any((c >= INSCRIBED) & (c != NO_INFORMATION)):
        bad.append(f"{np.sum((c >= INSCRIBED) & (c != NO_INFORMATION))} free cells lethal/inscribed")
    if np.any(cost[obstacle] != LETHAL_COST):
        bad.append(f"{np.sum(cost[obstacle] != LETHAL_COST)} of {obstacle.sum()} obstacle cells "
                   "not lethal")
    if c.size and c.max() - c.min() < 200:
        bad.append(f"free costs span only {c.min()}..{c.max()} (V is flattened)")
    return bad


NAV2 = {"trinary_costmap": False, "lethal_cost_threshold": 100}


@pytest.mark.parametrize("decoder", ["nav2-humble", "nav2-kilted", "ros1"])
def test_raw_costmap_reads_as_meant(field, tmp_path, decoder):
    y, _ = write_costmap(field, tmp_path / "v.yaml", 0.1)
    meta, img = _load(y)
    assert meta["mode"] == "raw" and img.dtype == np.uint8 and img.ndim == 2
    data = DECODERS[decoder](meta, img)
    V, part = _cells(field, meta, data.shape)
    assert (part >= 1).sum() > 100 and np.isfinite(V).sum() > 1000
    for unknown in (False, True):
        cost = interpret_value(data, track_unknown_space=unknown, **NAV2)
        assert nav2_reads_as_meant(V, part, cost) == []
    # the mapping stored in the YAML gives V back to within half a level
    sc = read_costmap_scale(y)
    free = np.isfinite(V)
    back = sc["v_min"] + data[free] * (sc["v_max"] - sc["v_min"]) / 99
    assert np.max(np.abs(back - V[free])) <= 0.5 * (sc["v_max"] - sc["v_min"]) / 99 * (1 + 1e-9)
    # Nav2's default trinary_costmap: true flattens V to free (why the parameter is needed)
    flat = interpret_value(data, lethal_cost_threshold=100)
    assert set(np.unique(flat[free])) == {0}
    # and the same file read as mode: scale is wrong (why the mode is raw)
    scaled = DECODERS["nav2-kilted"](dict(meta, mode="scale"), img)
    assert nav2_reads_as_meant(V, part, interpret_value(scaled, **NAV2)) != []


def _old_encoding(field, res):
    """The former export: pixels 0–253 graded in V, 254 elsewhere, mode raw."""
    g = field.to_grid(res)
    V, free = g["V"], g["free"]
    vmin, span = np.nanmin(V), np.nanmax(V) - np.nanmin(V)
    cost = np.full(V.shape, 254, dtype=np.uint8)
    cost[free] = np.clip(np.rint(253 * (V[free] - vmin) / span), 0, 253)
    return cost[::-1]


def test_the_old_encoding_fails_the_check(field):
    img = _old_encoding(field, 0.1)
    meta = {"mode": "raw", "negate": "0", "occupied_thresh": "0.65", "free_thresh": "0.196",
            "resolution": "0.1", "origin": [0.0, 0.0, 0.0]}
    for decoder in ("nav2-humble", "nav2-kilted"):
        data = DECODERS[decoder](meta, img)
        V, part = _cells(field, meta, data.shape)
        bad = nav2_reads_as_meant(V, part, interpret_value(data, track_unknown_space=True, **NAV2))
        assert any("unknown" in b for b in bad) and any("obstacle" in b for b in bad), bad


@pytest.mark.parametrize("decoder", ["nav2-humble", "nav2-kilted", "ros1"])
def test_trinary_map_is_the_free_space(field, tmp_path, decoder):
    y, _ = write_costmap(field, tmp_path / "free.yaml", 0.1, mode="trinary")
    meta, img = _load(y)
    assert meta["mode"] == "trinary"
    data = DECODERS[decoder](meta, img)
    V, part = _cells(field, meta, data.shape)
    free = np.isfinite(V)
    assert np.all(data[free] == 0) and np.all(data[(part >= 1) & ~free] == 100)
    cost = interpret_value(data)  # Nav2's defaults: a trinary static layer
    assert np.all(cost[free] == 0) and np.all(cost[(part >= 1) & ~free] == LETHAL_COST)


def test_a_frame_places_the_cells(field, tmp_path):
    """With frame=, cell (r, c) of the map as map_io delivers it holds V at that frame cell's
    centre (yaw included), and the YAML carries the frame's origin and resolution."""
    frame = fn.MapFrame(0.07, (45, 70), (0.3, -0.4, 0.2))
    y, _ = write_costmap(field, tmp_path / "f.yaml", frame=frame)
    meta, img = _load(y)
    assert img.shape == (45, 70) and float(meta["resolution"]) == 0.07
    assert np.allclose(meta["origin"], [0.3, -0.4, 0.2])
    data = map_io_kilted(meta, img)
    V, part = _cells(field, meta, data.shape)
    sc = read_costmap_scale(y)
    free = np.isfinite(V)
    assert free.sum() > 1000
    want = np.clip(np.rint(99 * (V[free] - sc["v_min"]) / (sc["v_max"] - sc["v_min"])), 0, 99)
    np.testing.assert_array_equal(data[free], want)
    assert nav2_reads_as_meant(V, part, interpret_value(data, **NAV2)) == []


def test_bad_arguments_name_themselves(field, tmp_path):
    with pytest.raises(fn.errors.InputError, match="mode"):
        write_costmap(field, tmp_path / "a.yaml", 0.1, mode="scale")
    with pytest.raises(fn.errors.InputError, match="resolution"):
        write_costmap(field, tmp_path / "a.yaml")
    with pytest.raises(fn.errors.InputError, match="frame"):
        write_costmap(field, tmp_path / "a.yaml", frame=(0.1, (3, 3)))
    assert not list(tmp_path.iterdir())
