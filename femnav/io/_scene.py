"""Scene files (TOML): a world, the problem parameters and the mesh settings.

Format (see ``examples/corridor.toml``)::

    [domain]
    box = { lower = [0, 0], upper = [10, 10] }

    [obstacles.west]
    rectangle = { lower = [3, 4], upper = [6.5, 6] }

    [obstacles.post]                    # transforms apply after the shape
    star = { center = [2, 2], r_outer = 1, r_inner = 0.5, n_points = 5 }
    rotate = 15                         # degrees (or { degrees = 15, about = [2, 2] })
    offset = 0.2                        # grow by the robot radius

    [obstacles.ring]                    # booleans: union / difference / intersection
    difference = [ { disc = { center = [5, 8], radius = 1 } },
                   { disc = { center = [5, 8], radius = 0.5 } } ]

    [goals.dock]
    disc = { center = [9, 9], radius = 0.5 }

    [problem]
    sigma = 2.0          # scalar or [[s11, s12], [s21, s22]]
    lam = 1.0
    alpha = 0.0

    [costs]              # by part name or class: goal, obstacle, wall
    goal = 0.0
    obstacle = 20.0
    wall = 20.0

    [mesh]
    h = 0.1
    order = 1            # 1 or 2
    goal_h = 0.05        # optional

Shapes: ``box`` / ``rectangle`` {lower, upper}; ``disc`` {center, radius};
``ellipse`` {center, semi_axes, angle}; ``polygon`` {vertices}; ``star``
{center, r_outer, r_inner, n_points, angle}; transforms ``translate`` [dx, dy],
``rotate``, ``scale``, ``offset``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib

from ..errors import FemnavError, SceneError
from ..geometry import _shapes2d as geo
from ..pde import NavigationProblem

__all__ = ["Scene", "load_scene", "parse_scene", "shape_from_spec"]

_SHAPES = {
    "box": (geo.box, ("lower", "upper")),
    "rectangle": (geo.rectangle, ("lower", "upper")),
    "disc": (geo.disc, ("center", "radius")),
    "ellipse": (geo.ellipse, ("center", "semi_axes", "angle")),
    "polygon": (geo.polygon, ("vertices",)),
    "star": (geo.star, ("center", "r_outer", "r_inner", "n_points", "angle")),
}
_BOOLS = ("union", "difference", "intersection")
_TRANSFORMS = ("translate", "rotate", "scale", "offset")
_TOP = {"domain", "obstacles", "goals", "problem", "costs", "mesh"}
_PROBLEM = {"sigma": (int, float, list), "lam": (int, float), "alpha": (int, float)}
_MESH = {"h": (int, float), "order": (int,), "goal_h": (int, float),
         "max_elements": (int,)}


@dataclass(frozen=True)
class Scene:
    """A parsed scene: the problem and the mesh settings."""

    problem: NavigationProblem
    h: float | None = None
    order: int = 1
    goal_h: float | None = None
    max_elements: int | None = None


class _Ctx:
    def __init__(self, text, source):
        self.lines = text.splitlines()
        self.source = source

    def error(self, where, msg):
        key = where.split(".")[-1]
        line = None
        pat = re.compile(rf"(^|[\s{{,\[.]){re.escape(key)}\s*[=\]]")
        head = where.split(".")[0]
        start = 0
        for i, ln in enumerate(self.lines):
            if ln.strip().startswith("[") and head in ln:
                start = i
                break
        for i in list(range(start, len(self.lines))) + list(range(0, start)):
            if pat.search(self.lines[i]):
                line = i + 1
                break
        loc = f"{self.source}, line {line}" if line else self.source
        return SceneError(f"{loc}: {where}: {msg}")


def shape_from_spec(spec, where="shape", ctx=None):
    """Build a :class:`~femnav.geometry.Shape` from a scene table."""
    ctx = ctx or _Ctx("", "<scene>")
    if not isinstance(spec, dict):
        raise ctx.error(where, f"must be a table with one shape key, got {spec!r}")
    kinds = [k for k in spec if k in _SHAPES or k in _BOOLS]
    unknown = [k for k in spec if k not in _SHAPES and k not in _BOOLS and k not in _TRANSFORMS]
    if unknown:
        raise ctx.error(f"{where}.{unknown[0]}",
                        f"unknown key; accepted: {sorted(_SHAPES) + list(_BOOLS) + list(_TRANSFORMS)}")
    if len(kinds) != 1:
        raise ctx.error(where, f"needs exactly one of {sorted(_SHAPES) + list(_BOOLS)}, "
                        f"got {kinds or 'none'}")
    kind = kinds[0]
    w = f"{where}.{kind}"
    try:
        if kind in _BOOLS:
            parts = spec[kind]
            if not isinstance(parts, list) or len(parts) < 2:
                raise ctx.error(w, "must be a list of at least two shapes")
            shapes = [shape_from_spec(s, f"{w}[{i}]", ctx) for i, s in enumerate(parts)]
            out = shapes[0]
            for s in shapes[1:]:
                out = (out | s if kind == "union" else out - s if kind == "difference"
                       else out & s)
        else:
            fn, keys = _SHAPES[kind]
            args = spec[kind]
            if isinstance(args, list):
                args = dict(zip(keys, args))
            if not isinstance(args, dict):
                raise ctx.error(w, f"must be a table with keys {keys}, got {args!r}")
            bad = [k for k in args if k not in keys]
            if bad:
                raise ctx.error(f"{w}.{bad[0]}", f"unknown key; accepted: {list(keys)}")
            out = fn(**args)
        for t in _TRANSFORMS:
            if t in spec:
                v = spec[t]
                if t == "rotate":
                    out = out.rotate(**v) if isinstance(v, dict) else out.rotate(v)
                else:
                    out = getattr(out, t)(v)
    except SceneError:
        raise
    except FemnavError as exc:
        raise ctx.error(w, str(exc)) from None
    except TypeError as exc:
        raise ctx.error(w, f"bad arguments: {exc}") from None
    return out


def _check_table(ctx, data, name, allowed):
    tab = data.get(name, {})
    if not isinstance(tab, dict):
        raise ctx.error(name, f"must be a table, got {tab!r}")
    for k, v in tab.items():
        if k not in allowed:
            raise ctx.error(f"{name}.{k}", f"unknown key; accepted: {sorted(allowed)}")
        if not isinstance(v, allowed[k]) or isinstance(v, bool):
            raise ctx.error(f"{name}.{k}", f"has type {type(v).__name__}; expected "
                            + " or ".join(t.__name__ for t in allowed[k]))
    return tab


def parse_scene(text: str, source: str = "<scene>") -> Scene:
    """Parse scene TOML ``text``; raise :class:`SceneError` naming key and line."""
    ctx = _Ctx(text, source)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{source}: malformed TOML: {exc}") from None
    for k in data:
        if k not in _TOP:
            raise ctx.error(k, f"unknown top-level key; accepted: {sorted(_TOP)}")
    if "domain" not in data:
        raise SceneError(f"{source}: missing [domain] table")
    domain = shape_from_spec(data["domain"], "domain", ctx)
    parts = {}
    for kind in ("obstacles", "goals"):
        tab = data.get(kind, {})
        if not isinstance(tab, dict):
            raise ctx.error(kind, f"must be a table of named shapes, got {tab!r}")
        parts[kind] = {n: shape_from_spec(s, f"{kind}.{n}", ctx) for n, s in tab.items()}
    prob = _check_table(ctx, data, "problem", _PROBLEM)
    mesh = _check_table(ctx, data, "mesh", _MESH)
    costs = data.get("costs", {})
    if not isinstance(costs, dict):
        raise ctx.error("costs", f"must be a table name = cost, got {costs!r}")
    for k, v in costs.items():
        if not isinstance(v, (int, float)) or isinstance(v, bool):
            raise ctx.error(f"costs.{k}", f"has type {type(v).__name__}; expected float")
    try:
        world = geo.World(domain, parts["obstacles"], parts["goals"])
        problem = NavigationProblem(world, costs=costs, **prob)
    except FemnavError as exc:
        raise SceneError(f"{source}: {exc}") from None
    return Scene(problem, mesh.get("h"), mesh.get("order", 1), mesh.get("goal_h"),
                 mesh.get("max_elements"))


def load_scene(path) -> Scene:
    """Read a scene file; see the module docstring for the format."""
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError(f"cannot read scene file {str(path)!r}: {exc}") from None
    return parse_scene(text, str(path))
