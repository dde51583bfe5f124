"""femnav: optimal navigation functions for noisy robots by finite elements.

The value ``V = −λ log Ψ`` of a stochastic optimal control problem with
matched noise is computed from the linear PDE for the desirability Ψ on a
body-fitted mesh of the free space (see :func:`femnav.solve`).

``import femnav`` is fast: the public names below are loaded from their
modules on first use (PEP 562), so that the command line and a plain import
pull in none of the heavy dependencies (matplotlib, pyamg, TetGen, trimesh,
meshio) until they are needed.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ._version import __version__

# public name -> module that defines it (relative to femnav)
_LAZY = {
    **dict.fromkeys(["FemnavError", "FemnavWarning", "FemnavDeprecationWarning", "GeometryError",
                     "MeshError", "ProblemError", "SceneError", "SolverError"], ".errors"),
    **dict.fromkeys(["Shape", "World", "box", "disc", "ellipse", "polygon", "rectangle", "star",
                     "Solid", "World3D", "ImplicitWorld", "ball", "box3", "capsule", "cylinder",
                     "mesh_from_file", "MapFrame",
                     "corridor_world", "maze_world", "two_corridor_world"], ".geometry"),
    **dict.fromkeys(["WorldMesh", "load_mesh", "mesh_world", "mesh_world3d", "grid_mesh"],
                    ".mesh"),
    **dict.fromkeys(["NO_CONDITION", "Condition", "NavigationProblem", "from_dynamics", "moving"],
                    ".problem"),
    "SolverOptions": ".linalg",
    "Field": ".field",
    **dict.fromkeys(["Descent", "FeynmanKac", "Rollouts", "Certificate"], ".paths"),
    **dict.fromkeys(["NavigationField", "RolloutDomain", "solve_basis", "SuperpositionBasis",
                     "TimeField"],
                    ".fem"),
    **dict.fromkeys(["GridFieldND", "GridTimeField"], ".grid"),
    **dict.fromkeys(["CSpace", "CSpaceField", "RigidRobot", "solve_cspace"], ".cspace"),
    **dict.fromkeys(["solve", "descend", "simulate", "feynman_kac", "certify",
                     "solve_implicit"], ".facade"),
    "compare": ".baselines",
    "progress": "._progress",
    **dict.fromkeys(["load_scene", "parse_scene", "load_field", "load_map", "read_map",
                     "read_places", "write_map"], ".io"),
    "sweep": ".studies",
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str) -> Any:
    """Load a public name from its module on first access."""
    try:
        module = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'femnav' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


if TYPE_CHECKING:  # static analysers and IDEs see the real names
    from ._progress import progress
    from .baselines import compare
    from .cspace import CSpace, CSpaceField, RigidRobot, solve_cspace
    from .errors import (FemnavDeprecationWarning, FemnavError, FemnavWarning, GeometryError,
                         MeshError, ProblemError, SceneError, SolverError)
    from .facade import certify, descend, feynman_kac, simulate, solve, solve_implicit
    from .fem import NavigationField, RolloutDomain, SuperpositionBasis, TimeField, solve_basis
    from .field import Field
    from .geometry import (ImplicitWorld, MapFrame, Shape, Solid, World, World3D, ball, box, box3, capsule,
                           corridor_world, cylinder, disc, ellipse, maze_world, mesh_from_file,
                           polygon, rectangle, star, two_corridor_world)
    from .grid import GridFieldND, GridTimeField
    from .io import load_field, load_map, load_scene, parse_scene, read_map, read_places, write_map
    from .linalg import SolverOptions
    from .mesh import WorldMesh, grid_mesh, load_mesh, mesh_world, mesh_world3d
    from .paths import Certificate, Descent, FeynmanKac, Rollouts
    from .problem import NO_CONDITION, Condition, NavigationProblem, from_dynamics, moving
    from .studies import sweep
