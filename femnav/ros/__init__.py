"""The ROS 2 bridge: the ``femnav-ros`` node and its ROS-free logic.

The node itself (:mod:`femnav.ros._node`, rclpy) needs the ``[ros]`` extra on
Python >= 3.12; everything exported here runs without ROS.
"""

from ._control import (DRIVES, Command, body_twist, check_map, descent_points, parse_goal,
                       pose_is_stale, quaternion_from_yaw, velocity_command, yaw_from_quaternion)
from ._entry import main
from ._solve import SolveSettings, Solved, goal_on_map, solve_on_map

__all__ = ["main", "DRIVES", "Command", "body_twist", "check_map", "descent_points", "parse_goal",
           "pose_is_stale", "quaternion_from_yaw", "velocity_command", "yaw_from_quaternion",
           "SolveSettings", "Solved", "goal_on_map", "solve_on_map"]
