"""The navigation problem and its PDE: parameters, from_dynamics, weak forms, assembly and the one solve driver.

Modules here are private; this package's public names are the ones below."""

from ._problem import NavigationProblem, DEFAULT_COSTS, NO_CONDITION, Condition
from ._dynamics import from_dynamics
from ._assemble import (
    assemble,
    assemble_parts,
    enforce_m_matrix,
    dirichlet_data,
    exit_vertices,
    fitted_reaction,
    wave_vectors,
    smooth_nodal,
    p1_diffusion_and_mass,
)
from ._basis import LazyBasis, P1Basis, make_basis
from ._linear import scaled_solve, DIRECT_LIMIT, DIRECT_LIMIT_3D, DIRECT_LIMIT_SYMMETRIC, SYMMETRIC_SPREAD
from ._estimate import estimate_value, max_plus_bound
from ._sweeps import sweep_solve
from ._driver import solve
from ._superpose import SuperpositionBasis
from ._superpose_solve import solve_basis
from ._implicit import solve_implicit
from ._adapt import solve_adaptive

__all__ = [
    "NavigationProblem",
    "DEFAULT_COSTS",
    "NO_CONDITION",
    "Condition",
    "from_dynamics",
    "assemble",
    "assemble_parts",
    "enforce_m_matrix",
    "dirichlet_data",
    "exit_vertices",
    "fitted_reaction",
    "wave_vectors",
    "smooth_nodal",
    "make_basis",
    "p1_diffusion_and_mass",
    "P1Basis",
    "LazyBasis",
    "solve",
    "solve_basis",
    "solve_implicit",
    "solve_adaptive",
    "SuperpositionBasis",
    "sweep_solve",
    "scaled_solve",
    "estimate_value",
    "max_plus_bound",
    "DIRECT_LIMIT",
    "DIRECT_LIMIT_3D",
    "DIRECT_LIMIT_SYMMETRIC",
    "SYMMETRIC_SPREAD",
]
