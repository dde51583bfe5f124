"""Body-fitted finite elements (P1/P2, 2D/3D): the field, point location, gradient recovery, assembly and forms, the mesh solve, adaptivity, superposition, the rollout domain and the compiled evaluation.

Modules here are private; this package's public names are the ones below."""

from ._locate import (PointLocator, interpolate_p1, p1_cell_gradients)
from ._recover import (average_gradient, gradient_averager, recover_gradient)
from ._vertex_tables import (recovered_v_gradient, psi_gradient, vertex_blend, vertex_rates, wall_vertices)
from ._p2 import (eval_p2, p2_shape, p2_jacobian, sub_p1, P2_EDGES, SUB_SIMPLICES)
from ._basis import (LazyBasis, P1Basis, make_basis)
from ._assemble_p2 import (p2_diffusion_and_mass)
from ._assemble import (assemble, assemble_parts, dirichlet_data, exit_vertices, fitted_reaction, wave_vectors, smooth_nodal, p1_diffusion_and_mass)
from ._p1_eval import (eval_p1_numpy, layer_tables)
from ._one_point import (p1_one)
from ._field_tables import (CompiledTables)
from ._field import (NavigationField)
from ._domain import (RolloutDomain)
from ._compiled_eval import (AVAILABLE, jit, walk, layer_p1, value_grad_p1, grad_p1, eval_p1, grad_p2, WALK_STEPS)
from ._compiled import (tables, run_steps, CHUNK)
from ._resolution import (check_resolution)
from ._error import (error_estimate)
from ._horizon import (solve_horizon, SCHEMES, MAX_LEVEL_BYTES, default_dt)
from ._timefield import (TimeField, TimeRollouts)
from ._solve import (solve_mesh, mesh_for, KH_LIMIT, DEFAULT_H_DIVISOR)
from ._superpose import (SuperpositionBasis)
from ._superpose_solve import (solve_basis)
from ._adapt import (solve_adaptive)

__all__ = ['PointLocator', 'interpolate_p1', 'p1_cell_gradients', 'average_gradient', 'gradient_averager', 'recover_gradient', 'recovered_v_gradient', 'psi_gradient', 'vertex_blend', 'vertex_rates', 'wall_vertices', 'eval_p2', 'p2_shape', 'p2_jacobian', 'sub_p1', 'P2_EDGES', 'SUB_SIMPLICES', 'LazyBasis', 'P1Basis', 'make_basis', 'p2_diffusion_and_mass', 'assemble', 'assemble_parts', 'dirichlet_data', 'exit_vertices', 'fitted_reaction', 'wave_vectors', 'smooth_nodal', 'p1_diffusion_and_mass', 'eval_p1_numpy', 'layer_tables', 'p1_one', 'CompiledTables', 'NavigationField', 'RolloutDomain', 'AVAILABLE', 'jit', 'walk', 'grad_p1', 'grad_p2', 'WALK_STEPS', 'tables', 'run_steps', 'CHUNK', 'check_resolution', 'error_estimate', 'solve_horizon', 'SCHEMES', 'MAX_LEVEL_BYTES', 'default_dt', 'TimeField', 'TimeRollouts', 'solve_mesh', 'mesh_for', 'KH_LIMIT', 'DEFAULT_H_DIVISOR', 'SuperpositionBasis', 'solve_basis', 'solve_adaptive', 'value_grad_p1', 'eval_p1', 'layer_p1']
