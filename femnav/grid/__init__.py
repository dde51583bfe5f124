"""Grids: the ImplicitWorld stencils (upwind and semi-Lagrangian), the n-D grid field and its rollout domain, and the paper's finite-difference baseline on a World.

Modules here are private; this package's public names are the ones below."""

from ._stencil import (grid_axes, grid_rows, directions, crossings, ghost_values, THETA_MIN)
from ._sl import (sl_rows, sl_steps, COURANT, NOISE_CELLS, SAMPLES)
from ._layer import (layer_values)
from ._field import (GridFieldND)
from ._domain import (GridDomain)
from ._solve import (solve_implicit)
from ._fdm import (GridField, solve_fdm, rasterize, grid_parts)
from ._horizon import (solve_horizon_grid, static_problem, grid_default_dt)
from ._timefield import (GridTimeField)

__all__ = ['grid_axes', 'grid_rows', 'directions', 'crossings', 'ghost_values', 'THETA_MIN', 'sl_rows', 'sl_steps', 'COURANT', 'NOISE_CELLS', 'SAMPLES', 'layer_values', 'GridFieldND', 'GridDomain', 'solve_implicit', 'GridField', 'solve_fdm', 'rasterize', 'grid_parts', 'solve_horizon_grid', 'static_problem', 'grid_default_dt', 'GridTimeField']
