"""fn.load_map: map_server's decoding rules, round trips, frames, places, both routes, bad files."""

import math

import numpy as np
import pytest

import femnav as fn

R = 0.05  # map resolution of the round trips


def _world():
    dom = fn.box((0, 0), (6, 4))
    obstacles = {"disc": fn.disc((1.5, 1.5), 0.6),
                 "block": fn.rectangle((3.0, 0.8), (4.5, 1.6)),
                 "ell": fn.ellipse((4.5, 3.0), (0.8, 0.4), 30.0),
                 "ell_l": fn.polygon([[2.0, 2.6], [3.2, 2.6], [3.2, 3.0], [2.4, 3.0], [2.4, 3.6],
                                      [2.0, 3.6]]),
                 "unknown": fn.rectangle((0.4, 3.0), (1.4, 3.6))}
    return fn.World(dom, obstacles=obstacles, goals={"dock": fn.disc((5.4, 0.6), 0.2)})


def _boundary_points(cs, step):
    pts = []
    for c in cs.to_polygons():
        c = np.asarray(c)
        for a, b in zip(c, np.roll(c, -1, axis=0)):
            n = max(1, int(math.ceil(np.linalg.norm(b - a) / step)))
            pts.append(a + np.linspace(0, 1, n, endpoint=False)[:, None] * (b - a))
    return np.concatenate(pts)


def _distance_to_edges(x, cs):
    """Brute force: distance from each of ``x (N, 2)`` to the nearest edge of ``cs``."""
    c = [np.asarray(p) for p in cs.to_polygons()]
    a = np.concatenate(c)
    b = np.concatenate([np.roll(p, -1, axis=0) for p in c])
    out = np.empty(len(x))
    for s in range(0, len(x), 512):
        xs = x[s:s + 512, None]
        ab = b - a
        t = np.clip(((xs - a) * ab).sum(-1) / (ab * ab).sum(-1), 0, 1)
        out[s:s + 512] = np.linalg.norm(xs - (a + t[..., None] * ab), axis=-1).min(axis=1)
    return out


def hausdorff(A, B, step):
    """Hausdorff distance of the outlines of A and B from boundary samples at ``step``
    (an over-estimate by at most ``step / 2``)."""
    from scipy.spatial import cKDTree

    a, b = _boundary_points(A, step), _boundary_points(B, step)
    return max(cKDTree(b).query(a)[0].max(), cKDTree(a).query(b)[0].max())


def _blocked(world, frame, h=R / 20):
    """Blocked region inside the map rectangle: obstacles and whatever lies outside the domain."""
    rect = fn.polygon(frame.corners()).section(h)
    dom, obs, _, _ = world.regions(h)
    return ((rect - dom) + obs) ^ rect


def _yaw_origin(world, yaw):
    b = world.domain.bounds()
    c, s = math.cos(yaw), math.sin(yaw)
    corners = np.array([[b[0], b[1]], [b[2], b[1]], [b[2], b[3]], [b[0], b[3]]])
    local = corners @ np.array([[c, -s], [s, c]])  # R^T p
    lo = local.min(axis=0) - R
    return (float(c * lo[0] - s * lo[1]), float(s * lo[0] + c * lo[1]), yaw)


@pytest.mark.parametrize("mode, image", [("trinary", "pgm"), ("trinary", "png"),
                                         ("scale", "png"), ("raw", "pgm")])
@pytest.mark.parametrize("negate", [False, True])
@pytest.mark.parametrize("yaw", [0.0, 0.5])
def test_round_trip_keeps_every_obstacle_within_a_cell(tmp_path, mode, image, negate, yaw):
    world = _world()
    origin = None if yaw == 0 else _yaw_origin(world, yaw)
    frame = fn.write_map(world, tmp_path / "map.yaml", R, origin=origin, mode=mode,
                         negate=negate, image=image)
    back = fn.load_map(tmp_path / "map.yaml", goals={"dock": (5.4, 0.6, 0.2)})
    assert back.frame == frame
    d = hausdorff(_blocked(world, frame), _blocked(back, frame), R / 50)
    assert d <= R, d
    # the unknown part comes back as unknown (its own part), in every mode
    h = R / 20
    u0, u1 = world.obstacles["unknown"].section(h), back.obstacles["unknown"].section(h)
    assert hausdorff(u0, u1, R / 50) <= R


def _pgm(path, rows, maxval=255, plain=False):
    a = np.asarray(rows)
    h, w = a.shape
    if plain:
        body = "\n".join(" ".join(str(int(v)) for v in r) for r in a).encode()
        path.write_bytes(f"P2\n{w} {h}\n{maxval}\n".encode() + body + b"\n")
    else:
        dt = np.uint8 if maxval < 256 else ">u2"
        path.write_bytes(f"P5\n{w} {h}\n{maxval}\n".encode() + a.astype(dt).tobytes())
    return path


def _yaml(path, image="m.pgm", **over):
    keys = dict(image=image, resolution=0.1, origin="[0.0, 0.0, 0.0]", negate=0,
                occupied_thresh=0.65, free_thresh=0.196)
    keys.update(over)
    path.write_text("".join(f"{k}: {v}\n" for k, v in keys.items() if v is not None))
    return path


@pytest.mark.parametrize("mode, negate, pixels, expected", [
    # nav2 map_io: occ = 1 − v/255 (negate: v/255); trinary > occ_th → 100, < free → 0, else −1
    ("trinary", 0, [0, 254, 205, 100, 89, 90], [100, 0, -1, -1, 100, -1]),
    ("trinary", 1, [0, 254, 205, 100, 165, 166], [0, 100, 100, -1, -1, 100]),
    # scale: between the thresholds rint((occ − free) / (occ_th − free) · 100)
    ("scale", 0, [0, 254, 128, 180], [100, 0, 67, 22]),
    # raw: round(v), kept in 0…100 only, negate does not apply
    ("raw", 0, [0, 37, 100, 101, 255], [0, 37, 100, -1, -1]),
    ("raw", 1, [0, 37, 100, 101, 255], [0, 37, 100, -1, -1]),
])
def test_decoding_follows_map_server(tmp_path, mode, negate, pixels, expected):
    _pgm(tmp_path / "m.pgm", [pixels])
    data, frame, meta = fn.read_map(_yaml(tmp_path / "m.yaml", mode=mode, negate=negate))
    assert data.tolist() == [expected]


def test_sixteen_bit_and_plain_pgm_decode_by_maxval(tmp_path):
    vals8 = [0, 254, 200, 128]
    _pgm(tmp_path / "m.pgm", [vals8])
    ref = fn.read_map(_yaml(tmp_path / "m.yaml"))[0]
    for maxval, plain in [(65535, False), (65535, True), (1000, False), (255, True)]:
        v = np.rint(np.array(vals8) / 255 * maxval).astype(int)
        _pgm(tmp_path / "m.pgm", [v], maxval, plain)
        assert np.array_equal(fn.read_map(_yaml(tmp_path / "m.yaml"))[0], ref), (maxval, plain)


def test_png_alpha_is_unknown_in_scale_mode_and_averaged_in_trinary(tmp_path):
    from PIL import Image

    la = np.array([[[254, 255], [254, 0], [0, 0], [205, 255]]], np.uint8)
    Image.fromarray(la, "LA").save(tmp_path / "m.png")
    scale = fn.read_map(_yaml(tmp_path / "m.yaml", image="m.png", mode="scale"))[0]
    assert scale.tolist() == [[0, -1, -1, 0]]
    # trinary averages alpha in (nav2: "to preserve existing behavior"):
    # (254·3 + 0)/4 = 190.5 → occ 0.253 → unknown; black transparent → occ 1 → occupied;
    # (205·3 + 255)/4 = 217.5 → occ 0.147 → free
    tri = fn.read_map(_yaml(tmp_path / "m.yaml", image="m.png"))[0]
    assert tri.tolist() == [[0, -1, 100, 0]]


@pytest.mark.parametrize("yaw", [0.0, 0.6])
def test_frame_of_a_loaded_map_puts_the_image_top_row_last(tmp_path, yaw):
    img = np.full((10, 15), 254)
    img[2:4, 11:13] = 0  # image rows 2-3 = map rows 7-6
    _pgm(tmp_path / "m.pgm", img)
    path = _yaml(tmp_path / "m.yaml", origin=f"[1.0, -2.0, {yaw}]")
    data, frame, _ = fn.read_map(path)
    assert data[7, 11] == 100 and data[6, 12] == 100 and (data == 100).sum() == 4
    w = fn.load_map(path, goals={"g": (*frame.cell_centre(2, 2), 0.05)}, unknown="free")
    inside = w.part_at(frame.cell_centre(7, 11)[None])[0]
    assert w.part_names[inside] == "obstacle_6_11"
    for rc in [(5, 11), (8, 11), (7, 10), (7, 13)]:
        assert w.part_at(frame.cell_centre(*rc)[None])[0] == -1


def _rooms_map(tmp_path):
    img = np.full((40, 60), 254)
    img[:, 30] = 0
    img[16:24, 30] = 254
    img[30:38, 45:58] = 205
    _pgm(tmp_path / "m.pgm", img)
    return _yaml(tmp_path / "m.yaml", resolution=0.05)


def test_places_files_yaml_and_toml(tmp_path):
    path = _rooms_map(tmp_path)
    (tmp_path / "p.yaml").write_text("dock: {x: 0.5, y: 0.5, radius: 0.1}\n"
                                     "desk: {x: 2.5, y: 1.0, radius: 0.1, yaw: 1.57}\n")
    (tmp_path / "p.toml").write_text("[dock]\nx = 0.5\ny = 0.5\nradius = 0.1\n")
    assert fn.read_places(tmp_path / "p.yaml") == {"dock": (0.5, 0.5, 0.1),
                                                   "desk": (2.5, 1.0, 0.1, 1.57)}
    assert fn.read_places(tmp_path / "p.toml") == {"dock": (0.5, 0.5, 0.1)}
    w = fn.load_map(path, places=tmp_path / "p.yaml", goals="desk")
    assert list(w.goals) == ["desk"]
    assert set(fn.load_map(path, places=tmp_path / "p.yaml").goals) == {"dock", "desk"}


def test_grid_route_is_an_implicit_world_of_signed_distances_to_the_same_outlines(tmp_path):
    path = _rooms_map(tmp_path)
    goals = {"dock": (0.5, 0.5, 0.1)}
    mesh_w = fn.load_map(path, goals=goals)
    grid_w = fn.load_map(path, goals=goals, route="grid")
    assert isinstance(grid_w, fn.ImplicitWorld) and grid_w.frame == mesh_w.frame
    assert grid_w.part_names == mesh_w.part_names
    X = np.random.default_rng(1).uniform([0, 0], [3, 2], (3000, 2))
    for name, shape in mesh_w.obstacles.items():
        cs = shape.section(0.01)
        exact = _distance_to_edges(X, cs)
        near = exact < 0.09  # exact within 8 samples (R/4 each); beyond, a lower bound
        from femnav.geometry import inside_contours
        sign = np.where(inside_contours(X, cs.to_polygons()), -1.0, 1.0)
        got = grid_w.evaluate(name, X)
        assert np.allclose(got[near], (sign * exact)[near], atol=1e-9)
        assert np.all(np.sign(got) == sign)
        assert np.all(np.abs(got) <= exact + 1e-12)


@pytest.mark.parametrize("route", ["mesh", "grid"])
def test_a_saved_map_field_keeps_its_frame(tmp_path, route):
    w = fn.load_map(_rooms_map(tmp_path), goals={"dock": (0.5, 0.5, 0.1)}, route=route)
    f = fn.solve(fn.NavigationProblem(w, sigma=0.3, lam=0.1, alpha=1.0), h=0.05)
    f.save(tmp_path / "f.npz")
    g = fn.load_field(tmp_path / "f.npz")
    assert g.problem.world.frame == w.frame


def test_unknown_cost_reaches_the_problem_of_a_loaded_map(tmp_path):
    w = fn.load_map(_rooms_map(tmp_path), goals={"dock": (0.5, 0.5, 0.1)}, unknown=2.0)
    assert fn.NavigationProblem(w).cost_of("unknown") == 2.0
    wg = fn.load_map(_rooms_map(tmp_path), goals={"dock": (0.5, 0.5, 0.1)}, unknown=2.0,
                     route="grid")
    assert fn.NavigationProblem(wg).cost_of("unknown") == 2.0


# -- bad files: each a FemnavError naming the key, the file or the cell -------------
BAD_YAML = [
    ({"image": None}, "key 'image' is missing"),
    ({"resolution": None}, "key 'resolution' is missing"),
    ({"origin": None}, "key 'origin' is missing"),
    ({"negate": None}, "key 'negate' is missing"),
    ({"free_thresh": None}, "key 'free_thresh' is missing"),
    ({"image": "nope.pgm"}, "key 'image' names .*nope.pgm.*does not exist"),
    ({"mode": "fancy"}, "key 'mode' = 'fancy' is not one of"),
    ({"occupied_thresh": 1.5}, "key 'occupied_thresh' = 1.5 must be"),
    ({"free_thresh": -0.1}, "key 'free_thresh' = -0.1 must be"),
    ({"free_thresh": 0.7}, "free_thresh = 0.7 must be smaller than occupied_thresh"),
    ({"resolution": 0}, "key 'resolution' = 0 must be > 0"),
    ({"resolution": ".nan"}, "key 'resolution' = nan must be a finite number"),
    ({"origin": "[0, 0]"}, "key 'origin' = \\[0, 0\\] must be \\[x, y, yaw\\]"),
    ({"negate": "maybe"}, "key 'negate' = 'maybe' must be 0, 1"),
]


@pytest.mark.parametrize("over, match", BAD_YAML)
def test_bad_yaml_keys(tmp_path, over, match):
    _pgm(tmp_path / "m.pgm", [[254, 254], [254, 254]])
    with pytest.raises(fn.FemnavError, match=match):
        fn.load_map(_yaml(tmp_path / "m.yaml", **over), goals={"g": (0.1, 0.1, 0.01)})


@pytest.mark.parametrize("content, match", [
    (b"P5\n20000 10000\n255\n", "20000 x 10000 = 200000000 cells, more than the budget"),
    (b"P5\n4 4\n255\n\x00\x00\x00", "damaged or truncated"),
    (b"P5\n2 2\n65536\n" + bytes(8), "not a readable PGM/PNG"),
    (b"P5\n2 2\n65535\n" + bytes(5), "damaged or truncated"),
    (b"\x89PNG\r\n\x1a\n" + bytes(40), "not a readable PGM/PNG"),
    (b"hello", "not a readable PGM/PNG"),
])
def test_bad_images(tmp_path, content, match):
    (tmp_path / "m.pgm").write_bytes(content)
    with pytest.raises(fn.FemnavError, match=match):
        fn.load_map(_yaml(tmp_path / "m.yaml"), goals={"g": (0.1, 0.1, 0.01)})


def test_non_utf8_yaml_and_bad_yaml(tmp_path):
    (tmp_path / "m.yaml").write_bytes(b"image: m\xe9.pgm\n")
    with pytest.raises(fn.FemnavError, match="not UTF-8 text \\(byte 8"):
        fn.load_map(tmp_path / "m.yaml", goals={"g": (0.1, 0.1, 0.01)})
    (tmp_path / "m.yaml").write_text("image: [unclosed\n")
    with pytest.raises(fn.FemnavError, match="not valid YAML at line"):
        fn.load_map(tmp_path / "m.yaml", goals={"g": (0.1, 0.1, 0.01)})


def test_bad_maps_and_goals(tmp_path):
    _pgm(tmp_path / "m.pgm", np.zeros((5, 5)))
    with pytest.raises(fn.FemnavError, match="no free cell"):
        fn.load_map(_yaml(tmp_path / "m.yaml"), goals={"g": (0.1, 0.1, 0.01)})
    path = _rooms_map(tmp_path)
    with pytest.raises(fn.FemnavError, match=r"outside the map \(cell \(row 100, col 100\)"):
        fn.load_map(path, goals={"g": (5.02, 5.02, 0.01)})
    with pytest.raises(fn.FemnavError, match=r"occupied cell \(row 10, col 30\)"):
        fn.load_map(path, goals={"g": (1.52, 0.52, 0.01)})
    with pytest.raises(fn.FemnavError, match=r"unknown cell \(row 5, col 50\)"):
        fn.load_map(path, goals={"g": (2.52, 0.27, 0.01)})
    with pytest.raises(fn.FemnavError, match="no place of the places file"):
        fn.load_map(path, goals="kitchen", places={"dock": {"x": 0.5, "y": 0.5, "radius": 0.1}})
    img = np.full((40, 60), 254)
    img[:, 30] = 0
    _pgm(tmp_path / "m.pgm", img)
    with pytest.raises(fn.FemnavError, match=r"1 component\(s\) cut off: [0-9.]+ m² around cell"):
        fn.load_map(path, goals={"g": (0.5, 0.5, 0.1)})


def test_bad_places(tmp_path):
    path = _rooms_map(tmp_path)
    for text, match in [("dock: {x: 0.5, y: 0.5}\n", "place 'dock' lacks key 'radius'"),
                        ("dock: {x: 0.5, y: 0.5, radius: -1}\n", "radius.*must be > 0"),
                        ("dock: {x: 0.5, y: 0.5, radius: 0.1, z: 3}\n", "unknown key 'z'"),
                        ("dock: 3\n", "must be a mapping")]:
        (tmp_path / "p.yaml").write_text(text)
        with pytest.raises(fn.FemnavError, match=match):
            fn.load_map(path, places=tmp_path / "p.yaml")
