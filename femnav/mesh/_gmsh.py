"""The gmsh backends (GPL-2.0-or-later) of :func:`~._triangle.mesh_world` and
:func:`~._tetgen.mesh_world3d`.

2D: the outline becomes gmsh's built-in (``geo``) kernel: one point per
outline vertex, one straight line per segment (its tag → the segment's
marker, so every boundary edge gmsh makes carries its part), one curve loop
per contour and a plane surface per outer contour with the holes inside it;
gmsh's Frontal-Delaunay mesher (``Mesh.Algorithm`` 6) with
``Mesh.MeshSizeMax`` = 0.82 h (outline edges shorter than 1.3 × that kept
whole), graded sizes through a size callback.

3D: the marked free-space surface triangulation is loaded as one discrete
surface per primitive (leaf), bounded into a volume by a surface loop; gmsh
keeps the surface mesh (discrete surfaces are not remeshed) and fills the
volume (Delaunay, ``Mesh.MeshSizeMax`` = 0.6 h), so every boundary face is an
input triangle with its leaf.

gmsh is one global state: calls are serialised by a lock, each builds its own
model (removed afterwards), gmsh is initialised without config files, signal
handler or terminal output and finalised again when femnav initialised it
(otherwise the options femnav set are restored).
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager
from itertools import count as _count

import numpy as np

from .._simplex import orient
from ..errors import MeshError
from ..geometry import inside_contours
from ._backends import PSLG

__all__ = ["gmsh_backend_2d", "gmsh_backend_3d", "SIZE_FACTOR_2D", "SIZE_FACTOR_3D"]

#: gmsh's size is an edge length; these factors (measured on the README world and
#: the spherical shell) make it give about as many elements as Triangle's area
#: bound (1.6 triangles per equilateral of side h) and TetGen's volume bound
#: (1.9 tets per regular tet of edge h): the same h is the same resolution
SIZE_FACTOR_2D = 0.82  # ≈ 1/√1.6 (outline edges up to 1.3 × the size are kept whole)
SIZE_FACTOR_3D = 0.6
_LOCK = threading.Lock()
_IDS = _count()


def _sigpipe_ignored() -> bool | None:
    """Whether the process ignores SIGPIPE at the C level (Linux: /proc), None elsewhere."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("SigIgn:"):
                    return bool(int(line.split()[1], 16) >> (signal.SIGPIPE - 1) & 1)
    except OSError:
        pass
    return None


@contextmanager
def _keep_sigpipe():
    """Undo gmsh's reset of SIGPIPE to its default action (which kills the process on a
    write to a closed pipe or socket: a browser closing a connection to a test server, a
    ROS node's peer going away). Python ignores SIGPIPE (and raises BrokenPipeError
    instead); gmsh's initialize and finalize set it back to "terminate". Restored at the
    C level through libc, which works from any thread (``signal.signal`` only from the
    main one)."""
    before = _sigpipe_ignored()
    try:
        yield
    finally:
        if before and _sigpipe_ignored() is False:
            import ctypes

            ctypes.CDLL(None).signal(signal.SIGPIPE, ctypes.c_void_p(1))  # SIG_IGN


@contextmanager
def _session(opts):
    """A fresh gmsh model with ``opts`` (name → number); gmsh errors → :class:`MeshError`."""
    import gmsh

    with _LOCK:
        mine = not gmsh.isInitialized()
        if mine:
            with _keep_sigpipe():
                gmsh.initialize(readConfigFiles=False, interruptible=False)
        opts = {"General.Terminal": 0, **opts}
        before = {k: gmsh.option.getNumber(k) for k in opts}  # a caller's own gmsh settings
        current = None if mine else gmsh.model.getCurrent()
        try:
            for k, v in opts.items():
                gmsh.option.setNumber(k, v)
            gmsh.model.add(f"femnav{next(_IDS)}")
            try:
                yield gmsh
            except Exception as exc:  # gmsh raises plain Exception with its last error
                if isinstance(exc, MeshError):
                    raise
                raise MeshError(f"gmsh failed: {exc}") from None
            finally:
                gmsh.model.mesh.removeSizeCallback()
                gmsh.model.remove()
        finally:
            if mine:
                with _keep_sigpipe():
                    gmsh.finalize()
            else:
                for k, v in before.items():
                    gmsh.option.setNumber(k, v)
                gmsh.model.setCurrent(current)


def _nodes(gmsh):
    tags, xyz, _ = gmsh.model.mesh.getNodes()
    idx = np.full(int(tags.max()) + 1, -1, np.int64)
    idx[tags.astype(np.int64)] = np.arange(len(tags))
    return xyz.reshape(-1, 3), idx


def _loops(pslg):
    """Per contour, its segment indices in order; outer contours and the holes of each."""
    order = np.argsort(pslg.contour, kind="stable")
    cuts = np.flatnonzero(np.diff(pslg.contour[order])) + 1
    groups = np.split(order, cuts)
    p = pslg.vertices
    a_, b_ = p[pslg.segments[:, 0]], p[pslg.segments[:, 1]]
    cross = a_[:, 0] * b_[:, 1] - a_[:, 1] * b_[:, 0]
    area = [0.5 * cross[g].sum() for g in groups]  # shoelace: > 0 counter-clockwise
    outer = [k for k, a in enumerate(area) if a > 0]
    polys = {k: p[pslg.segments[groups[k], 0]] for k in outer}
    holes = {k: [] for k in outer}
    for k in (k for k, a in enumerate(area) if a <= 0):
        s = pslg.segments[groups[k]]
        a, b = p[s[:, 0]], p[s[:, 1]]
        j = np.argmax(np.linalg.norm(b - a, axis=1))
        d = b[j] - a[j]
        x = (a[j] + b[j]) / 2 + 1e-6 * np.array([-d[1], d[0]])  # free side: left of the edge
        host = [o for o in outer if inside_contours(x, [polys[o]])[0]]
        if not host:
            raise MeshError("gmsh: a hole of the free-space outline lies in no outer contour")
        holes[min(host, key=lambda o: area[o])].append(k)
    return groups, outer, holes


def gmsh_backend_2d(pslg: PSLG, *, max_area: float, min_angle: float, cap: int,
                    sizing=None) -> dict:
    """Frontal-Delaunay triangulation of ``pslg`` by gmsh (see the module docstring).

    ``min_angle`` is not a gmsh control (its triangles measured ≥ 30° anyway);
    ``cap`` is checked by the caller on the result; ``max_area`` sets
    ``Mesh.MeshSizeMax`` to :data:`SIZE_FACTOR_2D` × the side of the equilateral
    triangle of that area.
    """
    h = SIZE_FACTOR_2D * float(np.sqrt(max_area / (np.sqrt(3) / 4)))
    groups, outer, holes = _loops(pslg)
    opts = {"Mesh.MeshSizeMax": h, "Mesh.MeshSizeMin": 0.0, "Mesh.Algorithm": 6,
            "Mesh.MeshSizeFromCurvature": 0, "Mesh.MeshSizeExtendFromBoundary": 1}
    with _session(opts) as gmsh:
        geo = gmsh.model.geo
        v = pslg.vertices
        lc = np.full(len(v), h) if sizing is None else np.minimum(h, SIZE_FACTOR_2D * sizing(v))
        pt = [geo.addPoint(x, y, 0.0, s) for (x, y), s in zip(v.tolist(), lc.tolist())]
        lines = np.array([geo.addLine(pt[a], pt[b]) for a, b in pslg.segments.tolist()])
        # outline edges already about the local size stay whole, as Triangle keeps them
        seg = pslg.segments
        whole = np.linalg.norm(v[seg[:, 1]] - v[seg[:, 0]], axis=1) <= 1.3 * lc[seg].min(axis=1)
        for tag in lines[whole].tolist():
            geo.mesh.setTransfiniteCurve(tag, 2)
        loop = [geo.addCurveLoop(lines[g].tolist()) for g in groups]
        for o in outer:
            geo.addPlaneSurface([loop[o]] + [loop[k] for k in holes[o]])
        geo.synchronize()
        if sizing is not None:
            gmsh.model.mesh.setSizeCallback(
                lambda dim, tag, x, y, z, lc: min(lc, SIZE_FACTOR_2D
                                                  * float(sizing(np.array([[x, y]]))[0])))
        gmsh.model.mesh.generate(2)
        xyz, idx = _nodes(gmsh)
        _, ntri = gmsh.model.mesh.getElementsByType(2)
        tri = idx[ntri.astype(np.int64)].reshape(-1, 3)
        segs, marks = [], []
        for k, tag in enumerate(lines.tolist()):
            _, nl = gmsh.model.mesh.getElementsByType(1, tag)
            segs.append(idx[nl.astype(np.int64)].reshape(-1, 2))
            marks.append(np.full(len(segs[-1]), pslg.markers[k]))
    p = xyz[:, :2]
    if not np.allclose(p[:len(v)], v, rtol=0, atol=1e-12 * max(1.0, np.abs(v).max())):
        raise MeshError("internal: gmsh renumbered the outline vertices")
    p[:len(v)] = v
    if len(tri) == 0:
        raise MeshError("gmsh returned no triangles; check that the world has free space")
    orient(p, tri)
    return {"vertices": p, "triangles": tri, "segments": np.vstack(segs),
            "segment_markers": np.concatenate(marks)}


def gmsh_backend_3d(V, F, leaf, holes, *, vmax, size, min_ratio, min_dihedral, cap):
    """Tetrahedra of the volume bounded by the marked surface ``V, F`` (see the module
    docstring); ``holes`` are not needed (the surface loop bounds the volume),
    ``min_ratio``/``min_dihedral`` are TetGen's and not used."""
    nl = int(leaf.max()) + 1
    opts = {"Mesh.MeshSizeMax": SIZE_FACTOR_3D * float(size), "Mesh.MeshSizeMin": 0.0,
            "Mesh.Algorithm3D": 1,
            "Mesh.MeshSizeFromCurvature": 0, "Mesh.MeshSizeExtendFromBoundary": 1,
            "Mesh.Optimize": 1}
    with _session(opts) as gmsh:
        surfs = [gmsh.model.addDiscreteEntity(2) for _ in range(nl)]
        gmsh.model.mesh.addNodes(2, surfs[0], np.arange(1, len(V) + 1), V.ravel())
        for k in range(nl):
            sel = np.flatnonzero(leaf == k)
            if sel.size:
                gmsh.model.mesh.addElementsByType(surfs[k], 2, [], (F[sel] + 1).ravel())
        used = [s for k, s in enumerate(surfs) if np.any(leaf == k)]
        sl = gmsh.model.geo.addSurfaceLoop(used)
        gmsh.model.geo.addVolume([sl])
        gmsh.model.geo.synchronize()
        gmsh.model.mesh.generate(3)
        xyz, idx = _nodes(gmsh)
        _, nt = gmsh.model.mesh.getElementsByType(4)
        tets = idx[nt.astype(np.int64)].reshape(-1, 4)
        faces, fleaf = [], []
        for k, s in enumerate(surfs):
            if np.any(leaf == k):
                _, nf = gmsh.model.mesh.getElementsByType(2, s)
                faces.append(idx[nf.astype(np.int64)].reshape(-1, 3))
                fleaf.append(np.full(len(faces[-1]), k))
    if len(tets) == 0:
        raise MeshError("gmsh made no tetrahedra of the free-space surface; parts that touch "
                        "in a point or an edge are the usual cause")
    return xyz, tets, np.vstack(faces), np.concatenate(fleaf)
