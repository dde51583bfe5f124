"""femnav-ros on a 400 x 600-cell map: latency from the map to the first costmap, the
cmd_vel rate held meanwhile, and the node's memory.

Run in the ``[ros]`` environment (Python >= 3.12) from the checkout::

    PYTHONPATH=. ROS_DOMAIN_ID=42 python tests/benchmarks/ros_node_latency.py [--maps 3]

It starts ``femnav-ros`` as a subprocess (pose from /odom, published here at 20 Hz),
publishes an office-like map (0.05 m cells, 30 m x 20 m, walls with doors and
pillars) with a goal, and prints one line per map: seconds from publishing to the
costmap's arrival, the solve time the node logged, the cmd_vel rate over the wait,
and the node's resident memory (VmRSS, and VmHWM, its peak).
"""

from __future__ import annotations

import argparse
import math
import os
import re
import subprocess
import sys
import time

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import OccupancyGrid, Odometry
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     reliability=ReliabilityPolicy.RELIABLE)


def office(seed: int, rows: int = 400, cols: int = 600) -> np.ndarray:
    rng = np.random.default_rng(seed)
    g = np.zeros((rows, cols), dtype=np.int8)
    for c in (150, 300, 450):  # three inner walls, each with two doors
        g[:, c:c + 4] = 100
        for d in rng.choice(np.arange(20, rows - 40), 2, replace=False):
            g[d:d + 24, c:c + 4] = 0
    for _ in range(25):  # pillars and furniture
        r, c = rng.integers(10, rows - 30), rng.integers(10, cols - 30)
        g[r:r + rng.integers(4, 20), c:c + rng.integers(4, 20)] = 100
    g[190:210, 20:40] = 0  # the start's room corner and the goal area kept free
    g[180:220, 540:580] = 0
    return g


def rss(pid: int) -> tuple[float, float]:
    text = open(f"/proc/{pid}/status").read()
    get = lambda k: float(re.search(rf"{k}:\s+(\d+) kB", text).group(1)) / 1024  # noqa: E731
    return get("VmRSS"), get("VmHWM")


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--maps", type=int, default=3)
    args = ap.parse_args()
    log = open("ros_node_latency.node.log", "w")
    node_p = subprocess.Popen([sys.executable, "-c", "import sys; from femnav.ros import main; "
                               "sys.exit(main())", "--ros-args", "-p", "pose_source:=odom",
                               "-p", "rate:=10.0"], stdout=log, stderr=subprocess.STDOUT)
    rclpy.init()
    n = rclpy.create_node("femnav_latency")
    map_pub = n.create_publisher(OccupancyGrid, "/map", LATCHED)
    goal_pub = n.create_publisher(PoseStamped, "/goal_pose", 10)
    odom_pub = n.create_publisher(Odometry, "/odom", 10)
    got, twists = [], []
    n.create_subscription(OccupancyGrid, "/femnav/value", lambda m: got.append(time.monotonic()),
                          LATCHED)
    n.create_subscription(Twist, "/cmd_vel", lambda m: twists.append(time.monotonic()), 10)

    def spin(seconds, until=None):
        end, last = time.monotonic() + seconds, 0.0
        while time.monotonic() < end and not (until and until()):
            rclpy.spin_once(n, timeout_sec=0.01)
            if time.monotonic() - last > 0.05:
                o = Odometry()
                o.pose.pose.position.x, o.pose.pose.position.y = 1.5, 10.0
                o.pose.pose.orientation.w = 1.0
                odom_pub.publish(o)
                last = time.monotonic()

    spin(120, lambda: goal_pub.get_subscription_count() > 0)
    spin(8)  # the node's warm-up solve
    print(f"idle node: VmRSS {rss(node_p.pid)[0]:.0f} MiB", flush=True)
    import femnav as fn

    maps, seed = [], 0
    while len(maps) < args.maps:  # offices whose free space is one piece
        g, seed = office(seed), seed + 1
        try:
            fn.World.from_occupancy(g, 0.05, (0, 0, 0), goals={"goal": (28.0, 10.0, 0.25)})
        except fn.errors.GeometryError:
            continue
        maps.append(g)
    for k, g in enumerate(maps):
        m = OccupancyGrid()
        m.header.frame_id = "map"
        m.info.resolution, (m.info.height, m.info.width) = 0.05, g.shape
        m.info.origin.orientation.w = 1.0
        m.data = g.reshape(-1).tolist()
        goal = PoseStamped()
        goal.pose.position.x, goal.pose.position.y = 28.0, 10.0
        n0, t_tw = len(got), len(twists)
        if k == 0:
            goal_pub.publish(goal)
        t0 = time.monotonic()
        map_pub.publish(m)
        spin(600, lambda: len(got) > n0)
        dt = got[-1] - t0 if len(got) > n0 else math.nan
        tw = [t for t in twists[t_tw:] if t >= t0]
        rate = (len(tw) - 1) / (tw[-1] - tw[0]) if len(tw) > 2 else math.nan
        gaps = np.diff(tw).max() if len(tw) > 2 else math.nan
        cur, peak = rss(node_p.pid)
        print(f"map {k}: 400 x 600 cells -> costmap in {dt:.2f} s; cmd_vel {rate:.2f} Hz over "
              f"the wait (longest gap {gaps:.3f} s); node VmRSS {cur:.0f} MiB, peak {peak:.0f} MiB",
              flush=True)
    spin(1.0)
    node_p.send_signal(2)
    node_p.wait(timeout=30)
    n.destroy_node()
    rclpy.shutdown()
    log.close()
    solves = re.findall(r"solved in ([\d.]+) s", open("ros_node_latency.node.log").read())
    print(f"node log: solves {solves} s; exit code {node_p.returncode}")
    return 0


if __name__ == "__main__":
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    sys.exit(main())
