"""The façade: the one front door :func:`solve`, which sends a problem to the
discretisation of its world, and the path functions that work on every field.

Modules here are private; this package's public names are the ones below."""

from ._solve import solve, ADAPT_KEYS, DISCRETISATION_KEYWORDS
from ._paths import descend, simulate, feynman_kac, certify, rollouts
from ._deprecated import solve_implicit, solve_grid

__all__ = ["solve", "ADAPT_KEYS", "DISCRETISATION_KEYWORDS", "descend", "simulate",
           "feynman_kac", "certify", "rollouts", "solve_implicit", "solve_grid"]
