"""Matplotlib figures: V over the mesh, obstacles, goals, −∇V and paths."""

from __future__ import annotations

import numpy as np

__all__ = ["plot_field", "plot_world", "plot_paths", "plot_rollouts", "plot_quiver",
           "plot_streamlines", "plot_slices", "save_figure"]

OBSTACLE_COLOR, GOAL_COLOR = "0.35", "tab:green"


def _polys(shape, seg):
    return [np.asarray(p) for p in shape.section(seg).to_polygons()]


def plot_world(world, ax=None, *, obstacle_color=OBSTACLE_COLOR, goal_color=GOAL_COLOR,
               legend=True, units=""):
    """Draw the domain edge, the obstacles (clipped to the domain) and the goals, with axis
    labels and a legend entry for each kind; returns the axes."""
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
    _label_axes(ax, units)
    if legend:
        _legend(ax, obstacle_color, goal_color, bool(world.obstacles))
    return ax


def _label_axes(ax, units=""):
    u = f" [{units}]" if units else ""
    ax.set_xlabel("x" + u)
    ax.set_ylabel("y" + u)


def _legend(ax, obstacle_color=OBSTACLE_COLOR, goal_color=GOAL_COLOR, obstacles=True):
    """Legend with goal / obstacle patches and whatever labelled lines the axes hold."""
    from matplotlib.patches import Patch

    handles, labels = ax.get_legend_handles_labels()
    kinds = [Patch(facecolor=goal_color, edgecolor="k", label="goal")]
    if obstacles:
        kinds.append(Patch(facecolor=obstacle_color, edgecolor="k", label="obstacle"))
    keep, seen = [], {"goal", "obstacle"}
    for h, lab in zip(handles, labels):  # one entry per label (paths drawn call by call)
        if lab not in seen:
            seen.add(lab)
            keep.append((h, lab))
    # a grey frame: white paths (on viridis) stay visible in the legend too
    ax.legend(handles=kinds + [h for h, _ in keep], loc="upper left", fontsize=7,
              framealpha=0.85, facecolor="0.72", edgecolor="0.4")


def plot_field(field, ax=None, *, levels=30, cmap="viridis", colorbar=True, lines=True):
    """Filled contours of V on the (P1 vertices of the) mesh with the world on top; returns
    the axes. A 3D field is drawn as its middle horizontal slice (see
    :func:`plot_slices` for several)."""
    import matplotlib.pyplot as plt
    import matplotlib.tri as mtri

    ax = ax or plt.gca()
    if field.mesh.dim() == 3:
        lo, hi = field.mesh.p.min(axis=1), field.mesh.p.max(axis=1)
        plot_slices(field, z=[0.5 * (lo[2] + hi[2])], axes=[ax], colorbar=colorbar)
        return ax
    m = field.mesh
    tri = mtri.Triangulation(m.p[0], m.p[1], m.t.T)
    V = field.V[: m.nvertices]
    cs = ax.tricontourf(tri, V, levels=levels, cmap=cmap)
    if lines:
        ax.tricontour(tri, V, levels=levels, colors="k", linewidths=0.3, alpha=0.5)
    if colorbar:
        plt.colorbar(cs, ax=ax, label="V (cost-to-go)")
    world = field.problem.world
    if hasattr(world, "obstacles"):
        plot_world(world, ax)
    else:  # a loaded field: no shapes, draw the mesh boundary by part class
        _plot_boundary(field, ax)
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


def _plot_boundary(field, ax):
    """The boundary facets of a 2D field's mesh, coloured by part class."""
    from matplotlib.collections import LineCollection

    wm = field.wmesh
    colour = {"goal": GOAL_COLOR, "obstacle": OBSTACLE_COLOR, "wall": "k"}
    for name, facets in (wm.mesh.boundaries or {}).items():
        seg = wm.mesh.p.T[wm.facets[:, facets].T]
        cls = wm.part_class.get(name, "obstacle")
        ax.add_collection(LineCollection(seg, colors=colour[cls], linewidths=2.0 if cls == "goal"
                                         else 1.2, zorder=3))
    ax.set_aspect("equal")
    _label_axes(ax)


def plot_slices(field, z=None, *, axes=None, n=160, cmap="viridis", colorbar=True,
                paths=None, band=None):
    """Horizontal slices ``z = const`` of a 3D field: V where free, obstacles grey, goals
    green; returns the figure.

    Parameters
    ----------
    field : NavigationField
        A 3D field.
    z : sequence of float, optional
        Slice heights (default: three through the domain).
    axes : sequence of Axes, optional
        One per slice (default: a new figure).
    n : int
        Grid points along the longer horizontal side.
    paths : sequence of (k, 3) float, optional
        Paths (e.g. :meth:`~femnav.NavigationField.descend` results): their points
        within ``band`` of each slice are drawn on it.
    band : float, optional
        Half-width of that band (default: a tenth of the height range).
    """
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    lo, hi = field.mesh.p.min(axis=1), field.mesh.p.max(axis=1)
    if z is None:
        z = lo[2] + (hi[2] - lo[2]) * np.array([0.2, 0.5, 0.8])
    if axes is None:
        fig, axes = plt.subplots(1, len(z), figsize=(4.2 * len(z), 3.6), squeeze=False,
                                 layout="constrained")
        axes = axes[0]
    fig = axes[0].figure
    span = hi[:2] - lo[:2]
    nx, ny = (np.maximum(2, np.round(n * span / span.max()))).astype(int)
    X, Y = np.meshgrid(np.linspace(lo[0], hi[0], nx), np.linspace(lo[1], hi[1], ny))
    world = field.problem.world
    vmin, vmax = np.nanmin(field.V), np.nanmax(field.V)
    for ax, zk in zip(axes, z):
        pts = np.c_[X.ravel(), Y.ravel(), np.full(X.size, zk)]
        V = field.value(pts).reshape(X.shape)
        im = ax.pcolormesh(X, Y, V, cmap=cmap, vmin=vmin, vmax=vmax, shading="auto")
        part = world.part_at(pts).reshape(X.shape)
        kind = np.full(X.shape, np.nan)
        for k, name in enumerate(world.part_names):
            cls = world.part_class(name)
            if cls in ("obstacle", "goal"):
                kind[part == k] = 0.0 if cls == "obstacle" else 1.0
        ax.pcolormesh(X, Y, np.ma.masked_invalid(kind), shading="auto", vmin=0, vmax=1,
                      cmap=ListedColormap([OBSTACLE_COLOR, GOAL_COLOR]))
        if paths is not None:
            w = band if band is not None else 0.1 * (hi[2] - lo[2])
            for k, pth in enumerate(_as_paths(paths)):
                pth = np.asarray(pth)
                near = np.abs(pth[:, 2] - zk) < w
                ax.plot(pth[near, 0], pth[near, 1], ".", color="tab:red", ms=2, zorder=5,
                        label=f"path within ±{w:.2g}" if k == 0 else None)
        ax.set_aspect("equal")
        ax.set_title(f"z = {zk:.3g}", fontsize=9)
        _label_axes(ax)
        if ax is not axes[0]:
            ax.set_ylabel("")
    if colorbar:
        fig.colorbar(im, ax=list(axes), label="V (cost-to-go)", shrink=0.85)
    _legend(axes[0], obstacles=bool(world.obstacles))
    return fig


def _as_paths(paths):
    """Arrays ``(k, 2)`` from arrays, a :class:`~femnav.paths.Descent` or a list of them,
    or :class:`~femnav.paths.Rollouts` with recorded paths."""
    if hasattr(paths, "path"):
        return [paths.path]
    if hasattr(paths, "outcome"):
        return list(paths.paths or [])
    if isinstance(paths, np.ndarray) and paths.ndim == 2:
        return [paths]
    return [p.path if hasattr(p, "path") else np.asarray(p) for p in paths]


def plot_paths(paths, ax=None, *, color="r", lw=1.0, alpha=1.0, start_marker=True,
               label="gradient path"):
    """Overlay paths: ``(k, 2)`` arrays, :func:`~femnav.descend` results or recorded
    :class:`~femnav.Rollouts`, with one legend entry for the paths and one for their starts;
    returns the axes."""
    import matplotlib.pyplot as plt

    ax = ax or plt.gca()
    for i, p in enumerate(_as_paths(paths)):
        p = np.asarray(p)
        ax.plot(p[:, 0], p[:, 1], color=color, lw=lw, alpha=alpha, zorder=5,
                label=label if i == 0 else None)
        if start_marker:
            ax.plot(*p[0], "o", color=color, ms=4, mec="k", mew=0.5, zorder=6,
                    label="start" if i == 0 else None)
    _refresh_legend(ax)
    return ax


def _refresh_legend(ax):
    """Redraw a legend made by :func:`plot_world` so that it lists what was added since."""
    leg = ax.get_legend()
    if leg is not None:
        texts = [t.get_text() for t in leg.get_texts()]
        _legend(ax, obstacles="obstacle" in texts)


_OUTCOME_COLORS = {"goal": "tab:blue", "collision": "tab:red", "timeout": "tab:orange"}


def representative_paths(rollouts, k: int) -> np.ndarray:
    """Indices of at most ``k`` recorded paths to draw: as many from each start, and
    each outcome that occurred (a collision, a timeout) among them when there is room.

    Parameters
    ----------
    rollouts : Rollouts
    k : int

    Returns
    -------
    (m,) int, m ≤ k
    """
    n = len(rollouts.paths or [])
    if n == 0 or k <= 0:
        return np.zeros(0, int)
    start, outcome = np.asarray(rollouts.start)[:n], np.asarray(rollouts.outcome)[:n]
    picked = []
    for out in ("collision", "timeout"):  # one of each rare outcome first
        hit = np.flatnonzero(outcome == out)
        if hit.size and len(picked) < k // 2:
            picked.append(int(hit[0]))
    per = max(1, (k - len(picked)) // max(1, len(np.unique(start))))
    for s in np.unique(start):
        rest = [int(i) for i in np.flatnonzero(start == s) if i not in picked]
        picked += rest[:per]
    return np.array(sorted(picked[:k]), int)


def plot_rollouts(rollouts, ax=None, *, max_paths=12, lw=0.6, alpha=0.7, exits=True,
                  colors=None):
    """Recorded rollout paths coloured by outcome, and the exit points; returns the axes.

    Parameters
    ----------
    rollouts : Rollouts
        From :func:`~femnav.paths.simulate` (``record=`` to have paths).
    max_paths : int
        Draw at most this many (representative) paths; the exit points of all paths
        show where the rest ended.
    exits : bool
        Mark every exit point (all paths, recorded or not).
    colors : dict, optional
        Colour per outcome (``"goal"``, ``"collision"``, ``"timeout"``).
    """
    import matplotlib.pyplot as plt

    ax = ax or plt.gca()
    colors = {**_OUTCOME_COLORS, **(colors or {})}
    seen = set()
    paths = rollouts.paths or []
    for i in representative_paths(rollouts, max_paths):
        p, out = paths[i], rollouts.outcome[i]
        ax.plot(p[:, 0], p[:, 1], color=colors[out], lw=lw, alpha=alpha, zorder=5,
                label=None if out in seen else f"noisy path ({out})")
        seen.add(out)
    if exits:
        for name in ("goal", "collision"):
            sel = rollouts.outcome == name
            if sel.any():
                e = rollouts.exit_point[sel]
                ax.plot(e[:, 0], e[:, 1], ".", ms=2, color=colors[name], zorder=6,
                        label=f"exit at {name} ({sel.mean():.1%})")
    x0 = rollouts.x0
    ax.plot(x0[:, 0], x0[:, 1], "o", color="k", ms=4, zorder=7, label="start")
    _refresh_legend(ax)
    return ax


def save_figure(fig, path, **kw):
    """Save a figure atomically (temporary file, then rename); ``path`` ends in one of
    :data:`~femnav.io.FIGURE_FORMATS`."""
    from ._files import FIGURE_FORMATS, atomic_path, check_output_path

    check_output_path(path, FIGURE_FORMATS, "figure")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=str(path).rsplit(".", 1)[-1], **kw)
