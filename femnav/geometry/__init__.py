"""Shapes and worlds: 2D shapes (manifold3d CrossSection recipes), 3D solids, the worlds they make up, built-in worlds.

Modules here are private; this package's public names are the ones below."""

from ._parts import CLASS_NAMES, WorldParts
from ._polyops import (
    ContourIndex,
    contour_edges,
    convex_hull,
    cross2,
    edges_cross,
    in_convex,
    inside_contours,
    is_convex,
    points_in_polygons,
    segment_distance,
)
from ._shapes2d import (
    Shape,
    Conic,
    box,
    rectangle,
    disc,
    ellipse,
    polygon,
    star,
)
from ._frame import MapFrame
from ._occupancy import FREE, OCCUPIED, UNKNOWN, occupancy_classes, occupancy_world, region_shape
from ._world2d import World
from ._world3d import World3D
from ._implicit import ImplicitWorld
from ._outline import OutlineDistance, implicit_twin
from ._solids import (
    Solid,
    Surface,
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
    "MapFrame",
    "FREE",
    "OCCUPIED",
    "UNKNOWN",
    "occupancy_classes",
    "occupancy_world",
    "region_shape",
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
    "ImplicitWorld",
    "OutlineDistance",
    "implicit_twin",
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
    "contour_edges",
    "convex_hull",
    "cross2",
    "edges_cross",
    "in_convex",
    "inside_contours",
    "ContourIndex",
    "is_convex",
    "points_in_polygons",
    "segment_distance",
]
