"""Is this mesh a mesh of that world? The check behind ``solve(problem, mesh=...)``.

A mesh made for another world (a goal moved, an obstacle added or removed)
would silently give the V of the other world. The mesh knows its boundary
parts by name; each part's facets must lie on that part of the world: a point
just outside the free space across a facet (its centre moved outward by a
twentieth, or for curved parts half, of the facet's size) must be inside the named
part. A part passes when most of its facets do (curved parts are realised by
chords, so a few facets may miss by less than the chord's sagitta); at most
:data:`MATCH_SAMPLE` facets of a part, evenly spread, are checked.
"""

from __future__ import annotations

import numpy as np

from ..errors import MeshError
from ._worldmesh import WorldMesh, outward_normals

__all__ = ["check_mesh_matches", "MATCH_SHARE", "MATCH_SAMPLE"]

#: share of a part's facets that must lie on the part
MATCH_SHARE = 0.8
#: facets checked per part at most (evenly spread; the share's standard error ≤ 0.7 %):
#: every facet of a 1e6-vertex 3D room took 2.4 s of the solve
MATCH_SAMPLE = 4000


def check_mesh_matches(wm: WorldMesh, world) -> None:
    """Raise a :class:`MeshError` naming the difference when ``wm`` is not a mesh of ``world``.

    Parameters
    ----------
    wm : WorldMesh
    world : World or World3D
        Anything with ``part_names`` and ``part_at``; a world without shapes (a
        loaded field's) is not checked.
    """
    if not hasattr(world, "obstacles"):
        return
    names = set(wm.mesh.boundaries or {})
    parts = set(world.part_names)
    missing, extra = sorted(parts - names), sorted(names - parts)
    # a part the mesh lacks is fine only if it does not touch the free space (clipped away)
    if extra:
        raise MeshError(f"the mesh has boundary parts {extra} that the world does not have "
                        f"(world parts: {sorted(parts)}): it was made for another world; "
                        "mesh this world (or solve without mesh=)")
    p = wm.mesh.p.T
    index = {n: k for k, n in enumerate(world.part_names)}
    if missing:  # only a part the free space never meets (clipped away) may be absent
        t = wm.mesh.t.T
        sample = t[:: max(1, len(t) // 20000)]
        inside = np.isin(np.asarray(world.part_at(p[sample].mean(axis=1))),
                         [index[n] for n in missing])
        if inside.any() or any(world.part_class(n) == "goal" for n in missing):
            raise MeshError(f"the mesh has no boundary for the world's parts {missing}, which "
                            "lie in its free space: it was made for another world; mesh this "
                            "world (or solve without mesh=)")
    bad = []
    for name, facets in wm.mesh.boundaries.items():
        facets = np.asarray(facets, int)
        if facets.size == 0:
            continue
        n_all = len(facets)
        facets = facets[:: -(-n_all // MATCH_SAMPLE)]  # at most MATCH_SAMPLE, evenly spread
        verts = p[wm.facets[:, facets].T]  # (k, d, d)
        centre = verts.mean(axis=1)
        size = np.linalg.norm(verts[:, 1] - verts[:, 0], axis=1)
        normal = outward_normals(wm, facets)
        hit = np.zeros(len(facets), bool)
        for step in (0.05, 0.5):  # thin parts, and curved ones the flat facet lies inside of
            probe = centre[~hit] + step * size[~hit, None] * normal[~hit]
            hit[~hit] = np.asarray(world.part_at(probe)) == index[name]
        share = float(hit.mean())
        if share < MATCH_SHARE:
            where = centre[~hit][0]
            bad.append(f"{name!r} ({share:.0%} of its {n_all} facets lie on it; e.g. "
                       f"near {np.round(where, 3).tolist()})")
    if bad:
        raise MeshError("the mesh is not a mesh of this world: its boundary parts "
                        + "; ".join(bad) + " — a part was moved, resized or replaced since "
                        "the mesh was made; mesh this world (or solve without mesh=)")
