"""Linear algebra of the log-space solve: the scaled solve, sweeps, the estimate W of V, Krylov, SA, sparse kernels, :class:`SolverOptions`.

Modules here are private; this package's public names are the ones below."""

from ._scatter import (complement, cells_to_csr, p1_cell_pairs, row_signs, asymmetry, csr_find)
from ._mmatrix import (enforce_m_matrix)
from ._scaled import (scaled_system)
from ._krylov import (guarded_krylov, krylov_chain, conjugated_solve, pointwise_cg, STALL_WINDOW, GMRES_RESTART, POINTWISE_ERROR)
from ._dissect import (nested_dissection, order_in_background, ordered_splu, ND_LEAF)
from ._ordered import (ordered_gauss_seidel, upper_weight, TRIANGULAR_WEIGHT)
from ._sa import (sa_hierarchy, SA_OMEGA, MAX_COARSE)
from ._linear import (scaled_solve, direct_is_cheaper, DIRECT_LIMIT, DIRECT_LIMIT_3D, DIRECT_LIMIT_SYMMETRIC, STAGNATION_RESIDUAL, SYMMETRIC_SPREAD, DIRECT_FALLBACK, TIME_BUDGET, REUSE_SPREAD, REUSE_MAXITER, DIRECT_LIMIT_SCALED, DROP)
from ._estimate import (estimate_value, max_plus_bound, warm_value, undirected_edges)
from ._options import (SolverOptions, SOLVER_OPTION_NAMES, options_from)
from ._sweeps import (sweep_solve, REPAIR_LIMIT, LOG_SPREAD)
from ._march import (march, time_levels, SCHEMES, MAX_LEVEL_BYTES)

__all__ = ['SolverOptions', 'SOLVER_OPTION_NAMES', 'options_from', 'complement', 'cells_to_csr', 'p1_cell_pairs', 'row_signs', 'asymmetry', 'csr_find', 'enforce_m_matrix', 'scaled_system', 'guarded_krylov', 'krylov_chain', 'conjugated_solve', 'pointwise_cg', 'STALL_WINDOW', 'GMRES_RESTART', 'POINTWISE_ERROR', 'nested_dissection', 'order_in_background', 'ordered_splu', 'ND_LEAF', 'ordered_gauss_seidel', 'upper_weight', 'TRIANGULAR_WEIGHT', 'sa_hierarchy', 'SA_OMEGA', 'MAX_COARSE', 'scaled_solve', 'direct_is_cheaper', 'DIRECT_LIMIT', 'DIRECT_LIMIT_3D', 'DIRECT_LIMIT_SYMMETRIC', 'STAGNATION_RESIDUAL', 'SYMMETRIC_SPREAD', 'DIRECT_FALLBACK', 'TIME_BUDGET', 'REUSE_SPREAD', 'REUSE_MAXITER', 'DIRECT_LIMIT_SCALED', 'DROP', 'estimate_value', 'max_plus_bound', 'warm_value', 'undirected_edges', 'sweep_solve', 'REPAIR_LIMIT', 'LOG_SPREAD', 'march', 'time_levels', 'SCHEMES', 'MAX_LEVEL_BYTES']
