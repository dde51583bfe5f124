"""Matplotlib figures: V over the mesh, obstacles, goals, −∇V and paths."""

from __future__ import annotations

import numpy as np

__all__ = ["plot_field", "plot_world", "plot_paths", "plot_rollouts", "plot_quiver",
           "plot_streamlines", "save_figure"]


def _polys(shape, seg):
    return [np.asarray(p) for p in shape.section(seg).to_polygons()]


def plot_world(world, ax=None, *, obstacle_color="0.35", goal_color="tab:green"):
    """Draw the domain edge, the obstacles (clipped to the domain) and the goals; returns the
    axes."""
    import matplotlib.pyplot as plt
    from matplotlib.patches import PathPatch
    from matplotlib.path import Path

    ax = ax or plt.gca()
    seg = world.scale / 400
    dom = world.domain.section(seg)

    def patch(polys, **kw):
        if not polys:
            return
        verts = np.vstack([np.vstack([p, p[:1]]) for p in polys])
        codes = np.concatenate([[Path.MOVETO] + [Path.LINETO] * (len(p) - 1) + [Path.CLOSEPOLY]
                                for p in polys])
        ax.add_patch(PathPatch(Path(verts, codes), **kw))

    for p in dom.to_polygons():
        q = np.vstack([p, p[:1]])
        ax.plot(q[:, 0], q[:, 1], color="k", lw=1.0)
    for s in world.obstacles.values():
        patch([np.asarray(p) for p in (s.section(seg) ^ dom).to_polygons()],
              facecolor=obstacle_color, edgecolor="k", lw=0.6, zorder=3)
    for s in world.goals.values():
        patch(_polys(s, seg), facecolor=goal_color, edgecolor="k", lw=0.6, zorder=3)
        c = np.mean(np.vstack(_polys(s, seg)), axis=0)
        ax.plot(*c, marker="*", color="gold", ms=12, mec="k", zorder=4)
    ax.set_aspect("equal")
    return ax


def plot_field(field, ax=None, *, levels=30, cmap="viridis", colorbar=True, lines=True):
    """Filled contours of V on the (P1 vertices of the) mesh with the world on top; returns
    the axes."""
    import matplotlib.pyplot as plt
    import matplotlib.tri as mtri

    ax = ax or plt.gca()
    m = field.mesh
    tri = mtri.Triangulation(m.p[0], m.p[1], m.t.T)
    V = field.V[: m.nvertices]
    cs = ax.tricontourf(tri, V, levels=levels, cmap=cmap)
    if lines:
        ax.tricontour(tri, V, levels=levels, colors="k", linewidths=0.3, alpha=0.5)
    if colorbar:
        plt.colorbar(cs, ax=ax, label="V (cost-to-go)")
    plot_world(field.problem.world, ax)
    return ax


def plot_streamlines(field, ax=None, *, n=40, color="w", density=1.2):
    """Streamlines of −∇V on a regular grid (NaN outside the free space); returns the axes."""
    import matplotlib.pyplot as plt

    ax = ax or plt.gca()
    x0, y0 = field.mesh.p.min(axis=1)
    x1, y1 = field.mesh.p.max(axis=1)
    X, Y = np.meshgrid(np.linspace(x0, x1, n), np.linspace(y0, y1, n))
    g = field.gradient(np.c_[X.ravel(), Y.ravel()])
    ax.streamplot(X, Y, -g[:, 0].reshape(X.shape), -g[:, 1].reshape(X.shape),
                  color=color, density=density, linewidth=0.6, arrowsize=0.7)
    return ax


def plot_quiver(field, ax=None, *, n=25, color="w", normalize=True):
    """Arrows of −∇V on an ``n × n`` grid (unit length if ``normalize``); returns the axes."""
    import matplotlib.pyplot as plt

    ax = ax or plt.gca()
    x0, y0 = field.mesh.p.min(axis=1)
    x1, y1 = field.mesh.p.max(axis=1)
    X, Y = np.meshgrid(np.linspace(x0, x1, n), np.linspace(y0, y1, n))
    g = -field.gradient(np.c_[X.ravel(), Y.ravel()])
    if normalize:
        with np.errstate(invalid="ignore", divide="ignore"):
            g /= np.linalg.norm(g, axis=1, keepdims=True)
    ax.quiver(X.ravel(), Y.ravel(), g[:, 0], g[:, 1], color=color, angles="xy", pivot="mid",
              zorder=4)
    return ax


def _as_paths(paths):
    """Arrays ``(k, 2)`` from arrays, a :class:`~femnav.simulate.Descent` or a list of them,
    or :class:`~femnav.simulate.Rollouts` with recorded paths."""
    if hasattr(paths, "path"):
        return [paths.path]
    if hasattr(paths, "outcome"):
        return list(paths.paths or [])
    if isinstance(paths, np.ndarray) and paths.ndim == 2:
        return [paths]
    return [p.path if hasattr(p, "path") else np.asarray(p) for p in paths]


def plot_paths(paths, ax=None, *, color="r", lw=1.0, alpha=1.0, start_marker=True):
    """Overlay paths: ``(k, 2)`` arrays, :func:`~femnav.simulate.descend` results or
    recorded :class:`~femnav.simulate.Rollouts`; returns the axes."""
    import matplotlib.pyplot as plt

    ax = ax or plt.gca()
    for p in _as_paths(paths):
        p = np.asarray(p)
        ax.plot(p[:, 0], p[:, 1], color=color, lw=lw, alpha=alpha, zorder=5)
        if start_marker:
            ax.plot(*p[0], "o", color=color, ms=3, zorder=6)
    return ax


_OUTCOME_COLORS = {"goal": "tab:blue", "collision": "tab:red", "timeout": "tab:orange"}


def plot_rollouts(rollouts, ax=None, *, max_paths=200, lw=0.5, alpha=0.5, exits=True,
                  colors=None):
    """Recorded rollout paths coloured by outcome, and the exit points; returns the axes.

    Parameters
    ----------
    rollouts : Rollouts
        From :func:`~femnav.simulate.simulate` (``record=`` to have paths).
    max_paths : int
        Draw at most this many paths.
    exits : bool
        Mark every exit point (all paths, recorded or not).
    colors : dict, optional
        Colour per outcome (``"goal"``, ``"collision"``, ``"timeout"``).
    """
    import matplotlib.pyplot as plt

    ax = ax or plt.gca()
    colors = {**_OUTCOME_COLORS, **(colors or {})}
    for i, p in enumerate((rollouts.paths or [])[:max_paths]):
        ax.plot(p[:, 0], p[:, 1], color=colors[rollouts.outcome[i]], lw=lw, alpha=alpha,
                zorder=5)
    if exits:
        for name in ("goal", "collision"):
            sel = rollouts.outcome == name
            if sel.any():
                e = rollouts.exit_point[sel]
                ax.plot(e[:, 0], e[:, 1], ".", ms=2, color=colors[name], zorder=6,
                        label=f"{name} ({sel.mean():.1%})")
    x0 = rollouts.x0
    ax.plot(x0[:, 0], x0[:, 1], "o", color="k", ms=4, zorder=7)
    return ax


def save_figure(fig, path, **kw):
    """Save a figure atomically (temporary file, then rename); ``path`` ends in one of
    :data:`~femnav.io.FIGURE_FORMATS`."""
    from ._files import FIGURE_FORMATS, atomic_path, check_output_path

    check_output_path(path, FIGURE_FORMATS, "figure")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=str(path).rsplit(".", 1)[-1], **kw)
