"""The ROS-free logic of the node: maps and goals checked, velocity commands, staleness.

Everything here takes and returns plain numbers and arrays, so that it runs and is
tested without ROS (Python 3.10+); :mod:`femnav.ros._node` only moves messages.

Velocity commands. ``cmd_vel`` is a ``geometry_msgs/Twist`` in the robot's body
frame. The field's optimal velocity at the pose is ``v = G u*(x)`` (world frame),
limited to ``max_speed``:

* ``drive="holonomic"``: ``(vx, vy) = R(−θ) v``, ``wz = 0``;
* ``drive="unicycle"`` (differential drive): with the heading error
  ``e = wrap(atan2(v_y, v_x) − θ)``, forward speed ``vx = max(0, |v| cos e)`` (the
  projection of v on the heading; never backwards) and turn rate
  ``wz = heading_gain · e`` clipped to ``±max_turn`` (``heading_gain`` in 1/s: the
  heading error decays as ``exp(−heading_gain · t)`` while the robot turns).

The command is zero when there is no field, the pose is older than
``pose_timeout`` seconds, or the pose is not in the field's free space (inside an
obstacle or off the map); inside a goal u* is zero by itself.
"""

from __future__ import annotations

import math
import re
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from ..geometry import MapFrame

__all__ = ["Command", "DRIVES", "body_twist", "pose_is_stale", "velocity_command", "check_map",
           "parse_goal", "yaw_from_quaternion", "quaternion_from_yaw", "descent_points"]

DRIVES = ("holonomic", "unicycle")


class Command(NamedTuple):
    """A body-frame velocity command and why it is what it is."""

    vx: float
    vy: float
    wz: float
    reason: str  # "ok", "no field", "no pose", "stale pose", "pose not in free space", "at goal"


ZERO = (0.0, 0.0, 0.0)


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Rotation about z of a unit quaternion, radians in (−π, π]."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_from_yaw(yaw: float) -> tuple[float, float, float, float]:
    """``(x, y, z, w)`` of a rotation by ``yaw`` about z."""
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


def pose_is_stale(received: float | None, now: float, timeout: float) -> bool:
    """Whether a pose received at ``received`` (seconds, None: never) is older than ``timeout`` at ``now``."""
    return received is None or not (now - received <= timeout)


def body_twist(v: Any, yaw: float, *, drive: str = "holonomic", max_speed: float = 0.5,
               heading_gain: float = 1.5, max_turn: float = 1.5) -> tuple[float, float, float]:
    """Body-frame ``(vx, vy, wz)`` for the world-frame velocity ``v`` (2,) at heading ``yaw``
    (see the module notes for the two drives)."""
    v = np.asarray(v, dtype=float).reshape(2)
    if not np.all(np.isfinite(v)):
        return ZERO
    speed = float(np.hypot(*v))
    if speed > max_speed > 0:
        v = v * (max_speed / speed)
        speed = max_speed
    c, s = math.cos(yaw), math.sin(yaw)
    if drive == "holonomic":
        return float(c * v[0] + s * v[1]), float(-s * v[0] + c * v[1]), 0.0
    if drive != "unicycle":
        raise InputError(f"drive={drive!r} must be one of {DRIVES}")
    if speed == 0.0:
        return ZERO
    err = math.atan2(v[1], v[0]) - yaw
    err = math.atan2(math.sin(err), math.cos(err))
    wz = max(-max_turn, min(max_turn, heading_gain * err))
    return max(0.0, speed * math.cos(err)), 0.0, float(wz)


def velocity_command(field: Any, pose: tuple[float, float, float] | None, received: float | None,
                     now: float, *, pose_timeout: float = 0.5, **drive: Any) -> Command:
    """The command at ``pose = (x, y, yaw)`` for ``field`` (None: no field), zero whenever it
    cannot be trusted; ``drive`` goes to :func:`body_twist`."""
    if field is None:
        return Command(*ZERO, "no field")
    if pose is None:
        return Command(*ZERO, "no pose")
    if pose_is_stale(received, now, pose_timeout):
        return Command(*ZERO, "stale pose")
    x = np.array([[pose[0], pose[1]]], dtype=float)
    if not np.all(np.isfinite(x)) or not bool(np.asarray(field.contains(x)).reshape(-1)[0]) \
            or not np.isfinite(np.asarray(field.value(x)).reshape(-1)[0]):
        return Command(*ZERO, "pose not in free space")
    u = np.asarray(field.control(x), dtype=float).reshape(-1)
    G = getattr(field, "G", None)
    v = np.asarray(G, dtype=float) @ u if isinstance(G, np.ndarray) and G.ndim == 2 else u
    if not np.any(v):
        return Command(*ZERO, "at goal")
    return Command(*body_twist(v[:2], float(pose[2]), **drive), "ok")


def check_map(width: int, height: int, resolution: float, origin: tuple[float, float, float],
              data: Any) -> tuple[NDArray[np.int8], MapFrame]:
    """An ``OccupancyGrid``'s fields as a ``(height, width)`` int8 grid (row 0 = origin row)
    and its :class:`~femnav.MapFrame`.

    Raises
    ------
    InputError
        An empty map, a resolution that is not a finite number > 0, data of the wrong
        length, values outside −1..100, a non-finite origin; naming the field.
    """
    width, height = int(width), int(height)
    if width < 1 or height < 1:
        raise InputError(f"map: info.width x info.height = {width} x {height}, an empty map")
    r = float(resolution)
    if not (math.isfinite(r) and r > 0):
        raise InputError(f"map: info.resolution = {resolution!r}, must be a finite number > 0")
    grid = np.asarray(data, dtype=np.int16).reshape(-1)
    if grid.size != width * height:
        raise InputError(f"map: data has {grid.size} cells, info says {width} x {height} = "
                         f"{width * height}")
    if grid.size and (grid.min() < -1 or grid.max() > 100):
        raise InputError(f"map: data values must lie in -1..100, found {grid.min()}..{grid.max()}")
    frame = MapFrame(r, (height, width), tuple(origin))  # checks the origin
    return grid.astype(np.int8).reshape(height, width), frame


_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"


def parse_goal(value: Any) -> tuple[float, float] | None:
    """The ``goal`` parameter: ``[x, y]`` as a list of numbers or a string ``"[x, y]"`` / ``"x,y"``;
    empty (``""``, ``[]``, None) is no goal."""
    if value is None or (isinstance(value, (str, list, tuple)) and len(value) == 0):
        return None
    if isinstance(value, str):
        nums = re.findall(_NUMBER, value)
        if len(nums) != 2 or re.sub(_NUMBER, "", value).strip(" []()\t,") != "":
            raise InputError(f"goal={value!r}: expected [x, y]")
        value = [float(n) for n in nums]
    try:
        g = [float(v) for v in value]
    except (TypeError, ValueError):
        raise InputError(f"goal={value!r}: expected [x, y]") from None
    if len(g) != 2 or not all(math.isfinite(v) for v in g):
        raise InputError(f"goal={value!r}: expected two finite numbers [x, y]")
    return g[0], g[1]


def descent_points(field: Any, start: Any, *, max_points: int = 400) -> NDArray[np.float64]:
    """The descent path of V from ``start`` (2,) as ``(k, 2)`` points (at most ``max_points``,
    thinned evenly, first and last kept); ``(0, 2)`` when the start is not in free space."""
    x0 = np.asarray(start, dtype=float).reshape(1, 2)
    if not np.isfinite(np.asarray(field.value(x0)).reshape(-1)[0]):
        return np.empty((0, 2))
    d = field.descend(x0[0])
    p = np.asarray(d.path, dtype=float)
    if len(p) > max_points:
        p = p[np.unique(np.linspace(0, len(p) - 1, max_points).round().astype(int))]
    return p
