"""Configuration spaces with rotation (femnav.cspace): exact geometry, the periodic
θ mesh, the solve against exact solutions, and gradient paths around a nut."""


import numpy as np
import pytest
from exact import annulus_log_psi

import femnav as fn
from femnav.cspace import TWO_PI, CSpace, RigidRobot, solve_cspace
from femnav.mesh import mesh_world

PARAMS = dict(sigma=5.0, lam=0.1, alpha=0.02, costs={"goal": 0.0, "obstacle": 1.0, "wall": 1.0})
# box corners off the grid of the geometry's numbers: no mesh node lies exactly on a
# C-obstacle boundary, so exact labels cannot flip by rounding
DOMAIN = ((-3.1, -3.03), (3.07, 3.1))


def gripper(rotate=0.0):
    parts = [fn.rectangle((-0.3, -1.05), (0.0, 1.05)), fn.rectangle((0.0, 0.75), (1.2, 1.05)),
             fn.rectangle((0.0, -1.05), (1.2, -0.75))]
    return RigidRobot([p.rotate(rotate) for p in parts],
                      grasp=fn.rectangle((0.0, -0.75), (1.2, 0.75)).rotate(rotate))


NUT = fn.rectangle((-0.55, -0.55), (0.55, 0.55))


@pytest.fixture(scope="module")
def space():
    return CSpace(gripper(), DOMAIN, obstacles={"nut": NUT}, target="nut")


@pytest.fixture(scope="module")
def field(space):
    return solve_cspace(space, h=0.2, n_theta=24, **PARAMS)


def random_poses(space, n, seed, free=False):
    rng = np.random.default_rng(seed)
    b = space.bounds
    P = np.column_stack([rng.uniform(b[0], b[2], 4 * n), rng.uniform(b[1], b[3], 4 * n),
                         rng.uniform(-TWO_PI, 2 * TWO_PI, 4 * n)])
    return P[space.classify(P) == -1][:n] if free else P[:n]


def test_slices_agree_with_polygon_tests(space):
    """Minkowski slices (convex hulls) and the per-pose polygon tests are two codes."""
    P = random_poses(space, 3000, seed=5)
    th = np.round(P[:, 2], 1)  # a few hundred distinct θ, any value
    P[:, 2] = th
    lab = np.concatenate([space.label_slice(P[th == t, :2], t) for t in np.unique(th)])
    order = np.concatenate([np.flatnonzero(th == t) for t in np.unique(th)])
    assert np.array_equal(lab, space.classify(P[order]))
    free = space.classify(P) == -1
    assert free.sum() > 500 and (~free).sum() > 200
    d = space.slice_distance(P[free][:300])
    assert np.allclose(d, space.clearance(P[free][:300]), atol=1e-6)  # Clipper: 1e-8
    contain = CSpace(gripper(), DOMAIN, obstacles={"nut": NUT}, target="nut", goal_rule="contain")
    g = contain.part_names.index("grasp")
    lab_c = np.concatenate([contain.label_slice(P[th == t, :2], t) for t in np.unique(th)])
    assert np.array_equal(lab_c, contain.classify(P[order]))
    c, o = contain.in_goal(P), space.in_goal(P)
    assert np.all(o[c]) and c.sum() < o.sum()
    assert g == space.part_names.index("grasp")


def test_c_obstacle_classification_within_resolution(space, field):
    """Mesh labels of 10⁴ random poses vs the exact polygon test: a mismatch lies within
    the workspace motion to its labelling vertex (≤ ρ = h_xy + r h_θ) of the boundary."""
    nodes = field.mesh.nodes
    pick = np.random.default_rng(1).choice(len(nodes), 3000, replace=False)
    node_poses = space.from_scaled(nodes[pick])
    nut = space.part_names.index("nut")
    assert np.array_equal(field.mesh.labels[pick] == nut, space.collides(node_poses))

    P = random_poses(space, 10_000, seed=2)
    lab, node = field.label(P, return_node=True)
    exact = space.collides(P)
    wrong = np.flatnonzero(exact != (lab == nut))
    assert 0 < wrong.size < 0.05 * len(P)
    Q, vtx = P[wrong], space.from_scaled(nodes[node[wrong]])
    motion = space.motion_bound(Q, vtx)  # no robot point moves more between Q and its vertex
    assert motion.max() <= field.mesh.resolution + 1e-12
    assert np.all(space.collides(vtx) != exact[wrong])  # the vertex is of the other class
    free = ~exact[wrong]  # wrongly labelled obstacle: its clearance is below the motion
    assert np.all(space.clearance(Q[free]) <= motion[free] + 1e-12)
    d = boundary_motion(space, Q[~free], vtx[~free])  # wrongly labelled free
    assert np.all(d <= motion[~free] + 1e-9)


def boundary_motion(space, a, b, n=40):
    """Motion bound from colliding poses ``a`` to the contact on the way to free ``b``."""
    dth = np.mod(b[:, 2] - a[:, 2] + np.pi, TWO_PI) - np.pi
    lo, hi = np.zeros(len(a)), np.ones(len(a))
    for _ in range(n):
        mid = (lo + hi) / 2
        x = np.c_[a[:, :2] + mid[:, None] * (b[:, :2] - a[:, :2]), a[:, 2] + mid * dth]
        c = space.collides(x)
        lo, hi = np.where(c, mid, lo), np.where(c, hi, mid)
    return hi * space.motion_bound(a, b)


def test_periodic_seam_values_and_gradients(space, field):
    m = field.mesh
    n2, nt, per = m.n2, m.n_theta, TWO_PI * space.ell
    V, G = field.nav.V, field.nav.nodal_gradient
    assert np.array_equal(V[:n2], V[nt * n2:])
    assert np.abs(G[:n2] - G[nt * n2:]).max() <= 1e-12 * np.abs(G).max()
    xy = np.random.default_rng(3).uniform(-2.9, 2.9, (400, 2))
    v0, g0 = field.nav.value_and_gradient(np.c_[xy, np.zeros(400)])
    v1, g1 = field.nav.value_and_gradient(np.c_[xy, np.full(400, per)])
    assert np.abs(v0 - v1).max() < 1e-12 and np.abs(g0 - g1).max() < 1e-10
    # continuity across the seam: poses ±ε about θ = 0 (θ = −ε is taken as 2π − ε)
    eps = 1e-7
    below, above = np.c_[xy, np.full(400, -eps)], np.c_[xy, np.full(400, eps)]
    va, vb = field.value(below), field.value(above)
    lip = (np.abs(field.gradient(below, smooth=False)[:, 2])
           + np.abs(field.gradient(above, smooth=False)[:, 2]))
    assert np.all(np.abs(va - vb) <= eps * lip + 1e-12)
    assert np.abs(field.gradient(below) - field.gradient(above)).max() < 1e-4
    # the gripper rotated in its own frame by 7 layers: V(x, y, θ) = V_old(x, y, θ + β), the
    # same discrete problem up to the DOF order, so equal to the iterative solve's accuracy
    # (every Ψ to a relative POINTWISE_ERROR: V to λ·POINTWISE_ERROR; measured 2.7e−8)
    from femnav.linalg._krylov import POINTWISE_ERROR

    k = 7
    shifted = CSpace(gripper(360.0 * k / nt), DOMAIN, obstacles={"nut": NUT}, target="nut",
                     ell=space.ell)
    f2 = solve_cspace(shifted, h=0.2, n_theta=nt, **PARAMS)
    assert np.abs(f2.V.reshape(nt, n2) - np.roll(field.V.reshape(nt, n2), -k, axis=0)).max() \
        < POINTWISE_ERROR * PARAMS["lam"]


def test_gradient_paths_grasp_without_touching_the_nut(space, field):
    starts = random_poses(space, 50, seed=4, free=True)
    assert len(starts) == 50
    paths = field.descend(starts)
    assert [p.reason for p in paths] == ["goal"] * 50
    ends = np.array([p.poses[-1] for p in paths])
    assert np.all(space.in_goal(ends))
    # independent check: every step sampled densely, exact polygon overlap test
    s = np.linspace(0, 1, 17)[:, None, None]
    dense = np.vstack([(p.poses[:-1] + s * np.diff(p.poses, axis=0)).reshape(-1, 3) for p in paths])
    assert not space.collides(dense).any()
    assert min(p.min_clearance for p in paths) > 0
    # V decreases along every path
    assert all(np.all(np.diff(field.value(p.poses)) < 0) for p in paths)


def test_theta_independent_screened_annulus():
    """No obstacles, goal disc r < a, wall circle r = b (θ-independent): V(x, y, θ) is the
    annulus solution; the θ layers and the seam identification must not disturb it."""
    a, b, sigma, lam, alpha, wall = 0.5, 2.0, 1.0, 0.5, 0.3, 2.0
    world = fn.World(fn.disc((0, 0), b), goals={"goal": fn.disc((0, 0), a)})
    space = CSpace(RigidRobot([fn.rectangle((-0.2, -0.1), (0.3, 0.1))]), world)
    costs = {"goal": 0.0, "wall": wall}
    # LU: the discrete problem's θ-independence to rounding (an iterative solve would
    # give it to its own accuracy, λ·POINTWISE_ERROR)
    f = solve_cspace(space, sigma=sigma, lam=lam, alpha=alpha, costs=costs, h=0.12, n_theta=12,
                     solver="direct")
    kappa = np.sqrt(2 * alpha / (lam * sigma))
    exact = lambda r: -lam * annulus_log_psi(np.clip(r, a, b), a, b, 0.0, wall, lam, kappa)  # noqa
    V = f.V.reshape(f.mesh.n_theta, f.mesh.n2)
    assert np.ptp(V, axis=0).max() < 1e-10
    assert np.abs(V - exact(np.linalg.norm(f.mesh.p2, axis=1))).max() < 3e-3
    # the same discrete problem in 2D: the extrusion's P1/lumped equations reduce to it
    f2 = fn.solve(fn.NavigationProblem(world, sigma=sigma, lam=lam, alpha=alpha, costs=costs),
                  mesh=mesh_world(world, 0.12), fitted=False, solver="direct")
    assert np.abs(V[0] - f2.V).max() < 1e-9
    rng = np.random.default_rng(6)
    r, phi = rng.uniform(a + 0.05, 1.5, 500), rng.uniform(0, TWO_PI, 500)
    P = np.c_[r * np.cos(phi), r * np.sin(phi), rng.uniform(-20, 20, 500)]
    assert np.abs(f.value(P) - exact(r)).max() < 6e-3
    assert np.abs(f.gradient(P)[:, 2]).max() < 1e-10


