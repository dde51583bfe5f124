"""The package's architecture, checked from its source: layers, no cycles, private modules.

femnav's subpackages follow the data flow (docs/explanation/package_layout.md)::

    errors, _validate, _simplex, _compat, _version, _progress
      < geometry < mesh < problem < linalg < field < paths
      < {fem, grid} < cspace < facade < baselines < io < studies < ros < cli

``field`` holds the Field protocol only, ``paths`` knows only the protocols, and
each discretisation (``fem``, ``grid``, ``cspace``) is a vertical slice above them.
A module imports only from its own subpackage or from a layer below it. The
few convenience methods that call upward import lazily, inside the method, and
are listed in :data:`UPWARD` (at most :data:`MAX_UPWARD`). No module imports
another subpackage's private module by a private name, no module reads a
private attribute (``obj._name``) of an object whose class another subpackage
defines, no module is over :data:`MAX_LINES` lines without saying why in its
docstring, and the module graph has no cycle.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "femnav"

LAYERS = {
    "errors": 0, "_compat": 0, "_version": 0, "_progress": 0, "_validate": 0.5, "_simplex": 0.5,
    "geometry": 1, "mesh": 2, "problem": 3, "linalg": 4, "field": 5, "paths": 6,
    "fem": 7, "grid": 7, "cspace": 7.5, "facade": 8, "baselines": 8.5, "io": 9, "studies": 9.5,
    "ros": 9.7, "cli": 10, "__main__": 10.5, "__init__": 11,
}

#: (module, function) pairs allowed to import from a higher layer, lazily: the
#: convenience methods a user expects on a field or a result.
UPWARD = {
    # every field's save() writes through the file layer (FieldMethods, the one place)
    ("femnav.field._protocol", "save"),
    # CompareResult.figure() draws with the plotting module of io
    ("femnav.baselines._comparison", "figure"),
}
MAX_UPWARD = 4
MAX_LINES = 450


def _modules():
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        name = ".".join(rel.parts)
        if name.endswith(".__init__"):
            name = name[: -len(".__init__")]
        out[name] = path
    return out


MODULES = _modules()


def _top(module: str) -> str:
    """Subpackage (or bottom module) of a dotted femnav module name."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _resolve(module: str, path: Path, node: ast.ImportFrom) -> list[str]:
    """Absolute femnav module names an ``ImportFrom`` node refers to."""
    if node.level == 0:
        base = node.module or ""
        if not base.startswith("femnav"):
            return []
    else:
        pkg = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
        pkg = pkg[: len(pkg) - (node.level - 1)]
        base = ".".join(pkg + ([node.module] if node.module else []))
    targets = []
    for alias in node.names:
        sub = f"{base}.{alias.name}"
        targets.append(sub if sub in MODULES else base)
    return targets


def _imports():
    """``(module, target, function or None, imported names)`` for every femnav import."""
    rows = []
    for module, path in MODULES.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))

        def visit(node, func, in_type_checking):
            for child in ast.iter_child_nodes(node):
                f = child.name if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)) else func
                tc = in_type_checking or (isinstance(child, ast.If)
                                          and "TYPE_CHECKING" in ast.unparse(child.test))
                if isinstance(child, ast.ImportFrom) and not tc:
                    for target in set(_resolve(module, path, child)):
                        rows.append((module, target, func, [a.name for a in child.names]))
                elif isinstance(child, ast.Import) and not tc:
                    for a in child.names:
                        if a.name.startswith("femnav"):
                            rows.append((module, a.name, func, []))
                visit(child, f, tc)

        visit(tree, None, False)
    return rows


IMPORTS = _imports()


def test_every_module_has_a_layer():
    assert {_top(m) for m in MODULES} <= set(LAYERS), {_top(m) for m in MODULES} - set(LAYERS)


def test_imports_go_down_the_layers():
    bad = []
    for module, target, func, _ in IMPORTS:
        src, dst = _top(module), _top(target)
        if src == dst or module == "femnav" or LAYERS[dst] < LAYERS[src]:
            continue
        if func is not None and (module, func) in UPWARD:
            continue
        bad.append(f"{module} ({'in ' + func if func else 'top level'}) imports {target}")
    assert not bad, "imports against the layer order:\n" + "\n".join(bad)


def test_no_private_names_across_subpackages():
    bad = [f"{module} imports {', '.join(n for n in names if n.startswith('_'))} from {target}"
           for module, target, _, names in IMPORTS
           if _top(module) != _top(target) and LAYERS[_top(target)] > 0
           and any(n.startswith("_") for n in names)]
    assert not bad, "\n".join(bad)


def test_no_import_cycles():
    graph = {m: set() for m in MODULES}
    for module, target, func, _ in IMPORTS:
        if (module, func) in UPWARD or module == "femnav" or target == "femnav":
            continue
        if target in graph and target != module:
            graph[module].add(target)
    # a package's __init__ importing its own private modules is the re-export, not a cycle edge
    # back: drop edges from a private module to its own package's __init__
    for m in graph:
        pkg = m.rsplit(".", 1)[0]
        graph[m].discard(pkg) if pkg != "femnav" and m != pkg else None
    state, stack, cycles = {}, [], []

    def dfs(u):
        state[u] = 1
        stack.append(u)
        for v in graph[u]:
            if state.get(v) == 1:
                cycles.append(stack[stack.index(v):] + [v])
            elif v not in state:
                dfs(v)
        stack.pop()
        state[u] = 2

    for m in graph:
        if m not in state:
            dfs(m)
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


@pytest.mark.parametrize("module", sorted(m for m in MODULES if m.count(".") == 2
                                           and not m.endswith("__main__")))
def test_private_modules_declare_all(module):
    tree = ast.parse(MODULES[module].read_text(encoding="utf-8"))
    assert MODULES[module].name.startswith("_"), f"{module}: modules in a subpackage are private"
    names = [t.id for n in tree.body if isinstance(n, ast.Assign) for t in n.targets
             if isinstance(t, ast.Name)]
    assert "__all__" in names, f"{module} has no explicit __all__"


def test_no_module_named_after_an_exported_function():
    import femnav

    for name in femnav.__all__:
        assert f"femnav.{name}" not in MODULES, f"femnav.{name} is both a module and a name"


def test_subpackages_reexport_their_all():
    import importlib

    for pkg in sorted({m.split(".")[1] for m in MODULES if m.count(".") == 2}):
        mod = importlib.import_module(f"femnav.{pkg}")
        assert hasattr(mod, "__all__"), pkg
        for name in mod.__all__:
            assert hasattr(mod, name), f"femnav.{pkg}.__all__ names {name!r}, not defined"


def test_top_level_names_all_resolve():
    import femnav

    for name in femnav.__all__:
        assert getattr(femnav, name) is not None


def test_upward_calls_are_few():
    assert len(UPWARD) <= MAX_UPWARD


def _private_attributes_by_package():
    """Private attribute names (``_x``, not dunder) each subpackage defines on its classes:
    methods, properties, class attributes and ``self._x = ...`` assignments."""
    out = {}
    for module, path in MODULES.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        top = _top(module)
        for node in ast.walk(tree):
            if isinstance(node, ast.ClassDef):
                for b in node.body:
                    names = []
                    if isinstance(b, (ast.FunctionDef, ast.AsyncFunctionDef)):
                        names = [b.name]
                    elif isinstance(b, ast.Assign):
                        names = [t.id for t in b.targets if isinstance(t, ast.Name)]
                    elif isinstance(b, ast.AnnAssign) and isinstance(b.target, ast.Name):
                        names = [b.target.id]
                    for n in names:
                        if n.startswith("_") and not n.startswith("__"):
                            out.setdefault(n, set()).add(top)
            elif (isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store)
                  and isinstance(node.value, ast.Name) and node.value.id == "self"
                  and node.attr.startswith("_") and not node.attr.startswith("__")):
                out.setdefault(node.attr, set()).add(top)
    return out


PRIVATE = _private_attributes_by_package()


def private_reads(modules=MODULES, private=PRIVATE):
    """``module:line: expr`` for every read of a private attribute defined only by other
    subpackages' classes (``self._x`` and ``cls._x`` are a class's own)."""
    bad = []
    for module, path in modules.items():
        top = _top(module)
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if not (isinstance(node, ast.Attribute) and node.attr.startswith("_")
                    and not node.attr.startswith("__")):
                continue
            if isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"):
                continue
            owners = private.get(node.attr)
            if owners and top not in owners:
                bad.append(f"{module}:{node.lineno}: {ast.unparse(node)} "
                           f"(defined in {', '.join(sorted(owners))})")
    return bad


def test_no_private_attributes_read_across_slices():
    bad = private_reads()
    assert not bad, "private attributes read across slices:\n" + "\n".join(bad)


def test_private_read_check_can_fail(tmp_path):
    """A module of one slice reading a private method of another's class is found."""
    f = tmp_path / "probe.py"
    f.write_text("def peek(field):\n    return field._eval_cells(None, None)\n")
    bad = private_reads({"femnav.paths._probe": f}, PRIVATE)
    assert bad and "_eval_cells" in bad[0], bad


@pytest.mark.parametrize("module", sorted(MODULES))
def test_modules_are_small_or_say_why(module):
    path = MODULES[module]
    text = path.read_text(encoding="utf-8")
    n = text.count("\n")
    if n <= MAX_LINES:
        return
    doc = ast.get_docstring(ast.parse(text)) or ""
    assert "lines" in doc and ("on purpose" in doc or "because" in doc), (
        f"{module} has {n} lines (> {MAX_LINES}) and its docstring does not say why")
