"""Point location and P1 evaluation on simplex meshes (triangles, tetrahedra).

:class:`PointLocator` buckets the simplices into a uniform grid (CSR arrays,
built in one compiled pass over the simplices) once and precomputes every simplex's inverse affine map.  A query tests the
simplex containing its grid cell's centre, walks up to ``_WALK`` steps across
the face of the most negative barycentric and, failing that, tests every
simplex that can meet the grid cell, keeping the one whose smallest barycentric
is largest: points on shared edges, faces and nodes are found.  Points in no
simplex get cell ``-1`` and NaN barycentrics, never an error.
"""

from __future__ import annotations

import numpy as np

from .._compat import HAVE_NUMBA, jit
from ..errors import GeometryError
from .._simplex import affine_maps as _affine_maps
from .._simplex import barycentric_columns, interpolate_p1, neighbours
from .._simplex import cell_gradients as _grads
from ._recover import _DEGENERATE, _check_mesh, _check_nodal, p1_cell_gradients
from ._locate_order import facet_neighbours, tile_order

__all__ = ["locate_points", "PointLocator", "facet_neighbours", "interpolate_p1", "p1_cell_gradients"]

_CHUNK = 1 << 15  # points per vectorised batch (keeps temporaries in cache)
_SMALL = 4  # batches up to this size take the pure-python path
_WALK = 3  # neighbour steps tried before testing all candidates of a grid cell


_neighbours = neighbours  # old private name (femnav.paths imports it)


@jit
def _grid_cells(live, i0, i1, shape, strides, origin, h, geo, grad_l1,
                tol):  # pragma: no cover - compiled
    d = shape.shape[0]
    n_grid = 1
    for k in range(d):
        n_grid *= shape[k]
    offsets = np.zeros(n_grid + 1, np.int64)
    best = np.full(n_grid, -np.inf)
    first = np.full(n_grid, -1, np.int64)
    lam = np.empty(d + 1)
    idx = np.empty(d, np.int64)
    for rnd in range(2):  # count, then fill (in simplex order within each cell)
        if rnd == 1:
            for g in range(n_grid):
                offsets[g + 1] += offsets[g]
            owner = np.empty(offsets[n_grid], np.int64)
            pos = offsets[:n_grid].copy()
        for s in range(live.shape[0]):
            c = live[s]
            for k in range(d):
                idx[k] = i0[s, k]
            while True:
                g = 0
                for k in range(d):
                    g += idx[k] * strides[k]
                total = 0.0
                mn = np.inf
                for q in range(d):
                    acc = 0.0
                    for k in range(d):
                        acc += geo[d + q * d + k, c] * (origin[k] + (idx[k] + 0.5) * h
                                                        - geo[k, c])
                    lam[q + 1] = acc
                    total += acc
                lam[0] = 1.0 - total
                keep = True
                for q in range(d + 1):
                    mn = min(mn, lam[q])
                    if lam[q] + 0.5 * h * (1 + 1e-6) * grad_l1[c, q] < -2 * tol:
                        keep = False
                if keep:
                    if rnd == 0:
                        offsets[g + 1] += 1
                    else:
                        owner[pos[g]] = c
                        pos[g] += 1
                        if mn > best[g]:
                            best[g] = mn
                            first[g] = c
                k = d - 1  # next grid cell of the box (last axis fastest)
                while k >= 0:
                    idx[k] += 1
                    if idx[k] <= i1[s, k]:
                        break
                    idx[k] = i0[s, k]
                    k -= 1
                if k < 0:
                    break
    return offsets, owner, first


@jit
def _cell_bary(x, j, geo, c, lam):  # pragma: no cover - compiled
    """Barycentrics of point ``x[j]`` in simplex ``c`` into ``lam``; their minimum (the
    arithmetic of :func:`~femnav._simplex.barycentric_columns`, in its order)."""
    d = x.shape[1]
    for i in range(d):
        acc = geo[c, d + i * d] * (x[j, 0] - geo[c, 0])
        for k in range(1, d):
            acc += geo[c, d + i * d + k] * (x[j, k] - geo[c, k])
        lam[i + 1] = acc
    acc = lam[1] + lam[2]
    for i in range(3, d + 1):
        acc += lam[i]
    lam[0] = 1.0 - acc
    mn = lam[0]
    for i in range(1, d + 1):  # np.minimum: NaN wins
        if lam[i] < mn or lam[i] != lam[i]:
            mn = lam[i]
    return mn


@jit
def _locate_points(x, origin, inv_h, shape, strides, first, geo, nbr, offsets, owner, tol,
                   n_walk, cells, bary):  # pragma: no cover - compiled
    """``PointLocator._locate_chunk`` compiled, one point at a time (the same choices:
    the grid cell's preferred simplex, ``n_walk`` steps across the face of the most
    negative barycentric, then the candidate with the largest smallest barycentric)."""
    d = x.shape[1]
    lam = np.empty(d + 1)
    for j in range(x.shape[0]):
        g = 0
        for k in range(d):
            s = (x[j, k] - origin[k]) * inv_h
            if not (s >= 0 and s < shape[k]):
                g = -1
                break
            g += int(s) * strides[k]
        if g < 0 or first[g] < 0:
            continue
        c = first[g]
        mn = _cell_bary(x, j, geo, c, lam)
        step = 0
        while not mn >= 0 and step < n_walk:
            face = 0
            for i in range(d, 0, -1):
                if lam[i] == mn:
                    face = i
            c = nbr[c, face]
            if c < 0:
                break
            step += 1
            mn = _cell_bary(x, j, geo, c, lam)
        if not (c >= 0 and mn >= 0):
            best, c = -np.inf, -1
            for r in range(offsets[g], offsets[g + 1]):
                mn = _cell_bary(x, j, geo, owner[r], lam)
                if mn > best:
                    best, c = mn, owner[r]
            if c < 0 or not best >= -tol:
                continue
            mn = _cell_bary(x, j, geo, c, lam)
        cells[j] = c
        for i in range(d + 1):
            bary[j, i] = lam[i]


locate_points = _locate_points  # the compiled single-point callers' name


class PointLocator:
    """Locate points in a triangle (2-D) or tetrahedron (3-D) mesh.

    Parameters
    ----------
    p : (n_nodes, d) float
        Node coordinates, ``d`` = 2 or 3.
    t : (n_cells, d+1) int
        Simplices; zero-volume ones are ignored (they contain no point).
    tol : float, optional
        A point is in a simplex when all its barycentrics are ``>= -tol``.
    grid_factor : float, optional
        Grid spacing over the mean simplex bounding-box size; default 0.5 for
        triangles and 0.75 for tetrahedra (at 1.37M tetrahedra 0.75 built the grid in
        3.3 s instead of 5.0 s and located 1e6 uniform points as fast, 0.96 s, in the
        same cells; 1.0 located them 1.6× slower).
    neighbours : (n_cells, d+1) int, optional
        The simplex across the face opposite each vertex, −1 on the boundary, when the
        caller has it (:func:`facet_neighbours`); computed from ``t`` otherwise.

    Attributes
    ----------
    p : (n_nodes, d) float
        Read-only copy of the nodes.
    t : (n_cells, d+1) int
        Read-only copy of the simplices.
    dim : int
        ``d``.
    """

    def __init__(self, p, t, *, tol=1e-10, grid_factor=None, neighbours=None):
        p, t = _check_mesh(p, t)
        d = self.dim = p.shape[1]
        if not (np.isfinite(tol) and tol >= 0):
            raise GeometryError(f"tol: expected a finite float >= 0, got {tol!r}")
        if grid_factor is None:
            grid_factor = 0.5 if d == 2 else 0.75
        if not (np.isfinite(grid_factor) and grid_factor > 0):
            raise GeometryError(f"grid_factor: expected a float > 0, got {grid_factor!r}")
        self.p, self.t, self._tol = p.copy(), t.copy(), float(tol)
        self.p.flags.writeable = self.t.flags.writeable = False
        v0, self._tinv, _, self._degenerate = _affine_maps(p, t, _DEGENERATE)
        if self._degenerate.all():
            raise GeometryError("t: all simplices have zero volume")
        # one column per simplex: v0 (d rows), then tinv row-major (d*d rows)
        self._geo = np.ascontiguousarray(np.hstack([v0, self._tinv.reshape(-1, d * d)]).T)
        if neighbours is None:
            self._nbr = _neighbours(t)
        else:
            self._nbr = np.array(neighbours, dtype=np.intp)
            if self._nbr.shape != t.shape:
                raise GeometryError(f"neighbours: expected shape {t.shape}, got {self._nbr.shape}")
        self._nbr[self._degenerate[self._nbr] & (self._nbr >= 0)] = -1  # never walk into them
        self._build_grid(np.flatnonzero(~self._degenerate), float(grid_factor))

    def _build_grid(self, live, factor):
        xs = self.p[self.t[live]]
        bmin, bmax = xs.min(axis=1), xs.max(axis=1)
        size = (bmax - bmin).max(axis=1)
        pad = (4 * self._tol + 1e-12) * size[:, None]
        lo, hi = self.p.min(axis=0), self.p.max(axis=0)
        h = max(factor * float(size.mean()), 1e-12 * float((hi - lo).max()))
        while True:  # shift by an irrational fraction of h (no alignment with
            origin = lo - 0.381966 * h  # structured meshes); cap for sparse meshes
            shape = (np.floor((hi - origin) / h) + 1).astype(np.intp)
            if np.prod(shape.astype(float)) <= 8 * live.size + 64:
                break
            h *= 1.25
        strides = np.r_[np.cumprod(shape[:0:-1])[::-1], 1].astype(np.intp)
        i0 = np.clip(np.floor((bmin - pad - origin) / h), 0, shape - 1).astype(np.int64)
        i1 = np.clip(np.floor((bmax + pad - origin) / h), 0, shape - 1).astype(np.int64)
        # one compiled pass per simplex over the grid cells of its box: the barycentrics
        # of each cell's centre drop the simplices that cannot meet the cell
        # (|lam_i(x) - lam_i(centre)| <= |grad lam_i|_1 h/2 in it) and pick, per cell,
        # the simplex containing its centre best
        grad_l1 = np.hstack([np.abs(self._tinv.sum(axis=1)).sum(1)[:, None],
                             np.abs(self._tinv).sum(axis=2)])
        self._offsets, owner, self._first = _grid_cells(
            np.ascontiguousarray(live, dtype=np.int64), i0, i1, shape.astype(np.int64),
            strides.astype(np.int64), np.asarray(origin, float), float(h),
            np.ascontiguousarray(self._geo), np.ascontiguousarray(grad_l1), self._tol)
        self._cells, self._origin, self._inv_h = owner, origin, 1.0 / h
        self._shape, self._strides = shape, strides
        self._py = (origin.tolist(), 1.0 / h, shape.astype(float).tolist(), strides.tolist())

    def _bary(self, xc, cand):
        """Barycentrics (list of d+1 ``(K,)``) of points ``xc`` (d arrays ``(K,)``)
        in simplices ``cand : (K,)``, and their minimum ``(K,)``."""
        return barycentric_columns(xc, np.take(self._geo, cand, axis=1))

    def locate(self, x):
        """Find the simplex containing each point.

        Parameters
        ----------
        x : (N, d) or (d,) float
            Query points; one point of shape ``(d,)`` counts as ``N = 1``.

        Returns
        -------
        cells : (N,) int
            Containing simplex, ``-1`` outside the mesh (and for NaN/inf).
        bary : (N, d+1) float
            Barycentric coordinates in ``cells``, NaN rows outside.
        """
        x = np.asarray(x, dtype=float)
        if x.ndim == 1 and x.shape[0] == self.dim:
            x = x[None]
        if x.ndim != 2 or x.shape[1] != self.dim:
            raise GeometryError(f"x: expected shape (N, {self.dim}) or ({self.dim},), "
                                f"got {x.shape}")
        if x.shape[0] <= _SMALL and not HAVE_NUMBA:
            return self._locate_small(x)
        cells = np.full(x.shape[0], -1, dtype=np.intp)
        bary = np.full((x.shape[0], self.dim + 1), np.nan)
        if HAVE_NUMBA:  # compiled, any batch (one point: ~2× the pure-python twin's speed)
            self._locate_compiled(x, cells, bary)
            return cells, bary
        for s in range(0, x.shape[0], _CHUNK):
            self._locate_chunk(x[s:s + _CHUNK], cells[s:s + _CHUNK], bary[s:s + _CHUNK])
        return cells, bary

    def _locate_chunk(self, x, cells_out, bary_out):
        s = (x - self._origin) * self._inv_h
        pts = np.flatnonzero(((s >= 0) & (s < self._shape)).all(axis=1))  # NaN: False
        cur = self._first[s[pts].astype(np.intp) @ self._strides]
        pts, cur, stuck = pts[cur >= 0], cur[cur >= 0], []
        for step in range(_WALK + 1):  # preferred simplex, then walk
            lam, mn = self._bary(x[pts].T, cur)
            hit = mn >= 0
            cells_out[pts[hit]] = cur[hit]
            bary_out[pts[hit]] = np.column_stack([lm[hit] for lm in lam])
            miss = np.flatnonzero(~hit)
            if step == _WALK or miss.size == 0:
                stuck.append(pts[miss])
                break
            face = np.zeros(miss.size, dtype=np.intp)
            for i in range(self.dim, 0, -1):
                face[lam[i][miss] == mn[miss]] = i
            nxt = self._nbr[cur[miss], face]
            stuck.append(pts[miss[nxt < 0]])
            pts, cur = pts[miss[nxt >= 0]], nxt[nxt >= 0]
        pts = np.concatenate(stuck)
        if pts.size == 0:
            return
        # all candidates of the grid cell, keep the one with the largest min barycentric
        g = s[pts].astype(np.intp) @ self._strides
        start = self._offsets[g]
        cnt = self._offsets[g + 1] - start
        seg = np.cumsum(cnt) - cnt
        rep = np.repeat(np.arange(pts.size), cnt)
        cand = self._cells[np.arange(rep.size) + np.repeat(start - seg, cnt)]
        lam, mn = self._bary(x[pts].T[:, rep], cand)
        best = np.maximum.reduceat(mn, seg)[rep]
        win = np.flatnonzero((mn == best) & (best >= -self._tol))
        win = win[np.r_[True, rep[win[1:]] != rep[win[:-1]]]] if win.size else win
        cells_out[pts[rep[win]]] = cand[win]
        bary_out[pts[rep[win]]] = np.column_stack([lm[win] for lm in lam])

    #: grid cells per axis of a tile of :meth:`spatial_order` (2D: 16 × 16 grid cells,
    #: about 60 simplices; 3D: 6 × 6 × 6, about 100)
    _TILE = {2: 16, 3: 6}

    def spatial_order(self, x: np.ndarray) -> np.ndarray | None:
        """A permutation ``(N,)`` of the points ``x : (N, d)`` that groups them by tiles of
        the locator's grid (None without numba).

        Located and evaluated in this order, neighbouring points meet the same simplices
        and vertices: on a 189k-triangle mesh, 1e6 uniform points were located 5× and
        evaluated 1.8× faster than in random order. Each point's arithmetic does not
        depend on the order, so the results are the same doubles.
        """
        if not HAVE_NUMBA:
            return None
        return tile_order(np.ascontiguousarray(x, dtype=float), np.asarray(self._origin, float),
                           float(self._inv_h), self._shape.astype(np.int64),
                           int(self._TILE.get(self.dim, 4)))

    def _locate_compiled(self, x, cells, bary):
        """:meth:`_locate_chunk` compiled (:func:`_locate_points`) into ``cells, bary``."""
        _locate_points(np.ascontiguousarray(x, dtype=float), *self.compiled_args(), cells, bary)

    def compiled_args(self) -> tuple:
        """The arrays and numbers :func:`_locate_points` takes after the points
        (``origin, inv_h, shape, strides, first, geo, nbr, offsets, cells, tol, n_walk``),
        for compiled callers that locate one point themselves."""
        if self._geo_rows is None:
            self._geo_rows = np.ascontiguousarray(self._geo.T)
            self._nbr64 = np.ascontiguousarray(self._nbr, dtype=np.int64)
            self._args = (np.asarray(self._origin, float), float(self._inv_h),
                          self._shape.astype(np.int64), self._strides.astype(np.int64),
                          np.ascontiguousarray(self._first, dtype=np.int64), self._geo_rows,
                          self._nbr64, self._offsets, self._cells, self._tol, _WALK)
        return self._args

    _geo_rows = None

    def _locate_small(self, x):
        """Pure-python twin of ``_locate_chunk`` (same arithmetic as
        :func:`~femnav._simplex.barycentric_columns`, same choices): one point in ~10 µs."""
        d, (origin, inv_h, shape, strides), rd = self.dim, self._py, range(self.dim)

        def bary(row, gr):
            dx = [row[k] - gr[k] for k in rd]
            lam = [sum([gr[d + i * d + k] * dx[k] for k in rd]) for i in rd]
            return [1.0 - sum(lam)] + lam

        cells, out = [], []
        for row in x.tolist():
            s = [(row[k] - origin[k]) * inv_h for k in rd]
            inside = all(0.0 <= s[k] < shape[k] for k in rd)  # False for NaN
            g = sum(int(s[k]) * strides[k] for k in rd) if inside else -1
            c = int(self._first[g]) if inside else -1
            bc, bl = -1, None
            for step in range(_WALK + 1 if c >= 0 else 0):
                lam = bary(row, self._geo[:, c].tolist())
                mn = min(lam)
                if mn >= 0:
                    bc, bl = c, lam
                    break
                face = lam.index(mn, 1) if mn in lam[1:] else 0
                c = int(self._nbr[c, face]) if step < _WALK else -1
                if c < 0:
                    break
            if bc < 0 and inside and self._first[g] >= 0:  # all candidates of the cell
                cand = self._cells[self._offsets[g]:self._offsets[g + 1]].tolist()
                lams = [bary(row, gr) for gr in self._geo[:, cand].T.tolist()]
                mins = [min(lam) for lam in lams]
                if max(mins) >= -self._tol:
                    bc = mins.index(max(mins))
                    bc, bl = cand[bc], lams[bc]
            cells.append(bc)
            out.append(bl if bc >= 0 else [np.nan] * (d + 1))
        return np.array(cells, dtype=np.intp), np.array(out, dtype=float).reshape(-1, d + 1)

    def contains(self, x):
        """``(N,) bool``: whether each point of ``x : (N, d)`` lies in the mesh."""
        return self.locate(x)[0] >= 0

    def interpolate(self, x, values):
        """Evaluate P1 nodal ``values : (n_nodes,) or (n_nodes, k)`` at
        ``x : (N, d)``; returns ``(N,)`` or ``(N, k)`` with NaN outside."""
        values = _check_nodal(values, self.p.shape[0], "values")
        return interpolate_p1(self.t, *self.locate(x), values)

    def cell_gradients(self, u):
        """``(n_cells, d)`` P1 gradients of ``u : (n_nodes,)`` (NaN on zero-volume cells)."""
        grad = _grads(self.t, self._tinv, _check_nodal(u, self.p.shape[0], "u", vector=False))
        grad[self._degenerate] = np.nan
        return grad

    def gradient(self, x, u):
        """Piecewise-constant P1 gradient ``(N, d)`` of ``u : (n_nodes,)`` at
        ``x : (N, d)``, NaN rows outside."""
        u = _check_nodal(u, self.p.shape[0], "u", vector=False)
        cells = self.locate(x)[0]
        out = np.full((cells.size, self.dim), np.nan)
        out[cells >= 0] = _grads(self.t[cells[cells >= 0]], self._tinv[cells[cells >= 0]], u)
        return out
