"""Body-fitted simplex meshes of a world's free space with named boundaries: Triangle, PythonCDT or gmsh (2D), TetGen or gmsh (3D), structured grids, readers.

Modules here are private; this package's public names are the ones below."""

from ._worldmesh import (
    WorldMesh,
    load_mesh,
    simplex_mesh,
    mesh_entities,
    simplex_entities,
    facet_index,
    with_named_boundaries,
    components_without_goal,
    outward_normals,
    DEFAULT_MAX_ELEMENTS,
)
from ._triangle import mesh_world, p2_mesh, delaunay_flips
from ._tetgen import mesh_world3d, p2_mesh3d, TETS_PER_VOLUME, AUTO_REFINE_TETS, AUTO_REFINE2_TETS
from ._backends import MESHERS_2D, MESHERS_3D
from ._grids import grid_mesh, structured_grid
from ._match import check_mesh_matches
from ._valid import fold_report, check_valid, guarded_moves

__all__ = [
    "check_mesh_matches",
    "fold_report",
    "check_valid",
    "guarded_moves",
    "WorldMesh",
    "mesh_world",
    "load_mesh",
    "p2_mesh",
    "simplex_mesh",
    "facet_index",
    "with_named_boundaries",
    "components_without_goal",
    "delaunay_flips",
    "outward_normals",
    "DEFAULT_MAX_ELEMENTS",
    "mesh_world3d",
    "p2_mesh3d",
    "TETS_PER_VOLUME",
    "AUTO_REFINE_TETS",
    "AUTO_REFINE2_TETS",
    "grid_mesh",
    "mesh_entities",
    "simplex_entities",
    "structured_grid",
    "MESHERS_2D",
    "MESHERS_3D",
]
