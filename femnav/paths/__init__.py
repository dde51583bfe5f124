"""Paths and rollouts on a field: gradient paths, the rollout kernel, Feynman–Kac and certificates.

Modules here are private; this package's public names are the ones below."""

from ._domain import RolloutDomain, boundary_crossing
from ._descent import Descent, descend
from ._rollouts import Rollouts, FeynmanKac, simulate, feynman_kac
from ._certify import (
    noise_factor,
    rollouts,
    certify,
    trajectory,
    RolloutResult,
    Certificate,
    Track,
)

__all__ = [
    "RolloutDomain",
    "boundary_crossing",
    "Descent",
    "descend",
    "Rollouts",
    "FeynmanKac",
    "simulate",
    "feynman_kac",
    "noise_factor",
    "rollouts",
    "certify",
    "trajectory",
    "RolloutResult",
    "Certificate",
    "Track",
]
