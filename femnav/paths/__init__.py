"""Paths and rollouts on a field: the path domains, the one rollout kernel
(:func:`simulate`), the one deterministic integrator (:func:`integrate`),
Feynman–Kac and certificates.

Modules here are private; this package's public names are the ones below."""

from ._domain import PathDomain, RolloutDomain, boundary_crossing, CROSSING_BISECTIONS
from ._domain import _apply_G as apply_control_matrix
from ._results import Rollouts, RolloutResult, FeynmanKac, Certificate, MIN_GOAL_PATHS, MAX_TIMEOUT
from ._kernel import noise_factor
from ._integrate import Descent, integrate
from ._descent import descend, Track, trajectory
from ._rollouts import simulate, feynman_kac
from ._certify import rollouts, certify
from ._grid_domain import GridDomain

__all__ = [
    "PathDomain",
    "RolloutDomain",
    "GridDomain",
    "boundary_crossing",
    "CROSSING_BISECTIONS",
    "Descent",
    "integrate",
    "descend",
    "Rollouts",
    "FeynmanKac",
    "simulate",
    "feynman_kac",
    "noise_factor",
    "apply_control_matrix",
    "rollouts",
    "certify",
    "trajectory",
    "RolloutResult",
    "Certificate",
    "Track",
    "MIN_GOAL_PATHS",
    "MAX_TIMEOUT",
]
