"""The other side of tests/test_ros_node.py: a ROS 2 process talking to femnav-ros over DDS.

Run inside the ``[ros]`` virtual environment (Python >= 3.12):
``python ros_driver.py SCENARIO.json OUT.npz``. It publishes the maps and goal the
scenario names (the map latched, as map_server does), plays a holonomic robot that
integrates the cmd_vel it receives and publishes its pose on /odom, records what
the node publishes (costmaps, their scale, plans, twists with the pose they were
received at), calls the solve service, and writes everything to OUT.npz. Phases:

1. ``map_a`` + ``goal`` → wait for a costmap, a plan, twists; drive ``drive_s`` seconds;
2. the service ``/femnav/solve`` for the same goal from ``service_start``;
3. ``map_b`` → wait for a second costmap (the replan);
4. bad messages: an empty map, a map of resolution 0, a goal inside an obstacle;
   then check the node still sends twists and publishes no new costmap.
"""

from __future__ import annotations

import json
import math
import sys
import time

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from nav_msgs.srv import GetPlan
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray

LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     reliability=ReliabilityPolicy.RELIABLE)


def grid_msg(grid, res, origin):
    m = OccupancyGrid()
    m.header.frame_id = "map"
    m.info.resolution = float(res)
    m.info.height, m.info.width = (int(v) for v in np.shape(grid)) if np.size(grid) else (0, 0)
    m.info.origin.position.x, m.info.origin.position.y = float(origin[0]), float(origin[1])
    m.info.origin.orientation.w = 1.0
    m.data = np.asarray(grid, dtype=np.int8).reshape(-1).tolist()
    return m


def main(scenario_path, out_path):
    sc = json.loads(open(scenario_path).read())
    rclpy.init()
    node = rclpy.create_node("femnav_test_driver")
    log = node.get_logger()
    map_pub = node.create_publisher(OccupancyGrid, "/map", LATCHED)
    goal_pub = node.create_publisher(PoseStamped, "/goal_pose", 10)
    odom_pub = node.create_publisher(Odometry, "/odom", 10)
    rec = {"costmaps": [], "costmap_t": [], "scales": [], "plans": [], "twists": [],
           "track": [], "events": {}}
    robot = np.array(sc["start"] + [0.0], dtype=float)  # x, y, yaw
    last_twist = [np.zeros(3), 0.0]

    def on_costmap(m):
        rec["costmaps"].append(np.array(m.data, dtype=np.int8).reshape(m.info.height, m.info.width))
        rec["costmap_t"].append(time.monotonic())
        rec.setdefault("costmap_info", [m.info.resolution, m.info.origin.position.x,
                                        m.info.origin.position.y])

    def on_twist(t):
        v = np.array([t.linear.x, t.linear.y, t.angular.z])
        rec["twists"].append([time.monotonic(), *robot, *v])
        last_twist[0], last_twist[1] = v, time.monotonic()

    node.create_subscription(OccupancyGrid, "/femnav/value", on_costmap, LATCHED)
    node.create_subscription(Float64MultiArray, "/femnav/value_scale",
                             lambda m: rec["scales"].append(list(m.data)), LATCHED)
    node.create_subscription(Path, "/femnav/plan", lambda m: rec["plans"].append(
        [[p.pose.position.x, p.pose.position.y] for p in m.poses]), 10)
    node.create_subscription(Twist, "/cmd_vel", on_twist, 10)
    client = node.create_client(GetPlan, "/femnav/solve")

    def publish_pose(dt):
        v, t = last_twist
        if dt > 0 and time.monotonic() - t < 0.5:  # holonomic body-frame twist, integrated
            c, s = math.cos(robot[2]), math.sin(robot[2])
            robot[0] += dt * (c * v[0] - s * v[1])
            robot[1] += dt * (s * v[0] + c * v[1])
            robot[2] += dt * v[2]
        o = Odometry()
        o.header.frame_id = "map"
        o.header.stamp = node.get_clock().now().to_msg()
        o.pose.pose.position.x, o.pose.pose.position.y = float(robot[0]), float(robot[1])
        o.pose.pose.orientation.z, o.pose.pose.orientation.w = (math.sin(robot[2] / 2),
                                                                math.cos(robot[2] / 2))
        odom_pub.publish(o)
        rec["track"].append([time.monotonic(), *robot])

    def goal_msg(g):
        p = PoseStamped()
        p.header.frame_id = "map"
        p.pose.position.x, p.pose.position.y = float(g[0]), float(g[1])
        p.pose.orientation.w = 1.0
        return p

    def spin_for(seconds, until=None, pose=True):
        end, last = time.monotonic() + seconds, time.monotonic()
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.02)
            now = time.monotonic()
            if pose and now - last >= 0.05:
                publish_pose(now - last)
                last = now
            if until is not None and until():
                return True
        return until is None

    t0 = time.monotonic()
    # the goal topic is not latched (as RViz's): wait until the node listens
    spin_for(sc["discovery_s"], lambda: goal_pub.get_subscription_count() > 0)
    rec["events"]["node_found_s"] = time.monotonic() - t0
    map_pub.publish(grid_msg(sc["map_a"], sc["resolution"], sc["origin"]))
    t_map = time.monotonic()
    goal_pub.publish(goal_msg(sc["goal"]))
    ok = spin_for(sc["solve_timeout_s"], lambda: len(rec["costmaps"]) >= 1)
    rec["events"]["first_costmap_s"] = time.monotonic() - t_map if ok else -1.0
    log.info(f"first costmap: {ok}")
    spin_for(sc["drive_s"])
    n_tw = len(rec["twists"])
    rec["events"]["drive_twists"] = n_tw
    # the service: solve for the goal, V at the start
    if client.wait_for_service(timeout_sec=10.0):
        req = GetPlan.Request()
        req.start = goal_msg(sc["service_start"])
        req.goal = goal_msg(sc["goal"])
        fut = client.call_async(req)
        spin_for(sc["solve_timeout_s"], lambda: fut.done())
        if fut.done() and fut.result() is not None:
            rec["service_plan"] = [[p.pose.position.x, p.pose.position.y, p.pose.position.z]
                                   for p in fut.result().plan.poses]
    # replan on a new map
    n0 = len(rec["costmaps"])
    map_pub.publish(grid_msg(sc["map_b"], sc["resolution"], sc["origin"]))
    t_map = time.monotonic()
    ok = spin_for(sc["solve_timeout_s"], lambda: len(rec["costmaps"]) > n0)
    rec["events"]["replan_s"] = time.monotonic() - t_map if ok else -1.0
    spin_for(1.0)
    # bad messages
    n1, tw1 = len(rec["costmaps"]), len(rec["twists"])
    map_pub.publish(grid_msg(np.zeros((0, 0)), sc["resolution"], sc["origin"]))
    spin_for(0.5)
    map_pub.publish(grid_msg(sc["map_b"], 0.0, sc["origin"]))
    spin_for(0.5)
    goal_pub.publish(goal_msg(sc["goal_in_obstacle"]))
    spin_for(sc["after_bad_s"])
    rec["events"]["costmaps_after_bad"] = len(rec["costmaps"]) - n1
    rec["events"]["twists_after_bad"] = len(rec["twists"]) - tw1
    rec["events"]["after_bad_s"] = sc["after_bad_s"] + 1.0
    rec["events"]["total_s"] = time.monotonic() - t0
    out = {"events": json.dumps(rec["events"]),
           "twists": np.array(rec["twists"]).reshape(-1, 7),
           "track": np.array(rec["track"]).reshape(-1, 4),
           "scales": np.array(rec["scales"]).reshape(-1, 3),
           "costmap_t": np.array(rec["costmap_t"]),
           "costmap_info": np.array(rec.get("costmap_info", [np.nan] * 3))}
    for k, c in enumerate(rec["costmaps"]):
        out[f"costmap_{k}"] = c
    for k, p in enumerate(rec["plans"]):
        out[f"plan_{k}"] = np.array(p).reshape(-1, 2)
    if "service_plan" in rec:
        out["service_plan"] = np.array(rec["service_plan"]).reshape(-1, 3)
    np.savez(out_path, **out)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
