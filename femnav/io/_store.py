"""femnav's own field file (``.npz``): save a solved field, load it back without the World.

A ``.vtu`` written by :func:`save_field` loads back too: beside Ψ, V and ∇V for
ParaView it carries the same description as a UInt8 field-data array
``femnav_meta`` (JSON) and the blend θ as point data; it holds vertex values
only, so a P2 field comes back as P1.

A robot that drives with a field needs V, the mesh it lives on, the part names
of its boundary, and the problem's plain parameters (λ, Σ, R, a constant G, α,
constant costs) — not the CSG recipe of the world or the user's callables.
:func:`save_npz` stores exactly those (arrays only; read back with
``allow_pickle=False``, so a field file cannot run code), and :func:`load_field`
returns a :class:`~femnav.NavigationField` whose ``value``, ``gradient``,
``control``, ``contains``, ``descend`` and ``simulate`` answer as the original
did. What cannot be stored — a drift, a state cost q(x), cost functions, a
state-dependent G — is named by a :class:`~femnav.FemnavWarning` at saving, and a
loaded field raises a :class:`~femnav.FemnavError` naming it when asked for
something that needs it (e.g. rollouts with the missing drift).

Without the world's shapes, a loaded field classifies a point outside the mesh
by the part of the nearest boundary facet (the original used the exact shapes;
the two agree except within about h of a curved boundary or of where two parts
meet).
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .._version import __version__
from ..errors import FemnavError, FemnavWarning, InputError
from ..cspace import CSpaceField, cspace_arrays, cspace_from_arrays, extruded_mesh
from ._files import FIELD_FORMATS, atomic_path, check_output_path, field_to_meshio

if TYPE_CHECKING:
    from ..fem import NavigationField

__all__ = ["save_field", "save_npz", "load_field", "StoredProblem", "StoredWorld", "FORMAT"]

FORMAT = "femnav-field/1"


@dataclass(frozen=True, eq=False)
class StoredWorld:
    """The parts of a stored field's boundary, classified by its mesh (no shapes).

    Attributes
    ----------
    part_names : tuple of str
    classes : dict of str to str
        ``"goal"``, ``"obstacle"`` or ``"wall"`` per part.
    scale : float
        Diagonal of the mesh's bounding box.
    dim : int
    locator : PointLocator
        Of the mesh (free space).
    facet_points : (k, d, d) float
        Vertices of every boundary facet ...
    facet_part : (k,) int
        ... and the index of its part.
    """

    part_names: tuple
    classes: dict
    scale: float
    dim: int
    locator: object = None
    facet_points: np.ndarray = None
    facet_part: np.ndarray = None

    def part_class(self, name: str) -> str:
        return self.classes[name]

    @property
    def goals(self) -> tuple:
        """The names of the goal parts."""
        return tuple(n for n in self.part_names if self.classes[n] == "goal")

    @cached_property
    def _facet_tree(self):
        """KD-tree of the facets' sample points and the facet of each point, built once:
        2D the facet midpoints (candidates for the exact segment distance), 3D the
        vertices and centres."""
        from scipy.spatial import cKDTree

        F = self.facet_points
        if self.dim == 2:
            return cKDTree(F.mean(axis=1)), np.arange(len(F))
        pts = np.concatenate([F.reshape(-1, self.dim), F.mean(axis=1)])
        owner = np.concatenate([np.repeat(np.arange(len(F)), self.dim), np.arange(len(F))])
        return cKDTree(pts), owner

    def part_at(self, x) -> np.ndarray:
        """``(N,) int``: −1 in the mesh (free space), else the part of the nearest
        boundary facet (its vertices and centre stand for it in 3D)."""
        from .._simplex import closest_on_segment
        from .._validate import points

        x = points(x, self.dim)[0]
        out = np.full(len(x), -1, dtype=int)
        outside = ~self.locator.contains(x)
        if outside.any():
            F, (tree, owner) = self.facet_points, self._facet_tree
            xo = x[outside]
            if self.dim == 2:
                k = min(8, len(F))
                cand = tree.query(xo, k=k)[1].reshape(len(xo), k)
                c, _ = closest_on_segment(xo[:, None], F[cand, 0], F[cand, 1])
                best = cand[np.arange(len(cand)), np.argmin(
                    np.linalg.norm(c - xo[:, None], axis=-1), axis=1)]
            else:
                best = owner[tree.query(xo)[1]]
            out[outside] = self.facet_part[best]
        return out


class _NotStored:
    """Stands in for a callable that was not saved; calling it says so."""

    def __init__(self, what: str, source: str):
        self.what, self.source = what, source

    def __call__(self, *args, **kwargs):
        raise FemnavError(f"this field was loaded from {self.source!r}; its {self.what} was a "
                          "Python callable and is not stored in the file: rebuild the problem "
                          "and solve (or save) again to use it")

    def __repr__(self):
        return f"<{self.what}: not stored in {self.source}>"


@dataclass(frozen=True, eq=False)
class StoredProblem:
    """The plain parameters of a stored field's problem (what the field's queries use).

    Attributes
    ----------
    world : StoredWorld
    sigma : (d, d) float
    lam : float
    alpha : float
    costs : dict of str to float
        Constant boundary costs by part name.
    R : (m, m) float
    G : None or (d, m) float
    missing : tuple of str
        The features that were callables and were not stored.
    source : str
    """

    world: StoredWorld
    sigma: np.ndarray
    lam: float
    alpha: float
    costs: dict
    R: np.ndarray
    G: object = None
    missing: tuple = ()
    source: str = ""
    degenerate: bool = False
    q: object = field(default=None, init=False)
    drift: object = field(default=None, init=False)

    def __post_init__(self):
        for what in ("q", "drift"):
            if what in self.missing:
                object.__setattr__(self, what, _NotStored(
                    "state cost q(x)" if what == "q" else "drift f(x)", self.source))

    @property
    def dim(self) -> int:
        return self.world.dim

    @property
    def control_cost(self) -> np.ndarray:
        return self.R

    @property
    def singular(self) -> bool:
        ev = np.linalg.eigvalsh(self.sigma)
        return bool(ev[0] <= 1e-12 * ev[-1])

    def cost_of(self, part: str):
        if part not in self.costs:
            _NotStored(f"boundary cost of {part!r}", self.source)()
        return self.costs[part]

    def boundary_cost(self, part: str, x) -> np.ndarray:
        return np.full(len(x), float(self.cost_of(part)))

    dirichlet_cost = boundary_cost

    def state_cost(self, x) -> np.ndarray:
        if self.q is not None:
            return self.q(x)
        return np.full(len(x), self.alpha)

    def drift_at(self, x) -> np.ndarray:
        if self.drift is not None:
            return self.drift(x)
        return np.zeros_like(np.asarray(x, float))


def _plain_costs(problem, names):
    """Constant costs per part, and the names whose cost is not a constant."""
    costs, missing = {}, []
    for name in names:
        try:
            c = problem.cost_of(name)
        except Exception:  # a part the problem does not know (e.g. from a loaded mesh)
            missing.append(f"cost of {name!r}")
            continue
        if isinstance(c, (int, float, np.integer, np.floating)) and not isinstance(c, bool):
            costs[name] = float(c)
        else:
            missing.append(f"cost of {name!r}")
    return costs, missing


def _field_meta(fld):
    """The stored description of a field: ``meta`` (JSON-able) and its arrays."""
    wm, problem = fld.wmesh, fld.problem
    mesh = wm.mesh
    names = list(mesh.boundaries or {})
    costs, missing = _plain_costs(problem, names)
    if getattr(problem, "q", None) is not None:
        missing.append("q")
    if getattr(problem, "drift", None) is not None:
        missing.append("drift")
    G = fld.G
    if callable(G):
        missing.append("G")
        G = None
    arrays = {"p": mesh.p, "t": mesh.t, "V": np.asarray(fld.V, float),
              "sigma": np.asarray(problem.sigma, float),
              "R": np.asarray(fld.control_cost, float)}
    if G is not None:
        arrays["G"] = np.asarray(G, float)
    for k, name in enumerate(names):
        arrays[f"facets_{k}"] = wm.facets[:, mesh.boundaries[name]]
    # how the field blends Ψ_h and V interpolation per vertex depends on the drift and q at
    # the vertices (NavigationField.vertex_blend): store it, so the loaded field answers the same
    # without those callables
    arrays["theta"] = np.asarray(fld.vertex_blend, float)
    if fld.order == 2:
        arrays["p2_doflocs"] = fld.basis.doflocs  # every DOF (a straight mesh: edge midpoints)
        arrays["p2_t"] = fld.basis.mesh.t
    meta = {"format": FORMAT, "femnav": __version__, "order": fld.order, "dim": fld.dim,
            "lam": float(problem.lam), "alpha": float(getattr(problem, "alpha", 0.0) or 0.0),
            "names": names, "classes": {n: wm.part_class.get(n, "obstacle") for n in names},
            "costs": costs, "missing": sorted(set(missing)),
            "degenerate": bool(getattr(problem, "degenerate", False))}
    return meta, arrays


def _cspace_meta(fld):
    """:func:`_field_meta` of a C-space field's extruded field, with the C-space."""
    meta, arrays = _field_meta(fld.nav)
    # every C-space part has a cost (C-obstacles and the C-goal are not mesh boundaries)
    costs, missing = _plain_costs(fld.problem, fld.cspace.part_names)
    meta["costs"] = costs
    meta["missing"] = sorted(set(meta["missing"]) | set(missing))
    cs_meta, cs_arrays = cspace_arrays(fld.cspace)
    cm = fld.mesh
    arrays.update({f"cs_{k}": v for k, v in cs_arrays.items()})
    arrays.update(cs_p2=cm.p2, cs_t2=cm.t2, cs_labels=cm.labels, cs_V=np.asarray(fld.V, float))
    names = list(cm.edges)
    for k, name in enumerate(names):
        arrays[f"cs_edges_{k}"] = cm.edges[name]
    meta.update(kind="cspace", cspace=cs_meta, n_theta=int(cm.n_theta), edge_names=names)
    return meta, arrays


def save_npz(fld, path) -> Path:
    """Write ``fld`` to femnav's own field file ``path`` (``.npz``), atomically.

    Parameters
    ----------
    fld : NavigationField or CSpaceField
        A C-space field stores its C-space too (the polygons its pose tests use:
        see :mod:`femnav.cspace`'s stored form), its 2D mesh, θ layers and node labels.
    path : str or Path
        Ends in ``.npz``.

    Returns
    -------
    Path

    Warns
    -----
    FemnavWarning
        Naming each feature that is a callable and is therefore not stored.
    """
    path = check_output_path(path, (".npz",), "field file")
    if isinstance(fld, CSpaceField):
        meta, arrays = _cspace_meta(fld)
    else:
        meta, arrays = _field_meta(fld)
    if meta["missing"]:
        warnings.warn(f"{path.name}: not stored (Python callables): "
                      f"{', '.join(meta['missing'])}; a loaded field answers value, gradient, "
                      "control and contains, and raises where these are needed",
                      FemnavWarning, stacklevel=3)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, meta=np.array(json.dumps(meta)), **arrays)
    return path


def load_field(path: str | Path) -> NavigationField | CSpaceField:
    """Read a field written by ``field.save("f.npz")`` or ``field.save("f.vtu")``; no
    World or callables needed.

    A ``.vtu`` holds V at the mesh vertices only: a P2 field comes back as the P1
    field of its vertex values (``info["loaded_as"]`` says so); ``.npz`` is exact.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    NavigationField or CSpaceField
        With a :class:`StoredProblem`; ``field.problem.missing`` lists what was not stored.
        A C-space field comes back as a :class:`~femnav.cspace.CSpaceField` on its
        rebuilt C-space (whose pose tests are the original's).

    Raises
    ------
    FemnavError
        A missing, truncated or foreign file, or one of a newer format.
    """
    import skfem

    from ..fem import NavigationField
    from ..mesh import WorldMesh, facet_index, simplex_mesh
    from ..fem import LazyBasis, make_basis

    if not isinstance(path, (str, Path)):
        raise InputError(f"field file {path!r} must be a file name (str or Path)")
    path = Path(path)
    if not path.is_file():
        raise InputError(f"field file {str(path)!r} does not exist or is not a file")
    if path.suffix.lower() == ".vtu":
        arrays, meta = _read_vtu(path)
    else:
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
            meta = json.loads(str(arrays.pop("meta")))
        except Exception as exc:
            raise InputError(f"{str(path)!r} is not a femnav field file ({exc})") from None
    if meta.get("format") != FORMAT:
        raise FemnavError(f"{str(path)!r}: format {meta.get('format')!r}; this femnav "
                          f"({__version__}) reads {FORMAT!r}")
    if meta.get("kind") == "cspace":
        return _load_cspace(path, meta, arrays)
    p, t = arrays["p"], arrays["t"]
    mesh = simplex_mesh(p.T, t.T)
    bounds = {}
    for k, name in enumerate(meta["names"]):
        idx = facet_index(mesh, arrays[f"facets_{k}"].T)
        if np.any(idx < 0):
            raise FemnavError(f"{str(path)!r}: boundary {name!r} does not match the mesh")
        bounds[name] = idx
    mesh = mesh.with_boundaries(bounds)
    wm = WorldMesh(mesh, dict(meta["classes"]), stats={"n_elements": mesh.nelements,
                                                       "n_vertices": mesh.nvertices})
    if meta["order"] == 1:
        basis = make_basis(wm, 1)
    else:
        cls, elem = ((skfem.MeshTri2, skfem.ElementTriP2()) if meta["dim"] == 2
                     else (skfem.MeshTet2, skfem.ElementTetP2()))
        m2 = cls(arrays["p2_doflocs"], arrays["p2_t"]).with_boundaries(bounds)
        basis = LazyBasis(m2, elem, intorder=4)
    V = arrays["V"]
    if V.shape != (basis.N,):
        raise FemnavError(f"{str(path)!r}: {V.size} values for {basis.N} DOFs")
    from ..fem import PointLocator

    lo, hi = p.min(axis=1), p.max(axis=1)
    fpts = [p.T[arrays[f"facets_{k}"].T] for k in range(len(meta["names"]))]
    fpart = np.concatenate([np.full(len(f), k) for k, f in enumerate(fpts)]) if fpts else \
        np.zeros(0, int)
    world = StoredWorld(tuple(meta["names"]), dict(meta["classes"]),
                        float(np.linalg.norm(hi - lo)), int(meta["dim"]),
                        PointLocator(p.T, t.T), np.concatenate(fpts), fpart)
    problem = StoredProblem(world, arrays["sigma"], meta["lam"], meta["alpha"],
                            dict(meta["costs"]), arrays["R"], arrays.get("G"),
                            tuple(meta["missing"]), str(path), meta["degenerate"])
    info = {"loaded_from": str(path), "femnav_version": meta["femnav"], "mesh": wm.stats}
    if meta.get("stored_order", meta["order"]) != meta["order"]:
        info["loaded_as"] = (f"P1 from the vertex values of a P{meta['stored_order']} field "
                             "(a .vtu holds no edge DOFs; save .npz to keep them)")
    # the stored per-vertex blend (see save_npz), when the file has one
    return NavigationField(problem=problem, wmesh=wm, basis=basis, V=V, info=info,
                           G=arrays.get("G"), blend=arrays.get("theta"))


def _load_cspace(path, meta, arrays):
    """The :class:`~femnav.cspace.CSpaceField` of a file written from one."""
    cs = cspace_from_arrays(meta["cspace"], {k[3:]: v for k, v in arrays.items()
                                             if k.startswith("cs_")})
    edges = {n: arrays[f"cs_edges_{k}"] for k, n in enumerate(meta["edge_names"])}
    cm = extruded_mesh(cs, arrays["cs_p2"], arrays["cs_t2"], edges, meta["n_theta"],
                       labels=arrays["cs_labels"])
    if cm.wmesh.mesh.nvertices != arrays["p"].shape[1] or not np.array_equal(
            cm.wmesh.mesh.t, arrays["t"]):
        raise FemnavError(f"{str(path)!r}: the stored C-space mesh does not rebuild the "
                          "stored extruded mesh")
    problem = StoredProblem(cs, arrays["sigma"], meta["lam"], meta["alpha"],
                            dict(meta["costs"]), arrays["R"], arrays.get("G"),
                            tuple(meta["missing"]), str(path), meta["degenerate"])
    info = {"loaded_from": str(path), "femnav_version": meta["femnav"], "mesh": cm.stats}
    return CSpaceField.from_values(cm, problem, arrays["cs_V"], info, blend=arrays["theta"])


def save_field(field: Any, path: str | Path) -> Path:
    """Write ``field`` to ``path``, atomically: ``.vtu`` / ``.vtk`` / ``.xdmf`` for ParaView
    (Ψ, V, ∇V, part names), or ``.npz``, femnav's own file that
    :func:`~femnav.load_field` reads back."""
    import meshio

    path = check_output_path(path, FIELD_FORMATS, "field file")
    if path.suffix.lower() == ".npz":  # femnav's own format: loads back (load_field)
        return save_npz(field, path)
    m = field_to_meshio(field)
    vtu = path.suffix.lower() == ".vtu"
    if vtu:  # what load_field needs, beside what ParaView shows
        meta, arrays = _field_meta(field)
        nv = field.mesh.nvertices
        meta.update(order=1, stored_order=field.order,
                    **{k: arrays[k].tolist() for k in ("sigma", "R", "G") if k in arrays})
        m.point_data["femnav_theta"] = np.asarray(arrays["theta"], float)[:nv]
    with atomic_path(path) as tmp:
        try:
            meshio.write(tmp, m, file_format={".vtu": "vtu", ".vtk": "vtk",
                                              ".xdmf": "xdmf"}[path.suffix.lower()])
            if vtu:
                _add_field_data(tmp, json.dumps(meta).encode())
        except FemnavError:
            raise
        except Exception as exc:
            raise FemnavError(f"cannot write {str(path)!r}: {exc}") from exc
    return path


_VTU_META = "femnav_meta"


def _add_field_data(path, payload: bytes):
    """Put ``payload`` into a written ``.vtu`` as the UInt8 field-data array
    ``femnav_meta`` (meshio writes no field data to VTU; ParaView lists it)."""
    text = Path(path).read_text()
    tag = "<UnstructuredGrid>"
    i = text.index(tag) + len(tag)
    arr = (f'<FieldData><DataArray type="UInt8" Name="{_VTU_META}" '
           f'NumberOfTuples="{len(payload)}" format="ascii">{" ".join(map(str, payload))}'
           "</DataArray></FieldData>")
    Path(path).write_text(text[:i] + arr + text[i:])


def _read_vtu(path):
    """``(arrays, meta)`` of a ``.vtu`` written by :func:`save_field`, in the
    layout of the ``.npz`` file."""
    import meshio

    try:
        m = meshio.read(path)
        meta = json.loads(bytes(np.asarray(m.field_data[_VTU_META], np.uint8)).decode())
    except KeyError:
        raise FemnavError(f"{str(path)!r} has no femnav field data ({_VTU_META}); it was not "
                          "written by femnav's field.save, or was re-saved by another "
                          "program") from None
    except Exception as exc:
        raise InputError(f"{str(path)!r} is not a readable femnav .vtu ({exc})") from None
    d = int(meta["dim"])
    cell, facet = {2: ("triangle", "line"), 3: ("tetra", "triangle")}[d]
    blocks = [(c.type, c.data, i) for i, c in enumerate(m.cells)]
    t = np.vstack([data for typ, data, _ in blocks if typ == cell])
    arrays = {"p": np.ascontiguousarray(m.points[:, :d].T), "t": np.ascontiguousarray(t.T),
              "V": np.asarray(m.point_data["V"], float),
              "theta": np.asarray(m.point_data["femnav_theta"], float)}
    for k in ("sigma", "R", "G"):
        if k in meta:
            arrays[k] = np.asarray(meta.pop(k), float)
    for k, name in enumerate(meta["names"]):
        col = m.cell_data[f"part:{name}"]
        arrays[f"facets_{k}"] = np.ascontiguousarray(np.vstack(
            [data[np.asarray(col[i]) == 1] for typ, data, i in blocks if typ == facet]).T)
    return arrays, meta
