"""3D worlds: CSG and STL solids, tetrahedral meshes, 3D navigation functions.

Spherical shell a < r < b (goal ball inside a ball domain), Ψ = 1 on r = a,
Ψ = exp(−φ_b/λ) on r = b, exact radial solutions:

* Laplace: Ψ = A + B/r;
* screened: Ψ = (A e^{κr} + B e^{−κr})/r with κ = √(2α/(λσ²)).

L2 errors of Ψ on three meshes, fitted against h_eff = (|Ω|/n_tets)^{1/3}:

* P1 (lumped reaction; through ``femnav.solve`` and as plain Galerkin from its
  building blocks): rate ≈ 2.1–2.2.
* P2 on the straight-sided mesh: rate ≈ 1.5 here, bounded by the O(h²)
  inscribed-polyhedron geometry error (pre-asymptotic: manifold3d rounds
  sphere segment counts up to multiples of 4, so the facet size does not
  shrink exactly with h); we assert 1.2–2.3.
* P2 on the isoparametric mesh of :func:`p2_mesh3d` (vertices and edge
  midpoints of the ball surfaces projected onto the spheres): rate ≈ 3.
"""

from dataclasses import replace
from functools import lru_cache

import numpy as np
import pytest
import scipy.sparse.linalg as spla
from skfem import Functional

import femnav as fn
import femnav.geometry as g3
from femnav.mesh import mesh_world3d, p2_mesh3d

from femnav.fem import assemble, dirichlet_data, make_basis

A, B = 0.5, 1.0
SHELL = g3.World3D(g3.ball((0, 0, 0), B), goals={"goal": g3.ball((0, 0, 0), A)})
SHELL_VOLUME = 4 / 3 * np.pi * (B**3 - A**3)
LAM, PHI_B = 1.0, 1.0
H_P1 = (0.2, 0.14, 0.1)
H_P2 = (0.3, 0.22, 0.16)


def shell_exact(r, alpha):
    """Exact Ψ(r) on the shell with Ψ(a) = 1, Ψ(b) = exp(−φ_b/λ) (σ² = 1)."""
    r = np.clip(r, A, B)
    ga, gb = 1.0, np.exp(-PHI_B / LAM)
    if alpha == 0:
        c1 = (ga - gb) / (1 / A - 1 / B)
        return ga - c1 / A + c1 / r
    k = np.sqrt(2 * alpha / LAM)
    M = np.array([[np.exp(k * A) / A, np.exp(-k * A) / A], [np.exp(k * B) / B, np.exp(-k * B) / B]])
    c = np.linalg.solve(M, [ga, gb])
    return (c[0] * np.exp(k * r) + c[1] * np.exp(-k * r)) / r


def shell_problem(alpha):
    return fn.NavigationProblem(SHELL, sigma=1.0, lam=LAM, alpha=alpha,
                                costs={"goal": 0.0, "wall": PHI_B})


@lru_cache(maxsize=None)
def shell_mesh(h):
    return mesh_world3d(SHELL, h)


def l2_error(basis, psi, alpha):
    X = np.asarray(basis.global_coordinates())
    ex = shell_exact(np.sqrt((X**2).sum(axis=0)), alpha)
    return np.sqrt(Functional(lambda w: (w.u - w.ex) ** 2).assemble(
        basis, u=basis.interpolate(psi), ex=ex))


def rate(hs, errs):
    heff = [(SHELL_VOLUME / shell_mesh(h).mesh.nelements) ** (1 / 3) for h in hs]
    return np.polyfit(np.log(heff), np.log(errs), 1)[0]


def galerkin_p1(problem, wm):
    """P1 without the M-matrix correction, from femnav.solve's own building blocks."""
    basis = make_basis(wm, 1)
    Amat = assemble(problem, basis, lumped=True, upwind=False).tocsr()
    bd, phi = dirichlet_data(problem, wm, basis)
    inner = np.setdiff1d(np.arange(basis.N), bd)
    u = np.zeros(basis.N)
    u[bd] = np.exp(-phi / problem.lam)
    u[inner] = spla.spsolve(Amat[inner][:, inner].tocsc(), -Amat[inner][:, bd] @ u[bd])
    return basis, u


@pytest.mark.parametrize("alpha", [0.0, 2.0])
def test_shell_p1_rate(alpha):
    problem = shell_problem(alpha)
    errs = [l2_error(*galerkin_p1(problem, shell_mesh(h)), alpha) for h in H_P1]
    assert 1.7 <= rate(H_P1, errs) <= 2.6, errs
    assert errs[-1] < 5e-3


@pytest.mark.parametrize("alpha", [0.0, 2.0])
def test_shell_p1_rate_through_solve(alpha):
    problem = shell_problem(alpha)
    errs = [l2_error((f := fn.solve(problem, mesh=shell_mesh(h), order=1)).basis, f.psi, alpha)
            for h in H_P1]
    assert rate(H_P1, errs) >= 1.7, errs


def test_shell_p2_straight_rate():
    problem = shell_problem(0.0)
    errs = []
    for h in H_P2:
        # no curved facets recorded: straight-sided P2 (the default snaps to the spheres)
        wm = replace(shell_mesh(h), curve_facets=np.zeros(0, int))
        f = fn.solve(problem, mesh=wm, order=2, solver="amg")
        errs.append(l2_error(f.basis, f.psi, 0.0))
    assert 1.2 <= rate(H_P2, errs) <= 2.3, errs


@pytest.mark.parametrize("alpha", [0.0, 2.0])
def test_shell_p2_curved_rate(alpha):
    problem = shell_problem(alpha)
    errs = []
    for h in H_P2:
        f = fn.solve(problem, mesh=shell_mesh(h), order=2, solver="amg")  # snaps by default
        errs.append(l2_error(f.basis, f.psi, alpha))
    assert rate(H_P2, errs) >= 2.6, errs
    assert errs[-1] < 1e-3


def test_p2_mesh_nodes_on_spheres():
    wm = shell_mesh(0.3)
    M2 = p2_mesh3d(wm)
    bd = M2.dofs.get_facet_dofs(M2.boundary_facets()).flatten()
    r = np.linalg.norm(M2.doflocs[:, bd], axis=0)
    assert np.min(np.minimum(np.abs(r - A), np.abs(r - B))) < 1e-12
    assert np.max(np.minimum(np.abs(r - A), np.abs(r - B))) < 1e-12
    assert np.array_equal(M2.facets, wm.mesh.facets)  # same numbering, same boundaries
    assert set(M2.boundaries) == {"wall", "goal"}


# -- a CSG world: every boundary facet named, and named after what it lies on ---------
ROOM_LO, ROOM_HI = np.zeros(3), np.array([3.0, 2.0, 1.5])
PARTS = {
    "ball": g3.ball((0.8, 0.6, 0.7), 0.3),
    "crate": g3.box3((1.6, 0.0, 0.0), (2.1, 0.6, 0.5)),  # touches the floor and a wall
    "pipe": g3.capsule((0.5, 1.5, 0.4), (1.8, 1.5, 1.0), 0.15),
    "lamp": g3.cylinder((2.5, 1.4, 0.0), 0.12, 0.9) | g3.ball((2.5, 1.4, 1.0), 0.2),
}
GOAL_C, GOAL_R = np.array([2.6, 0.4, 1.1]), 0.2
CSG = g3.World3D(g3.box3(ROOM_LO, ROOM_HI), obstacles=PARTS,
                 goals={"dock": g3.ball(GOAL_C, GOAL_R)})


def box_surface_distance(x, lo, hi):
    inside = np.all((x >= lo) & (x <= hi), axis=1)
    d_in = np.min(np.c_[x - lo, hi - x], axis=1)
    d_out = np.linalg.norm(np.maximum(np.maximum(lo - x, x - hi), 0), axis=1)
    return np.where(inside, d_in, d_out)


def segment_distance(x, p0, p1):
    d = p1 - p0
    s = np.clip((x - p0) @ d / (d @ d), 0, 1)
    return np.linalg.norm(x - p0 - s[:, None] * d, axis=1)


def surface_distance(name, x):
    """Distance of x (N, 3) to the exact surface of a part."""
    if name == "wall":
        return box_surface_distance(x, ROOM_LO, ROOM_HI)
    if name == "ball":
        return np.abs(np.linalg.norm(x - (0.8, 0.6, 0.7), axis=1) - 0.3)
    if name == "crate":
        return box_surface_distance(x, np.array([1.6, 0, 0]), np.array([2.1, 0.6, 0.5]))
    if name == "pipe":
        return np.abs(segment_distance(x, np.array([0.5, 1.5, 0.4]),
                                       np.array([1.8, 1.5, 1.0])) - 0.15)
    if name == "lamp":
        q = x - (2.5, 1.4, 0.0)
        side = np.abs(np.hypot(q[:, 0], q[:, 1]) - 0.12)
        cap = np.where(np.hypot(q[:, 0], q[:, 1]) <= 0.12, np.abs(q[:, 2] - 0.9), np.inf)
        bulb = np.abs(np.linalg.norm(q - (0, 0, 1.0), axis=1) - 0.2)
        return np.minimum(np.minimum(side, cap), bulb)
    return np.abs(np.linalg.norm(x - GOAL_C, axis=1) - GOAL_R)


@pytest.mark.parametrize("refine", [0, 1])
def test_csg_boundary_names(refine):
    h = 0.15
    wm = mesh_world3d(CSG, h, refine=refine)
    m = wm.mesh
    named = np.concatenate(list(m.boundaries.values()))
    assert np.array_equal(np.sort(named), np.sort(m.boundary_facets()))
    assert len(np.unique(named)) == len(named)
    assert set(m.boundaries) == set(CSG.part_names)
    assert wm.part_class == {"wall": "wall", "ball": "obstacle", "crate": "obstacle",
                             "pipe": "obstacle", "lamp": "obstacle", "dock": "goal"}
    names = CSG.part_names
    for name, facets in m.boundaries.items():
        x = m.p.T[m.facets[:, facets].T]  # (k, 3, 3)
        d = surface_distance(name, x.reshape(-1, 3))
        curved = name in ("ball", "pipe", "lamp", "dock")
        assert np.max(d) < (h * 2**refine) ** 2 / 0.3 if curved else np.max(d) < 1e-9, name
        # a point just beyond each facet (outward from the free space) is in that part
        c = x.mean(axis=1)
        n = np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0])
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        inner = m.p.T[m.t.T[m.f2t[0, facets]]].mean(axis=1)
        n *= np.sign(np.einsum("ij,ij->i", c - inner, n))[:, None]
        beyond = CSG.part_at(c + 1e-6 * n)
        assert np.mean(beyond == names.index(name)) > 0.97, name
    # the crate's faces on the floor and on the wall y = 0 are not boundary
    crate = m.p.T[m.facets[:, m.boundaries["crate"]].T].mean(axis=1)
    assert not np.any(np.isclose(crate[:, 2], 0.0) | np.isclose(crate[:, 1], 0.0))


def test_part_at_and_validation():
    x = np.array([[0.8, 0.6, 0.7], [1.8, 0.3, 0.2], [2.6, 0.4, 1.1], [0.1, 0.1, 0.1],
                  [-1, 0, 0], [1.15, 1.5, 0.7]])
    assert CSG.part_at(x).tolist() == [1, 2, 5, -1, 0, 3]
    room = g3.box3((0, 0, 0), (1, 1, 1))
    with pytest.raises(fn.GeometryError, match="goals\\['g'\\].*outside the domain"):
        g3.World3D(room, goals={"g": g3.ball((1.0, 0.5, 0.5), 0.2)})
    with pytest.raises(fn.GeometryError, match="goals\\['g'\\] lies inside an obstacle"):
        g3.World3D(room, obstacles={"o": g3.ball((0.5, 0.5, 0.5), 0.4)},
                   goals={"g": g3.ball((0.5, 0.5, 0.5), 0.1)})
    with pytest.raises(fn.GeometryError, match="no free space"):
        g3.World3D(room, obstacles={"o": g3.box3((-1, -1, -1), (2, 2, 2)) - g3.ball((.5,) * 3, .1)},
                   goals={"g": g3.ball((0.5, 0.5, 0.5), 0.1)})
    with pytest.raises(fn.GeometryError, match="radius"):
        g3.ball((0, 0, 0), -1.0)
    with pytest.raises(fn.MeshError, match="max_elements"):
        mesh_world3d(CSG, 0.005)


def test_solids_exact_offsets_and_transforms():
    c = g3.capsule((0, 0, 0), (1, 0, 0), 0.2).offset(0.1)
    assert abs(c.volume(0.01) - (np.pi * 0.09 + 4 / 3 * np.pi * 0.027)) < 2e-3
    assert c.contains(np.array([[0.5, 0.29, 0], [0.5, 0.31, 0]])).tolist() == [True, False]
    b = g3.box3((0, 0, 0), (1, 1, 1)).offset(0.1)  # Minkowski with a faceted ball
    assert abs(b.volume(0.02) - (1 + 0.6 + 0.03 * np.pi + 4 / 3 * np.pi * 1e-3)) < 5e-3
    r = g3.box3((0, 0, 0), (2, 1, 1)).rotate(90, axis=(0, 0, 1))
    assert np.allclose(r.bounds(), (-1, 0, 0, 0, 2, 1), atol=1e-12)
    assert g3.ball((1, 1, 1), 1).scale(2).contains(np.array([2.0, 2, 3.9]))[0]


def write_box_stl(path, drop=0, flip=False):
    import trimesh

    tm = trimesh.creation.box(extents=(0.4, 0.4, 0.4))
    faces = tm.faces[drop:]
    if flip:
        faces = faces[:, ::-1]
    trimesh.Trimesh(tm.vertices + 0.5, faces, process=False).export(path)
    return path


def test_stl_obstacle(tmp_path):
    good = g3.mesh_from_file(write_box_stl(tmp_path / "crate.stl"))
    inverted = g3.mesh_from_file(write_box_stl(tmp_path / "inside_out.stl", flip=True))
    for s in (good, inverted):
        assert abs(s.volume() - 0.064) < 1e-6  # STL stores float32
        assert s.contains(np.array([[0.5, 0.5, 0.5], [0.75, 0.5, 0.5]])).tolist() == [True, False]
    with pytest.raises(fn.GeometryError, match="broken.stl.*not watertight"):
        g3.mesh_from_file(write_box_stl(tmp_path / "broken.stl", drop=2))
    with pytest.raises(fn.GeometryError, match="missing.stl"):
        g3.mesh_from_file(tmp_path / "missing.stl")


def test_anisotropic_mesh_suits_sigma():
    """Meshing in y = Σ^{-1/2}x cuts the positive off-diagonals of the P1 matrix."""
    world = g3.World3D(g3.box3((0, 0, 0), (2, 2, 2)), goals={"g": g3.ball((1, 1, 1), 0.3)})
    S = np.diag([4.0, 1.0, 0.25])
    problem = fn.NavigationProblem(world, sigma=S)
    frac = []
    for sig in (None, S):
        wm = mesh_world3d(world, 0.35, sigma=sig)
        C = assemble(problem, make_basis(wm, 1), upwind=False).tocoo()
        off = C.row != C.col
        frac.append(np.mean(C.data[off] > 1e-12 * np.abs(C.data).max()))
    assert frac[1] < frac[0] - 0.04, frac


def descend(field, x0, goal_index, world, step=0.05, max_steps=1500):
    """Normalised explicit Euler on −∇V with step halving when V does not decrease."""
    x, path = np.asarray(x0, float), [np.asarray(x0, float)]
    v = field.value(x)
    for _ in range(max_steps):
        g = field.gradient(x)
        y = x - step * g / max(np.linalg.norm(g), 1e-300)
        if world.part_at(y[None])[0] == goal_index:
            return np.array(path + [y]), True
        vy = field.value(y)
        if not np.isfinite(vy) or vy >= v:
            step /= 2
            if step < 1e-5:
                break
            continue
        x, v = y, vy
        path.append(x)
    return np.array(path), False


def test_gradient_path_reaches_goal_and_export(tmp_path):
    world = g3.World3D(g3.box3((0, 0, 0), (3, 1.5, 1.5)),
                       obstacles={"wall_a": g3.box3((1.3, 0, 0), (1.6, 1.1, 1.5))},
                       goals={"goal": g3.ball((2.6, 0.4, 0.6), 0.2)})
    problem = fn.NavigationProblem(world, sigma=0.5, lam=0.5, alpha=1.0,
                                   costs={"goal": 0.0, "obstacle": 10.0, "wall": 10.0})
    field = fn.solve(problem, h=0.15)
    path, ok = descend(field, (0.3, 0.4, 0.6), world.part_names.index("goal"), world)
    assert ok
    assert np.all(world.part_at(path[:-1]) == -1)  # never through the obstacle
    assert path[:, 1].max() > 1.1  # it went round the wall, through the gap
    out = tmp_path / "room.vtu"
    field.save(out)
    import meshio

    m = meshio.read(out)
    assert m.cells_dict["tetra"].shape == (field.mesh.nelements, 4)
    assert np.allclose(m.point_data["V"], field.V[:field.mesh.nvertices])




def test_tetgen_keeps_the_element_budget():
    """A 2e-3 gap at h = 0.3: the volume estimate passes, TetGen's Steiner cap stops
    the mesher; a returned mesh never exceeds max_elements, and the time is bounded."""
    import time
    world = fn.World3D(fn.box3((0, 0, 0), (2, 2, 2)),
                       obstacles={"a": fn.box3((0.3, 0.3, 0.3), (1, 1.7, 1.7)),
                                  "b": fn.box3((1.002, 0.3, 0.3), (1.7, 1.7, 1.7))},
                       goals={"g": fn.ball((1.8, 1.8, 1.8), 0.1)})
    for budget in (4000, 20_000):
        t0 = time.perf_counter()
        try:
            wm = fn.mesh_world3d(world, 0.3, max_elements=budget)
        except fn.MeshError as exc:
            assert "max_elements" in str(exc)
        else:
            assert wm.mesh.nelements <= budget
        assert time.perf_counter() - t0 < 30
    for kw in ({"min_ratio": 1.0}, {"min_dihedral": 25.0}, {"min_ratio": float("nan")},
               {"max_elements": 0}):
        with pytest.raises(fn.MeshError):
            fn.mesh_world3d(world, 0.3, **kw)


@pytest.mark.parametrize("refine", [0, 1, 2])
def test_boundary_vertices_lie_on_the_exact_spheres(refine):
    """The mesher's points on curved facets and every split's midpoints are projected onto
    the spheres (boundary caps removed first). Without it 41-54 % of the outer sphere's
    vertices were off it at h = 0.1, by up to twice the chord error, and the volume was
    the chord polyhedron's."""
    from femnav._simplex import signed_volumes

    wm = mesh_world3d(SHELL, 0.1, refine=refine)
    m = wm.mesh
    for name, rad in (("wall", B), ("goal", A)):
        v = np.unique(m.facets[:, m.boundaries[name]])
        on = np.abs(np.linalg.norm(m.p[:, v], axis=0) - rad) < 1e-9
        assert on.mean() > 0.85, (name, on.mean())
    vol = signed_volumes(m.p.T, m.t.T) / 6
    assert vol.min() > 0
    # near the volume of chords of size h (≈ area · h²/(8R) per sphere), not of the size
    # TetGen met (h·2^refine): measured 0.98 / 1.77 / 2.86 of it, and 1.52 / 4.13 / 9.50
    # with only the midpoints projected
    chord = 4 * np.pi * (B**2 * 0.1**2 / (8 * B) - A**2 * 0.1**2 / (8 * A))
    assert abs(vol.sum() - SHELL_VOLUME) < (1.2, 2.2, 3.5)[refine] * chord, vol.sum()


def test_auto_refine_switches_at_the_estimate(monkeypatch):
    """refine="auto" (the default) meshes at h below AUTO_REFINE_TETS estimated tets, at
    2h split into 8 above, at 4h split twice above AUTO_REFINE2_TETS; a bad refine is a
    MeshError."""
    import femnav.mesh._tetgen as tg

    def tetgen_tets(wm):  # boundary caps are removed before the splits
        return wm.stats["n_tetgen"] - wm.stats["n_caps"]

    small = mesh_world3d(SHELL, 0.1)
    assert small.stats["refine"] == 0 and tetgen_tets(small) == small.mesh.nelements
    est = small.stats["estimated_elements"]
    monkeypatch.setattr(tg, "AUTO_REFINE_TETS", est / 2)
    split = mesh_world3d(SHELL, 0.1)
    assert split.stats["refine"] == 1 and split.mesh.nelements == 8 * tetgen_tets(split)
    monkeypatch.setattr(tg, "AUTO_REFINE2_TETS", est / 1.5)
    split2 = mesh_world3d(SHELL, 0.1)
    assert split2.stats["refine"] == 2 and split2.mesh.nelements == 64 * tetgen_tets(split2)
    # the same mesh size: within the estimate's spread of the direct one
    for wm in (split, split2):
        assert 0.5 < wm.mesh.nelements / small.mesh.nelements < 2
    for bad in ("yes", -1, 1.5):
        with pytest.raises(fn.MeshError):
            mesh_world3d(SHELL, 0.25, refine=bad)
