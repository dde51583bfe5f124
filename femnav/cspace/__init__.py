"""SE(2) configuration spaces of rigid polygon robots: exact C-obstacles, periodic meshes, the C-space field.

Modules here are private; this package's public names are the ones below."""

from ._space import RigidRobot, CSpace, TWO_PI
from ._mesh import CSpaceMesh, mesh_cspace, extruded_mesh, grid_triangles, extrude
from ._field import CSpaceField
from ._solve import solve_cspace, solve_cspace_problem, DIRECT_LIMIT_3D
from ._stored import cspace_arrays, cspace_from_arrays
from ._paths import CSpaceDomain, PosePath, descend, simulate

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
    "solve_cspace_problem",
    "DIRECT_LIMIT_3D",
    "CSpaceDomain",
    "PosePath",
    "descend",
    "simulate",
]


def __getattr__(name: str):
    """Deprecated names (one release): ``PoseRollouts`` is :class:`femnav.paths.Rollouts`,
    ``rollout`` is :func:`simulate`."""
    from ..errors import warn_deprecated

    if name == "PoseRollouts":
        from ..paths import Rollouts

        warn_deprecated("femnav.cspace.PoseRollouts", "femnav.paths.Rollouts", stacklevel=2)
        return Rollouts
    if name == "rollout":
        warn_deprecated("femnav.cspace.rollout", "femnav.cspace.simulate (or fn.simulate)",
                        stacklevel=2)
        return simulate
    raise AttributeError(f"module 'femnav.cspace' has no attribute {name!r}")
