"""Grid fields in a field file: the stored form of a :class:`~femnav.grid.GridFieldND` and its loader.

A grid field evaluates from its nodes: origin and spacing, V, the free mask,
the ghost signs, the wall layer ``(d, part, φ)`` per node, and the problem's
plain parameters. Those are stored as they are, so the loaded field's
multilinear values are the original's bit for bit.

The :class:`~femnav.geometry.ImplicitWorld`'s parts are Python callables and
cannot be stored. The file holds each part's function sampled at the grid
nodes (float32, one array per part); the loaded field's world is a
:class:`StoredImplicitWorld` whose part functions are the multilinear
interpolants of those samples (:class:`NodeFunction`): equal to the user's
at the nodes (in float32), off by O(h² κ) between them (within 0.02 of the
surface, measured: a disc of radius 0.4 and one of 0.2 at h = 0.1, 0.003 and
0.007; 4D balls of radius 0.35 and ~0.25 at h = 0.2, 0.03 and 0.05). That is
enough for ``descend`` and ``simulate`` (:class:`~femnav.grid.GridDomain` calls
the world's functions at every step; the rollouts agree with the original's
statistically, not path by path). Only in the cells a part given by a signed
distance cuts does the field itself call the part's distance at the query
point (the wall layer, :mod:`femnav.grid._layer`): there the loaded field
answers with the interpolated distance, not the user's function, and its V
differs (90th percentile of |ΔV| in those cells 0.06 on the 2D grid, 0.7 on
the coarse 4D one; up to 3–4 right at a costly surface, where V is steep).
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from .._version import __version__
from ..errors import FemnavError
from ..geometry import ImplicitWorld
from ..grid import GridFieldND
from ._stored import (FORMAT, FileKeys, file_array, frame_meta, missing_callables, plain_costs,
                      stored_frame, stored_problem)

__all__ = ["NodeFunction", "StoredImplicitWorld", "grid_meta", "load_grid_field"]


class NodeFunction:
    """The multilinear interpolant of a part's function sampled at the grid nodes.

    At a node (within 10⁻⁹ cells) it is the node's sample exactly; outside the box
    (non-periodic axes) it continues the nearest face's values (the box is the
    wall there); periodic axes wrap.

    Parameters
    ----------
    origin, h : (n,) float
        Node ``i`` is ``origin + h·i``.
    values : (n_0, …, n_{n−1}) float32
        The function at the nodes.
    periodic : (n,) bool
    predicate : bool
        The part was a predicate: its samples are −1 inside, +1 outside, and the
        interpolant answers True where it is negative.
    """

    def __init__(self, origin: np.ndarray, h: np.ndarray, values: np.ndarray, periodic,
                 predicate: bool = False):
        self.origin, self.h = np.asarray(origin, float), np.asarray(h, float)
        self.values = values
        self.periodic = tuple(bool(p) for p in periodic)
        self.predicate = bool(predicate)
        # periodic axes: the first slice again after the last (the cell across the seam)
        self._padded = np.pad(values, [(0, 1) if p else (0, 0) for p in self.periodic],
                              mode="wrap") if any(self.periodic) else values

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """The interpolant at ``X : (N, n)`` → ``(N,)`` float (bool for a predicate)."""
        from scipy.ndimage import map_coordinates

        s = (np.asarray(X, float) - self.origin) / self.h
        r = np.rint(s)
        s = np.where(np.abs(s - r) <= 1e-9, r, s)  # a node's own value at ``origin + h·i``
        for k, per in enumerate(self.periodic):
            if per:
                s[:, k] = np.mod(s[:, k], self.values.shape[k])
        out = map_coordinates(self._padded, s.T, output=np.float64, order=1, mode="nearest",
                              prefilter=False)
        return out < 0 if self.predicate else out

    def __repr__(self):
        kind = "predicate" if self.predicate else "function"
        return f"<{kind} interpolated from {self.values.shape} nodes>"


@dataclass(frozen=True, eq=False)
class StoredImplicitWorld(ImplicitWorld):
    """The :class:`~femnav.geometry.ImplicitWorld` of a loaded grid field: the box,
    periodic axes and part names of the original, each part's function a
    :class:`NodeFunction` (see the module notes).

    Attributes
    ----------
    source : str
        The file it was read from.
    """

    source: str = ""


def _jsonable(obj):
    """A JSON value for what ``info`` may hold beside plain ones (numpy numbers and
    arrays; anything else as its repr)."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return repr(obj)


def _info(info: dict) -> dict:
    """``info`` as JSON values (keys that are no str: the whole dict as its repr)."""
    try:
        return json.loads(json.dumps(info, default=_jsonable))
    except (TypeError, ValueError):
        return {"repr": repr(info)}


def grid_meta(fld: GridFieldND, chunk: int = 1 << 18) -> tuple[dict, dict]:
    """The stored description of a grid field.

    Parameters
    ----------
    fld : GridFieldND
    chunk : int
        Nodes sampled at a time (the part functions).

    Returns
    -------
    meta : dict
        JSON-able: ``kind = "grid"``, dim, λ, α, part names and classes, the
        obstacles', goals' and predicates' names, lower bounds, periodic axes,
        constant costs, the callables not stored, the field's ``info``.
    arrays : dict of str to numpy.ndarray
        ``V``, ``free``, ``sign`` (when set) and ``part_k`` (float32) of the grid's
        shape ``(n_0, …, n_{n−1})``; ``origin (n,)``, ``h (n,)``, ``bounds (n, 2)``;
        ``layer_d (N,) float32``, ``layer_part (N,) int8``, ``layer_phi (N,)`` (when
        set); ``sigma (n, n)``, ``R (m, m)``, ``G (n, m)`` (when constant).
    """
    problem, world = fld.problem, fld.problem.world
    names = list(world.part_names)
    costs, missing = plain_costs(problem, names)
    missing += missing_callables(problem, fld.G)
    arrays = {"V": np.asarray(fld.V, float), "free": np.asarray(fld.free, bool),
              "origin": np.asarray(fld.origin, float), "h": np.asarray(fld.h, float),
              "bounds": np.asarray(world.bounds, float),
              "sigma": np.asarray(problem.sigma, float), "R": np.asarray(fld.control_cost, float)}
    if fld.G is not None and not callable(fld.G):
        arrays["G"] = np.asarray(fld.G, float)
    if fld.sign is not None:
        arrays["sign"] = np.asarray(fld.sign, np.int8)
    if fld.layer is not None:
        d, part, phi = fld.layer
        arrays.update(layer_d=np.asarray(d), layer_part=np.asarray(part),
                      layer_phi=np.asarray(phi))
    parts = [*world.obstacles, *world.goals]
    shape, total = fld.V.shape, fld.V.size
    samples = {n: np.empty(total, np.float32) for n in parts}
    predicates = set()
    for s0 in range(0, total, chunk):
        idx = np.arange(s0, min(total, s0 + chunk))
        X = fld.origin + np.array(np.unravel_index(idx, shape)).T * fld.h
        for name in parts:
            d = world.distance(name, X)
            if d is None:
                predicates.add(name)
                d = world.evaluate(name, X)  # −1 inside, +1 outside
            samples[name][idx] = d
    for k, name in enumerate(parts):
        arrays[f"part_{k}"] = samples[name].reshape(shape)
    meta = {"format": FORMAT, "femnav": __version__, "kind": "grid", "dim": fld.dim,
            "lam": float(problem.lam), "alpha": float(getattr(problem, "alpha", 0.0) or 0.0),
            "names": names, "classes": {n: world.part_class(n) for n in names},
            "obstacles": list(world.obstacles), "goals": list(world.goals),
            "predicates": sorted(predicates),
            "lower_bounds": list(getattr(world, "lower_bounds", ())),
            "periodic": [bool(p) for p in world.periodic], "costs": costs,
            "missing": sorted(set(missing)),
            "degenerate": bool(getattr(problem, "degenerate", False)),
            "info": _info(fld.info)}
    frame = frame_meta(world)
    if frame is not None:
        meta["frame"] = frame
    return meta, arrays


def load_grid_field(meta: FileKeys, arrays: FileKeys) -> GridFieldND:
    """The :class:`~femnav.grid.GridFieldND` of a file written from one, checked like a
    solved field: V finite at the free nodes, every array of the grid's shape, the
    box consistent with the nodes, λ, Σ, R, G as a problem checks them.

    Parameters
    ----------
    meta, arrays : FileKeys
        As :func:`grid_meta` wrote them.

    Returns
    -------
    GridFieldND
        On a :class:`StoredImplicitWorld` and a :class:`~femnav.io.StoredProblem`.

    Raises
    ------
    FemnavError
        Naming the missing or inconsistent key and the file.
    """
    src = arrays.source

    def bad(key, msg):
        return FemnavError(f"{src!r}: key {key!r}: {msg}; the file was edited or damaged")

    V = file_array(arrays, "V")
    n = V.ndim
    if n < 1 or meta["dim"] != n:
        raise bad("V", f"a {n}-D grid for dim={meta['dim']!r}")
    free = file_array(arrays, "free", "b", V.shape)
    if not np.all(np.isfinite(V[free])):
        raise bad("V", "NaN or inf at free nodes")
    origin = file_array(arrays, "origin", shape=(n,), finite_values=True).astype(float)
    h = file_array(arrays, "h", shape=(n,), finite_values=True).astype(float)
    if np.any(h <= 0):
        raise bad("h", f"{h.tolist()} must be > 0")
    bounds = file_array(arrays, "bounds", shape=(n, 2), finite_values=True)
    periodic = meta["periodic"]
    if not (isinstance(periodic, list) and len(periodic) == n
            and all(isinstance(p, bool) for p in periodic)):
        raise bad("periodic", f"{periodic!r} is not {n} booleans")
    cells = np.array(V.shape) - np.where(periodic, 0, 1)
    if not (np.allclose(bounds[:, 0], origin, rtol=0, atol=1e-9 * np.abs(bounds).max())
            and np.allclose(bounds[:, 1], origin + h * cells, rtol=1e-9)):
        raise bad("bounds", f"{bounds.tolist()} is not the box of the nodes")
    sign = None
    if "sign" in arrays:
        sign = file_array(arrays, "sign", "i", V.shape).astype(np.int8)
    obstacles, goals = list(meta["obstacles"]), list(meta["goals"])
    parts = obstacles + goals
    predicates = set(meta["predicates"])
    funcs = {name: NodeFunction(origin, h, file_array(arrays, f"part_{k}", "f", V.shape,
                                                      finite_values=True),
                                periodic, name in predicates)
             for k, name in enumerate(parts)}
    try:
        world = StoredImplicitWorld(bounds=bounds, periodic=tuple(periodic),
                                    obstacles={k: funcs[k] for k in obstacles},
                                    goals={k: funcs[k] for k in goals},
                                    lower_bounds=tuple(meta["lower_bounds"]),
                                    frame=stored_frame(meta), source=src)
    except FemnavError as exc:
        raise bad("obstacles", f"the stored parts make no world ({exc})") from None
    names = list(world.part_names)
    if meta["names"] != names or meta["classes"] != {p: world.part_class(p) for p in names}:
        raise bad("names", f"{meta['names']!r} with classes {meta['classes']!r} are not "
                  f"the parts {names!r} of the stored obstacles and goals")
    layer = None
    if "layer_d" in arrays or "layer_part" in arrays or "layer_phi" in arrays:
        d = file_array(arrays, "layer_d", "f", (V.size,))
        part = file_array(arrays, "layer_part", "i", (V.size,))
        phi = file_array(arrays, "layer_phi", "f", (V.size,))
        if part.size and (part.min() < -1 or part.max() >= len(names)):
            raise bad("layer_part", f"part indices outside [-1, {len(names)})")
        layer = (d.astype(np.float32), part.astype(np.int8), phi.astype(float))
    problem = stored_problem(world, meta, arrays)
    if problem.G is None and problem.R.shape != (n, n):
        raise bad("R", f"shape {problem.R.shape} without G, expected ({n}, {n})")
    info = meta["info"]
    if not isinstance(info, dict):
        raise bad("info", f"{type(info).__name__}, expected a mapping")
    info = {**info, "loaded_from": src, "femnav_version": meta["femnav"]}
    return GridFieldND(problem=problem, origin=origin, h=h, V=V.astype(float), free=free,
                       info=info, sign=sign, layer=layer)
