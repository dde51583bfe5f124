"""Closed-loop comparison of navigation methods on one world and noise Σ.

(A little over 450 lines on purpose: the three methods' set-up, the starts and one
table/figure type belong together.)

Methods
-------
``"femnav"``
    :func:`femnav.solve` (finite elements, order ``order``, mesh size ``h``);
    the robot applies ``u* = −R⁻¹∇V``.
``"grid_fdm"``
    The paper's grid method (:func:`femnav.baselines.grid_fdm.solve_grid`,
    spacing ``grid_h``); the robot applies its ``u* = −R⁻¹∇V_grid``.
``"rimon_koditschek"``
    The Rimon–Koditschek navigation function φ_κ (sphere worlds: a disc domain
    with disc obstacles) or φ_κ∘h_λ (star worlds: disc/ellipse domain with
    disc, ellipse, star, rectangle or star-shaped polygon obstacles), goal point
    = centre of the (single) goal.  It only gives a direction, so its speed is
    borrowed from femnav (``rk_speed``): ``"match"`` (default) uses
    ``u = −|u*(x)| ∇φ/|∇φ|`` with u* femnav's optimal control at the same
    point (same speed profile, only the direction differs); ``"mean"`` uses
    the constant speed ``mean |u*|`` over 2000 free sample points; a number is
    a constant speed.  κ is :func:`~femnav.baselines.sphere_world.find_kappa`'s
    (sampled) choice unless given.

All methods are rolled out with the same :func:`femnav.paths.simulate`
(the same mesh-based exit detection, noise Σ, time step, starts and seed), so
the cost ``J = ∫(q + ½uᵀRu)dt + φ(X_τ)`` is measured identically.

Table columns (:data:`COLUMNS`): success (goal before collision), collision and
timeout fractions; mean J and its standard error (over exited paths); V(x0),
the cost the method predicts (mean of its V over the starts; n/a for φ_κ);
mean time to goal and clearance (mean over successful paths of each path's
smallest distance to an obstacle or the wall); path length of the noise-free
closed loop ``ẋ = u(x)`` (mean over the starts that reach the goal; a noisy
Euler–Maruyama path has no finite length as dt → 0); solve and rollout seconds.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import FemnavWarning, GeometryError, ProblemError, warn_deprecated
from ..geometry import World
from ..problem import NavigationProblem

__all__ = ["compare", "CompareResult", "MethodResult", "rk_world", "COLUMNS", "METHODS"]

METHODS = ("femnav", "grid_fdm", "rimon_koditschek")
COLUMNS = ("method", "success", "collision", "timeout", "mean J", "J stderr", "V(x0)",
           "time to goal", "clearance", "path length", "solve s", "rollout s")


@dataclass(frozen=True, eq=False)
class MethodResult:
    """One method's field, rollouts and summary row (``row`` keys: :data:`COLUMNS`)."""

    name: str
    row: dict
    rollouts: object = None
    field: object = None
    level: object = None  # callable (N, 2) -> (N,): the function whose level sets are drawn
    note: str = ""


class _Table(str):
    """The Markdown table; calling it (the 0.2 method ``table()``) is deprecated."""

    def __call__(self) -> str:
        warn_deprecated("CompareResult.table()", "CompareResult.table (a property)")
        return str(self)


@dataclass(frozen=True, eq=False)
class CompareResult:
    """Outcome of :func:`compare`: ``methods`` (list of MethodResult), ``x0`` (K, 2),
    ``problem`` and ``settings`` (dict)."""

    methods: list
    x0: np.ndarray
    problem: NavigationProblem
    settings: dict = field(default_factory=dict)

    def __getitem__(self, name):
        for m in self.methods:
            if m.name == name:
                return m
        raise KeyError(name)

    def __repr__(self) -> str:
        """One line per method: success, collision and mean cost (the full table is
        :attr:`table`)."""
        rows = [f"  {m.name}: success {m.row.get('success', np.nan):.3f}, collision "
                f"{m.row.get('collision', np.nan):.3f}, mean J {m.row.get('mean J', np.nan):.3f}"
                for m in self.methods]
        return (f"CompareResult({len(self.x0)} starts × {self.settings.get('n_paths')} paths, "
                f"seed {self.settings.get('seed')}; .table for the Markdown table)\n"
                + "\n".join(rows))

    @property
    def table(self) -> str:
        """The Markdown table (one row per method, columns :data:`COLUMNS`), a ``str``.
        Calling it, ``res.table()``, still works in 0.3 with a deprecation warning."""
        fmt = dict.fromkeys(COLUMNS[1:], "{:.3f}")
        fmt.update({"time to goal": "{:.2f}", "path length": "{:.2f}", "solve s": "{:.2f}",
                    "rollout s": "{:.1f}"})
        lines = ["| " + " | ".join(COLUMNS) + " |",
                 "|---|" + "---:|" * (len(COLUMNS) - 1)]
        for m in self.methods:
            cells = [m.name]
            for c in COLUMNS[1:]:
                v = m.row.get(c, np.nan)
                cells.append("n/a" if v is None or not np.isfinite(v) else fmt[c].format(v))
            lines.append("| " + " | ".join(cells) + " |")
        notes = [f"- {m.name}: {m.note}" for m in self.methods if m.note]
        s = self.settings
        head = (f"{s.get('n_paths')} paths from each of {len(self.x0)} starts, "
                f"dt = {s.get('dt', float('nan')):.3g}, seed {s.get('seed')}")
        return _Table("\n\n".join([head, "\n".join(lines)]
                             + (["\n".join(notes)] if notes else [])) + "\n")

    def figure(self, path=None, n_show=6, resolution=160):
        """Level sets of each method side by side (a colorbar each) with ``n_show``
        representative noisy paths (as many per start; a collision among them when one
        occurred) and the exit points of all paths.

        Levels are quantiles of each method's function over the free space (V for
        femnav and grid_fdm, φ_κ for Rimon–Koditschek), so the panels are comparable
        although the functions' scales differ.  Saved atomically to ``path`` if given.

        Returns
        -------
        matplotlib.figure.Figure
        """
        import matplotlib.pyplot as plt

        from ..io import plot_rollouts, plot_world, save_figure

        shown = [m for m in self.methods if m.level is not None]
        world = self.problem.world
        b = world.domain.bounds()
        X, Y = np.meshgrid(np.linspace(b[0], b[2], resolution), np.linspace(b[1], b[3], resolution))
        pts = np.c_[X.ravel(), Y.ravel()]
        free = world.part_at(pts) == -1
        fig, axes = plt.subplots(1, max(1, len(shown)), figsize=(5.2 * max(1, len(shown)), 4.3),
                                 squeeze=False)
        for i, (ax, m) in enumerate(zip(axes[0], shown)):
            Z = np.full(len(pts), np.nan)
            Z[free] = m.level(pts[free])
            ok = np.isfinite(Z)
            if ok.sum() > 10:
                lv = np.unique(np.nanquantile(Z[ok], np.linspace(0, 1, 21)))
                if len(lv) > 1:
                    cs = ax.contourf(X, Y, Z.reshape(X.shape), levels=lv, cmap="viridis")
                    ax.contour(X, Y, Z.reshape(X.shape), levels=lv, colors="k",
                               linewidths=0.3, alpha=0.6)
                    # each panel its own scale: V for femnav and grid_fdm, φ_κ ∈ [0, 1] for RK
                    cb = fig.colorbar(cs, ax=ax, shrink=0.8, format="%.3g",
                                      label="φ_κ (levels: quantiles)" if m.name ==
                                      "rimon_koditschek" else "V (levels: quantiles)")
                    cb.ax.tick_params(labelsize=7)
            plot_world(world, ax, legend=i == 0)  # one legend: the panels share it
            if m.rollouts is not None and m.rollouts.paths:  # white reads on viridis
                plot_rollouts(m.rollouts, ax, max_paths=n_show, lw=0.5, alpha=0.8,
                              colors={"goal": "white"})
            r = m.row
            ax.set_title(f"{m.name}: success {r['success']:.2f}, J {r['mean J']:.2f}", fontsize=9)
            ax.set_xlim(b[0], b[2])
            ax.set_ylim(b[1], b[3])
        fig.tight_layout()
        if path is not None:
            save_figure(fig, path, dpi=120)
        return fig


def _star_set(where, shape):
    """A femnav primitive as a Rimon–Koditschek StarObstacle (angles: degrees → radians)."""
    from . import _star_world as st

    p = getattr(shape, "params", {}) or {}
    k = p.get("kind")
    if k == "disc":
        return st.ellipse_obstacle(p["center"], [p["radius"]] * 2, 0.0, name=where)
    if k == "ellipse":
        return st.ellipse_obstacle(p["center"], p["semi_axes"], np.radians(p["angle"]), name=where)
    if k == "star":
        return st.star_obstacle(p["center"], p["r_outer"], p["r_inner"], p["n_points"],
                                np.radians(p["angle"]), name=where)
    if k in ("rectangle", "polygon"):
        v = shape.args[0]
        return st.polygon_star_obstacle(np.mean(v, axis=0), v, name=where)
    raise GeometryError(f"{where}: no Rimon–Koditschek (star-shaped) counterpart for a "
                        f"{k or shape.op!r} shape; use disc, ellipse, star, rectangle or "
                        "polygon primitives")


def rk_world(problem: NavigationProblem):
    """The Rimon–Koditschek world of a femnav problem.

    A disc domain with disc obstacles is a sphere world; otherwise every part
    must be a star-shaped primitive (disc, ellipse, star, rectangle, polygon
    star-shaped about its vertex mean).  The goal point is the centre of the
    single goal's disc, ellipse or star.

    Returns
    -------
    kind : {"sphere", "star"}
    world : SphereWorld or StarWorld

    Raises
    ------
    GeometryError
        Naming the part without a counterpart, or (from SphereWorld/StarWorld)
        overlapping or wall-touching obstacles.
    """
    from ._sphere_world import SphereWorld
    from ._star_world import StarWorld

    world = problem.world
    if len(world.goals) != 1:
        raise GeometryError(f"goals: Rimon–Koditschek needs one goal, got {len(world.goals)}")
    gname, gshape = next(iter(world.goals.items()))
    gp = getattr(gshape, "params", {}) or {}
    if gp.get("kind") not in ("disc", "ellipse", "star"):
        raise GeometryError(f"goals[{gname!r}]: the goal point is the centre of a disc, "
                            f"ellipse or star goal, got {gp.get('kind') or gshape.op!r}")
    goal = np.asarray(gp["center"], float)
    shapes = [world.domain] + list(world.obstacles.values())
    if all((getattr(s, "params", {}) or {}).get("kind") == "disc" for s in shapes):
        p = world.domain.params
        obs = [(s.params["center"], s.params["radius"]) for s in shapes[1:]]
        return "sphere", SphereWorld(p["center"], p["radius"], obs, goal)
    outer = _star_set("domain", world.domain)
    obs = [_star_set(f"obstacles[{n!r}]", s) for n, s in world.obstacles.items()]
    return "star", StarWorld(outer, obs, goal)


def _free_samples(dom, n, seed, margin):
    """``n`` seeded uniform points of the meshed free space, ``margin`` from its boundary."""
    rng = np.random.default_rng(seed)
    b = dom.world.domain.bounds()
    out, count = [], 0
    for _ in range(200):
        x = rng.uniform([b[0], b[1]], [b[2], b[3]], size=(8 * n + 64, 2))
        cells, bary = dom.locator.locate(x)
        ok = cells >= 0
        dist = np.zeros(len(x))
        dist[ok] = dom.interpolate(dom.table, cells[ok], bary[ok])[:, 0]
        keep = x[ok & (dist >= margin)]
        out.append(keep)
        count += len(keep)
        if count >= n:
            break
    if count < n:
        raise ProblemError(f"x0: found only {count} free points {margin:g} away from every "
                           "boundary; give x0 explicitly")
    return np.vstack(out)[:n]


def _spread_starts(dom, problem, n, seed):
    """``n`` starts spread over the free space: from 400 seeded free candidates (5% of the
    domain size from every boundary), greedily the one farthest from the goals' centres and
    the starts already taken (farthest-point sampling)."""
    cand = _free_samples(dom, max(400, n), seed, 0.05 * problem.world.scale)
    b = np.array([g.bounds() for g in problem.world.goals.values()]).reshape(-1, 4)
    goals = 0.5 * (b[:, :2] + b[:, 2:])  # the goals' centres
    dist = np.min(np.linalg.norm(cand[:, None] - goals[None], axis=2), axis=1)
    picked = []
    for _ in range(n):
        i = int(np.argmax(dist))
        picked.append(cand[i])
        dist = np.minimum(dist, np.linalg.norm(cand - cand[i], axis=1))
    return np.array(picked)


def _summary(r, solve_s, roll_s):
    ok, ex = r.outcome == "goal", r.outcome != "timeout"
    cost = r.cost[ex]
    nan = float("nan")
    return {"method": None, "success": float(ok.mean()),
            "collision": float((r.outcome == "collision").mean()),
            "timeout": float((~ex).mean()),
            "mean J": float(cost.mean()) if len(cost) else nan,
            "J stderr": float(cost.std(ddof=1) / np.sqrt(len(cost))) if len(cost) > 1 else nan,
            "time to goal": float(r.exit_time[ok].mean()) if ok.any() else nan,
            "clearance": float(r.min_clearance[ok].mean()) if ok.any() else nan,
            "solve s": float(solve_s), "rollout s": float(roll_s)}


def _nominal_length(dom, policy, x0, max_steps=4000):
    """Length of the noise-free path ``ẋ = u(x)`` from each start ``x0 : (K, 2)`` → ``(K,)``
    (:func:`femnav.paths.integrate` on the direction of u, steps ≤ h/4), NaN when it
    does not reach a goal."""
    from ..paths import integrate

    def flow(x, cells, bary, mode, s):
        v = np.asarray(policy(x), dtype=float)
        return None, v, ~(np.linalg.norm(v, axis=1) > 0)

    paths = integrate(dom, flow, x0, step=dom.h / 4, t_max=100 * dom.scale, max_steps=max_steps)
    return np.array([p.length if p.reason == "goal" else np.nan for p in paths])


def _safe(policy):
    def u(x):
        out = np.asarray(policy(x), dtype=float)
        return np.where(np.isfinite(out), out, 0.0)
    return u


def _rk_setup(problem, fem, kappa, rk_lam, rk_speed, seed):
    """(policy, level function, seconds, note) of the Rimon–Koditschek method."""
    from . import _sphere_world as sw
    from . import _star_world as st

    t0 = time.perf_counter()
    kind, w = rk_world(problem)
    model = w if kind == "sphere" else w.model
    if kappa is None:
        kappa = sw.find_kappa(model, seed=seed).kappa
    if kind == "sphere":
        grad = lambda x: sw.navigation_gradient(w, x, kappa)  # noqa: E731
        level = lambda x: sw.navigation_function(w, x, kappa)  # noqa: E731
    else:
        grad = lambda x: st.star_navigation_gradient(w, x, rk_lam, kappa)  # noqa: E731
        level = lambda x: st.star_navigation_function(w, x, rk_lam, kappa)  # noqa: E731
    seconds = time.perf_counter() - t0
    note = f"{kind} world, kappa = {kappa:g}" + (f", lambda = {rk_lam:g}" if kind == "star" else "")
    if isinstance(rk_speed, str) and rk_speed == "match":
        def speed(x):
            return np.linalg.norm(fem.control(x), axis=1)
        note += "; speed |u| = |u*_femnav(x)| pointwise"
    else:
        if isinstance(rk_speed, str):
            if rk_speed != "mean":
                raise ProblemError(f"rk_speed={rk_speed!r} must be 'match', 'mean' or a number")
            pts = _free_samples(fem.rollout_domain, 2000, seed, 0.0)
            c = float(np.nanmean(np.linalg.norm(fem.control(pts), axis=1)))
        else:
            c = float(rk_speed)
            if not (np.isfinite(c) and c > 0):
                raise ProblemError(f"rk_speed={rk_speed!r} must be 'match', 'mean' or > 0")
        speed = lambda x: np.full(len(x), c)  # noqa: E731
        note += f"; constant speed |u| = {c:.3g}"

    def policy(x):
        g = grad(x)
        n = np.linalg.norm(g, axis=1, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            return -speed(x)[:, None] * g / n
    return _safe(policy), level, seconds, note


def compare(world_or_problem: World | NavigationProblem, methods: Sequence[str] = METHODS, *,
            x0: ArrayLike | None = None, n_starts: int = 8, n_paths: int = 200, seed: int = 0,
            h: float | None = None, order: int = 1, grid_h: float | None = None,
            kappa: float | None = None, rk_lam: float = 1e6, rk_speed: str | float = "match",
            dt: float | None = None, t_max: float | None = None, record: int = 12,
            **problem_kwargs: Any) -> CompareResult:
    """Solve one world with several methods and roll each out in closed loop.

    Parameters
    ----------
    world_or_problem : World or NavigationProblem
        A World is wrapped as ``NavigationProblem(world, **problem_kwargs)``.
    methods : sequence of str
        From :data:`METHODS`.  A method that does not apply (Rimon–Koditschek on a
        world that is not a sphere/star world) gives a row of n/a and a warning.
    x0 : (K, 2) float, optional
        Starts; default ``n_starts`` free points at least 5% of the domain size from
        every boundary, spread over the free space: each the seeded candidate farthest
        from the goals and the starts before it.
    n_paths : int
        Paths per start (per method).
    seed : int
        Seeds the starts, κ search and the rollouts (the same noise for every method).
    h, order : float, int
        femnav mesh size (default domain size / 50) and element order.
    grid_h : float, optional
        Grid spacing of grid_fdm (default ``h``).
    kappa, rk_lam, rk_speed
        Rimon–Koditschek κ (default: find_kappa), λ of the star map h_λ, and the
        speed rule (module docstring).
    dt, t_max : float, optional
        Rollout step, default ``min(h²/(4σ²_max), h / (2 u₉₅))`` (h the mean mesh
        edge, u₉₅ the 95th percentile of femnav's ``|u*|`` over the free space), and
        time limit, default 10 · domain size / median ``|u*|``.
    record : int
        Paths kept per method for the figure.

    Returns
    -------
    CompareResult
    """
    from ..paths import simulate
    from ..facade import solve

    if isinstance(world_or_problem, NavigationProblem):
        if problem_kwargs:
            raise ProblemError(f"give problem parameters {sorted(problem_kwargs)} only with a "
                               "World, not with a NavigationProblem")
        problem = world_or_problem
    elif isinstance(world_or_problem, World):
        problem = NavigationProblem(world_or_problem, **problem_kwargs)
    else:
        raise ProblemError(f"world_or_problem must be a World or NavigationProblem, got "
                           f"{type(world_or_problem).__name__}")
    if problem.dim != 2:
        raise ProblemError(f"compare is planar (d = 2), got d = {problem.dim}")
    methods = tuple(methods)
    bad = [m for m in methods if m not in METHODS]
    if bad or not methods:
        raise ProblemError(f"methods={methods!r}: accepted are {METHODS}")
    h = float(h) if h is not None else problem.world.scale / 50
    t0 = time.perf_counter()
    fem = solve(problem, h=h, order=order)
    fem_s = time.perf_counter() - t0
    dom = fem.rollout_domain
    if x0 is None:
        x0 = _spread_starts(dom, problem, int(n_starts), seed)
    x0 = np.atleast_2d(np.asarray(x0, dtype=float))
    probe = _free_samples(dom, 2000, seed + 7, 0.0)
    speed = np.linalg.norm(fem.control(probe), axis=1)
    s2max = float(np.linalg.eigvalsh(problem.sigma)[-1])
    if dt is None:
        dt = min(dom.h ** 2 / (4 * s2max), dom.h / (2 * np.nanpercentile(speed, 95)))
    if t_max is None:
        t_max = 10 * problem.world.scale / max(np.nanmedian(speed), 1e-12)
    kw = dict(n_paths=int(n_paths), dt=float(dt), seed=int(seed), t_max=float(t_max),
              record=int(record), domain=dom)
    out = []
    for name in methods:
        try:
            if name == "femnav":
                fld, solve_s, policy = fem, fem_s, _safe(fem.control)
                note = f"P{order}, h = {h:g}, {fem.info['unknowns']} unknowns"
            elif name == "grid_fdm":
                from ..grid import solve_fdm

                fld = solve_fdm(problem, grid_h or h)
                solve_s, policy = sum(fld.info["seconds"].values()), _safe(fld.control)
                note = f"h = {fld.h:g}, {fld.info['unknowns']} unknowns"
            else:
                fld = None
                policy, level, solve_s, note = _rk_setup(problem, fem, kappa, rk_lam,
                                                         rk_speed, seed)
        except GeometryError as exc:
            if name != "rimon_koditschek":
                raise
            warnings.warn(f"rimon_koditschek does not apply to this world: {exc}",
                          FemnavWarning, stacklevel=2)
            row = {c: float("nan") for c in COLUMNS}
            out.append(MethodResult(name, {**row, "method": name}, note=f"not applicable: {exc}"))
            continue
        t0 = time.perf_counter()
        if fld is fem:
            r = simulate(fem, x0, **{k: v for k, v in kw.items() if k != "domain"})
        else:
            r = simulate(problem, x0, policy=policy, **kw)
        row = _summary(r, solve_s, time.perf_counter() - t0)
        row["method"] = name
        row["V(x0)"] = float(np.mean(fld.value(x0))) if fld is not None else float("nan")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # no start reached: NaN
            row["path length"] = float(np.nanmean(_nominal_length(dom, policy, x0)))
        out.append(MethodResult(name, row, r, fld, fld.value if fld is not None else level, note))
    settings = dict(n_paths=int(n_paths), seed=int(seed), dt=float(dt), t_max=float(t_max),
                    h=h, order=order, grid_h=grid_h or h, rk_speed=rk_speed)
    return CompareResult(out, x0, problem, settings)
