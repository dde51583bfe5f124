"""The navigation problem: Σ, λ, q, f, costs (:class:`NavigationProblem`), :func:`from_dynamics`, boundary conditions.

Modules here are private; this package's public names are the ones below."""

from ._problem import (NavigationProblem, DEFAULT_COSTS, NO_CONDITION, Condition, from_dynamics)
from ._dynamics import (problem_from_dynamics)
from ._horizon import (Moving, moving, check_horizon, terminal_values, takes_time, state_cost_at, covered_parts, timed_parts, timed_value)

__all__ = ['NavigationProblem', 'DEFAULT_COSTS', 'NO_CONDITION', 'Condition', 'from_dynamics', 'problem_from_dynamics', 'Moving', 'moving', 'check_horizon', 'terminal_values', 'takes_time', 'state_cost_at', 'covered_parts', 'timed_parts', 'timed_value']
