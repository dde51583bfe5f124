"""SE(2) configuration spaces of rigid polygon robots: exact C-obstacles, periodic meshes, the C-space field.

Modules here are private; this package's public names are the ones below."""

from ._space import RigidRobot, CSpace, TWO_PI
from ._mesh import CSpaceMesh, mesh_cspace, extruded_mesh, grid_triangles, extrude
from ._field import CSpaceField
from ._solve import solve_cspace, DIRECT_LIMIT_3D
from ._stored import cspace_arrays, cspace_from_arrays
from ._paths import CSpaceDomain, PosePath, PoseRollouts, descend, simulate, rollout

__all__ = [
    "RigidRobot",
    "CSpace",
    "TWO_PI",
    "CSpaceMesh",
    "mesh_cspace",
    "extruded_mesh",
    "cspace_arrays",
    "cspace_from_arrays",
    "grid_triangles",
    "extrude",
    "CSpaceField",
    "solve_cspace",
    "DIRECT_LIMIT_3D",
    "CSpaceDomain",
    "PosePath",
    "PoseRollouts",
    "descend",
    "simulate",
    "rollout",
]
