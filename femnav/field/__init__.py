"""The navigation field: point location, gradient recovery and the one field class (V, ∇V, u* at any point).

Modules here are private; this package's public names are the ones below."""

from ._locate import PointLocator, interpolate_p1, p1_cell_gradients
from ._recover import average_gradient, recover_gradient
from ._navigation import NavigationField
from ._resolution import check_resolution
from ._error import error_estimate
from ._grid import GridFieldND

__all__ = [
    "PointLocator",
    "interpolate_p1",
    "p1_cell_gradients",
    "average_gradient",
    "recover_gradient",
    "NavigationField",
    "check_resolution",
    "error_estimate",
    "GridFieldND",
]
