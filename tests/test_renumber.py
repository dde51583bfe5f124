"""Vertex renumbering for locality: the same mesh, neighbours near in memory."""

import numpy as np
import pytest

import femnav as fn
from femnav._simplex import locality_order, renumber, signed_volumes


def test_z_curve_order_of_a_grid():
    # a 4 × 4 grid: the Z-curve visits the quadrants lower-left, lower-right,
    # upper-left, upper-right, and the same inside each quadrant
    x, y = np.meshgrid(np.arange(4.0), np.arange(4.0))
    p = np.c_[x.ravel(), y.ravel()]
    order = locality_order(p)
    assert p[order][:4].tolist() == [[0, 0], [1, 0], [0, 1], [1, 1]]
    quad = (p[order] // 2) @ np.array([1, 2])
    assert quad.tolist() == sorted(quad.tolist())
    assert sorted(order.tolist()) == list(range(16))


@pytest.mark.parametrize("d", [2, 3])
def test_renumber_keeps_the_mesh(d):
    rng = np.random.default_rng(d)
    p = rng.random((200, d))
    from scipy.spatial import Delaunay

    t = Delaunay(p).simplices
    seg = t[:7, :2]
    q, s, seg2 = renumber(p, t, seg)
    # the same cells (as point sets), the same segments, the same orientation
    old = {frozenset(map(tuple, p[c])) for c in t}
    assert {frozenset(map(tuple, q[c])) for c in s} == old
    assert np.array_equal(q[seg2], p[seg])
    assert np.allclose(np.sort(np.abs(signed_volumes(q, s))),
                       np.sort(np.abs(signed_volumes(p, t))))
    assert np.all(np.diff(s.min(axis=1)) >= 0)  # cells by their first vertex


def test_meshes_come_out_local():
    """Triangle numbers inserted points in insertion order; femnav's meshes come back in
    Z-curve order: the mean index distance along edges is small against the mesh size."""
    from femnav.geometry import corridor_world

    world = corridor_world(1.5)
    wm = fn.mesh_world(world, h=0.05)
    f = wm.facets
    gap = np.abs(f[0].astype(np.int64) - f[1]).mean()
    assert gap < 0.02 * wm.mesh.nvertices, gap
    perm = np.random.default_rng(0).permutation(wm.mesh.nvertices)
    assert np.abs(perm[f[0]] - perm[f[1]]).mean() > 10 * gap  # a scattered order is not
