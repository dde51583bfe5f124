"""Built-in worlds: the paper's corridor world (demo and balanced layouts) and a maze."""

from __future__ import annotations

from ..errors import GeometryError
from ._shapes2d import box, disc, rectangle
from ._world2d import World

__all__ = ["corridor_world", "two_corridor_world", "maze_world", "CORRIDOR_PARAMETERS",
           "MAZE_COSTS"]

#: Parameters of the paper's corridor example (Σ = 2I, λ = 1, Navigation PDE).
CORRIDOR_PARAMETERS = {"sigma": 2.0, "lam": 1.0, "alpha": 0.0,
                       "costs": {"goal": 0.0, "obstacle": 20.0, "wall": 20.0}}

#: Boundary costs of the paper's maze example (goal 0, obstacles and walls 20).
MAZE_COSTS = {"goal": 0.0, "obstacle": 20.0, "wall": 20.0}


def corridor_world(narrow: float = 1.5) -> World:
    """The two-corridor world of the paper (Sec. VI-B) as ``femnav demo`` solves it.

    A 10 × 10 square, goal disc of radius 0.5 at (9, 9) in the top-right corner,
    and a band of two obstacles at 4 ≤ y ≤ 6 leaving a wide corridor of width 3
    along the left wall and a narrow one of width ``narrow`` starting at x = 6.5;
    the east obstacle runs into (and is clipped by) the right wall.

    Here the narrow corridor lies on the straight route to the goal, so nearly
    every start right of x ≈ 3 takes it even at width 1.5; the width comparison
    of the paper is made on :func:`two_corridor_world`.
    """
    return World(
        domain=box((0, 0), (10, 10)),
        obstacles={"west": rectangle((3.0, 4.0), (6.5, 6.0)),
                   "east": rectangle((6.5 + narrow, 4.0), (11.0, 6.0))},
        goals={"dock": disc((9.0, 9.0), 0.5)},
    )


def two_corridor_world(narrow: float = 1.5, wide: float = 3.0) -> World:
    """The corridor world laid out so that only the corridor widths differ.

    A 10 × 10 square; a band of three obstacles at 3.5 ≤ y ≤ 6.5 (corridors 3
    long) leaves a wide corridor of width ``wide`` centred at x = 2.5 and a
    narrow one of width ``narrow`` centred at x = 7.5; the goal is a disc of
    radius 0.5 at (5, 9), on the mirror line x = 5, so the two corridors are
    equally far from it and the world is mirror-symmetric except for the
    widths. Obstacles ``west`` (from the left wall to the wide corridor),
    ``middle`` (between the corridors) and ``east`` (to the right wall; both
    outer ones are clipped by the wall); goal ``dock``.

    Raises
    ------
    GeometryError
        Unless ``0 < narrow < 5`` and ``0 < wide < 5`` (the corridors must not
        overlap each other or the walls).
    """
    for name, w in (("narrow", narrow), ("wide", wide)):
        if not 0 < float(w) < 5:
            raise GeometryError(f"{name}={w!r} must lie in (0, 5)")
    y0, y1 = 3.5, 6.5
    return World(
        domain=box((0, 0), (10, 10)),
        obstacles={"west": rectangle((-1.0, y0), (2.5 - wide / 2, y1)),
                   "middle": rectangle((2.5 + wide / 2, y0), (7.5 - narrow / 2, y1)),
                   "east": rectangle((7.5 + narrow / 2, y0), (11.0, y1))},
        goals={"dock": disc((5.0, 9.0), 0.5)},
    )


def maze_world() -> World:
    """A small maze in the 10 × 10 square with the goal at the origin corner.

    Two partitions of thickness 0.4 leave the left and the right wall in turn
    (``partition_a``: 0 ≤ x ≤ 6.8, 3.1 ≤ y ≤ 3.5; ``partition_b``: 3.2 ≤ x ≤ 10,
    6.5 ≤ y ≤ 6.9), so the way from the top corridor to the goal winds through
    two gaps 3.2 wide; a ``stub`` (4.8 ≤ x ≤ 5.2, 3.5 ≤ y ≤ 4.9) hangs into the
    middle corridor, a square ``block`` (2 ≤ x ≤ 3, 8 ≤ y ≤ 9) stands in the top
    corridor and a ``pillar`` (disc of radius 0.5 at (7, 1.5)) in the bottom
    one. The goal ``home`` is the quarter disc of radius 0.6 about the origin
    (the corner (0, 0)).
    """
    square = box((0, 0), (10, 10))
    return World(
        domain=square,
        obstacles={"partition_a": rectangle((-1.0, 3.1), (6.8, 3.5)),
                   "partition_b": rectangle((3.2, 6.5), (11.0, 6.9)),
                   "stub": rectangle((4.8, 3.5), (5.2, 4.9)),
                   "block": rectangle((2.0, 8.0), (3.0, 9.0)),
                   "pillar": disc((7.0, 1.5), 0.5)},
        goals={"home": disc((0.0, 0.0), 0.6) & square},
    )
