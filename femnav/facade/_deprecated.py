"""The former front doors, kept for one release: each warns with its new spelling
(:class:`~femnav.errors.FemnavDeprecationWarning`) and calls :func:`femnav.solve`'s route."""

from __future__ import annotations

from typing import Any

from ..errors import ProblemError, warn_deprecated
from ..grid import GridField, GridFieldND, solve_fdm
from ..grid import solve_implicit as grid_solve
from ..linalg import SOLVER_OPTION_NAMES, SolverOptions
from ..problem import NavigationProblem

__all__ = ["solve_implicit", "solve_grid"]


def _options(legacy: dict[str, Any], where: str) -> SolverOptions:
    options = legacy.pop("options", None)
    bad = sorted(set(legacy) - set(SOLVER_OPTION_NAMES))
    if bad:
        raise ProblemError(f"{where} got an unknown keyword {bad[0]!r}")
    base = SolverOptions() if options is None else options
    return base.replace(**legacy) if legacy else base


def solve_implicit(problem: NavigationProblem, h: Any, *, max_nodes: int = 40_000_000,
                   shortley_weller: bool = True, ghost_nodes: bool = True,
                   scheme: str = "upwind", **legacy: Any) -> GridFieldND:
    """Deprecated: ``fn.solve(problem, h)`` on an :class:`~femnav.ImplicitWorld`
    (solver keywords as ``options=fn.SolverOptions(...)``)."""
    warn_deprecated("fn.solve_implicit(problem, h, ...)",
                    "fn.solve(problem, h, options=fn.SolverOptions(...)) on an ImplicitWorld")
    return grid_solve(problem, h, max_nodes=max_nodes, shortley_weller=shortley_weller,
                      ghost_nodes=ghost_nodes, scheme=scheme,
                      options=_options(legacy, "solve_implicit"))


def solve_grid(problem: NavigationProblem, h: float, *, cross: str = "auto",
               max_nodes: int = 10_000_000, **legacy: Any) -> GridField:
    """Deprecated: ``fn.solve(problem, h, scheme="fdm")``, the paper's finite-difference
    baseline (:func:`femnav.grid.solve_fdm`, which also takes ``cross``)."""
    warn_deprecated("femnav.baselines.solve_grid(problem, h)",
                    "fn.solve(problem, h, scheme='fdm') or femnav.grid.solve_fdm(problem, h, "
                    "cross=...)")
    return solve_fdm(problem, h, cross=cross, max_nodes=max_nodes,
                     options=_options(legacy, "solve_grid"))
