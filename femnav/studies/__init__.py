"""Studies around the solver: parameter sweeps on dask.distributed.

Modules here are private; this package's public names are the ones below.
"""

from ._sweep import sweep

__all__ = ["sweep"]
