"""The stored form of a finite-horizon field (:class:`~femnav.fem.TimeField`, :class:`~femnav.grid.GridTimeField`).

A grid horizon field (kind ``grid_horizon``) is stored as its level 0 grid field
(:func:`~._store_grid.grid_meta`: the static world's parts sampled at the nodes)
plus V and the ghost signs at every node and level (``full``, ``signs``), the free
nodes' levels and the nodes moving parts cover at each level (``rings``).

A horizon field is stored as its first level's mesh field (:func:`~._store_mesh.mesh_meta`:
the mesh, parts, Σ, λ, R, G, the per-vertex blend) plus ``levels (L, n)`` and
``times (L,)``, the constant terminal cost, the scheme and Δt. Moving parts (their
shapes and paths) and callable costs are Python objects and are not stored: a
loaded field answers ``value``, ``gradient``, ``control`` at any (x, t) and raises,
naming what is missing, where a rollout would need them.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from ..errors import FemnavError
from ..fem import TimeField
from ..grid import GridTimeField
from ..problem import timed_parts
from ._store_grid import grid_meta, load_grid_field
from ._store_mesh import load_mesh_field, mesh_meta
from ._stored import FileKeys, NotStored, file_array

__all__ = ["horizon_meta", "load_horizon_field", "TIME_FIELDS"]

#: the finite-horizon fields this module stores
TIME_FIELDS = (TimeField, GridTimeField)


def horizon_meta(fld: TimeField | GridTimeField) -> tuple[dict, dict]:
    """``(meta, arrays)`` of a horizon field (see the module notes)."""
    if isinstance(fld, GridTimeField):
        return _grid_horizon_meta(fld)
    meta, arrays = mesh_meta(fld.base_field)
    moving = _horizon_meta(meta, fld, sorted(getattr(fld.problem, "moving", {}) or {}), "horizon")
    arrays["levels"] = np.asarray(fld.levels, float)
    arrays["times"] = np.asarray(fld.times, float)
    if moving:
        arrays["rings"] = np.array([fld.moving_ring(k) for k in range(len(fld.times))])
    return meta, arrays


def _horizon_meta(meta: dict, fld: Any, moving: list[str], kind: str) -> list[str]:
    """Add a time field's keys to ``meta`` (kind, horizon, terminal cost, moving parts,
    scheme, dt) and what a file cannot store (a callable φ_T, the moving parts) to its
    ``missing``; returns ``moving``."""
    missing = list(meta["missing"])
    phiT = getattr(fld.problem, "terminal_cost", None)
    if callable(phiT) or phiT is None:
        missing.append("terminal_cost")
        phiT = None
    if moving:
        missing.append("moving parts " + ", ".join(moving))
    meta.update(kind=kind, horizon=float(fld.horizon), terminal_cost=phiT, moving=moving,
                scheme=str(fld.info.get("scheme", "")), dt=float(fld.info.get("dt", np.nan)),
                missing=sorted(set(missing)))
    return moving


def _times(arrays: FileKeys) -> np.ndarray:
    times = file_array(arrays, "times", "f", finite_values=True).astype(float)
    if times.ndim != 1 or len(times) < 2 or times[0] != 0 or np.any(np.diff(times) <= 0):
        raise FemnavError(f"{arrays.source!r}: key 'times' must increase strictly from 0 "
                          f"(got {len(times)} values)")
    return times


def _grid_horizon_meta(fld: GridTimeField) -> tuple[dict, dict]:
    """A grid horizon field: level 0 as a grid field (:func:`grid_meta`, its static world),
    V and the ghost signs at every node and level, the covered nodes of every level."""
    meta, arrays = grid_meta(fld.level(0))
    pr = fld.problem
    _horizon_meta(meta, fld, sorted(set(getattr(pr, "moving", {}) or {}) | set(timed_parts(pr.world))),
                  "grid_horizon")
    L = len(fld.times)
    full = np.empty((L, fld.free.size))
    signs = np.ones((L, fld.free.size), np.int8)
    for k in range(L):
        V, sign = fld.full_values(k)
        full[k] = V
        if sign is not None:
            signs[k] = sign
    arrays.update(levels=np.asarray(fld.levels, float), times=np.asarray(fld.times, float),
                  full=full, signs=signs,
                  rings=np.array([fld.covered(k) for k in range(L)]))
    return meta, arrays


def load_grid_horizon_field(meta: FileKeys, arrays: FileKeys) -> GridTimeField:
    """The :class:`~femnav.grid.GridTimeField` of a file written from one, checked like
    :func:`load_horizon_field` (``full``, ``signs``, ``rings`` of shape ``(L, nodes)``)."""
    src = arrays.source
    base = load_grid_field(meta, arrays)
    times = _times(arrays)
    L, total = len(times), base.V.size
    full = file_array(arrays, "full", "f", shape=(L, total)).astype(float)
    signs = file_array(arrays, "signs", "i", shape=(L, total)).astype(np.int8)
    rings = file_array(arrays, "rings", "b", shape=(L, total))
    nf = int(np.asarray(base.free).sum())
    levels = file_array(arrays, "levels", "f", shape=(L, nf), finite_values=True).astype(float)
    horizon = float(meta["horizon"])
    if not np.isclose(horizon, times[-1]):
        raise FemnavError(f"{src!r}: horizon {horizon} is not the last time {times[-1]}")
    phiT = meta["terminal_cost"]
    problem = replace(base.problem, horizon=horizon,
                      terminal_cost=NotStored("terminal cost φ_T(x)", src) if phiT is None
                      else float(phiT))
    info = dict(base.info, scheme=meta["scheme"], dt=float(meta["dt"]), steps=L - 1,
                unknowns=nf, not_stored=list(meta["moving"]))
    return GridTimeField(problem=problem, static=base.problem, origin=base.origin, h=base.h,
                         free=np.asarray(base.free, bool),
                         phi_node=np.full(total, np.nan), times=times, levels=levels,
                         info=info, full=full, signs=signs, base=base, rings=rings)


def load_horizon_field(meta: FileKeys, arrays: FileKeys) -> TimeField | GridTimeField:
    """The :class:`~femnav.fem.TimeField` (or :class:`~femnav.grid.GridTimeField`, kind
    ``grid_horizon``) of a file written from one, checked: ``times`` strictly increasing
    from 0, ``levels`` finite of shape ``(len(times), n_dofs)``."""
    if meta.get("kind") == "grid_horizon":
        return load_grid_horizon_field(meta, arrays)
    src = arrays.source
    base = load_mesh_field(meta, arrays)
    times = _times(arrays)
    levels = file_array(arrays, "levels", "f", shape=(len(times), base.V.size),
                        finite_values=True).astype(float)
    horizon = float(meta["horizon"])
    if not np.isclose(horizon, times[-1]):
        raise FemnavError(f"{src!r}: horizon {horizon} is not the last time {times[-1]}")
    rings = arrays.get("rings")
    if rings is not None:
        rings = file_array(arrays, "rings", "b", shape=levels.shape)
    phiT = meta["terminal_cost"]
    problem = replace(base.problem, horizon=horizon,
                      terminal_cost=NotStored("terminal cost φ_T(x)", src) if phiT is None
                      else float(phiT))
    info = dict(base.info, scheme=meta["scheme"], dt=float(meta["dt"]),
                steps=len(times) - 1, unknowns=base.V.size)
    return TimeField(problem=problem, wmesh=base.wmesh, basis=base.basis, times=times,
                     levels=levels, info=info, base=base, rings=rings)
