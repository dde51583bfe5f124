"""Classical navigation functions and the paper's grid method, and the comparison of all.

Rimon–Koditschek sphere and star worlds, the finite-difference grid method of
the paper, and :func:`compare` (the same rollouts for every method). Modules
here are private; this package's public names are the ones below.
"""

from ._sphere_world import (SphereWorld, DescentResult, KappaResult, beta, navigation_function,
                            navigation_gradient, navigation_log_ratio, sample_free,
                            gradient_descent, find_kappa)
from ._star_world import (StarObstacle, StarWorld, ellipse_obstacle, polygon_star_obstacle,
                          star_obstacle, unit_directions, boundary_points, h_lambda, h_jacobian,
                          star_navigation_function, star_navigation_gradient, star_log_ratio)
from ..facade import solve_grid
from ..grid import GridField, rasterize, grid_parts, solve_fdm
from ._comparison import compare, CompareResult, MethodResult, rk_world, COLUMNS, METHODS
from ._mppi import MPPIRun, mppi_rollouts, straight_line_cost

__all__ = ["SphereWorld", "DescentResult", "KappaResult", "beta", "navigation_function",
           "navigation_gradient", "navigation_log_ratio", "sample_free", "gradient_descent",
           "find_kappa", "StarObstacle", "StarWorld", "ellipse_obstacle", "polygon_star_obstacle",
           "star_obstacle", "unit_directions", "boundary_points", "h_lambda", "h_jacobian",
           "star_navigation_function", "star_navigation_gradient", "star_log_ratio",
           "GridField", "solve_grid", "solve_fdm", "rasterize", "grid_parts",
           "compare", "CompareResult", "MethodResult", "rk_world", "COLUMNS", "METHODS",
           "MPPIRun", "mppi_rollouts", "straight_line_cost"]
