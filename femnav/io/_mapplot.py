"""Figures of map worlds: the map image under V and the paths, in the map frame."""

from __future__ import annotations

import numpy as np

__all__ = ["map_corners", "plot_map", "plot_map_field"]


def map_corners(frame) -> np.ndarray:
    """World positions ``(rows + 1, cols + 1, 2)`` of every cell corner of ``frame``."""
    rows, cols = frame.shape
    jj, ii = np.meshgrid(np.arange(cols + 1), np.arange(rows + 1))
    local = np.stack([jj.ravel(), ii.ravel()], axis=1) * frame.resolution
    return frame.to_world(local).reshape(rows + 1, cols + 1, 2)


def plot_map(data, frame, ax=None, *, alpha: float = 1.0):
    """The OccupancyGrid ``data (rows, cols)`` (row 0 = origin row) as map_saver's greys
    (free white, occupied black, unknown grey), drawn cell for cell in the map frame."""
    import matplotlib.pyplot as plt

    ax = ax or plt.gca()
    d = np.asarray(data, float)
    grey = np.where(d < 0, 205 / 255, 1.0 - np.clip(d, 0, 100) / 100 * 254 / 255)
    c = map_corners(frame)
    ax.pcolormesh(c[..., 0], c[..., 1], grey, cmap="gray", vmin=0, vmax=1, alpha=alpha,
                  shading="flat", rasterized=True)
    ax.set_aspect("equal")
    return ax


def plot_map_field(field, data, frame, ax=None, *, starts=None, levels: int = 25,
                   cmap: str = "viridis", colorbar: bool = True):
    """V over the map image (free cells), its level lines and the descent paths from
    ``starts (K, 2)``, all in the map frame; returns the axes."""
    import matplotlib.pyplot as plt

    ax = ax or plt.gca()
    plot_map(data, frame, ax)
    centres = frame.cell_centres().reshape(-1, 2)
    inside = np.asarray(field.contains(centres), bool)
    V = np.full(len(centres), np.nan)
    if inside.any():
        V[inside] = field.value(centres[inside])
    V = np.ma.masked_invalid(V.reshape(frame.shape))
    c = map_corners(frame)
    # the colours span the bulk of V (its 95th percentile), not the thin wall layers
    vmax = float(np.percentile(V.compressed(), 95)) if V.count() else None
    mesh = ax.pcolormesh(c[..., 0], c[..., 1], V, cmap=cmap, alpha=0.8, shading="flat",
                         rasterized=True, vmax=vmax)
    cc = frame.cell_centres()
    if V.count() > 3 and np.ptp(V.compressed()) > 0:
        ax.contour(cc[..., 0], cc[..., 1], V, levels=np.linspace(V.min(), vmax, levels),
                   colors="k", linewidths=0.3, alpha=0.5)
    if colorbar:
        plt.colorbar(mesh, ax=ax, label="V (cost-to-go)", extend="max")
    if starts is not None and len(starts):
        from ._plots import plot_paths

        paths = field.descend(np.asarray(starts, float).reshape(-1, 2))
        plot_paths(paths if isinstance(paths, list) else [paths], ax, color="w", lw=1.4)
    ax.set_xlabel("x (m, map frame)")
    ax.set_ylabel("y (m)")
    return ax
