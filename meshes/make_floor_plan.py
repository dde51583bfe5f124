"""Generate the sample floor plan ``meshes/floor_plan.yaml`` + ``.pgm`` + ``.places.yaml``.

A 12 m × 8 m ROS map (map_server trinary PGM, 0.05 m cells: 240 × 160) of an
office as a SLAM run would leave it: an outer wall with five rooms off a
corridor, 0.9 m doors, a pillar, a table and a diagonal partition, an unscanned
(unknown, 205) patch behind a cabinet and everything outside the building
unknown, and one stray occupied pixel (a speck that ``load_map`` drops with a
warning). Pure numpy + Pillow, no femnav: the image is what any other tool would
produce.

``python meshes/make_floor_plan.py`` rewrites the sample; ``--resolution 0.02
--out DIR`` writes the same plan at 0.02 m (600 × 400 cells: the benchmark's
size) elsewhere.
"""

import argparse
from pathlib import Path

import numpy as np

WIDTH, HEIGHT = 12.0, 8.0
T = 0.15  # wall thickness

#: walls and furniture as (x0, y0, x1, y1) rectangles, metres
WALLS = [
    (0.5, 0.5, 11.5, 0.5 + T), (0.5, 7.5 - T, 11.5, 7.5),  # outer wall
    (0.5, 0.5, 0.5 + T, 7.5), (11.5 - T, 0.5, 11.5, 7.5),
    (0.5, 3.2, 11.5, 3.2 + T), (0.5, 4.7, 11.5, 4.7 + T),  # the corridor's walls
    (4.2, 0.5, 4.2 + T, 3.2), (7.9, 0.5, 7.9 + T, 3.2),  # rooms below the corridor
    (5.6, 4.7, 5.6 + T, 7.5), (8.6, 4.7, 8.6 + T, 7.5),  # rooms above it
]
DOORS = [  # cut out of the walls (x0, y0, x1, y1)
    (2.0, 3.1, 2.9, 3.5), (5.6, 3.1, 6.5, 3.5), (9.3, 3.1, 10.2, 3.5),
    (1.8, 4.6, 2.7, 5.0), (6.6, 4.6, 7.5, 5.0), (9.8, 4.6, 10.7, 5.0),
    (7.85, 1.6, 8.2, 2.5),  # between the two lower right rooms
]
TABLE = (2.0, 1.2, 3.2, 2.0)
CABINET = (10.6, 6.3, 11.35, 7.35)  # occupied; the unknown patch lies in front of its shelves
UNKNOWN_PATCH = (10.1, 6.3, 10.6, 7.35)
PILLAR = ((6.2, 1.8), 0.3)
PARTITION = ((1.2, 5.4), (3.6, 6.9), 0.12)  # a diagonal wall: start, end, thickness
SPECK = (5.0, 2.4)  # one stray occupied cell
PLACES = {
    "dock": {"x": 0.95, "y": 3.95, "radius": 0.2},
    "office_a": {"x": 1.2, "y": 2.4, "radius": 0.2},
    "office_b": {"x": 6.0, "y": 0.95, "radius": 0.2},
    "lab": {"x": 10.4, "y": 1.2, "radius": 0.2},
    "meeting": {"x": 4.5, "y": 6.7, "radius": 0.2},
    "kitchen": {"x": 7.3, "y": 6.6, "radius": 0.2, "yaw": 1.5708},
    "store": {"x": 9.4, "y": 6.5, "radius": 0.2},
}


def _rect(x, y, r):
    return (x >= r[0]) & (x <= r[2]) & (y >= r[1]) & (y <= r[3])


def occupancy(resolution=0.05):
    """The map as OccupancyGrid data ``(rows, cols)`` (row 0 = the bottom row): 100
    occupied, 0 free, −1 unknown."""
    cols, rows = int(round(WIDTH / resolution)), int(round(HEIGHT / resolution))
    y, x = (np.mgrid[0:rows, 0:cols] + 0.5) * resolution
    occ = np.zeros((rows, cols), bool)
    for w in WALLS:
        occ |= _rect(x, y, w)
    for d in DOORS:
        occ &= ~_rect(x, y, d)
    occ |= _rect(x, y, TABLE) | _rect(x, y, CABINET)
    (cx, cy), r = PILLAR
    occ |= np.hypot(x - cx, y - cy) <= r
    (ax, ay), (bx, by), t = PARTITION
    u = np.clip(((x - ax) * (bx - ax) + (y - ay) * (by - ay)) / ((bx - ax) ** 2 + (by - ay) ** 2),
                0, 1)
    occ |= np.hypot(x - ax - u * (bx - ax), y - ay - u * (by - ay)) <= t / 2
    data = np.where(occ, 100, 0).astype(np.int8)
    inside = _rect(x, y, (0.5, 0.5, 11.5, 7.5))
    data[~inside] = -1  # never scanned
    data[_rect(x, y, UNKNOWN_PATCH)] = -1
    i, j = int(SPECK[1] / resolution), int(SPECK[0] / resolution)
    data[i, j] = 100
    return data


def write(out: Path, name="floor_plan", resolution=0.05):
    from PIL import Image

    data = occupancy(resolution)
    px = np.where(data == 100, 0, np.where(data == 0, 254, 205)).astype(np.uint8)[::-1]
    out.mkdir(parents=True, exist_ok=True)
    Image.fromarray(px, "L").save(out / f"{name}.pgm", format="PPM")
    (out / f"{name}.yaml").write_text(
        f"image: {name}.pgm\nmode: trinary\nresolution: {resolution}\n"
        "origin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    (out / f"{name}.places.yaml").write_text("".join(
        f"{k}: {{{', '.join(f'{a}: {b}' for a, b in v.items())}}}\n" for k, v in PLACES.items()))
    return out / f"{name}.yaml"


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", type=float, default=0.05)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent))
    a = ap.parse_args()
    print(write(Path(a.out), resolution=a.resolution))
