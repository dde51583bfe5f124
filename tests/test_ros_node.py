"""femnav-ros: its ROS-free logic, and the node itself over real DDS.

The DDS test needs Python 3.12 and the ROS 2 wheels. The ``ros_python`` fixture
uses ``$FEMNAV_ROS_PYTHON`` if set (a Python with ``femnav[ros]`` importable), else
builds once a virtual environment ``~/.cache/femnav/ros-venv-<hash of the
requirements>`` with ``pip install -e "<checkout>[ros]"`` from a Python 3.12 it
finds (``python3.12`` on the PATH, pyenv's versions). Without either the test
fails saying why: it is never skipped. Node and driver (tests/ros_driver.py) run
with this checkout first on PYTHONPATH and a private ROS_DOMAIN_ID.
"""

from __future__ import annotations

import fcntl
import glob
import hashlib
import json
import math
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import femnav as fn
from femnav.errors import InputError
from femnav.ros import (SolveSettings, body_twist, check_map, parse_goal, pose_is_stale,
                        velocity_command)

CHECKOUT = Path(__file__).resolve().parents[1]
WORLD = fn.World(fn.box((0, 0), (6, 4)), obstacles={"pillar": fn.disc((3, 2), 0.8)},
                 goals={"dock": fn.disc((5.2, 3.2), 0.4)})


# -- the ROS-free logic -------------------------------------------------------------------
def test_body_twist_rotates_into_the_body_frame():
    # heading +y: a world velocity +x is the robot's right, body -y
    assert np.allclose(body_twist([0.3, 0.0], math.pi / 2), (0.0, -0.3, 0.0))
    assert np.allclose(body_twist([3.0, 4.0], 0.0, max_speed=1.0), (0.6, 0.8, 0.0))
    # unicycle: forward speed = projection on the heading, turn = gain x heading error
    vx, vy, wz = body_twist([0.0, 0.4], 0.0, drive="unicycle", heading_gain=2.0, max_turn=9.0)
    assert abs(vx) < 1e-12 and vy == 0.0 and math.isclose(wz, 2.0 * math.pi / 2)
    vx, _, wz = body_twist([0.4, 0.0], math.pi / 4, drive="unicycle", heading_gain=1.0)
    assert math.isclose(vx, 0.4 * math.cos(math.pi / 4)) and math.isclose(wz, -math.pi / 4)
    assert body_twist([-0.4, 0.0], 0.0, drive="unicycle", max_turn=1.0) == (0.0, 0.0, 1.0)
    with pytest.raises(InputError, match="drive"):
        body_twist([1, 0], 0.0, drive="tank")


def test_staleness_and_goals():
    assert pose_is_stale(None, 10.0, 0.5) and pose_is_stale(9.0, 10.0, 0.5)
    assert not pose_is_stale(9.6, 10.0, 0.5)
    assert parse_goal("[1.5, -2]") == (1.5, -2.0) == parse_goal([1.5, -2]) == parse_goal("1.5,-2")
    assert parse_goal("") is None and parse_goal([]) is None
    for bad in ("[1, 2, 3]", "one,two", [1.0, float("nan")], "[1, 2] x"):
        with pytest.raises(InputError, match="goal"):
            parse_goal(bad)


def test_bad_maps_are_named():
    with pytest.raises(InputError, match="empty"):
        check_map(0, 0, 0.05, (0, 0, 0), [])
    with pytest.raises(InputError, match="resolution"):
        check_map(2, 2, 0.0, (0, 0, 0), [0] * 4)
    with pytest.raises(InputError, match="cells"):
        check_map(2, 2, 0.1, (0, 0, 0), [0] * 3)
    grid, frame = check_map(3, 2, 0.1, (1.0, 2.0, 0.0), [0, 0, 100, -1, 0, 0])
    assert grid.shape == (2, 3) and grid[0, 2] == 100 and frame.shape == (2, 3)


@pytest.fixture(scope="module")
def field():
    return fn.solve(fn.NavigationProblem(WORLD, sigma=1.0, lam=1.0), h=0.25)


def test_velocity_command_points_down_the_gradient_and_stops_when_unsure(field):
    kw = {"pose_timeout": 0.5, "max_speed": 100.0}
    assert velocity_command(None, (1, 1, 0), 0.0, 0.1, **kw).reason == "no field"
    assert velocity_command(field, None, None, 0.1, **kw).reason == "no pose"
    assert velocity_command(field, (1, 1, 0), 0.0, 2.0, **kw).reason == "stale pose"
    c = velocity_command(field, (3.0, 2.0, 0.3), 0.0, 0.1, **kw)  # inside the pillar
    assert c.reason == "pose not in free space" and (c.vx, c.vy, c.wz) == (0, 0, 0)
    x = np.array([1.0, 1.0])
    c = velocity_command(field, (*x, 0.7), 0.0, 0.1, **kw)
    world_v = np.array([math.cos(0.7) * c.vx - math.sin(0.7) * c.vy,
                        math.sin(0.7) * c.vx + math.cos(0.7) * c.vy])
    np.testing.assert_allclose(world_v, field.control(x[None])[0], rtol=1e-9)  # u* = -R^-1 grad V
    g = field.gradient(x[None])[0]
    assert world_v @ -g > 0.999 * np.linalg.norm(world_v) * np.linalg.norm(g)


# -- the node over DDS --------------------------------------------------------------------
def _requirements():
    try:
        import tomllib
    except ImportError:  # Python 3.10
        import tomli as tomllib
    project = tomllib.loads((CHECKOUT / "pyproject.toml").read_text())["project"]
    return sorted(project["dependencies"]) + sorted(project["optional-dependencies"]["ros"])


def _python312():
    """A working Python 3.12: pyenv's versions, then python3.12 on the PATH (a pyenv shim
    there may name a version that is not selected, so each is tried)."""
    found = sorted(glob.glob(os.path.expanduser("~/.pyenv/versions/3.12*/bin/python"))
                   + glob.glob("/root/.pyenv/versions/3.12*/bin/python")) + [shutil.which("python3.12")]
    for p in found:
        if p and os.access(p, os.X_OK):
            r = subprocess.run([p, "-c", "import sys, venv; print(sys.version_info[:2])"],
                               capture_output=True, text=True, timeout=60)
            if r.returncode == 0 and r.stdout.strip() == "(3, 12)":
                return p
    return None


@pytest.fixture(scope="session")
def ros_python():
    """A Python >= 3.12 with femnav[ros]: ``$FEMNAV_ROS_PYTHON`` or the cached venv."""
    given = os.environ.get("FEMNAV_ROS_PYTHON")
    check = [ "-c", "import rclpy, nav_msgs.msg, geometry_msgs.msg, std_msgs.msg, femnav"]
    if given:
        r = subprocess.run([given, *check], capture_output=True, text=True, timeout=120)
        if r.returncode:
            pytest.fail(f"FEMNAV_ROS_PYTHON={given} cannot import ROS 2 and femnav: "
                        f"{r.stderr.strip()[-800:]}", pytrace=False)
        return given
    base = _python312()
    if base is None:
        pytest.fail("the ROS 2 node test needs Python 3.12 (the ROS Kilted wheels are cp312): none "
                    "found as python3.12 or under ~/.pyenv/versions; install one or set "
                    "FEMNAV_ROS_PYTHON", pytrace=False)
    tag = hashlib.sha256("\n".join(_requirements() + [base]).encode()).hexdigest()[:12]
    venv = Path(os.path.expanduser("~/.cache/femnav")) / f"ros-venv-{tag}"
    venv.parent.mkdir(parents=True, exist_ok=True)
    py = venv / "bin" / "python"
    with open(str(venv) + ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # one build at a time; parallel runs wait for it
        if not (venv / "femnav-ok").exists():
            shutil.rmtree(venv, ignore_errors=True)
            steps = [[base, "-m", "venv", str(venv)],
                     [str(py), "-m", "pip", "install", "-q", "-e", f"{CHECKOUT}[ros]"]]
            for cmd in steps:
                r = subprocess.run(cmd, capture_output=True, text=True, timeout=2400)
                if r.returncode:
                    pytest.fail(f"building the ROS venv failed at {' '.join(cmd)}: "
                                f"{(r.stdout + r.stderr).strip()[-1500:]}", pytrace=False)
            r = subprocess.run([str(py), *check], capture_output=True, text=True, timeout=300)
            if r.returncode:
                pytest.fail(f"the ROS venv {venv} cannot import ROS 2: {r.stderr.strip()[-800:]}",
                            pytrace=False)
            (venv / "femnav-ok").write_text("\n".join(_requirements()))
    return str(py)


RES, ORIGIN = 0.1, (-1.0, -0.5, 0.0)
GOAL, START, RADIUS = (4.2, 2.8), (-0.3, 0.3), 0.25
SETTINGS = SolveSettings(sigma=0.5, lam=1.0, obstacle_cost=20.0, goal_radius=RADIUS, h=0.2)


def _maps():
    a = np.zeros((40, 60), dtype=np.int8)  # 6 m x 4 m
    a[10:30, 25:33] = 100  # a block at x 1.5..2.3, y 0.5..2.5
    a[:4, 54:] = -1  # an unknown corner (an obstacle to the node)
    b = a.copy()
    b[:25, 40:46] = 100  # a second block, x 3.0..3.6, y -0.5..2.0
    return a, b


def _reference(grid):
    """fn.solve on the world of ``grid``, as the node poses it (``info.resolution`` is a
    float32 in the message: 0.1 arrives as 0.10000000149, and the mesh follows it)."""
    res = float(np.float32(RES))
    frame = fn.MapFrame(res, grid.shape, ORIGIN)
    world = fn.World.from_occupancy(grid, res, ORIGIN, goals={"goal": fn.disc(GOAL, RADIUS)})
    problem = fn.NavigationProblem(world, sigma=SETTINGS.sigma, lam=SETTINGS.lam,
                                   costs={"goal": 0.0, "obstacle": 20.0, "wall": 20.0})
    f = fn.solve(problem, SETTINGS.h)
    return f, frame, f.value(frame.cell_centres().reshape(-1, 2)).reshape(grid.shape)


def _check_costmap(codes, scale, V, grid):
    """The costmap decoded (centre of its level) against V from fn.solve."""
    c = codes.astype(np.int64) % 256
    free = np.isfinite(V)
    assert np.all(c[free] <= 99), "a free cell is not graded"
    assert np.all(c[grid >= 65] == 100) and np.all(c[grid == -1] == 100)
    v0, v1 = scale[0], scale[1]
    assert math.isclose(v0, np.nanmin(V), rel_tol=1e-6, abs_tol=1e-9)
    assert math.isclose(v1, np.nanmax(V), rel_tol=1e-6)
    step = (v1 - v0) / 99
    err = np.abs(v0 + c[free] * step - V[free])
    assert err.max() <= 0.5 * step * (1 + 1e-6), (err.max(), step)


def _start(cmd, env, log):
    return subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, cwd=CHECKOUT)


def test_node_over_dds(ros_python, tmp_path):
    map_a, map_b = _maps()
    scenario = {"map_a": map_a.tolist(), "map_b": map_b.tolist(), "resolution": RES,
                "origin": list(ORIGIN), "goal": list(GOAL), "start": list(START),
                "service_start": [0.0, 3.0], "goal_in_obstacle": [1.9, 1.5],
                "discovery_s": 120.0, "solve_timeout_s": 150.0, "drive_s": 14.0, "after_bad_s": 4.0}
    (tmp_path / "scenario.json").write_text(json.dumps(scenario))
    domain = random.Random(os.getpid() * 1000 + time.time_ns()).randrange(10, 100)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONPATH=str(CHECKOUT), PYTHONUNBUFFERED="1", RCUTILS_COLORIZED_OUTPUT="0")
    node_cmd = [ros_python, "-c", "import sys; from femnav.ros import main; sys.exit(main())",
                "--ros-args", "-p", "pose_source:=odom", "-p", "rate:=10.0",
                "-p", f"sigma:={SETTINGS.sigma}", "-p", f"h:={SETTINGS.h}",
                "-p", f"goal_radius:={RADIUS}", "-p", "max_speed:=0.5", "-p", "pose_timeout:=0.5"]
    with open(tmp_path / "node.log", "w") as nlog, open(tmp_path / "driver.log", "w") as dlog:
        node = _start(node_cmd, env, nlog)
        try:
            driver = _start([ros_python, str(CHECKOUT / "tests" / "ros_driver.py"),
                             str(tmp_path / "scenario.json"), str(tmp_path / "out.npz")], env, dlog)
            try:
                rc = driver.wait(timeout=600)
            finally:
                if driver.poll() is None:
                    driver.kill()
            alive = node.poll() is None
            node.send_signal(signal.SIGINT)
            node_rc = node.wait(timeout=30)
        finally:
            if node.poll() is None:
                node.kill()
    node_log, driver_log = (tmp_path / "node.log").read_text(), (tmp_path / "driver.log").read_text()
    why = f"\n--- node log ---\n{node_log[-3000:]}\n--- driver log ---\n{driver_log[-2000:]}"
    assert rc == 0 and alive and node_rc == 0, why
    assert "shutting down" in node_log, why
    out = np.load(tmp_path / "out.npz")
    ev = json.loads(str(out["events"]))
    assert ev["first_costmap_s"] > 0 and ev["replan_s"] > 0, (ev, why)

    # 1. the costmap of map A is fn.solve's V on the same world, graded as documented
    f_a, frame, V_a = _reference(map_a)
    _check_costmap(out["costmap_0"], out["scales"][0], V_a, map_a)
    assert np.allclose(out["costmap_info"], [RES, ORIGIN[0], ORIGIN[1]])
    # 2. plans end in the goal
    plans = [out[k] for k in sorted(out.files) if k.startswith("plan_")]
    assert plans and all(len(p) > 2 for p in plans[:3])
    for p in plans[:3]:
        assert np.linalg.norm(p[-1] - GOAL) <= RADIUS + SETTINGS.h, p[-1]
    # 3. twists point down grad V (holonomic: body frame rotated back by the pose's yaw)
    t_replan = out["costmap_t"][1]
    tw = out["twists"]
    tw = tw[(tw[:, 0] < t_replan) & (np.hypot(tw[:, 4], tw[:, 5]) > 1e-9)]
    assert len(tw) > 50, len(tw)
    yaw = tw[:, 3]
    v = np.c_[np.cos(yaw) * tw[:, 4] - np.sin(yaw) * tw[:, 5],
              np.sin(yaw) * tw[:, 4] + np.cos(yaw) * tw[:, 5]]
    g = f_a.gradient(tw[:, 1:3])
    # not in the goal, where ∇V = 0: the driver records each twist with the pose it moved
    # the robot to, one tick after the pose the node answered (outside the goal)
    ok = np.all(np.isfinite(g), axis=1) & (np.hypot(*(tw[:, 1:3] - GOAL).T) > RADIUS)
    cos = np.sum(v[ok] * -g[ok], axis=1) / (np.linalg.norm(v[ok], axis=1) *
                                            np.linalg.norm(g[ok], axis=1))
    assert np.median(cos) > 0.98 and np.mean(cos > 0.8) > 0.95, np.quantile(cos, [0, .05, .5])
    # the closed loop: the robot got to the goal and never entered an occupied cell
    track = out["track"][:, 1:3]
    rc_ = frame.cell_of(track)
    assert np.all(map_a[rc_[:, 0], rc_[:, 1]] == 0)
    assert np.min(np.linalg.norm(track - GOAL, axis=1)) <= RADIUS + 0.1
    # the control rate held
    all_tw = out["twists"][:, 0]
    rate = (len(all_tw) - 1) / (all_tw[-1] - all_tw[0])
    assert rate > 8.0, rate
    # 4. the service: V at the start is fn.solve's
    sp = out["service_plan"]
    assert np.allclose(sp[0, :2], scenario["service_start"])
    assert math.isclose(sp[0, 2], f_a.value(np.array([scenario["service_start"]]))[0], rel_tol=1e-6)
    assert np.linalg.norm(sp[-1, :2] - GOAL) <= RADIUS + SETTINGS.h
    # 5. a new map: replanned, the costmap is fn.solve's on map B
    last = max(int(k.split("_")[1]) for k in out.files if k.startswith("costmap_") and
               k.split("_")[1].isdigit())
    _, _, V_b = _reference(map_b)
    _check_costmap(out[f"costmap_{last}"], out["scales"][-1], V_b, map_b)
    assert np.all(out[f"costmap_{last}"][:25, 40:46] == 100) and np.any(out["costmap_0"][:25, 40:46] < 100)
    # 6. bad messages logged and ignored, the node stayed up
    assert ev["costmaps_after_bad"] == 0, ev
    assert ev["twists_after_bad"] >= 0.8 * 10 * ev["after_bad_s"] * 0.8, ev
    assert "ignored a map message" in node_log and "empty map" in node_log, why
    assert "info.resolution = 0.0" in node_log and "in an obstacle" in node_log, why
    figure = os.environ.get("FEMNAV_ROS_FIGURE")
    if figure:
        _figure(figure, out, frame, V_a, map_a, plans[0], track)


def _figure(path, out, frame, V, grid, plan, track):
    """V decoded from the node's costmap, the node's first plan and the robot's track."""
    import matplotlib.pyplot as plt

    sc = out["scales"][0]
    c = out["costmap_0"].astype(np.int64) % 256
    img = np.where(c <= 99, sc[0] + c * (sc[1] - sc[0]) / 99, np.nan)
    x0, y0 = frame.origin[:2]
    ext = (x0, x0 + frame.shape[1] * frame.resolution, y0, y0 + frame.shape[0] * frame.resolution)
    fig, ax = plt.subplots(figsize=(7, 4.4))
    im = ax.imshow(img, origin="lower", extent=ext, cmap="viridis")
    ax.imshow(np.where(grid != 0, 1.0, np.nan), origin="lower", extent=ext, cmap="gray_r",
              vmin=0, vmax=1.5)
    ax.plot(plan[:, 0], plan[:, 1], "w--", lw=1.5, label="/femnav/plan (first)")
    ax.plot(track[:, 0], track[:, 1], "r-", lw=1.5, label="robot track (driven by /cmd_vel)")
    ax.add_patch(plt.Circle(GOAL, RADIUS, fill=False, color="w"))
    ax.set_aspect("equal")
    ax.legend(loc="upper left", fontsize=8)
    fig.colorbar(im, ax=ax, label="V decoded from /femnav/value")
    ax.set_title("femnav-ros over DDS (tests/test_ros_node.py)")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
