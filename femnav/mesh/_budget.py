"""The 2D mesh budget: outline cleaning, the element estimate and Triangle's cap.

Triangle refines every feature of its input down to the feature's own size: a
gap of 1e−5 between two obstacles at ``h = 0.3`` gives a quarter of a million
triangles, a 1e−8 gap makes it run for ever. Three guards make
``max_elements`` a budget:

* :func:`clean_outline` removes free space thinner than ``eps = 1e−3 h`` (a
  morphological opening with mitred joins, so real corners are kept) and the
  outline vertices it leaves closer than ``eps`` (which would also spoil the
  P1 M-matrix with needle triangles);
* :func:`estimate_elements` counts the area term and, per outline edge shorter
  than ``h``, the graded layers Triangle puts around it (``log₂(h / L)``);
* :func:`steiner_cap` bounds the Steiner points Triangle may add (its switch
  ``S``): a mesh that hits the cap raises :class:`MeshError` instead of growing.
"""

from __future__ import annotations

import math

import manifold3d as m3d
import numpy as np

from .._validate import finite
from ..errors import MeshError, MeshOptionError

__all__ = ["clean_outline", "estimate_elements", "steiner_cap", "check_cap", "tetgen_quality",
           "MAX_OUTLINE_VERTICES", "CLEAN_FRACTION", "MIN_RATIO_LIMIT", "MAX_DIHEDRAL_LIMIT"]

#: features thinner than this fraction of h are removed before meshing
CLEAN_FRACTION = 1e-3
#: the opening is O(n²) in manifold3d's offset for dense outlines: above this
#: many vertices the outline is used as it is (and the budget decides)
MAX_OUTLINE_VERTICES = 20_000
_EQ_AREA = math.sqrt(3) / 4


def clean_outline(free: m3d.CrossSection, h: float) -> tuple[m3d.CrossSection, bool]:
    """``free`` without slivers and vertex pairs far below ``h``, and whether it changed.

    Parameters
    ----------
    free : manifold3d.CrossSection
        The free space (domain − obstacles − goals).
    h : float
        The smallest target size of the mesh.

    Returns
    -------
    free : manifold3d.CrossSection
        Unchanged (the same object) when it has no feature thinner than
        ``CLEAN_FRACTION · h``.
    changed : bool
    """
    eps = CLEAN_FRACTION * h
    if free.num_vert() > MAX_OUTLINE_VERTICES:
        return free, False
    polys = free.to_polygons()
    short = min((np.linalg.norm(p - np.roll(p, -1, axis=0), axis=1).min() for p in polys
                 if len(p)), default=np.inf)
    opened = free.offset(-eps, m3d.JoinType.Miter, 1000.0).offset(eps, m3d.JoinType.Miter,
                                                                  1000.0)
    thin = (opened.num_contour() != free.num_contour()
            or abs(opened.area() - free.area()) > 1e-3 * eps * eps
            or opened.num_vert() < free.num_vert())
    if not thin and short >= eps:
        return free, False
    out = (opened if thin else free).simplify(eps)
    return out, True


def estimate_elements(polys, area: float, h: float, det: float = 1.0) -> float:
    """Triangles Triangle will make for the outline ``polys`` at size ``h``.

    Parameters
    ----------
    polys : list of (M, 2) float
        The outline, in the coordinates the mesh is made in.
    area : float
        Area of the free space in those coordinates.
    h : float
    det : float
        Area scale of the map to those coordinates (``|det T|``).

    Returns
    -------
    float
        ``1.6 area / (√3/4 h²)`` plus ``1.5 log₂(1 + h / L)`` per edge of length ``L``
        (calibrated on clusters of small discs and on narrow slits).
    """
    est = 1.6 * area * det / (_EQ_AREA * h**2)
    for p in polys:
        L = np.linalg.norm(p - np.roll(p, -1, axis=0), axis=1)
        est += 1.5 * float(np.log2(1.0 + h / np.maximum(L, 1e-300)).sum())
    return est


def steiner_cap(max_elements: int, n_input: int) -> int:
    """Steiner points Triangle may add so that the mesh stays within ``max_elements``.

    A triangulation of ``V`` vertices has fewer than ``2 V`` triangles; the cap
    is ``max_elements // 2`` plus a margin for the boundary.
    """
    if n_input >= max_elements:
        raise MeshError(f"the free-space outline has {n_input} vertices, more than "
                        f"max_elements={max_elements}; simplify the geometry or raise "
                        "max_elements")
    return max(max_elements // 2 + n_input // 2, 16)


def check_cap(out: dict, n_before: int, cap: int, max_elements: int, h: float,
              mesher: str = "Triangle") -> None:
    """Raise :class:`MeshError` when the mesher used up its Steiner cap or the budget."""
    added = len(out.get("vertices", ())) - n_before
    nt = len(out.get("triangles", ()))
    if added >= cap or nt > max_elements:
        raise MeshOptionError(f"h={h:g} needs more than max_elements={max_elements} triangles "
                        f"({mesher} stopped at {nt} triangles): the world has features "
                        "much smaller than h (narrow gaps, tiny parts, dense outlines); "
                        "use a larger h, simplify the geometry or raise max_elements")


#: TetGen's quality refinement terminates for radius-edge ratios down to about 1.1 and
#: dihedral bounds up to about 18° (its manual); stricter bounds may never finish.
MIN_RATIO_LIMIT, MAX_DIHEDRAL_LIMIT = 1.1, 18.0


def tetgen_quality(min_ratio, min_dihedral):
    """Validated TetGen quality bounds ``(min_ratio, min_dihedral)``."""
    min_ratio = finite("min_ratio", min_ratio, error=MeshOptionError)
    if min_ratio < MIN_RATIO_LIMIT:
        raise MeshOptionError(f"min_ratio={min_ratio:g} must be >= {MIN_RATIO_LIMIT}: TetGen's "
                        "refinement may not terminate for smaller radius-edge ratios (2 is "
                        "the default and guaranteed)")
    min_dihedral = finite("min_dihedral", min_dihedral, 0.0, error=MeshOptionError)
    if min_dihedral > MAX_DIHEDRAL_LIMIT:
        raise MeshOptionError(f"min_dihedral={min_dihedral:g} must be <= {MAX_DIHEDRAL_LIMIT:g} "
                        "degrees: TetGen may not terminate for larger dihedral bounds "
                        "(default 10)")
    return min_ratio, min_dihedral
