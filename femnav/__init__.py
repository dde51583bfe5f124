"""femnav: optimal navigation functions for noisy robots by finite elements.

The value ``V = −λ log Ψ`` of a stochastic optimal control problem with
matched noise is computed from the linear PDE for the desirability Ψ on a
body-fitted mesh of the free space (see ``femnav.solve``).
"""

from ._version import __version__
from .errors import (FemnavError, FemnavWarning, GeometryError, MeshError, ProblemError,
                     SceneError, SolverError)
from .geometry import Shape, World, box, disc, ellipse, polygon, rectangle, star
from .mesh import WorldMesh, load_mesh, mesh_world
from .problem import NO_CONDITION, Condition, NavigationProblem
from .solve import solve
from .field import NavigationField
from .scene import load_scene, parse_scene
from .worlds import corridor_world, maze_world, two_corridor_world
from .compare import compare
from .dynamics import certify, from_dynamics, grid_mesh
from .cspace import CSpace, RigidRobot
from .geometry3d import Solid, World3D, ball, box3, capsule, cylinder, mesh_from_file
from .mesh3d import mesh_world3d
from .cspace_mesh import solve_cspace
from .simulate import (Descent, FeynmanKac, RolloutDomain, Rollouts, descend, feynman_kac,
                       simulate)


__all__ = [
    "__version__",
    "FemnavError", "FemnavWarning", "GeometryError", "MeshError", "ProblemError",
    "SceneError", "SolverError",
    "Shape", "World", "box", "disc", "ellipse", "polygon", "rectangle", "star",
    "WorldMesh", "load_mesh", "mesh_world",
    "NavigationProblem", "solve", "NavigationField",
    "load_scene", "parse_scene", "corridor_world", "two_corridor_world", "maze_world",
    "compare", "NO_CONDITION", "Condition", "certify", "from_dynamics", "grid_mesh",
    "CSpace", "RigidRobot", "solve_cspace",
    "Solid", "World3D", "ball", "box3", "capsule", "cylinder", "mesh_from_file", "mesh_world3d",
    "descend", "simulate", "feynman_kac", "Descent", "Rollouts", "FeynmanKac", "RolloutDomain",
]
