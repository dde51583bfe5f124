"""Paths and rollouts on a field: the path domains, the one rollout kernel
(:func:`simulate`), the one deterministic integrator (:func:`integrate`),
Feynman–Kac and certificates.

Modules here are private; this package's public names are the ones below."""

from ._domain import PathDomain, boundary_crossing, CROSSING_BISECTIONS
from ._domain import apply_control_matrix
from ._results import Rollouts, FeynmanKac, Certificate, MIN_GOAL_PATHS, MAX_TIMEOUT
from ._kernel import noise_factor
from ._integrate import Descent, integrate
from ._descent import descend, Track, trajectory
from ._rollouts import simulate, feynman_kac
from ._certify import rollouts, certify
from ._time import TimeRollouts, TimeFieldMethods, mark_hits, mark_moving, EXIT_BISECTIONS, DRIFT_STEP, LAYER_STEP, MAX_SUBSTEPS

__all__ = [
    "PathDomain",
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
    "TimeRollouts",
    "TimeFieldMethods",
    "mark_hits",
    "mark_moving",
    "EXIT_BISECTIONS",
    "DRIFT_STEP",
    "LAYER_STEP",
    "MAX_SUBSTEPS",
    "trajectory",
    "Certificate",
    "Track",
    "MIN_GOAL_PATHS",
    "MAX_TIMEOUT",
]


def __getattr__(name: str) -> type[Rollouts]:
    """Deprecated names (one release): ``RolloutResult`` is :class:`Rollouts`."""
    if name == "RolloutResult":
        from ..errors import warn_deprecated

        warn_deprecated("femnav.paths.RolloutResult", "femnav.paths.Rollouts", stacklevel=2)
        return Rollouts
    raise AttributeError(f"module 'femnav.paths' has no attribute {name!r}")
