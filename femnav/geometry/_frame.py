"""The frame of a raster map: where its cells lie in the world, as ROS places them.

A :class:`MapFrame` is the ``info`` of a ``nav_msgs/OccupancyGrid`` (and the
``resolution`` / ``origin`` of a map-server YAML): cell ``(row, col)`` covers the
square ``[col, col + 1] × [row, row + 1] · resolution`` of the map's own axes,
rotated by ``yaw`` about, and then moved to, ``origin = (x, y)``. Row 0 is the
origin row (the *bottom* row of the map as RViz shows it; an image's top row is
the map's last row).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError

__all__ = ["MapFrame"]


@dataclass(frozen=True)
class MapFrame:
    """Cells of a raster map in world coordinates (the ``OccupancyGrid.info`` of ROS).

    Parameters
    ----------
    resolution : float
        Metres (world units) per cell, > 0.
    shape : (int, int)
        ``(rows, cols)`` of the grid (``(info.height, info.width)``).
    origin : (float, float, float)
        ``(x, y, yaw)`` of the corner of cell ``(0, 0)`` that lies at the
        origin of the grid's own axes, as in ``info.origin`` / the YAML ``origin``.

    Examples
    --------
    >>> f = MapFrame(0.05, (40, 60), (-1.0, -1.0, 0.0))
    >>> f.cell_centre(0, 0)
    array([-0.975, -0.975])
    >>> f.cell_of([[-0.975, -0.975]])
    array([[0, 0]])
    """

    resolution: float
    shape: tuple[int, int]
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        r = float(self.resolution)
        if not (math.isfinite(r) and r > 0):
            raise InputError(f"MapFrame: resolution must be a finite number > 0, got {self.resolution!r}")
        shape = tuple(int(s) for s in self.shape)
        if len(shape) != 2 or min(shape) < 1:
            raise InputError(f"MapFrame: shape must be (rows, cols) >= 1, got {self.shape!r}")
        origin = tuple(float(o) for o in self.origin)
        if len(origin) == 2:
            origin = origin + (0.0,)
        if len(origin) != 3 or not all(math.isfinite(o) for o in origin):
            raise InputError(f"MapFrame: origin must be finite (x, y, yaw), got {self.origin!r}")
        object.__setattr__(self, "resolution", r)
        object.__setattr__(self, "shape", shape)
        object.__setattr__(self, "origin", origin)

    @property
    def yaw(self) -> float:
        """Rotation of the grid's axes against the world's, radians."""
        return self.origin[2]

    def _rotation(self) -> NDArray[np.float64]:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([[c, -s], [s, c]])

    def to_world(self, local: ArrayLike) -> NDArray[np.float64]:
        """Grid-axis coordinates (metres from the origin, ``(N, 2)`` as ``(x, y)``) to world ``(N, 2)``."""
        p = np.asarray(local, dtype=float).reshape(-1, 2)
        return p @ self._rotation().T + np.array(self.origin[:2])

    def to_local(self, xy: ArrayLike) -> NDArray[np.float64]:
        """World points ``(N, 2)`` to grid-axis coordinates ``(N, 2)`` (metres, before scaling to cells)."""
        p = np.asarray(xy, dtype=float).reshape(-1, 2)
        return (p - np.array(self.origin[:2])) @ self._rotation()

    def cell_centre(self, row: int, col: int) -> NDArray[np.float64]:
        """World position ``(2,)`` of the centre of cell ``(row, col)``."""
        return self.to_world([[(col + 0.5) * self.resolution, (row + 0.5) * self.resolution]])[0]

    def cell_centres(self) -> NDArray[np.float64]:
        """World positions ``(rows, cols, 2)`` of every cell's centre."""
        rows, cols = self.shape
        jj, ii = np.meshgrid(np.arange(cols) + 0.5, np.arange(rows) + 0.5)
        local = np.stack([jj.ravel(), ii.ravel()], axis=1) * self.resolution
        return self.to_world(local).reshape(rows, cols, 2)

    def cell_of(self, xy: ArrayLike) -> NDArray[np.int64]:
        """``(row, col)`` of the cells holding world points ``xy`` ``(N, 2)``; may lie outside the grid."""
        loc = self.to_local(xy) / self.resolution
        return np.stack([np.floor(loc[:, 1]), np.floor(loc[:, 0])], axis=1).astype(np.int64)

    def contains(self, xy: ArrayLike) -> NDArray[np.bool_]:
        """``(N,)`` whether each world point lies on the grid."""
        rc = self.cell_of(xy)
        return (rc[:, 0] >= 0) & (rc[:, 0] < self.shape[0]) & (rc[:, 1] >= 0) & (rc[:, 1] < self.shape[1])

    def corners(self) -> NDArray[np.float64]:
        """World positions ``(4, 2)`` of the grid's outer corners, counter-clockwise from the origin."""
        h, w = self.shape[0] * self.resolution, self.shape[1] * self.resolution
        return self.to_world([[0, 0], [w, 0], [w, h], [0, h]])
