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
    mesher = "cdt"       # optional: triangle (default), cdt, gmsh; 3D: tetgen (default), gmsh

Limits (so that no scene can make femnav hang or run out of memory while
reading it): a scene file is a regular file of at most :data:`MAX_SCENE_BYTES`;
shapes nest at most :data:`MAX_DEPTH` deep; booleans are not numbers.

Shapes: ``box`` / ``rectangle`` {lower, upper}; ``disc`` {center, radius};
``ellipse`` {center, semi_axes, angle}; ``polygon`` {vertices}; ``star``
{center, r_outer, r_inner, n_points, angle}; transforms ``translate`` [dx, dy],
``rotate``, ``scale``, ``offset``.

3D scenes (a solid ``[domain]`` makes a :class:`~femnav.geometry.World3D`; see
``meshes/room.toml``): ``box3`` {lower, upper}; ``ball`` {center, radius};
``cylinder`` {p0, p1, radius} (or {p0, radius, height, axis}); ``capsule`` {p0,
p1, radius}; ``mesh`` {file} (STL / OBJ / PLY, relative to the scene file);
transforms ``translate`` [dx, dy, dz], ``rotate`` {degrees, axis, about},
``scale``, ``offset``; the same booleans. ``sigma`` is then a scalar or a 3 × 3
matrix.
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
from .. import geometry as geo
from ..problem import NavigationProblem

__all__ = ["Scene", "load_scene", "parse_scene", "shape_from_spec", "MAX_SCENE_BYTES", "MAX_DEPTH"]

#: largest scene file read (bytes); a scene is a description, not data
MAX_SCENE_BYTES = 1 << 20
#: deepest nesting of boolean shapes
MAX_DEPTH = 32

def _mesh_file(file, _base=None, _allow_outside=False):
    """A scene's mesh file: relative to the scene's folder, and inside it unless the
    caller allows more (a scene handed to a service must not read the machine's files)."""
    path = Path(file)
    if not path.is_absolute() and _base is not None:
        path = Path(_base) / path
    if not _allow_outside:
        root = Path(_base if _base is not None else ".").resolve()
        real = path.resolve()
        if real != root and root not in real.parents:
            raise SceneError(f"mesh file {str(file)!r} is outside the scene's folder "
                             f"{str(root)!r}; scene paths resolve inside it unless the caller "
                             "allows more (load_scene(..., allow_outside=True), CLI "
                             "--allow-outside)")
    return geo.mesh_from_file(path)


_SHAPES = {
    "box3": (geo.box3, ("lower", "upper")),
    "ball": (geo.ball, ("center", "radius")),
    "cylinder": (geo.cylinder, ("p0", "p1", "radius", "height", "axis")),
    "capsule": (geo.capsule, ("p0", "p1", "radius")),
    "mesh": (_mesh_file, ("file",)),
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
         "max_elements": (int,), "mesher": (str,)}


@dataclass(frozen=True)
class Scene:
    """A parsed scene: the problem and the mesh settings."""

    problem: NavigationProblem
    h: float | None = None
    order: int = 1
    goal_h: float | None = None
    max_elements: int | None = None
    mesher: str | None = None


class _Ctx:
    def __init__(self, text, source, base=None, allow_outside=False):
        self.lines = text.splitlines()
        self.source = source
        self.base = base  # folder that relative mesh files are read from
        self.allow_outside = allow_outside  # mesh files outside that folder too

    def line_of(self, where):
        """Line number of the key ``where`` (dotted, with ``[i]`` list indices): its
        table's header (the longest ``[a.b]`` prefix of it), then the first line below
        that header, and before the next one, that names the remaining keys."""
        keys = [k for k in re.split(r"\.|\[\d+\]", where) if k]
        start, used = 0, 0
        for i, ln in enumerate(self.lines):
            st = ln.strip()
            if st.startswith("[") and "]" in st:
                head = [k.strip().strip('"') for k in st.strip("[]").split("]")[0].split(".")]
                if keys[:len(head)] == head and len(head) > used:
                    start, used = i, len(head)
        rest = keys[used:]
        if not rest:
            return start + 1 if used else None
        end = next((i for i in range(start + 1, len(self.lines))
                    if self.lines[i].strip().startswith("[") and used), len(self.lines))
        for key in (rest[-1], rest[0]):
            pat = re.compile(rf"(^|[\s{{,]){re.escape(key)}\s*=")
            for i in range(start, end):
                if pat.search(self.lines[i]):
                    return i + 1
        return start + 1 if used else None

    def error(self, where, msg):
        line = self.line_of(where)
        loc = f"{self.source}, line {line}" if line else self.source
        return SceneError(f"{loc}: {where}: {msg}")


def _no_bools(value, where, ctx):
    """TOML booleans are not numbers: reject them anywhere inside a shape's arguments."""
    if isinstance(value, bool):
        raise ctx.error(where, f"{value!r} is a boolean; expected a number")
    if isinstance(value, (list, tuple)):
        for v in value:
            _no_bools(v, where, ctx)
    if isinstance(value, dict):
        for k, v in value.items():
            _no_bools(v, f"{where}.{k}", ctx)


def shape_from_spec(spec, where="shape", ctx=None, depth=0):
    """Build a :class:`~femnav.geometry.Shape` from a scene table."""
    ctx = ctx or _Ctx("", "<scene>")
    if depth > MAX_DEPTH:
        raise ctx.error(where, f"shapes nest more than {MAX_DEPTH} deep")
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
            shapes = [shape_from_spec(s, f"{w}[{i}]", ctx, depth + 1)
                      for i, s in enumerate(parts)]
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
            _no_bools(args, w, ctx)
            out = (fn(**args, _base=ctx.base, _allow_outside=ctx.allow_outside)
                   if kind == "mesh" else fn(**args))
    except SceneError:
        raise
    except FemnavError as exc:
        raise ctx.error(w, str(exc)) from None
    except TypeError as exc:
        raise ctx.error(w, f"bad arguments: {exc}") from None
    for t in _TRANSFORMS:
        if t not in spec:
            continue
        v, wt = spec[t], f"{where}.{t}"
        _no_bools(v, wt, ctx)
        try:
            if t == "rotate" and isinstance(v, dict):
                out = out.rotate(**v)
            else:
                out = getattr(out, t)(v)
        except FemnavError as exc:
            raise ctx.error(wt, str(exc)) from None
        except (TypeError, ValueError) as exc:
            raise ctx.error(wt, f"bad value {v!r}: {exc}") from None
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


def parse_scene(text: str, source: str = "<scene>", base: str | Path | None = None, *,
                allow_outside: bool = False) -> Scene:
    """Parse scene TOML ``text``; raise :class:`SceneError` naming key and line.

    ``base``: the folder relative ``mesh = { file = ... }`` paths are read from
    (default: the current folder; :func:`load_scene` passes the scene's own).
    ``allow_outside``: also read mesh files outside that folder (absolute paths, ``..``);
    by default such a path is a :class:`SceneError`."""
    ctx = _Ctx(text, source, base, allow_outside)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{source}: malformed TOML: {exc}") from None
    except RecursionError:
        raise SceneError(f"{source}: tables or arrays nest too deep (shapes nest at most "
                         f"{MAX_DEPTH} deep)") from None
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
    mesher = mesh.get("mesher")
    if mesher is not None:
        from ..mesh import MESHERS_2D, MESHERS_3D

        known = MESHERS_3D if getattr(world, "dim", 2) == 3 else MESHERS_2D
        if mesher not in known:
            raise ctx.error("mesh.mesher", f"{mesher!r} is not a {getattr(world, 'dim', 2)}D "
                            f"mesher; accepted: {', '.join(known)}")
    return Scene(problem, mesh.get("h"), mesh.get("order", 1), mesh.get("goal_h"),
                 mesh.get("max_elements"), mesher)


def load_scene(path: str | Path, *, allow_outside: bool = False) -> Scene:
    """Read a scene file; see the module docstring for the format and the limits.

    Mesh files resolve inside the scene's folder; ``allow_outside=True`` lets a scene
    read any file the process can (absolute paths, ``..``)."""
    if not isinstance(path, (str, Path)):
        raise SceneError(f"scene path {path!r} must be a file name (str or Path)")
    path = Path(path)
    if not path.is_file():
        what = "does not exist" if not path.exists() else "is not a regular file"
        raise SceneError(f"scene file {str(path)!r} {what}")
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_SCENE_BYTES + 1)
    except OSError as exc:
        raise SceneError(f"cannot read scene file {str(path)!r}: {exc.strerror or exc}") from None
    if len(raw) > MAX_SCENE_BYTES:
        raise SceneError(f"scene file {str(path)!r} is larger than {MAX_SCENE_BYTES} bytes; "
                         "a scene describes a world (use mesh_from_file for large geometry)")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SceneError(f"scene file {str(path)!r} is not UTF-8 text: {exc}") from None
    return parse_scene(text, str(path), path.parent, allow_outside=allow_outside)
