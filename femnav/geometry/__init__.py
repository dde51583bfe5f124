"""Shapes and worlds: 2D shapes (manifold3d CrossSection recipes), 3D solids, the worlds they make up, built-in worlds.

Modules here are private; this package's public names are the ones below."""

from ._shapes2d import (
    CLASS_NAMES,
    Shape,
    Conic,
    World,
    WorldParts,
    box,
    rectangle,
    disc,
    ellipse,
    polygon,
    star,
)
from ._solids import (
    Solid,
    Surface,
    World3D,
    box3,
    ball,
    cylinder,
    capsule,
    mesh_from_file,
    winding_number,
)
from ._worlds import (
    corridor_world,
    two_corridor_world,
    maze_world,
    CORRIDOR_PARAMETERS,
    MAZE_COSTS,
)

__all__ = [
    "CLASS_NAMES",
    "Shape",
    "Conic",
    "World",
    "WorldParts",
    "box",
    "rectangle",
    "disc",
    "ellipse",
    "polygon",
    "star",
    "Solid",
    "Surface",
    "World3D",
    "box3",
    "ball",
    "cylinder",
    "capsule",
    "mesh_from_file",
    "winding_number",
    "corridor_world",
    "two_corridor_world",
    "maze_world",
    "CORRIDOR_PARAMETERS",
    "MAZE_COSTS",
]
