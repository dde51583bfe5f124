"""The stored form of a finite-horizon field (:class:`~femnav.fem.TimeField`).

A horizon field is stored as its first level's mesh field (:func:`~._store_mesh.mesh_meta`:
the mesh, parts, Σ, λ, R, G, the per-vertex blend) plus ``levels (L, n)`` and
``times (L,)``, the constant terminal cost, the scheme and Δt. Moving parts (their
shapes and paths) and callable costs are Python objects and are not stored: a
loaded field answers ``value``, ``gradient``, ``control`` at any (x, t) and raises,
naming what is missing, where a rollout would need them.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..errors import FemnavError
from ..fem import TimeField
from ._store_mesh import load_mesh_field, mesh_meta
from ._stored import FileKeys, NotStored, file_array

__all__ = ["horizon_meta", "load_horizon_field"]


def horizon_meta(fld: TimeField) -> tuple[dict, dict]:
    """``(meta, arrays)`` of a horizon field (see the module notes)."""
    meta, arrays = mesh_meta(fld.base_field)
    pr = fld.problem
    missing = list(meta["missing"])
    phiT = getattr(pr, "terminal_cost", None)
    if callable(phiT) or phiT is None:
        missing.append("terminal_cost")
        phiT = None
    moving = sorted(getattr(pr, "moving", {}) or {})
    if moving:
        missing.append("moving parts " + ", ".join(moving))
    meta.update(kind="horizon", horizon=float(fld.horizon), terminal_cost=phiT,
                moving=moving, scheme=str(fld.info.get("scheme", "")),
                dt=float(fld.info.get("dt", np.nan)), missing=sorted(set(missing)))
    arrays["levels"] = np.asarray(fld.levels, float)
    arrays["times"] = np.asarray(fld.times, float)
    if moving:
        arrays["rings"] = np.array([fld.moving_ring(k) for k in range(len(fld.times))])
    return meta, arrays


def load_horizon_field(meta: FileKeys, arrays: FileKeys) -> TimeField:
    """The :class:`~femnav.fem.TimeField` of a file written from one, checked: ``times``
    strictly increasing from 0, ``levels`` finite of shape ``(len(times), n_dofs)``."""
    src = arrays.source
    base = load_mesh_field(meta, arrays)
    times = file_array(arrays, "times", "f", finite_values=True).astype(float)
    if times.ndim != 1 or len(times) < 2 or times[0] != 0 or np.any(np.diff(times) <= 0):
        raise FemnavError(f"{src!r}: key 'times' must increase strictly from 0 "
                          f"(got {len(times)} values)")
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
