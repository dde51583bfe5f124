"""The commands of ``femnav``: demo, solve, compare, sweep, info (each ``_cmd_*(args)``)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

__all__ = ["cmd_demo", "cmd_solve", "cmd_compare", "cmd_sweep", "cmd_info", "cmd_export",
           "BACKENDS", "METHODS_DEFAULT"]


def _report(field, stages, out=sys.stdout):
    st = field.info["mesh"]
    info = field.info
    cells = "tetrahedra" if field.mesh.dim() == 3 else "triangles"
    print(f"  mesh      {st['n_elements']} {cells}, {st['n_vertices']} vertices, "
          f"P{field.order}, {field.basis.N} DOFs", file=out)
    print(f"  solver    {info['solver']}, {info.get('iterations', '-')} iteration(s), "
          f"residual {info.get('residual', float('nan')):.1e}, {info['sweeps']} sweep(s)",
          file=out)
    print("  seconds   " + ", ".join(f"{k} {v:.2f}" for k, v in stages.items()), file=out)


def _solve_and_write(problem, h, order, goal_h, vtu, png, title, max_elements=None, mesher=None,
                     monotone="auto"):
    from ..facade import solve
    from ..io import plot_field, save_figure
    from ..linalg import SolverOptions

    stages = {}
    t = time.perf_counter()
    opts = SolverOptions(monotone={"auto": "auto", "on": True, "off": False}[monotone])
    field = solve(problem, h=h, order=order, goal_h=goal_h, max_elements=max_elements,
                  mesher=mesher, options=opts)
    stages.update(field.info["seconds"])
    t0 = time.perf_counter()
    field.save(vtu)
    stages["write vtu"] = time.perf_counter() - t0
    if png is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        t0 = time.perf_counter()
        fig, ax = plt.subplots(figsize=(6.4, 5.6))
        if field.mesh.dim() == 2:
            from ..io import plot_paths

            plot_field(field, ax)
            starts = _sample_starts(field, 5)
            if len(starts):
                plot_paths(field.descend(starts), ax, color="w", lw=1.2)
        else:  # the horizontal slice through the goal, with gradient paths from it
            zk = _goal_height(field)
            _plot_slice_with_paths(field, ax, zk)
            title = f"{title} (slice z = {zk:.3g}, through the goal)"
        ax.set_title(title)
        save_figure(fig, png, dpi=120, bbox_inches="tight")
        plt.close(fig)
        stages["plot"] = time.perf_counter() - t0
    stages["total"] = time.perf_counter() - t
    _report(field, stages)
    print(f"  wrote     {vtu}" + (f", {png}" if png else ""))
    return field


def _cmd_demo(args):
    from ..geometry import CORRIDOR_PARAMETERS, corridor_world
    from ..problem import NavigationProblem

    out = Path(args.out)
    if not out.is_dir():
        from ..errors import InputError

        raise InputError(f"--out {str(out)!r} is not an existing folder")
    _check_outputs(out / "demo.vtu", out / "demo.png")
    problem = NavigationProblem(corridor_world(1.5), **CORRIDOR_PARAMETERS)
    print("femnav demo: the paper's two-corridor world (Navigation PDE, "
          "Σ = 2I, λ = 1, narrow corridor 1.5)")
    _solve_and_write(problem, args.h, args.order, None, out / "demo.vtu", out / "demo.png",
                     "femnav demo: V for the corridor world", mesher=args.mesher)
    return 0


def _cmd_solve(args):
    from ..errors import InputError
    from ..io import load_scene
    from ._mapcmd import MAP_ONLY_OPTIONS, cmd_solve_map, is_map_file

    if is_map_file(args.scene):
        return cmd_solve_map(args, _check_outputs, _sample_starts, _report)
    given = [f"--{k}" for k in MAP_ONLY_OPTIONS if getattr(args, k, None) is not None]
    if given:
        raise InputError(f"{', '.join(given)} apply to a map file (.yaml), not to the scene "
                         f"{args.scene!r}")
    if args.output is None:
        raise InputError("femnav solve SCENE.toml needs -o OUTPUT (.vtu, .vtk)")
    _check_outputs(args.output, args.plot)
    scene = load_scene(args.scene, allow_outside=getattr(args, "allow_outside", False))
    h = args.h if args.h is not None else scene.h
    order = args.order if args.order is not None else scene.order
    print(f"femnav solve {args.scene}: {scene.problem.level} problem, "
          f"parts {', '.join(scene.problem.world.part_names)}")
    _solve_and_write(scene.problem, h, order, scene.goal_h, Path(args.output),
                     Path(args.plot) if args.plot else None, f"V for {Path(args.scene).name}",
                     scene.max_elements, args.mesher or scene.mesher, args.monotone)
    return 0


def _cmd_compare(args):
    from ..io import check_output_path, run_compare_cli

    check_output_path(args.output, (".md",), "table")
    _check_outputs(None, args.plot)
    methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    kw = {} if args.starts is None else {"x0": _parse_starts(args.starts)}
    run_compare_cli(args.scene, args.output, args.plot, n_paths=args.paths, seed=args.seed,
                    methods=methods, h=args.h, **kw)
    print(f"  wrote     {args.output}" + (f", {args.plot}" if args.plot else ""))
    return 0


# what each backend brings and under which licence (the wrapper's and, where it
# differs, that of the code it wraps); ``femnav info`` prints it with the versions
METHODS_DEFAULT = ("femnav", "grid_fdm", "rimon_koditschek")  # = femnav.baselines.METHODS

BACKENDS = (
    ("numpy", "arrays", "BSD-3-Clause"),
    ("scipy", "sparse matrices, SuperLU, graphs", "BSD-3-Clause"),
    ("scikit-fem", "finite-element assembly", "BSD-3-Clause"),
    ("manifold3d", "2D/3D CSG", "Apache-2.0"),
    ("triangle", "2D mesher (default)",
     "wrapper LGPL-3.0; Triangle's C code: free for research, not for commercial use"),
    ("tetgen", "3D mesher", "wrapper MIT; TetGen's C++ code: AGPL-3.0"),
    ("pyamg", "algebraic multigrid", "MIT"),
    ("meshio", "mesh files (VTK, gmsh)", "MIT"),
    ("trimesh", "STL files", "MIT"),
    ("matplotlib", "figures", "matplotlib licence (PSF-based)"),
)


def _cmd_info(args):
    import platform
    from importlib import metadata

    from .._version import __version__

    print(f"femnav {__version__} (MIT)")
    print(f"Python {platform.python_version()} ({platform.python_implementation()}, "
          f"{platform.system()} {platform.machine()})")
    width = max(len(n) for n, _, _ in BACKENDS)
    for name, role, licence in BACKENDS:
        try:
            version = metadata.version(name)
        except metadata.PackageNotFoundError:
            version = "not installed"
        print(f"  {name:<{width}}  {version:<12} {role}; {licence}")
    return 0


class _SceneProblems:
    """``make_problem`` of ``femnav sweep``: the scene's problem with some parameters
    replaced (``lam``, ``sigma``, ``alpha``, ``cost.<part or class>``); picklable."""

    def __init__(self, problem):
        self.problem = problem

    def __call__(self, **kw):
        from dataclasses import replace

        costs = dict(self.problem.costs)
        plain = {}
        for key, value in kw.items():
            if key.startswith("cost."):
                costs[key[5:]] = value
            else:
                plain[key] = value
        return replace(self.problem, costs=costs, **plain)


class _MeasureAt:
    """``measure`` of ``femnav sweep``: V at the start points and V's range."""

    def __init__(self, starts):
        self.starts = starts

    def __call__(self, field, rng):
        import numpy as np

        out = {"V_min": float(np.min(field.V)), "V_max": float(np.max(field.V))}
        if self.starts is not None:
            for x, v in zip(self.starts, field.value(self.starts)):
                out["V(" + ",".join(f"{c:g}" for c in x) + ")"] = float(v)
        return out


_SWEEP_PARAMS = {"lam": float, "sigma": float, "alpha": float, "h": float, "order": int}


def _parse_param(text):
    """``name=v1,v2,...`` → (name, [values]) for ``femnav sweep --param``."""
    from ..errors import FemnavError, InputError

    name, sep, values = text.partition("=")
    name = name.strip()
    if not sep or not values.strip():
        raise FemnavError(f"--param {text!r}: expected name=v1,v2,...")
    kind = _SWEEP_PARAMS.get(name, float if name.startswith("cost.") else None)
    if kind is None:
        raise InputError(f"--param {text!r}: unknown parameter {name!r}; accepted: "
                          f"{sorted(_SWEEP_PARAMS)} and cost.<part or class>")
    try:
        return name, [kind(v) for v in values.split(",") if v.strip()]
    except ValueError:
        raise InputError(f"--param {text!r}: values must be {kind.__name__}s") from None


def _cmd_sweep(args):
    from ..io import atomic_path, check_output_path, load_scene
    from ..studies import sweep

    check_output_path(args.output, (".csv",), "table")
    params = dict(_parse_param(t) for t in args.param)
    scene = load_scene(args.scene, allow_outside=getattr(args, "allow_outside", False))
    solve_kw = {"order": scene.order}
    if scene.h is not None:
        solve_kw["h"] = scene.h
    if scene.goal_h is not None:
        solve_kw["goal_h"] = scene.goal_h
    if scene.mesher is not None:
        solve_kw["mesher"] = scene.mesher
    starts = _parse_starts(args.starts) if args.starts else None
    client = "serial" if args.scheduler == "serial" else (args.scheduler or None)
    n = 1
    for v in params.values():
        n *= len(v)
    print(f"femnav sweep {args.scene}: {n} combination(s) of {', '.join(params)} "
          f"on {'this process' if client == 'serial' else client or 'a local dask cluster'}")
    table = sweep(_SceneProblems(scene.problem), params, solve=solve_kw,
                  measure=_MeasureAt(starts), client=client, seed=args.seed)
    with atomic_path(args.output) as tmp:
        table.to_csv(tmp, index=False)
    print(table.to_string(index=False))
    print(f"  wrote     {args.output}")
    return 0


def _goal_height(field):
    """The height of the first goal's centre (its bounding box's)."""
    goal = next(iter(field.problem.world.goals.values()))
    b = goal.bounds()
    return 0.5 * (float(b[2]) + float(b[5]))


def _plot_slice_with_paths(field, ax, zk):
    """The slice ``z = zk`` of a 3D field with gradient paths from up to 5 free starts on it
    (spread over the slice, the costliest first); the paths' points near the slice shown."""
    import numpy as np

    from ..io import plot_slices

    lo, hi = field.mesh.p.min(axis=1), field.mesh.p.max(axis=1)
    g = np.linspace(0.1, 0.9, 7)
    cand = np.array([[lo[0] + a * (hi[0] - lo[0]), lo[1] + b * (hi[1] - lo[1]), zk]
                     for a in g for b in g])
    v = field.value(cand)
    ok = np.isfinite(v) & (v < 0.9 * np.nanmax(field.V))
    cand, v = cand[ok], v[ok]
    picked = []
    for i in np.argsort(-v):
        if len(picked) == 5:
            break
        if all(np.linalg.norm(cand[i] - q) > 0.25 * np.linalg.norm(hi - lo) for q in picked):
            picked.append(cand[i])
    paths = field.descend(np.array(picked)) if picked else None
    plot_slices(field, z=[zk], axes=[ax], paths=paths, band=0.25 * (hi[2] - lo[2]))


def _sample_starts(field, k):
    """Up to ``k`` free points spread over the field's bounding box, V below its maximum."""
    import numpy as np

    lo, hi = field.mesh.p.min(axis=1), field.mesh.p.max(axis=1)
    g = np.linspace(0.1, 0.9, 7)
    cand = lo + (hi - lo) * np.array([[a, b] for a in g for b in g])
    v = field.value(cand)
    ok = np.isfinite(v) & (v < 0.9 * np.nanmax(field.V))
    cand, v = cand[ok], v[ok]
    if len(cand) == 0:
        return cand
    order = np.argsort(-v)  # the costliest starts: the longest, most telling paths
    picked = [cand[order[0]]]
    for i in order[1:]:  # spread them out
        if len(picked) == k:
            break
        if min(np.linalg.norm(cand[i] - q) for q in picked) > 0.25 * np.linalg.norm(hi - lo):
            picked.append(cand[i])
    return np.array(picked)


def _check_outputs(field_path, figure_path):
    """Fail before any work when an output cannot be written (ending, folder, rights)."""
    from ..io import FIELD_FORMATS, FIGURE_FORMATS, check_output_path

    if field_path is not None:
        check_output_path(field_path, FIELD_FORMATS, "output")
    if figure_path is not None:
        check_output_path(figure_path, FIGURE_FORMATS, "--plot")


def _parse_starts(text):
    """``"x,y;x,y"`` → ``(K, d)`` float array of start points."""
    import numpy as np

    from ..errors import FemnavError

    try:
        rows = [[float(v) for v in item.split(",")] for item in text.split(";") if item.strip()]
        arr = np.array(rows, dtype=float)
    except ValueError:
        raise FemnavError(f"--starts {text!r}: expected points 'x,y;x,y;...'") from None
    if arr.ndim != 2 or arr.shape[0] == 0 or not np.isfinite(arr).all():
        raise FemnavError(f"--starts {text!r}: expected points 'x,y;x,y;...' of one dimension")
    return arr


def _cmd_export(args):
    from ..io import check_output_path, load_field, write_costmap, write_grid

    if args.output is None and args.costmap is None:
        from ..errors import FemnavError

        raise FemnavError("femnav export: give -o GRID.npz and/or --costmap MAP.yaml")
    if args.output is not None:
        check_output_path(args.output, (".npz",), "grid file")
    if args.costmap is not None:
        check_output_path(args.costmap, (".yaml", ".yml"), "costmap")
    field = load_field(args.field)
    framed = getattr(getattr(field.problem, "world", None), "frame", None) is not None
    grid = args.grid if args.grid is not None or framed else 0.05
    print(f"femnav export {args.field}: a {field.dim}D {type(field).__name__}, "
          + (f"grid {grid:g}" if grid is not None else "the map's cells"))
    if args.output is not None:
        write_grid(field, args.output, grid if grid is not None else field.problem.world.frame.resolution)
        print(f"  wrote     {args.output}")
    if args.costmap is not None:
        y, p = write_costmap(field, args.costmap, grid, mode=args.mode, v_max=args.v_max)
        print(f"  wrote     {y}, {p} (mode {args.mode})")
    return 0


cmd_demo, cmd_solve, cmd_compare, cmd_sweep, cmd_info, cmd_export = (
    _cmd_demo, _cmd_solve, _cmd_compare, _cmd_sweep, _cmd_info, _cmd_export)
