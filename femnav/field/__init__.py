"""The Field protocol every navigation field answers, and what the fields share:
log-space evaluation and grid sampling.

Modules here are private; this package's public names are the ones below."""

from ._logspace import PSI_FLOOR, P2_FLOOR, log_p1, log_p1_one, log_p2, psi_weights
from ._protocol import Field, FieldMethods, ProblemControls, PROTOCOL_METHODS, PROTOCOL_ATTRIBUTES
from ._sample import sample_grid, MAX_GRID_POINTS

__all__ = ["Field", "FieldMethods", "ProblemControls", "PROTOCOL_METHODS", "PROTOCOL_ATTRIBUTES", "sample_grid",
           "MAX_GRID_POINTS", "PSI_FLOOR", "P2_FLOOR", "log_p1", "log_p1_one", "log_p2", "psi_weights"]
