"""World3D.from_voxels: marching cubes against exact spheres and boxes."""

import numpy as np
import pytest

import femnav as fn

R = 0.08  # voxel size
N = 20  # voxels per axis: the box [0, 1.6]³
C = np.array([0.8, 0.8, 0.8])


def _centres():
    ax = (np.arange(N) + 0.5) * R
    return np.meshgrid(ax, ax, ax, indexing="ij")


def _shell_v(r, a, b, lam, kappa, phi_a, phi_b):
    """Exact V on the spherical shell a < r < b: Ψ = (A e^{κr} + B e^{−κr}) / r."""
    M = np.array([[np.exp(kappa * a) / a, np.exp(-kappa * a) / a],
                  [np.exp(kappa * b) / b, np.exp(-kappa * b) / b]])
    A, B = np.linalg.solve(M, [np.exp(-phi_a / lam), np.exp(-phi_b / lam)])
    return -lam * np.log((A * np.exp(kappa * r) + B * np.exp(-kappa * r)) / r)


def test_voxelised_sphere_matches_the_exact_shell_within_a_voxel():
    """Free space = a voxelised ball of radius b around a goal ball of radius a: V lies
    between the exact shells of outer radius b ± R (the marching-cubes surface lies
    within √3/2 voxel of the sphere) and near the exact b."""
    a, b, lam, sigma, alpha, phi = 0.2, 0.7, 0.5, 1.0, 1.0, 3.0
    X, Y, Z = _centres()
    vox = (X - C[0]) ** 2 + (Y - C[1]) ** 2 + (Z - C[2]) ** 2 >= b ** 2
    w = fn.World3D.from_voxels(vox, R, (0, 0, 0), goals={"g": fn.ball(C, a)})
    assert list(w.obstacles) == ["obstacle_0_0_0"]
    p = fn.NavigationProblem(w, sigma=sigma, lam=lam, alpha=alpha,
                             costs={"g": 0.0, "obstacle": phi, "wall": phi})
    f = fn.solve(p, h=R)
    kappa = np.sqrt(2 * alpha / (lam * sigma ** 2))
    rng = np.random.default_rng(0)
    d = rng.normal(size=(40, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    r = rng.uniform(a + 0.05, b - 1.5 * R, 40)
    V = f.value(C + r[:, None] * d)
    lo, mid, hi = (_shell_v(r, a, bb, lam, kappa, 0.0, phi) for bb in (b + R, b, b - R))
    assert np.all((V >= lo - 0.01) & (V <= hi + 0.01))
    assert np.all(np.abs(V - mid) <= 0.25 * (hi - lo) + 0.01), np.abs(V - mid).max()


def test_voxelised_box_keeps_its_faces_and_matches_the_exact_box_world():
    X, Y, Z = _centres()
    lo, hi = np.array([0.48, 0.48, 0.48]), np.array([1.12, 1.28, 1.12])  # on voxel faces
    inside = (X > lo[0]) & (X < hi[0]) & (Y > lo[1]) & (Y < hi[1]) & (Z > lo[2]) & (Z < hi[2])
    goals = {"g": fn.ball((0.25, 0.25, 0.25), 0.12)}
    w = fn.World3D.from_voxels(inside, R, (0, 0, 0), goals=goals)
    (name, solid), = w.obstacles.items()
    assert name == "obstacle_6_6_6"
    V, F = solid.args
    on_face = np.isclose(V, lo, atol=1e-9) | np.isclose(V, hi, atol=1e-9)
    assert np.all(on_face.any(axis=1) | (np.abs(V - np.clip(V, lo, hi)).max(axis=1) < 1e-9))
    side = hi - lo
    # each edge loses a prism of cross-section R²/8 (chamfers of half a voxel)
    chamfer = R ** 2 / 8 * 4 * side.sum()
    vol = solid.manifold(R).volume()
    assert abs(vol - (np.prod(side) - chamfer)) <= R ** 3, (vol, np.prod(side) - chamfer)
    exact = fn.World3D(fn.box3((0, 0, 0), (1.6, 1.6, 1.6)),
                       obstacles={"box": fn.box3(lo, hi)}, goals=goals)
    kw = dict(sigma=1.0, lam=0.5, alpha=1.0, costs={"g": 0.0, "obstacle": 3.0, "wall": 3.0})
    fv = fn.solve(fn.NavigationProblem(w, **kw), h=R)
    fe = fn.solve(fn.NavigationProblem(exact, **kw), h=R)
    x = np.random.default_rng(1).uniform(0.1, 1.5, (400, 3))
    far = (np.abs(x - np.clip(x, lo, hi)).max(axis=1) > 2 * R) & (np.linalg.norm(x - 0.25, axis=1) > 0.2)
    dv = np.abs(fv.value(x[far]) - fe.value(x[far]))
    assert np.quantile(dv, 0.9) < 0.03 and dv.max() < 0.1, (np.quantile(dv, 0.9), dv.max())


def test_inflate_grows_a_voxel_ball_by_the_radius():
    X, Y, Z = _centres()
    vox = (X - C[0]) ** 2 + (Y - C[1]) ** 2 + (Z - C[2]) ** 2 < 0.3 ** 2
    goals = {"g": (0.15, 0.15, 0.15, 0.1)}
    v0 = next(iter(fn.World3D.from_voxels(vox, R, (0, 0, 0), goals=goals).obstacles.values()))
    v1 = next(iter(fn.World3D.from_voxels(vox, R, (0, 0, 0), inflate=0.16,
                                          goals=goals).obstacles.values()))
    r0 = (v0.manifold(R).volume() * 3 / (4 * np.pi)) ** (1 / 3)
    r1 = (v1.manifold(R).volume() * 3 / (4 * np.pi)) ** (1 / 3)
    assert abs(r0 - 0.3) < R / 2 and abs(r1 - r0 - 0.16) < R / 2, (r0, r1)


@pytest.mark.parametrize("kwargs, match", [
    (dict(voxels=np.zeros((3, 3))), "3D"),
    (dict(voxels=np.full((3, 3, 3), 2.0)), r"voxels\[0, 0, 0\] = 2.0"),
    (dict(resolution=0.0), "resolution"),
    (dict(origin=(0, 0)), "origin"),
    (dict(inflate=-1.0), "inflate"),
    (dict(goals=None), "goals"),
    (dict(goals={"g": (0.05, 0.05, 0.05, 0.01)}), r"occupied voxel \(0, 0, 0\)"),
    (dict(goals={"g": (5.0, 0.05, 0.05, 0.01)}), "outside the voxel grid"),
])
def test_bad_voxel_inputs(kwargs, match):
    vox = np.zeros((4, 4, 4), bool)
    vox[0, 0, 0] = True
    args = dict(voxels=vox, resolution=0.1, origin=(0, 0, 0),
                goals={"g": (0.25, 0.25, 0.25, 0.05)})
    args.update(kwargs)
    with pytest.raises(fn.FemnavError, match=match):
        fn.World3D.from_voxels(args.pop("voxels"), args.pop("resolution"), args.pop("origin"),
                               **args)
