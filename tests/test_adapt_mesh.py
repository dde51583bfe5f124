"""Size fields finer than the chord gap at curved parts (mesh_world(size=), issue 21).

A curved part is cut into chords of length h whose vertices lie on the curve;
vertices the mesher inserts on a chord are projected onto the curve, by up to
the gap h²/(8R). Where the size field asks for cells smaller than that gap the
projected vertices used to pass their neighbours and the mesh folded (an
obstacle of radius 0.5 at h = 0.3, size 0.01: 360 folded edges, the cells'
area 0.3 % over the free space). The curved chords are now split to the size
field before meshing. Checked from the mesh's geometry alone: no interior edge
has both its cells on one side, the cells' areas add up to the area the
boundary encloses, and the boundary vertices lie on their circles.
"""

import numpy as np
import pytest

import femnav as fn
from femnav.mesh import mesh_world

R, C = 0.5, np.array([2.5, 1.5])
WORLD = fn.World(fn.box((0, 0), (4, 3)), obstacles={"disc": fn.disc(tuple(C), R)},
                 goals={"goal": fn.disc((0.8, 1.5), 0.1)})


def fine_at_disc(s, band=0.1, h=0.3):
    def size(x):
        return np.where(np.abs(np.linalg.norm(x - C, axis=1) - R) < band, s, h)
    return size


def folded_edges(wm):
    """Interior edges whose two cells lie on the same side of the edge's line."""
    m = wm.mesh
    p, t, f, f2t = m.p.T, m.t.T, m.facets, m.f2t
    inner = f2t[1] >= 0
    a, b = p[f[0, inner]], p[f[1, inner]]

    def side(cells):
        o = t[cells].sum(axis=1) - f[0, inner] - f[1, inner]
        u, v = b - a, p[o] - a
        return np.sign(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])

    return int(np.sum(side(f2t[0, inner]) * side(f2t[1, inner]) >= 0))


def areas(wm):
    """Sum of the cells' |areas| and the area the boundary facets enclose (each
    facet oriented with its cell on the left: shoelace)."""
    m = wm.mesh
    p, t = m.p.T, m.t.T
    e1, e2 = p[t[:, 1]] - p[t[:, 0]], p[t[:, 2]] - p[t[:, 0]]
    cells = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]).sum()
    bf = np.flatnonzero(m.f2t[1] < 0)
    a, b = m.facets[0, bf], m.facets[1, bf]
    o = t[m.f2t[0, bf]].sum(axis=1) - a - b
    u, v = p[b] - p[a], p[o] - p[a]
    left = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0] > 0
    a, b = np.where(left, a, b), np.where(left, b, a)
    enclosed = 0.5 * np.sum(p[a, 0] * p[b, 1] - p[b, 0] * p[a, 1])
    return cells, enclosed


@pytest.mark.parametrize("s", [0.02, 0.01, 0.004])
def test_fine_size_at_a_curved_obstacle_does_not_fold(s):
    wm = mesh_world(WORLD, 0.3, size=fine_at_disc(s))
    assert folded_edges(wm) == 0
    cells, enclosed = areas(wm)
    assert abs(cells - enclosed) <= 1e-12 * cells
    # the free space: box − disc − goal, up to the chords' segments (below 1e-3 here)
    assert abs(cells - (12 - np.pi * R**2 - np.pi * 0.01)) < 0.02
    # the disc's boundary: vertices on the circle, chords split to the size field
    m = wm.mesh
    e = m.facets[:, m.boundaries["disc"]]
    r = np.linalg.norm(m.p.T[np.unique(e)] - C, axis=1)
    assert np.abs(r - R).max() < 1e-9
    chord = np.linalg.norm(m.p[:, e[0]] - m.p[:, e[1]], axis=0)
    assert chord.max() <= 1.05 * s  # evenly along the chord, then projected: 3 % longer
    assert set(m.boundaries) == {"wall", "disc", "goal"}


@pytest.mark.parametrize("mesher", ["cdt", "gmsh"])
def test_other_meshers_and_an_anisotropic_metric(mesher):
    import importlib

    importlib.import_module({"cdt": "pythoncdt", "gmsh": "gmsh"}[mesher])  # test dependencies
    wm = mesh_world(WORLD, 0.3, size=fine_at_disc(0.01), mesher=mesher)
    assert folded_edges(wm) == 0
    sig = np.array([[2.0, 0.6], [0.6, 0.8]])
    wa = mesh_world(WORLD, 0.3, size=fine_at_disc(0.01), sigma=sig)
    assert folded_edges(wa) == 0
    cells, enclosed = areas(wa)
    assert abs(cells - enclosed) <= 1e-12 * cells


def test_a_p1_solve_on_the_fine_mesh_keeps_the_maximum_principle():
    """The adaptive loop's use: a screened solve on such a mesh (an M-matrix, Ψ in (0, 1])."""
    p = fn.NavigationProblem(WORLD, sigma=1.0, lam=0.5, alpha=1.0,
                             costs={"goal": 0.0, "obstacle": 10.0, "wall": 10.0})
    f = fn.solve(p, mesh=mesh_world(WORLD, 0.3, size=fine_at_disc(0.005)))
    assert f.info["m_matrix"]
    assert np.all(f.V >= -1e-12) and np.all(f.V <= 10.0 + 1e-9)
