"""A C-space as plain arrays (for femnav's field file) and back.

A :class:`~femnav.cspace.CSpace` tests poses against polygons: the contours of
the robot's parts and grasp region, of the obstacles and the target (curved
shapes as the chords it realised them with), and, for a World domain, the
contours of its parts. :func:`cspace_arrays` stores exactly those contours;
:func:`cspace_from_arrays` rebuilds a CSpace from them whose pose tests are the
original's. A part of one contour comes back as a polygon with the same vertices
(identical tests); a part with several contours (holes, disjoint pieces) is
rebuilt by union and difference of its contours' polygons, so its vertices
pass through Clipper once more (differences of order 1e−8 of the world's size,
in touching cases only). A World domain's parts are stored as the chords
:meth:`~femnav.World.part_at` uses by default (domain size / 2000).
"""

from __future__ import annotations

import numpy as np

from ..errors import GeometryError
from ..geometry import World, polygon
from ._robot import RigidRobot
from ._space import CSpace

__all__ = ["cspace_arrays", "cspace_from_arrays"]


def _put(arrays: dict, key: str, contours) -> None:
    """Store a list of ``(n_i, 2)`` contours as ``key_v`` (Σn_i, 2) and ``key_n`` (k,)."""
    contours = [np.asarray(c, float) for c in contours]
    arrays[f"{key}_v"] = np.concatenate(contours).reshape(-1, 2)
    arrays[f"{key}_n"] = np.array([len(c) for c in contours], dtype=np.int64)


def _get(arrays, key: str) -> list:
    v, n = arrays[f"{key}_v"], arrays[f"{key}_n"]
    return np.split(v, np.cumsum(n)[:-1])


def _shape(contours):
    """A Shape of ``contours`` (counter-clockwise outlines, clockwise holes)."""
    def signed_area(c):
        return 0.5 * np.sum(c[:, 0] * np.roll(c[:, 1], -1) - np.roll(c[:, 0], -1) * c[:, 1])

    if len(contours) == 1:
        return polygon(contours[0])
    outer = [polygon(c) for c in contours if signed_area(c) > 0]
    holes = [polygon(c) for c in contours if signed_area(c) <= 0]
    if not outer:
        raise GeometryError("a stored C-space part has no outer contour")
    s = outer[0]
    for o in outer[1:]:
        s = s | o
    for hole in holes:
        s = s - hole
    return s


def cspace_arrays(cs: CSpace) -> tuple[dict, dict]:
    """The description of ``cs``: ``meta`` (JSON-able) and its contour arrays.

    Returns
    -------
    meta : dict
    arrays : dict of str to ndarray
        ``"<part>_v"`` (n, 2) float vertices and ``"<part>_n"`` (k,) int contour lengths.
    """
    arrays: dict = {}
    robot = cs.robot
    for i, region in enumerate(robot.body):
        _put(arrays, f"robot{i}", region.contours)
    if robot.grasp_region is not None:
        _put(arrays, "grasp", robot.grasp_region.contours)
    obstacles = list(cs._obs)
    for i, name in enumerate(obstacles):
        _put(arrays, f"obstacle{i}", cs._obs[name].contours)
    target = None
    if cs._target is not None:
        hit = [n for n in obstacles if cs._obs[n] is cs._target]
        if hit:
            target = hit[0]
        else:
            _put(arrays, "target", cs._target.contours)
    world = None
    if cs.world is not None:
        w = cs.world
        seg = w.scale / 2000  # the realisation World.part_at uses by default
        world = {"obstacles": list(w.obstacles), "goals": list(w.goals)}
        _put(arrays, "domain", w.domain.section(seg).to_polygons())
        for kind in ("obstacles", "goals"):
            for i, (name, s) in enumerate(getattr(w, kind).items()):
                _put(arrays, f"{kind}{i}", s.section(seg).to_polygons())
    meta = {"n_robot": len(robot.body), "grasp": robot.grasp_region is not None,
            "obstacles": obstacles, "target": target, "goal_rule": cs.goal_rule,
            "goal_name": cs.goal_name, "ell": float(cs.ell),
            "bounds": [float(b) for b in cs.bounds], "world": world}
    return meta, arrays


def cspace_from_arrays(meta: dict, arrays) -> CSpace:
    """Rebuild the CSpace that :func:`cspace_arrays` described."""
    robot = RigidRobot([_shape(_get(arrays, f"robot{i}")) for i in range(meta["n_robot"])],
                       grasp=_shape(_get(arrays, "grasp")) if meta["grasp"] else None)
    obstacles = {name: _shape(_get(arrays, f"obstacle{i}"))
                 for i, name in enumerate(meta["obstacles"])}
    target = meta["target"]
    if target is None and "target_v" in arrays:
        target = _shape(_get(arrays, "target"))
    w = meta["world"]
    if w is None:
        b = meta["bounds"]
        domain = ((b[0], b[1]), (b[2], b[3]))
    else:
        domain = World(_shape(_get(arrays, "domain")),
                       obstacles={n: _shape(_get(arrays, f"obstacles{i}"))
                                  for i, n in enumerate(w["obstacles"])},
                       goals={n: _shape(_get(arrays, f"goals{i}"))
                              for i, n in enumerate(w["goals"])})
    return CSpace(robot, domain, obstacles=obstacles, target=target,
                  goal_rule=meta["goal_rule"], goal_name=meta["goal_name"], ell=meta["ell"])
