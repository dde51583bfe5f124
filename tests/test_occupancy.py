"""World.from_occupancy: frames, outlines against the cells, names, specks, unknown policy."""

import warnings

import numpy as np
import pytest

import femnav as fn


def _rooms(rows=40, cols=60):
    """Two rooms joined by a 3-cell door, an L-shaped wall piece and an unknown corner."""
    g = np.zeros((rows, cols), np.int8)
    g[0, :] = g[-1, :] = g[:, 0] = g[:, -1] = 100
    g[:, 30] = 100
    g[16:24, 30] = 0  # the door
    g[8:12, 8:20] = 100
    g[8:25, 8:11] = 100
    g[30:39, 45:59] = -1
    return g


@pytest.mark.parametrize("rows", ["bottom-up", "top-down"])
@pytest.mark.parametrize("yaw", [0.0, 0.7])
def test_frames_occupied_pixel_centre_is_inside_and_its_free_neighbour_is_not(rows, yaw):
    g = np.zeros((20, 30), np.int8)
    g[5, 7] = g[5, 8] = g[6, 7] = 100  # an L of three cells at (row 5-6, col 7-8), origin rows
    arr = g if rows == "bottom-up" else g[::-1]
    frame = fn.MapFrame(0.1, g.shape, (1.0, -2.0, yaw))
    goal = frame.cell_centre(15, 20)
    w = fn.World.from_occupancy(arr, 0.1, (1.0, -2.0, yaw), rows=rows, min_area=0.0,
                                goals={"dock": (*goal, 0.05)})
    assert w.frame == frame
    occ = [frame.cell_centre(5, 7), frame.cell_centre(5, 8), frame.cell_centre(6, 7)]
    free = [frame.cell_centre(6, 8), frame.cell_centre(4, 7), frame.cell_centre(5, 6),
            frame.cell_centre(5, 9)]
    names = w.part_names
    assert [names[i] for i in w.part_at(np.array(occ))] == ["obstacle_5_7"] * 3
    assert list(w.part_at(np.array(free))) == [-1] * 4


def _random_blobs(seed, rows=48, cols=64):
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:rows, 0:cols] + 0.5
    occ = np.zeros((rows, cols), bool)
    for _ in range(7):
        c, r = rng.uniform([0, 0], [cols, rows]), rng.uniform(2, 7)
        occ |= np.hypot(x - c[0], y - c[1]) < r
    for _ in range(5):  # one-cell-thick lines at random angles: diagonals and saddles
        p, a = rng.uniform([0, 0], [cols, rows]), rng.uniform(0, np.pi)
        t = np.linspace(0, 15, 200)
        ii = np.clip((p[1] + t * np.sin(a)).astype(int), 0, rows - 1)
        jj = np.clip((p[0] + t * np.cos(a)).astype(int), 0, cols - 1)
        occ[ii, jj] = True
    return occ


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("simplify_cells", [None, 0.35])
def test_outlines_keep_every_cell_centre_on_its_side(seed, simplify_cells):
    """No free cell's centre in an obstacle, every occupied centre in one (simplified
    outlines never cross free cells), on blobs and 1-cell lines with diagonal steps."""
    from scipy import ndimage

    occ = _random_blobs(seed)
    labels, _ = ndimage.label(~occ)  # free space is 4-connected: fill what the goal's misses
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    occ = labels != np.argmax(sizes)
    free_rc = np.argwhere(~occ)
    r = 0.05
    frame = fn.MapFrame(r, occ.shape, (0.0, 0.0, 0.3))
    goal = frame.cell_centre(*free_rc[len(free_rc) // 2])
    simplify = None if simplify_cells is None else simplify_cells * r
    w = fn.World.from_occupancy(occ, r, frame.origin, simplify=simplify, min_area=0.0,
                                goals={"dock": (*goal, 1e-3)})
    centres = frame.cell_centres()
    part = w.part_at(centres.reshape(-1, 2), h=r / 100).reshape(occ.shape)
    names = np.array(w.part_names)
    is_obstacle = np.isin(names[part], list(w.obstacles)) & (part >= 0)
    goal_rc = tuple(frame.cell_of(goal[None])[0])
    is_obstacle[goal_rc] = occ[goal_rc]
    assert np.array_equal(is_obstacle, occ), np.argwhere(is_obstacle != occ)[:5]


def test_names_are_stable_when_another_obstacle_appears_or_a_speck_is_dropped():
    g = _rooms()
    goal = {"dock": (0.3, 1.5, 0.05)}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fn.FemnavWarning)
        w1 = fn.World.from_occupancy(g, 0.05, goals=goal)
        g2 = g.copy()
        g2[2:4, 2:4] = 100  # a new obstacle that comes first in row-major order
        g2[25, 20] = 100  # a speck
        w2 = fn.World.from_occupancy(g2, 0.05, goals=goal)
    assert set(w1.obstacles) <= set(w2.obstacles)
    assert set(w2.obstacles) - set(w1.obstacles) == {"obstacle_2_2"}
    assert "unknown" in w1.obstacles and w1.part_class("unknown") == "obstacle"


def test_specks_below_min_area_are_dropped_and_reported():
    g = _rooms()
    g[25, 20] = 100
    g[5, 40:42] = 100
    with pytest.warns(fn.FemnavWarning, match=r"2 speck\(s\).*cell \(row 5, col 40\).*"
                                              r"cell \(row 25, col 20\)"):
        w = fn.World.from_occupancy(g, 0.05, min_area=2.5 * 0.05**2,
                                    goals={"dock": (0.3, 1.5, 0.05)})
    assert "obstacle_25_20" not in w.obstacles and "obstacle_5_40" not in w.obstacles
    with warnings.catch_warnings():
        warnings.simplefilter("error", fn.FemnavWarning)
        w0 = fn.World.from_occupancy(g, 0.05, min_area=0.0, goals={"dock": (0.3, 1.5, 0.05)})
    assert {"obstacle_25_20", "obstacle_5_40"} <= set(w0.obstacles)


def test_unknown_policy_and_inflation():
    g = _rooms()
    goal = {"dock": (0.3, 1.5, 0.05)}
    frame = fn.MapFrame(0.05, g.shape)
    inside_unknown = frame.cell_centre(35, 50)[None]
    free_w = fn.World.from_occupancy(g, 0.05, unknown="free", goals=goal)
    assert "unknown" not in free_w.part_names and free_w.part_at(inside_unknown)[0] == -1
    cost_w = fn.World.from_occupancy(g, 0.05, unknown=3.5, goals=goal)
    assert cost_w.costs == {"unknown": 3.5}
    p = fn.NavigationProblem(cost_w, lam=0.5, costs={"obstacle": 30.0})
    assert p.cost_of("unknown") == 3.5 and p.cost_of("obstacle_0_0") == 30.0
    # inflate grows an obstacle by the radius: a point 0.08 from a wall face is
    # free at inflate 0.05 and inside at 0.1 (the wall at col 30 spans x ∈ [1.5, 1.55])
    x = np.array([[1.5 - 0.08, 0.5]])
    for r, inside in [(0.05, False), (0.1, True)]:
        w = fn.World.from_occupancy(g, 0.05, inflate=r, goals=goal)
        assert (w.part_at(x)[0] >= 0) == inside


@pytest.mark.parametrize("data, dtype", [(100, np.int8), (1.0, float), (True, bool)])
def test_grid_encodings_agree(data, dtype):
    g = np.zeros((20, 20), dtype)
    g[5:10, 5:10] = data
    w = fn.World.from_occupancy(g, 0.1, goals={"dock": (1.5, 1.5, 0.1)})
    assert list(w.obstacles) == ["obstacle_5_5"]
    assert w.obstacles["obstacle_5_5"].area() == pytest.approx(0.25 - 4 * 0.5 * 0.05**2, rel=1e-6)


@pytest.mark.parametrize("kwargs, match", [
    (dict(grid=np.full((5, 5), 101, np.int16)), r"cell \(row 0, col 0\) = 101"),
    (dict(grid=np.full((5, 5), 1.5)), r"cell \(row 0, col 0\) = 1.5"),
    (dict(resolution=0.0), "resolution"),
    (dict(resolution=float("nan")), "resolution"),
    (dict(occupied=1.2), "occupied"),
    (dict(free=0.7), "free=0.7 must be smaller"),
    (dict(rows="left-right"), "rows"),
    (dict(unknown="maybe"), "unknown"),
    (dict(simplify=0.05), "simplify"),
    (dict(goals={"dock": (9.0, 9.0, 0.1)}), r"outside the map \(cell \(row 90, col 90\)"),
    (dict(goals={"dock": (0.25, 0.25, 0.1)}), r"occupied cell \(row 2, col 2\)"),
    (dict(goals=None), "goals"),
])
def test_bad_inputs_name_the_argument_or_cell(kwargs, match):
    g = np.zeros((10, 10), np.int8)
    g[2, 2] = 100
    g[7, 7] = -1
    args = dict(grid=g, resolution=0.1, goals={"dock": (0.65, 0.45, 0.05)}, min_area=0.0)
    args.update(kwargs)
    with pytest.raises(fn.FemnavError, match=match):
        fn.World.from_occupancy(args.pop("grid"), args.pop("resolution"), **args)


def test_a_goal_in_unknown_space_and_a_cut_off_room_are_errors():
    g = _rooms()
    with pytest.raises(fn.GeometryError, match=r"unknown cell \(row 35, col 50\)"):
        fn.World.from_occupancy(g, 0.05, goals={"dock": (2.525, 1.775, 0.02)})
    g[16:24, 30] = 100  # close the door
    with pytest.raises(fn.GeometryError, match=r"1 component\(s\) cut off"):
        fn.World.from_occupancy(g, 0.05, goals={"dock": (0.3, 1.5, 0.05)})
