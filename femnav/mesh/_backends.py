"""The meshers behind :func:`~._triangle.mesh_world` and :func:`~._tetgen.mesh_world3d`.

A backend only turns a planar straight-line graph (2D) or a marked surface
triangulation (3D) into simplices; everything before it (outline, markers,
budget estimate) and after it (curve projection, Delaunay flips in the
Σ-metric, part names, stats) is one shared code path in the callers.

========  ==========================  =====================  ===========================
mesher    package                     licence                dimension
========  ==========================  =====================  ===========================
triangle  ``triangle`` (Shewchuk)     non-commercial only    2D
cdt       ``PythonCDT`` (CDT)         MPL-2.0                2D
gmsh      ``gmsh``                    GPL-2.0-or-later       2D, 3D
tetgen    ``tetgen`` (TetGen)         AGPL-3.0               3D
========  ==========================  =====================  ===========================

2D backends: ``backend(pslg, *, max_area, min_angle, cap, sizing)`` with
``pslg`` a :class:`PSLG` in the meshing coordinates, returning a dict with
``vertices (n, 2)``, ``triangles (nt, 3)`` (counter-clockwise),
``segments (nb, 2)`` (every boundary edge) and ``segment_markers (nb,)`` (the
``markers`` entry of the input segment each boundary edge lies on). The input
vertices keep their indices (first ``len(pslg.vertices)`` output vertices).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

import numpy as np

from .._simplex import orient, volumes
from ..errors import MeshError, MeshOptionError, install_hint
from ..geometry import inside_contours

__all__ = ["PSLG", "MESHERS_2D", "MESHERS_3D", "LICENCES", "DEFAULT_MESHER_2D",
           "DEFAULT_MESHER_3D", "NAMES", "check_mesher", "require", "EQ_AREA", "triangle_backend",
           "tetgen_backend"]

EQ_AREA = np.sqrt(3) / 4  # area of the equilateral triangle of unit side
MESHERS_2D = ("triangle", "cdt", "gmsh")
MESHERS_3D = ("tetgen", "gmsh")
DEFAULT_MESHER_2D = "triangle"
DEFAULT_MESHER_3D = "tetgen"
#: mesher → its name in messages
NAMES = {"triangle": "Triangle", "cdt": "PythonCDT", "gmsh": "gmsh", "tetgen": "TetGen"}
#: mesher → (module, pip name, licence)
LICENCES = {
    "triangle": ("triangle", "triangle", "Triangle's licence: free for research, "
                 "not for commercial use"),
    "cdt": ("pythoncdt", "PythonCDT", "MPL-2.0"),
    "gmsh": ("gmsh", "gmsh", "GPL-2.0-or-later"),
    "tetgen": ("tetgen", "tetgen", "AGPL-3.0"),
}


@dataclass(frozen=True)
class PSLG:
    """The free-space outline as a planar straight-line graph (meshing coordinates).

    Attributes
    ----------
    vertices : (n, 2) float
        Distinct vertices.
    segments : (m, 2) int
        Outline edges (no vertex inside an edge), each contour's edges in order
        along it.
    markers : (m,) int
        Marker (≥ 1) of each segment, carried onto every piece of it.
    contour : (m,) int
        The contour each segment belongs to.
    polys : list of (k, 2) float
        The contours as polygons (outer counter-clockwise, holes clockwise).
    """

    vertices: np.ndarray
    segments: np.ndarray
    markers: np.ndarray
    contour: np.ndarray
    polys: list


def require(mesher: str):
    """The package module of ``mesher``; a :class:`MeshError` naming the install when absent."""
    mod, pip, lic = LICENCES[mesher]
    try:
        return importlib.import_module(mod)
    except ImportError:
        extra = f"{install_hint(mesher)}, or " if mesher in ("cdt", "gmsh") else ""
        raise MeshOptionError(f"mesher={mesher!r} needs the package {pip!r}, which is not installed: "
                              f"{extra}pip install {pip} (licence: {lic})") from None


def check_mesher(mesher, dim: int) -> str:
    """``mesher`` if it is a ``dim``-D mesher whose package imports; a :class:`MeshError`
    naming the accepted ones (with their licences) or the install otherwise."""
    allowed = MESHERS_2D if dim == 2 else MESHERS_3D
    if not isinstance(mesher, str) or mesher not in allowed:
        opts = ", ".join(f"{m!r} ({LICENCES[m][2]})" for m in allowed)
        raise MeshOptionError(f"mesher={mesher!r} is not a {dim}D mesher; accepted: {opts}")
    require(mesher)
    return mesher


# --------------------------------------------------------------------------- Triangle


def _triangulate(inp, opts):
    import triangle as tr

    try:
        return tr.triangulate(inp, opts)
    except RuntimeError as exc:
        raise MeshError(f"Triangle failed on the free-space outline ({exc}); parts that touch "
                        "in a sliver or at a point can cause this: move them apart or merge "
                        "them") from None


def _hole_points(vertices, segments, polys):
    """Points inside every removed region, from a first unrefined triangulation."""
    t = _triangulate({"vertices": vertices, "segments": segments}, "pQ")
    if "triangles" not in t or len(t["triangles"]) == 0:
        raise MeshError("Triangle failed to triangulate the free-space outline")
    c = t["vertices"][t["triangles"]].mean(axis=1)
    return c[~inside_contours(c, polys)]


def triangle_backend(pslg: PSLG, *, max_area: float, min_angle: float, cap: int,
                      sizing=None) -> dict:
    """Triangle's quality CDT (``pq<angle>a<area>S<cap>``), then up to 8 rounds of its
    own refinement (``r``) by ``sizing`` (target edge length at centroids)."""
    vtx, segs = pslg.vertices, pslg.segments
    inp = {"vertices": vtx, "segments": segs, "segment_markers": pslg.markers}
    holes = _hole_points(vtx, segs, pslg.polys)
    if len(holes):
        inp["holes"] = holes
    opts = f"pq{min_angle:g}a{np.format_float_positional(max_area, trim='-')}QS{cap}"
    out = _triangulate(inp, opts)
    for _ in range(getattr(sizing, "rounds", 8) if sizing is not None else 0):
        c = out["vertices"][out["triangles"]].mean(axis=1)
        out["triangle_max_area"] = EQ_AREA * sizing(c) ** 2
        if np.all(volumes(out["vertices"], out["triangles"]) <= out["triangle_max_area"] * 1.01):
            break
        left = cap - (len(out["vertices"]) - len(vtx))
        if left <= 0:  # the budget is used up: the caller's check raises
            break
        out = _triangulate({k: out[k] for k in ("vertices", "triangles", "segments",
                                                  "segment_markers", "triangle_max_area")}
                           | ({"holes": holes} if len(holes) else {}),
                           f"rpq{min_angle:g}aQS{left}")
    if "triangles" not in out or len(out["triangles"]) == 0:
        raise MeshError("Triangle returned no triangles; check that the world has free space")
    tri = np.asarray(out["triangles"], np.int64)
    orient(out["vertices"], tri)
    return {"vertices": out["vertices"], "triangles": tri,
            "segments": np.asarray(out["segments"], np.int64),
            "segment_markers": np.asarray(out["segment_markers"]).reshape(-1)}


# --------------------------------------------------------------------------- TetGen


def tetgen_backend(V, F, leaf, holes, *, vmax, size, min_ratio, min_dihedral, cap):
    """TetGen's quality constrained Delaunay tetrahedralisation of the marked surface."""
    import tetgen

    try:
        tg = tetgen.TetGen(V, F.astype(np.int32), (leaf + 1).astype(np.int32))
        for x in holes:
            tg.add_hole(x)
        node, elem, _, _ = tg.tetrahedralize(
            quality=True, minratio=float(min_ratio), mindihedral=float(min_dihedral),
            maxvolume=float(vmax), fixedvolume=True, steinerleft=cap)
        faces = np.asarray(tg.trifaces, dtype=np.int64)
        fleaf = np.asarray(tg.triface_markers, dtype=np.int64).ravel() - 1
    except (RuntimeError, ValueError) as exc:
        raise MeshError(f"TetGen failed on the free-space surface ({len(F)} triangles): "
                        f"{exc}. Parts that touch in a point or an edge, or slivers thinner "
                        "than h, are the usual cause: move or offset them slightly, or "
                        "try another h") from None
    return np.asarray(node, float), np.asarray(elem, np.int64)[:, :4].copy(), faces, fleaf
