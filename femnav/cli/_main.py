"""The ``femnav`` command: ``femnav demo``, ``femnav solve SCENE.toml``, ``femnav compare``,
``femnav sweep``, ``femnav info``, ``femnav warm``; also ``python -m femnav``.

Exit codes: 0 success, 2 bad input (a :class:`~femnav.FemnavError`, message on
stderr), 3 internal failure (any other exception; ``--verbose`` shows the trace),
130 interrupted (Ctrl-C), 143 terminated (SIGTERM). Every output path is checked
before any work; an interrupted or terminated run leaves no temporary file.
"""

from __future__ import annotations

import argparse
import re
import sys
import traceback

from ._commands import (BACKENDS, METHODS_DEFAULT, cmd_compare, cmd_demo, cmd_export, cmd_solve,
                        cmd_sweep)
from ._mapcmd import MAP_DEFAULTS
from ._warm import cmd_info, cmd_warm

__all__ = ["main", "build_parser", "EXIT_BAD_INPUT", "EXIT_INTERNAL", "EXIT_INTERRUPTED",
           "EXIT_TERMINATED", "BACKENDS"]

EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 3
EXIT_INTERRUPTED = 130  # 128 + SIGINT, the shell convention
EXIT_TERMINATED = 143  # 128 + SIGTERM


class _Terminated(BaseException):
    """Raised by the SIGTERM handler so that ``finally`` blocks clean up."""


def _argument(check):
    """An argparse type from a femnav validator (its message names the value)."""

    def convert(text):
        from ..errors import FemnavError

        try:
            return check(text)
        except FemnavError as exc:
            raise argparse.ArgumentTypeError(str(exc).split("=", 1)[-1]) from None

    convert.__name__ = check.__name__
    return convert


def _float_arg(text):
    from .._validate import positive_number

    try:
        value = float(text)
    except ValueError:
        value = text
    return positive_number("value", value)


def _whole_arg(minimum):
    """A validator of whole numbers ≥ ``minimum`` (its message names the value)."""
    def whole(text):
        from .._validate import count

        try:
            value = int(text)
        except ValueError:
            value = text
        return count("value", value, minimum)

    return whole


def _non_negative_arg(text):
    from .._validate import finite

    try:
        value = float(text)
    except ValueError:
        value = text
    return finite("value", value, 0.0)


_positive_float, _positive_int = _argument(_float_arg), _argument(_whole_arg(1))
_non_negative_float = _argument(_non_negative_arg)
_seed = _argument(_whole_arg(0))


class _DefaultsFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Adds "(default: …)" only where the help text does not already say it, and not for
    options without a value (flags) or without a default."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "(default" in text or action.nargs == 0 or any(
                action.default is d for d in (None, False, argparse.SUPPRESS)):
            return text
        return super()._get_help_string(action)


def _global_options(p, default):
    """``--verbose`` and ``--progress/--no-progress`` on ``p`` (the main parser, and every
    subcommand's with ``default=SUPPRESS``)."""
    p.add_argument("--verbose", action="store_true",
                   default=False if default is None else default,
                   help="show the traceback on failure")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=default,
                   help="progress bars and stage times on stderr (default: when stderr is "
                   "a terminal)")


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    """A warning as one line on stderr: ``femnav: warning: …`` (no source text, which would
    land inside the progress bars)."""
    text = " ".join(str(message).split())
    print(f"femnav: warning: {text}", file=sys.stderr if file is None else file)


def build_parser():
    from .._version import __version__
    from ..mesh import MESHERS_2D, MESHERS_3D

    fmt = _DefaultsFormatter
    p = argparse.ArgumentParser(prog="femnav", formatter_class=fmt,
                                description="Optimal navigation functions for noisy robots "
                                "by finite elements.")
    p.add_argument("--version", action="version", version=f"femnav {__version__}")
    _global_options(p, None)
    # the same options after the subcommand (femnav solve scene.toml --progress): defaults
    # SUPPRESS there, so that an option given before the subcommand is not reset
    common = argparse.ArgumentParser(add_help=False)
    _global_options(common, argparse.SUPPRESS)
    sub = p.add_subparsers(dest="command", required=True)
    _add = sub.add_parser

    def add_parser(name, **kw):
        return _add(name, parents=[common], **kw)

    sub.add_parser = add_parser
    d = sub.add_parser("demo", help="solve the built-in corridor world", formatter_class=fmt,
                       description="Solve the paper's two-corridor world (Sigma = 2I, "
                       "lambda = 1) and write demo.vtu and demo.png.")
    d.add_argument("--out", default=".", help="folder for demo.vtu and demo.png")
    d.add_argument("--h", type=_positive_float, default=0.1, help="mesh size")
    d.add_argument("--order", type=int, choices=(1, 2), default=1, help="element order")
    d.add_argument("--mesher", choices=MESHERS_2D, help="2D mesher (default: triangle; "
                   "cdt is the permissively licensed one)")
    s = sub.add_parser("solve", help="solve a scene file or a ROS map", formatter_class=fmt,
                       description="Solve the navigation problem of a TOML scene file and "
                       "write V, Psi and grad V for ParaView; or of a ROS map (map.yaml + "
                       "PGM/PNG) for --goal X,Y[,R] or --place NAME (minimum-time defaults: "
                       "lam 0.05, sigma 0.3, alpha 1, obstacle cost 50).")
    s.add_argument("scene", help="scene file (.toml) or map file (.yaml)")
    s.add_argument("-o", "--output", help="output field file (.vtu, .vtk, .npz; required for "
                   "a scene)")
    s.add_argument("--plot", help="also write a figure (.png, .pdf, .svg)")
    s.add_argument("--h", type=_positive_float, help="mesh size (default: the scene's)")
    s.add_argument("--order", type=int, choices=(1, 2), help="element order "
                   "(default: the scene's)")
    s.add_argument("--mesher", choices=tuple(dict.fromkeys(MESHERS_2D + MESHERS_3D)),
                   help="mesher: triangle, cdt, gmsh (2D), tetgen, gmsh (3D) (default: the "
                   "scene's, else triangle / tetgen)")
    s.add_argument("--allow-outside", action="store_true",
                   help="let the scene read mesh files outside its own folder")
    s.add_argument("--monotone", choices=("auto", "on", "off"), default="auto",
                   help="P1 maximum principle: 'on' enforces it on every cell (first order "
                   "where the mesh is not an M-matrix, as 3D meshes often are), 'auto' repairs "
                   "only where a solve lost positivity, 'off' reports that as an error")
    s.add_argument("--goal", help="map: the goal disc X,Y[,R] in map metres (R default "
                   "max(2 cells, 0.1))")
    s.add_argument("--place", help="map: the goal is this place of the places file")
    s.add_argument("--places", help="map: places file (YAML/TOML name: {x, y, radius}); "
                   "default <map>.places.yaml or places.yaml beside the map")
    s.add_argument("--inflate", type=_non_negative_float,
                   help="map: robot radius, grows every obstacle (m)")
    s.add_argument("--unknown", help="map: unknown cells as 'obstacle' (default), 'free' or "
                   "an exit cost COST")
    for name in ("lam", "sigma", "alpha", "cost"):
        s.add_argument(f"--{name}", type=_positive_float if name != "alpha" else
                       _non_negative_float, help=f"map: {name} (default "
                       f"{MAP_DEFAULTS[name]:g}; cost is the obstacles' and the wall's)")
    c = sub.add_parser("compare", formatter_class=fmt,
                       help="compare femnav, the paper's grid method and Rimon-Koditschek",
                       description="Compare femnav, the paper's grid method and "
                       "Rimon-Koditschek on a scene under the same noisy rollouts.")
    c.add_argument("scene", help="scene file (.toml)")
    c.add_argument("-o", "--output", required=True, help="output Markdown table (.md)")
    c.add_argument("--plot", help="also write the side-by-side figure (.png, .pdf, .svg)")
    c.add_argument("--paths", type=_positive_int, default=200,
                   help="rollouts per start and method")
    c.add_argument("--seed", type=_seed, default=0, help="random seed (a whole number >= 0)")
    c.add_argument("--h", type=_positive_float,
                   help="mesh size / grid spacing (default: the scene's)")
    c.add_argument("--starts", help="start points 'x,y;x,y;...' (default: free points spread "
                   "over the free space, away from the goals)")
    c.add_argument("--methods", default=",".join(METHODS_DEFAULT),
                   help="comma-separated subset of the methods")
    w = sub.add_parser("sweep", formatter_class=fmt, help="solve a scene for every "
                       "combination of parameters (on dask.distributed)",
                       description="Solve a scene for every combination of parameters, one "
                       "task each on a dask.distributed cluster, and write a CSV table.")
    w.add_argument("scene", help="scene file (.toml)")
    w.add_argument("--param", action="append", required=True, metavar="NAME=V1,V2,...",
                   help="a parameter and its values (lam, sigma, alpha, h, order, "
                   "cost.<part or class>); repeat for a product")
    w.add_argument("-o", "--output", required=True, help="output table (.csv)")
    w.add_argument("--scheduler", help="dask scheduler address, or 'serial' to run here "
                   "(default: a local cluster, one worker per core)")
    w.add_argument("--starts", help="also record V at these points 'x,y;x,y;...'")
    w.add_argument("--seed", type=_seed, default=0, help="root of the tasks' random streams "
                   "(a whole number >= 0)")
    e = sub.add_parser("export", formatter_class=fmt, help="sample a saved field (.npz) on "
                       "a grid, or write it as a ROS costmap", description="Sample a field "
                       "saved with field.save('f.npz') on a regular grid (V, grad V, u*) and/or "
                       "write it as a map-server map (PGM + YAML): --mode raw, V graded onto "
                       "0-99, obstacles 100, unknown 255, as Nav2 reads it with "
                       "trinary_costmap: false and lethal_cost_threshold: 100; --mode "
                       "trinary, the free space alone (ROS 1 map_server).")
    e.add_argument("field", help="field file (.npz) written by field.save")
    e.add_argument("-o", "--output", help="grid file (.npz)")
    e.add_argument("--grid", type=_positive_float, default=None, help="cell size (default: "
                   "a field solved on a map: that map's cells; else 0.05)")
    e.add_argument("--costmap", help="costmap YAML (.yaml); the .pgm is written beside it")
    e.add_argument("--mode", choices=("raw", "trinary"), default="raw",
                   help="costmap encoding: raw (V costmap) or trinary (free space)")
    e.add_argument("--v-max", type=_positive_float, help="V given the top free level 99 "
                   "(default: the largest V)")
    sub.add_parser("info", formatter_class=fmt,
                       help="print femnav's version, Python and each backend's version and "
                       "licence, and whether the compiled-kernel cache is warm")
    sub.add_parser("warm", formatter_class=fmt,
                   help="compile femnav's kernels once and write numba's cache (run after "
                   "installing: the first solve then does not wait ~20 s)",
                   description="Run the demo's solve, a mesh field's queries and rollouts and "
                   "a small 3D grid field's solve, queries and rollouts in a temporary folder, "
                   "so that their numba kernels are compiled and cached beside the sources "
                   "(or in NUMBA_CACHE_DIR); femnav info then reports the cache warm.")
    return p


_POINT_OPTIONS = ("--starts", "--goal")  # values that may begin with a minus sign ("-7,0;-2,6")
_NUMBER = re.compile(r"^-\.?\d")


def _attach_negative_values(argv):
    """``--starts -7,0`` → ``--starts=-7,0``: argparse reads a value that begins with a
    minus sign as an option; a point list is never one."""
    out = list(argv)
    for k in range(len(out) - 2, -1, -1):
        if out[k] in _POINT_OPTIONS and _NUMBER.match(out[k + 1]):
            out[k:k + 2] = [f"{out[k]}={out[k + 1]}"]
    return out


def main(argv=None):
    """Entry point of the ``femnav`` command; returns the exit code."""
    from ..errors import FemnavError

    import signal

    parser = build_parser()
    args = parser.parse_args(_attach_negative_values(sys.argv[1:] if argv is None else argv))
    cmd = {"demo": cmd_demo, "solve": cmd_solve, "compare": cmd_compare,
           "sweep": cmd_sweep, "export": cmd_export, "info": cmd_info,
           "warm": cmd_warm}[args.command]

    def _on_term(signum, frame):
        raise _Terminated()

    previous = None
    try:
        previous = signal.signal(signal.SIGTERM, _on_term)
    except ValueError:  # not the main thread (e.g. called from a worker): leave SIGTERM alone
        pass
    show = sys.stderr.isatty() if args.progress is None else args.progress
    try:
        import warnings

        from .._progress import progress

        with progress(show), warnings.catch_warnings():
            warnings.showwarning = _one_line_warning
            return cmd(args)
    except KeyboardInterrupt:
        _cleanup()
        print("femnav: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except _Terminated:
        _cleanup()
        print("femnav: terminated", file=sys.stderr)
        return EXIT_TERMINATED
    except FemnavError as exc:
        if args.verbose:
            traceback.print_exc()
        print(f"femnav: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Exception as exc:  # internal failure
        if args.verbose:
            traceback.print_exc()
        print(f"femnav: internal error ({type(exc).__name__}): {exc}; "
              "rerun with --verbose and report it", file=sys.stderr)
        return EXIT_INTERNAL
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _cleanup():
    """Remove temporary files of writes cut short (only if the io layer was loaded)."""
    io = sys.modules.get("femnav.io")
    if io is not None:
        io.remove_live_temporaries()
