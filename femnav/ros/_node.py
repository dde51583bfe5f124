"""The ``femnav-ros`` node (rclpy): /map in; V costmap, descent path and cmd_vel out.

Needs the ``[ros]`` extra (ROS 2 Kilted wheels, Python ≥ 3.12). Threads, each doing
one kind of work, so that nothing slow stands between a pose and its cmd_vel:

* the main thread spins a single-threaded executor over the inputs (map, goal,
  pose) and the control timer: each callback is short;
* solves run in the solver thread, and a finished solve replaces the node's state
  in one assignment;
* plans (a descent: seconds on a large map) run in the planner thread;
* the ``~/solve`` service (it waits for a solve) is served by a second node of the
  same name plus ``_service`` (the service keeps the name ``<node>/solve``) on its own
  executor and thread.

rclpy's ``MultiThreadedExecutor`` is not used: with its pool of Python threads the
executor's own loop took 40 % of a core and cmd_vel fell to 5 Hz (set to 10 Hz) on an
idle 2-core machine (rclpy 9.1.2); the single-threaded executor holds 10 Hz.
See docs/howto/ros2.md for topics and parameters.
"""

from __future__ import annotations

import math
import signal
from dataclasses import replace
import threading
import time
from typing import Any

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, Twist
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from nav_msgs.srv import GetPlan
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rcl_interfaces.msg import ParameterDescriptor
from std_msgs.msg import Float64MultiArray

from ..errors import FemnavError
from ..geometry import MapFrame
from ._control import (DRIVES, check_map, descent_points, parse_goal, quaternion_from_yaw,
                       velocity_command, yaw_from_quaternion)
from ._solve import SolveSettings, Solved, goal_on_map, solve_on_map

__all__ = ["FemnavNode", "run"]

LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     reliability=ReliabilityPolicy.RELIABLE)
PARAMETERS = {  # name: default (documented in docs/howto/ros2.md)
    "map_topic": "/map", "goal_topic": "/goal_pose", "pose_source": "amcl",
    "amcl_topic": "/amcl_pose", "odom_topic": "/odom", "costmap_topic": "/femnav/value",
    "plan_topic": "/femnav/plan", "cmd_vel_topic": "/cmd_vel", "frame_id": "map",
    "field": "", "rate": 10.0, "plan_rate": 1.0, "pose_timeout": 0.5, "drive": "holonomic",
    "max_speed": 0.5, "heading_gain": 1.5, "max_turn": 1.5, "solve_timeout": 120.0,
    "warm_up": True,
    **{k: v for k, v in SolveSettings().__dict__.items()},
}


class FemnavNode(Node):
    """The node; ``run()`` spins it."""

    def __init__(self) -> None:
        super().__init__("femnav")
        for name, default in PARAMETERS.items():
            self.declare_parameter(name, default)
        self.declare_parameter("goal", "", ParameterDescriptor(dynamic_typing=True))
        p = {name: self.get_parameter(name).value for name in PARAMETERS}
        if p["drive"] not in DRIVES:
            raise FemnavError(f"parameter drive={p['drive']!r} must be one of {DRIVES}")
        if p["pose_source"] not in ("amcl", "odom"):
            raise FemnavError(f"parameter pose_source={p['pose_source']!r} must be amcl or odom")
        self.p = p
        self.settings = SolveSettings(**{k: type(getattr(SolveSettings(), k))(p[k])
                                         for k in SolveSettings().__dict__})
        self.log = self.get_logger()
        self.state: Solved | None = None  # replaced whole by the solver thread
        self.map: tuple[np.ndarray, Any] | None = None
        self.goal = parse_goal(self.get_parameter("goal").value)
        self.pose: tuple[float, float, float] | None = None
        self.pose_received: float | None = None
        self.sent = 0
        self._wake = threading.Condition()
        self._request = 0  # version of the latest map/goal
        self._done = threading.Event()
        self._stop = False
        self.costmap_pub = self.create_publisher(OccupancyGrid, p["costmap_topic"], LATCHED)
        self.scale_pub = self.create_publisher(Float64MultiArray, p["costmap_topic"] + "_scale",
                                               LATCHED)
        self.plan_pub = self.create_publisher(Path, p["plan_topic"], 10)
        self.cmd_pub = self.create_publisher(Twist, p["cmd_vel_topic"], 10)
        # inputs and the control timer on this node's executor (each callback is short); a
        # descent (a plan on a large map takes seconds) in the planner thread, and the
        # service, which waits for a solve, on a node of its own (see the module docstring)
        self.create_subscription(OccupancyGrid, p["map_topic"], self.on_map, LATCHED)
        self.create_subscription(PoseStamped, p["goal_topic"], self.on_goal, 10)
        if p["pose_source"] == "amcl":
            self.create_subscription(PoseWithCovarianceStamped, p["amcl_topic"],
                                     lambda m: self.on_pose(m.pose.pose), 10)
        else:
            self.create_subscription(Odometry, p["odom_topic"], lambda m: self.on_pose(m.pose.pose),
                                     10)
        self.create_timer(1.0 / float(p["rate"]), self.on_control)
        self.service_node = rclpy.create_node(self.get_name() + "_service",
                                              namespace=self.get_namespace())
        self.service_node.create_service(GetPlan, self.get_fully_qualified_name() + "/solve",
                                         self.on_solve)
        self._halt = threading.Event()  # set by stop(): the planner thread ends
        self._worker = threading.Thread(target=self._solver, name="femnav-solver", daemon=True)
        self._worker.start()
        self._planner = threading.Thread(target=self._plans, name="femnav-planner", daemon=True)
        self._planner.start()
        if p["field"]:
            self._load_field(p["field"])
        self.log.info(f"femnav node up: map {p['map_topic']}, goal {p['goal_topic']}"
                      f"{f' / goal:={list(self.goal)}' if self.goal else ''}, pose "
                      f"{p['amcl_topic'] if p['pose_source'] == 'amcl' else p['odom_topic']}, "
                      f"cmd_vel at {p['rate']:g} Hz ({p['drive']})")

    # -- inputs ----------------------------------------------------------------------------
    def on_map(self, msg: OccupancyGrid) -> None:
        o = msg.info.origin
        yaw = yaw_from_quaternion(o.orientation.x, o.orientation.y, o.orientation.z,
                                  o.orientation.w)
        try:
            grid, frame = check_map(msg.info.width, msg.info.height, msg.info.resolution,
                                    (o.position.x, o.position.y, yaw), msg.data)
        except FemnavError as exc:
            self.log.error(f"ignored a map message: {exc}")
            return
        self.map = (grid, frame)
        self.log.info(f"map {frame.shape[1]} x {frame.shape[0]} cells at {frame.resolution:g} m")
        self._ask()

    def on_goal(self, msg: PoseStamped) -> None:
        g = (float(msg.pose.position.x), float(msg.pose.position.y))
        if not all(math.isfinite(v) for v in g):
            self.log.error(f"ignored a goal message: position {g} is not finite")
            return
        if self.map is not None:
            try:
                goal_on_map(*self.map, g, self.settings)
            except FemnavError as exc:
                self.log.error(f"ignored a goal message: {exc}")
                return
        self.goal = g
        self.log.info(f"goal ({g[0]:.3f}, {g[1]:.3f})")
        self._ask()

    def on_pose(self, pose: Any) -> None:
        q = pose.orientation
        self.pose = (float(pose.position.x), float(pose.position.y),
                     yaw_from_quaternion(q.x, q.y, q.z, q.w))
        self.pose_received = time.monotonic()

    def _load_field(self, path: str) -> None:
        from ..io import load_field, value_costmap, costmap_frame

        try:
            f = load_field(path)
            frame = costmap_frame(f, None if getattr(f.problem.world, "frame", None) else 0.05)
            codes, scale = value_costmap(f, frame, self.settings.v_max or None)
        except FemnavError as exc:
            self.log.error(f"field:={path}: {exc}")
            return
        self.state = Solved(f, frame, (math.nan, math.nan), codes, scale, 0.0, 0)
        self._publish_costmap(self.state)
        self.log.info(f"field {path} loaded")

    # -- the solver thread -----------------------------------------------------------------
    def _ask(self) -> None:
        with self._wake:
            self._request += 1
            self._wake.notify()

    def _warm_up(self) -> None:
        """Solve a 12 x 12-cell map once, so that compiling femnav's kernels (numba, on first
        use) happens before the first real map, not after it."""
        t0 = time.perf_counter()
        grid = np.zeros((12, 12), dtype=np.int8)
        try:
            solve_on_map(grid, MapFrame(0.1, grid.shape), (0.6, 0.6),
                         SolveSettings(h=0.2, goal_radius=0.2))
        except Exception as exc:  # reported, not fatal: real maps are solved all the same
            self.log.warn(f"warm-up solve failed: {type(exc).__name__}: {exc}")
            return
        self.log.info(f"warmed up in {time.perf_counter() - t0:.2f} s")

    def _solver(self) -> None:
        if self.p["warm_up"]:
            self._warm_up()
        done, last = 0, None
        while True:
            with self._wake:
                while not self._stop and (self._request == done or self.map is None
                                          or self.goal is None):
                    self._wake.wait()
                if self._stop:
                    return
                version, (grid, frame), goal = self._request, self.map, self.goal
            done = version
            s = self.state
            if s is not None and last == (id(grid), goal) and s.goal == goal:
                self.state = replace(s, version=version)  # the same map and goal: no solve
                self._done.set()
                continue
            try:
                solved = solve_on_map(grid, frame, goal, self.settings, version)
            except Exception as exc:  # a bad map must not end the node
                self.log.error(f"solve failed, keeping the previous field: "
                               f"{type(exc).__name__}: {exc}")
                self._done.set()
                continue
            self.state, last = solved, (id(grid), goal)
            self._publish_costmap(solved)
            self.log.info(f"solved in {solved.seconds:.2f} s: V {solved.scale['v_min']:.3g}.."
                          f"{solved.scale['v_max']:.3g} (map version {version})")
            self._done.set()

    def _publish_costmap(self, s: Solved) -> None:
        m = OccupancyGrid()
        m.header.frame_id = self.p["frame_id"]
        m.header.stamp = self.get_clock().now().to_msg()
        m.info.resolution = float(s.frame.resolution)
        m.info.height, m.info.width = (int(v) for v in s.frame.shape)
        ox, oy, yaw = s.frame.origin
        m.info.origin.position.x, m.info.origin.position.y = float(ox), float(oy)
        q = quaternion_from_yaw(yaw)
        (m.info.origin.orientation.x, m.info.origin.orientation.y, m.info.origin.orientation.z,
         m.info.origin.orientation.w) = q
        m.data = s.codes.reshape(-1).view(np.int8).tolist()
        self.costmap_pub.publish(m)
        self.scale_pub.publish(Float64MultiArray(
            data=[s.scale["v_min"], s.scale["v_max"], float(s.scale["levels"])]))

    # -- outputs ---------------------------------------------------------------------------
    def on_control(self) -> None:
        s = self.state
        cmd = velocity_command(None if s is None else s.field, self.pose, self.pose_received,
                               time.monotonic(), pose_timeout=self.p["pose_timeout"],
                               drive=self.p["drive"], max_speed=self.p["max_speed"],
                               heading_gain=self.p["heading_gain"], max_turn=self.p["max_turn"])
        t = Twist()
        t.linear.x, t.linear.y, t.angular.z = cmd.vx, cmd.vy, cmd.wz
        self.cmd_pub.publish(t)
        self.sent += 1
        if cmd.reason not in ("ok", getattr(self, "_last_reason", "ok")):
            self.log.warn(f"cmd_vel zero: {cmd.reason}")
        self._last_reason = cmd.reason

    def _path(self, s: Solved, start: Any, with_value: bool) -> Path:
        pts = descent_points(s.field, start)
        msg = Path()
        msg.header.frame_id = self.p["frame_id"]
        msg.header.stamp = self.get_clock().now().to_msg()
        V = s.field.value(pts) if with_value and len(pts) else np.zeros(len(pts))
        for (x, y), v in zip(pts, V):
            ps = PoseStamped()
            ps.header = msg.header
            ps.pose.position.x, ps.pose.position.y = float(x), float(y)
            ps.pose.position.z = float(v)
            ps.pose.orientation.w = 1.0
            msg.poses.append(ps)
        return msg

    def on_plan(self) -> None:
        s, pose = self.state, self.pose
        if s is None or pose is None:
            return
        self.plan_pub.publish(self._path(s, pose[:2], False))

    def _plans(self) -> None:
        """The planner thread: :meth:`on_plan` at ``plan_rate`` until :meth:`stop`."""
        period = 1.0 / float(self.p["plan_rate"])
        while not self._halt.wait(period):
            try:
                self.on_plan()
            except Exception as exc:  # a failed plan must not end the node
                self.log.error(f"plan failed: {type(exc).__name__}: {exc}")

    def on_solve(self, req: Any, resp: Any) -> Any:
        """GetPlan: solve for ``req.goal`` on the current map; the plan from ``req.start``
        (or the robot's pose if ``req.start.header.frame_id`` is empty), each pose's
        ``position.z`` = V there, so ``plan.poses[0].pose.position.z`` is V at the start."""
        g = (float(req.goal.pose.position.x), float(req.goal.pose.position.y))
        if self.map is None:
            self.log.error("solve service: no map yet")
            return resp
        try:
            goal_on_map(*self.map, g, self.settings)
        except FemnavError as exc:
            self.log.error(f"solve service: {exc}")
            return resp
        self._done.clear()
        self.goal = g
        self._ask()
        deadline = time.monotonic() + float(self.p["solve_timeout"])
        while time.monotonic() < deadline:
            s = self.state
            if s is not None and s.goal == g and s.version >= self._request:
                break
            self._done.wait(0.05)
            self._done.clear()
        s = self.state
        if s is None or s.goal != g:
            self.log.error("solve service: no field for that goal in time")
            return resp
        start = ((req.start.pose.position.x, req.start.pose.position.y)
                 if req.start.header.frame_id else (self.pose or (math.nan, math.nan))[:2])
        resp.plan = self._path(s, start, True)
        v0 = resp.plan.poses[0].pose.position.z if resp.plan.poses else math.nan
        self.log.info(f"solve service: goal {g}, V at the start {v0:.6g}")
        return resp

    def stop(self) -> None:
        self._halt.set()
        with self._wake:
            self._stop = True
            self._wake.notify()
        self.cmd_pub.publish(Twist())  # the robot stops when the node does


def run(args: list[str] | None = None) -> int:
    """Spin the node until SIGINT / SIGTERM; publish a zero Twist and shut down cleanly."""
    rclpy.init(args=args, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        node = FemnavNode()
    except FemnavError as exc:
        print(f"femnav-ros: {exc}")
        rclpy.shutdown()
        return 2
    ex, service_ex = SingleThreadedExecutor(), SingleThreadedExecutor()
    ex.add_node(node)
    service_ex.add_node(node.service_node)

    def serve() -> None:
        try:
            while not stop.is_set() and rclpy.ok():
                service_ex.spin_once(timeout_sec=0.1)
        except ExternalShutdownException:  # pragma: no cover - rclpy shut down under it
            pass

    server = threading.Thread(target=serve, name="femnav-service", daemon=True)
    server.start()
    try:
        while not stop.is_set() and rclpy.ok():
            ex.spin_once(timeout_sec=0.1)
    finally:
        node.log.info(f"shutting down ({node.sent} cmd_vel sent)")
        stop.set()
        node.stop()
        server.join(timeout=2.0)
        ex.shutdown(timeout_sec=2.0)
        service_ex.shutdown(timeout_sec=2.0)
        node.service_node.destroy_node()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
