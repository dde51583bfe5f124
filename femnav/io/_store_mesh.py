"""Mesh fields in a field file: the stored form of a NavigationField and of a CSpaceField, and their loaders.

A stored mesh field is its mesh (``p``, ``t``; P2 DOFs), V, the boundary facets
of each part (``facets_k``), the per-vertex blend θ and the problem's plain
parameters (:mod:`._stored`). Without the world's shapes the loaded field's
:class:`StoredWorld` classifies a point outside the mesh by the part of the
nearest boundary facet (see :mod:`._store`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from .._version import __version__
from ..cspace import CSpaceField, cspace_arrays, cspace_from_arrays, extruded_mesh
from ..errors import FemnavError
from ..geometry import Conic, Surface
from ._stored import (FORMAT, FileKeys, file_array, frame_meta, missing_callables, plain_costs,
                      stored_frame, stored_problem)

if TYPE_CHECKING:  # annotations only (the loader imports the mesh slice on use)
    from ..fem import NavigationField

__all__ = ["StoredWorld", "mesh_meta", "cspace_meta", "load_mesh_field", "load_cspace_field"]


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
    frame : MapFrame or None
        The raster map the original world was built from.
    """

    part_names: tuple
    classes: dict
    scale: float
    dim: int
    locator: object = None
    facet_points: np.ndarray = None
    facet_part: np.ndarray = None
    frame: object = None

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


def mesh_meta(fld: NavigationField) -> tuple[dict, dict]:
    """The stored description of a mesh field.

    Parameters
    ----------
    fld : NavigationField

    Returns
    -------
    meta : dict
        JSON-able: format, version, order, dim, λ, α, part names and classes,
        constant costs, the callables not stored.
    arrays : dict of str to numpy.ndarray
        ``p (d, n_v)``, ``t (d+1, n_t)``, ``V (n_dofs,)``, ``sigma (d, d)``,
        ``R (m, m)``, ``G (d, m)`` (when constant), ``facets_k`` per part,
        ``theta (n_dofs,)`` and, for P2, ``p2_doflocs`` and ``p2_t``.
    """
    wm, problem = fld.wmesh, fld.problem
    mesh = wm.mesh
    names = list(mesh.boundaries or {})
    costs, missing = plain_costs(problem, names)
    missing += missing_callables(problem, fld.G)
    G = None if callable(fld.G) else fld.G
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
    # ... and the layer rule between the nodes on q and the drift at the vertices
    if fld.vertex_rates is not None:
        arrays["rates"] = np.asarray(fld.vertex_rates, float)
    if fld.order == 2:
        arrays["p2_doflocs"] = fld.basis.doflocs  # every DOF (a straight mesh: edge midpoints)
        arrays["p2_t"] = fld.basis.mesh.t
    meta = {"format": FORMAT, "femnav": __version__, "order": fld.order, "dim": fld.dim,
            "lam": float(problem.lam), "alpha": float(getattr(problem, "alpha", 0.0) or 0.0),
            "names": names, "classes": {n: wm.part_class.get(n, "obstacle") for n in names},
            "costs": costs, "missing": sorted(set(missing)),
            "degenerate": bool(getattr(problem, "degenerate", False))}
    frame = frame_meta(problem.world)
    if frame is not None:
        meta["frame"] = frame
    meta.update(curves_meta(wm))
    return meta, arrays


def curves_meta(wm) -> dict:
    """The curved primitives of ``wm`` (:class:`~femnav.mesh.WorldMesh`) and the vertices
    of the facets on them, JSON-able (empty when it has none): what the curved-wall
    shift of V between the nodes needs (:mod:`femnav.fem._layer_eval`)."""
    idx = np.asarray(wm.curve_facets, int)
    if not idx.size or not wm.curves:
        return {}
    curves = []
    for c in wm.curves:
        if isinstance(c, Conic):
            curves.append({"type": "conic", "center": list(map(float, c.center)),
                           "matrix": np.asarray(c.matrix, float).tolist()})
        else:
            curves.append({"type": "surface", "kind": str(c.kind), "length": float(c.length),
                           "center": list(map(float, c.center)),
                           "matrix": np.asarray(c.matrix, float).tolist()})
    return {"curves": curves, "curve_facets": wm.facets[:, idx].T.tolist(),
            "curve_index": np.asarray(wm.curve_index, int).tolist()}


def load_curves(meta: FileKeys, mesh) -> dict:
    """:func:`curves_meta` read back for ``mesh``: ``curve_facets``, ``curve_index`` and
    ``curves`` for :class:`~femnav.mesh.WorldMesh` (empty when the file has none).

    Raises
    ------
    FemnavError
        Malformed entries, or facets that are not the mesh's boundary facets.
    """
    from ..mesh import facet_index

    if "curves" not in meta:
        return {}
    src = meta.source
    try:
        curves = []
        for c in meta["curves"]:
            center = tuple(float(v) for v in c["center"])
            matrix = tuple(tuple(float(v) for v in row) for row in c["matrix"])
            if not np.isfinite(np.asarray(matrix)).all() or abs(np.linalg.det(matrix)) == 0:
                raise ValueError(f"curve matrix {matrix} is not invertible")
            curves.append(Conic(center, matrix) if c["type"] == "conic" else
                          Surface(str(c["kind"]), center, matrix, float(c["length"])))
        facets = np.asarray(meta["curve_facets"], dtype=np.int64).reshape(-1, mesh.t.shape[0] - 1)
        index = np.asarray(meta["curve_index"], dtype=np.int64)
        if index.shape != (len(facets),) or (index.size and not 0 <= index.min() <= index.max()
                                               < len(curves)):
            raise ValueError("curve_index does not match the curves and facets")
        if facets.size and (facets.min() < 0 or facets.max() >= mesh.nvertices):
            raise ValueError("curve facet vertices out of range")
    except (KeyError, ValueError, TypeError) as exc:
        raise FemnavError(f"{src!r}: its curved walls are incomplete or edited "
                          f"({type(exc).__name__}: {exc})") from None
    idx = facet_index(mesh, facets)
    if np.any(idx < 0):
        raise FemnavError(f"{src!r}: its curved-wall facets do not match the mesh")
    return {"curve_facets": idx, "curve_index": index, "curves": tuple(curves)}


def cspace_meta(fld: CSpaceField) -> tuple[dict, dict]:
    """:func:`mesh_meta` of a C-space field's extruded field, with the C-space.

    Parameters
    ----------
    fld : CSpaceField

    Returns
    -------
    meta : dict
        With ``kind = "cspace"``, the C-space's description, ``n_theta`` and the
        names of the 2D mesh's edges.
    arrays : dict of str to numpy.ndarray
        :func:`mesh_meta`'s, with ``cs_*`` (the C-space's polygons, 2D mesh
        ``cs_p2 (2, n)``, ``cs_t2 (3, k)``, node labels, V ``cs_V``, edges).
    """
    meta, arrays = mesh_meta(fld.nav)
    # every C-space part has a cost (C-obstacles and the C-goal are not mesh boundaries)
    costs, missing = plain_costs(fld.problem, fld.cspace.part_names)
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


def load_mesh_field(meta: FileKeys, arrays: FileKeys) -> NavigationField:
    """The :class:`~femnav.NavigationField` of a file written from one.

    Parameters
    ----------
    meta, arrays : FileKeys
        As :func:`mesh_meta` wrote them.

    Returns
    -------
    NavigationField
    """
    import skfem

    from ..fem import LazyBasis, NavigationField, PointLocator, make_basis
    from ..mesh import WorldMesh, facet_index, simplex_mesh

    src = arrays.source
    p, t = arrays["p"], arrays["t"]
    mesh = simplex_mesh(p.T, t.T)
    bounds = {}
    for k, name in enumerate(meta["names"]):
        idx = facet_index(mesh, arrays[f"facets_{k}"].T)
        if np.any(idx < 0):
            raise FemnavError(f"{src!r}: boundary {name!r} does not match the mesh")
        bounds[name] = idx
    mesh = mesh.with_boundaries(bounds)
    wm = WorldMesh(mesh, dict(meta["classes"]), stats={"n_elements": mesh.nelements,
                                                       "n_vertices": mesh.nvertices},
                   **load_curves(meta, mesh))
    if meta["order"] == 1:
        basis = make_basis(wm, 1)
    else:
        cls, elem = ((skfem.MeshTri2, skfem.ElementTriP2()) if meta["dim"] == 2
                     else (skfem.MeshTet2, skfem.ElementTetP2()))
        m2 = cls(arrays["p2_doflocs"], arrays["p2_t"]).with_boundaries(bounds)
        basis = LazyBasis(m2, elem, intorder=4)
    V = arrays["V"]
    if V.shape != (basis.N,):
        raise FemnavError(f"{src!r}: {V.size} values for {basis.N} DOFs")
    lo, hi = p.min(axis=1), p.max(axis=1)
    fpts = [p.T[arrays[f"facets_{k}"].T] for k in range(len(meta["names"]))]
    fpart = np.concatenate([np.full(len(f), k) for k, f in enumerate(fpts)]) if fpts else \
        np.zeros(0, int)
    world = StoredWorld(tuple(meta["names"]), dict(meta["classes"]),
                        float(np.linalg.norm(hi - lo)), int(meta["dim"]),
                        PointLocator(p.T, t.T), np.concatenate(fpts), fpart,
                        stored_frame(meta))
    problem = stored_problem(world, meta, arrays)
    info = {"loaded_from": src, "femnav_version": meta["femnav"], "mesh": wm.stats}
    if meta.get("stored_order", meta["order"]) != meta["order"]:
        info["loaded_as"] = (f"P1 from the vertex values of a P{meta['stored_order']} field "
                             "(a .vtu holds no edge DOFs; save .npz to keep them)")
    # the stored per-vertex blend (see mesh_meta), when the file has one
    rates = None
    if "rates" in arrays:  # q and the drift at the vertices (see mesh_meta)
        rates = file_array(arrays, "rates", shape=(mesh.nvertices, int(meta["dim"]) + 1),
                           finite_values=True)
    return NavigationField(problem=problem, wmesh=wm, basis=basis, V=V, info=info,
                           G=problem.G, blend=arrays.get("theta"), rates=rates)


def load_cspace_field(meta: FileKeys, arrays: FileKeys) -> CSpaceField:
    """The :class:`~femnav.cspace.CSpaceField` of a file written from one.

    Parameters
    ----------
    meta, arrays : FileKeys
        As :func:`cspace_meta` wrote them.

    Returns
    -------
    CSpaceField
        On its rebuilt C-space (whose pose tests are the original's).
    """
    src = arrays.source
    cs = cspace_from_arrays(meta["cspace"], {k[3:]: v for k, v in arrays.items()
                                             if k.startswith("cs_")})
    edges = {n: arrays[f"cs_edges_{k}"] for k, n in enumerate(meta["edge_names"])}
    cm = extruded_mesh(cs, arrays["cs_p2"], arrays["cs_t2"], edges, meta["n_theta"],
                       labels=arrays["cs_labels"])
    if cm.wmesh.mesh.nvertices != arrays["p"].shape[1] or not np.array_equal(
            cm.wmesh.mesh.t, arrays["t"]):
        raise FemnavError(f"{src!r}: the stored C-space mesh does not rebuild the "
                          "stored extruded mesh")
    problem = stored_problem(cs, meta, arrays)
    info = {"loaded_from": src, "femnav_version": meta["femnav"], "mesh": cm.stats}
    return CSpaceField.from_values(cm, problem, arrays["cs_V"], info, blend=arrays["theta"])
