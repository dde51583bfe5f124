"""Numerics you can trust: discrete maximum principle and the full dynamic range.

* M-matrix: the P1 matrix has off-diagonals ≤ 0 and row sums ≥ 0, so Ψ > 0
  and V has no interior local minimum, also for strongly anisotropic Σ, for
  κh ≥ 4 and for a drift with Péclet number ≥ 100.
* Dynamic range: V keeps ≤ 1 % relative error where Ψ is far below 1e−308
  (screened annulus with κ(b − a) = 2000 and a wall cost φ/λ = 2000),
  compared with the exact V in log form.
"""

import importlib

import numpy as np
import pytest
import scipy.sparse as sp
from exact import annulus_log_psi

import femnav as fn

S = importlib.import_module("femnav.fem")

WORLD = fn.World(
    fn.box((0, 0), (4, 3)),
    obstacles={"disc": fn.disc((1.2, 1.5), 0.5), "star": fn.star((2.8, 1.2), 0.6, 0.3, 5),
               "bar": fn.rectangle((1.9, 2.2), (2.3, 3.5))},
    goals={"goal": fn.disc((3.6, 2.6), 0.2)},
)
ROT = np.array([[np.cos(0.5), -np.sin(0.5)], [np.sin(0.5), np.cos(0.5)]])


def no_interior_local_minimum(field):
    """Every interior node has a mesh neighbour with smaller V (up to rounding)."""
    m = field.mesh
    inner = np.setdiff1d(np.arange(m.nvertices), m.boundary_nodes())
    e = m.facets
    V = field.V[: m.nvertices]
    nmin = np.full(m.nvertices, np.inf)
    np.minimum.at(nmin, e[0], V[e[1]])
    np.minimum.at(nmin, e[1], V[e[0]])
    bad = nmin[inner] > V[inner] + 1e-12 * np.abs(V).max()
    return not np.any(bad), int(np.sum(bad))


def interior_rows(problem, field, **kw):
    """The assembled matrix, its interior rows, and their off-diagonal entries among interior DOFs."""
    A = S.assemble(problem, field.basis, **kw)
    bd, _ = S.dirichlet_data(problem, field.wmesh, field.basis)
    inner = np.setdiff1d(np.arange(field.basis.N), bd)
    Aii = A[inner][:, inner].tocoo()
    return A, inner, Aii.data[Aii.row != Aii.col]


def m_matrix(problem, field):
    A, inner, off = interior_rows(problem, field)
    rowsum = np.asarray(A[inner].sum(axis=1)).ravel()
    return off.max() <= 0 and rowsum.min() >= -1e-10 * abs(A).max()


CASES = {
    "anisotropic_10": dict(sigma=ROT @ np.diag([2.0, 0.2]) @ ROT.T, lam=1.0),
    "screened_kh_4": dict(sigma=1.0, lam=0.5, alpha=800.0),  # κ = 56.6, h ≈ 0.08 → κh ≥ 4
    "peclet_100": dict(sigma=0.1, lam=1.0,
                       drift=lambda x: np.c_[2.0 + 0.5 * np.sin(3 * x[:, 1]), 1.5 + 0 * x[:, 0]]),
}


@pytest.mark.parametrize("name", list(CASES))
def test_maximum_principle(name):
    kw = CASES[name]
    problem = fn.NavigationProblem(WORLD, costs={"goal": 0.0, "obstacle": 5.0, "wall": 8.0}, **kw)
    field = fn.solve(problem, h=0.1)
    if name == "screened_kh_4":
        kappa = np.sqrt(2 * 800.0 / 0.5)
        e = field.mesh.p[:, field.mesh.facets]
        assert kappa * np.median(np.linalg.norm(e[:, 0] - e[:, 1], axis=0)) >= 4
    if name == "peclet_100":
        # Péclet number |f| L / σ² of the problem as solved: the drift evaluated at the
        # mesh nodes (median speed, as the median edge above), L the domain's extent,
        # σ² the largest eigenvalue of Σ (measured: 2.67 · 4 / 0.1 ≈ 107)
        x = field.mesh.p.T
        speed = np.median(np.linalg.norm(problem.drift_at(x), axis=1))
        assert speed * np.ptp(x, axis=0).max() / np.linalg.eigvalsh(problem.sigma).max() >= 100
        # and the drift dominates at the mesh scale: on this very mesh plain Galerkin has
        # positive interior off-diagonals (measured: 3122 of 9868), so the M-matrix
        # asserted below is the upwinding's doing, not the mesh's
        _, _, off = interior_rows(problem, field, upwind=False)
        assert np.mean(off > 0) > 0.1
    assert m_matrix(problem, field)
    assert np.all(np.isfinite(field.V)) and np.all(field.psi > 0)
    ok, bad = no_interior_local_minimum(field)
    assert ok, f"{bad} interior local minima"


def test_plain_galerkin_breaks_the_principle():
    """The check above can fail: without upwinding the drift case has positive off-diagonals."""
    kw = CASES["peclet_100"]
    problem = fn.NavigationProblem(WORLD, **kw)
    basis = S.make_basis(fn.mesh_world(WORLD, 0.1), 1)
    A = S.assemble(problem, basis, upwind=False).tocoo()
    assert A.data[A.row != A.col].max() > 0


A_IN, B_OUT = 0.5, 1.5
ANNULUS = fn.World(fn.disc((0, 0), B_OUT), goals={"goal": fn.disc((0, 0), A_IN)})


@pytest.mark.parametrize("solver", ["direct", "amg"])
def test_dynamic_range_screened(solver):
    lam = 1.0
    kappa = 2000.0 / (B_OUT - A_IN)
    problem = fn.NavigationProblem(ANNULUS, sigma=1.0, lam=lam, alpha=0.5 * kappa**2 * lam,
                                   costs={"goal": 0.0, "wall": 2000.0 * lam})
    field = fn.solve(problem, h=0.04, solver=solver)
    x = field.mesh.p.T
    r = np.linalg.norm(x, axis=1)
    Vex = -lam * annulus_log_psi(np.clip(r, A_IN, B_OUT), A_IN, B_OUT, 0.0, 2000.0, lam, kappa)
    tiny = Vex / lam > 745  # Ψ below the smallest subnormal double
    assert tiny.sum() > 1000
    assert np.all(np.isfinite(field.V)) and np.all(field.psi >= 0)
    rel = np.abs(field.V[tiny] - Vex[tiny]) / Vex[tiny]
    assert rel.max() <= 0.01, rel.max()
    # and at arbitrary points, not only at nodes
    pts = np.c_[np.linspace(0.9, 1.45, 50), np.zeros(50)]
    Vp = -lam * annulus_log_psi(np.linalg.norm(pts, axis=1), A_IN, B_OUT, 0.0, 2000.0, lam, kappa)
    assert np.max(np.abs(field.value(pts) - Vp) / Vp) <= 0.01


def test_dynamic_range_costs():
    """Laplace with goal and wall costs φ/λ = 1500 and 2000: Ψ < 1e−308 everywhere."""
    lam = 0.01
    problem = fn.NavigationProblem(ANNULUS, sigma=1.0, lam=lam,
                                   costs={"goal": 1500 * lam, "wall": 2000 * lam})
    field = fn.solve(problem, h=0.05)
    r = np.linalg.norm(field.mesh.p.T, axis=1)
    Vex = -lam * annulus_log_psi(np.clip(r, A_IN, B_OUT), A_IN, B_OUT, 15.0, 20.0, lam, 0.0)
    assert np.all(field.psi == 0)  # underflows, yet V is right
    inner = np.setdiff1d(np.arange(field.mesh.nvertices), field.mesh.boundary_nodes())
    assert np.max(np.abs(field.V - Vex)[inner] / Vex[inner]) <= 0.01


def test_fitted_reaction_is_consistent_and_exact_for_plane_waves():
    """Small κh: the fitted reaction equals the lumped mass; plane waves are exact."""
    problem = fn.NavigationProblem(ANNULUS, sigma=1.0, lam=1.0, alpha=0.5)
    basis = S.make_basis(fn.mesh_world(ANNULUS, 0.05), 1)
    parts = S.assemble_parts(problem, basis)
    x = basis.doflocs.T
    k_small = np.tile([0.6, 0.8], (len(x), 1)) * 1e-3
    inner = np.setdiff1d(np.arange(len(x)), basis.get_dofs().all())
    r = S.fitted_reaction(parts["D"], x, k_small, np.zeros(len(x)))
    m = parts["M"].diagonal() / problem.alpha  # lumped mass
    qk = 0.5 * np.sum(k_small[0] ** 2)
    assert np.allclose(r[inner], qk * m[inner], rtol=2e-2)
    k = np.tile([30.0, 40.0], (len(x), 1))  # |k| h = 2.5
    r = S.fitted_reaction(parts["D"], x, k, np.zeros(len(x)))
    psi = np.exp(-x @ k[0])
    res = (parts["D"] + sp.diags(r)) @ psi
    assert np.max(np.abs(res[inner]) / (r[inner] * psi[inner])) < 1e-8
    # plain lumping is off for such a wave (1D: by the factor 2(cosh x − 1)/x² = 1.64
    # at x = |k|h = 2.5; it grows like e^x/x²)
    lumped = 0.5 * 2500 * m
    assert np.median(r[inner] / lumped[inner]) > 1.15


@pytest.mark.parametrize("dim", [2, 3])
def test_fast_p1_matrices_match_scikit_fem(dim):
    import skfem
    from skfem import BilinearForm, asm

    mesh = skfem.MeshTri.init_circle(4) if dim == 2 else skfem.MeshTet().refined(3)
    Sig = np.array([[2.0, 0.3], [0.3, 0.5]]) if dim == 2 else np.diag([2.0, 1.0, 0.5])
    D, m = S.p1_diffusion_and_mass(mesh, Sig)
    elem = skfem.ElementTriP1() if dim == 2 else skfem.ElementTetP1()
    basis = skfem.CellBasis(mesh, elem)

    @BilinearForm
    def a(u, v, w):
        return 0.5 * sum(Sig[i, j] * u.grad[j] * v.grad[i] for i in range(dim) for j in range(dim))

    @BilinearForm
    def mass(u, v, w):
        return u * v

    assert abs(D - asm(a, basis)).max() < 1e-12 * abs(D).max()
    assert np.allclose(m, np.asarray(asm(mass, basis).sum(axis=1)).ravel())


def test_flat_cells_contribute_nothing():
    """A zero-area triangle, and a sliver of relative area 1e-12·∏|e| whose inverse
    Jacobian would be ~1e12, add nothing to the P1 matrices (the rest is exact)."""
    import skfem

    p = np.array([[0, 0], [1, 0], [0, 1], [2, 0], [50, 0], [100, 0], [50, 1e-11]], float)
    good = np.array([[0, 1, 2]])
    flat = np.array([[1, 3, 4]])  # collinear
    sliver = np.array([[0, 5, 6]])  # |det| = 1e-9 > 1e-13·max|det|, but ≤ 1e-12·∏|e|
    Sig = np.array([[1.0, 0.2], [0.2, 0.5]])
    D0, m0 = S.p1_diffusion_and_mass(skfem.MeshTri(p.T, good.T), Sig)
    D, m = S.p1_diffusion_and_mass(skfem.MeshTri(p.T, np.r_[good, flat, sliver].T), Sig)
    assert np.all(np.isfinite(D.data))
    D = D.toarray()
    assert np.array_equal(D[:3, :3], D0.toarray()) and not D[3:].any() and not D[:, 3:].any()
    assert np.array_equal(m[:3], m0[:3]) and not m[3:].any()
    # the good cell alone: ½ ∫ Σ∇λᵢ·∇λⱼ on the unit right triangle, by hand
    G = np.array([[-1.0, -1.0], [1.0, 0.0], [0.0, 1.0]])
    np.testing.assert_allclose(D0.toarray()[:3, :3], 0.5 * 0.5 * G @ Sig @ G.T, rtol=1e-14)
    np.testing.assert_allclose(m0[:3], 0.5 / 3)


def test_numpy_scalars_and_bad_numbers():
    problem = fn.NavigationProblem(ANNULUS, sigma=1.0, lam=1.0, alpha=0.5)
    f = fn.solve(problem, h=np.float32(0.3))
    g = fn.solve(problem, h=float(np.float32(0.3)))
    np.testing.assert_array_equal(f.V, g.V)
    fn.solve(problem, h=np.int64(1), max_sweeps=np.int64(2), maxiter=np.int32(50))
    for kw, match in [({"max_sweeps": 0}, "max_sweeps"), ({"max_sweeps": 1.5}, "max_sweeps"),
                      ({"maxiter": 0}, "maxiter"), ({"tol": -1e-3}, "tol"),
                      ({"tol": float("nan")}, "tol"), ({"fit_rtol": -1.0}, "fit_rtol")]:
        with pytest.raises(fn.ProblemError, match=match):
            fn.solve(problem, h=0.3, **kw)
    with pytest.raises(fn.ProblemError, match="h="):
        fn.solve(problem, h=np.float64("nan"))
    with pytest.raises(fn.ProblemError, match="goal_h="):
        fn.solve(problem, h=0.3, goal_h=0)
    with pytest.raises(fn.ProblemError, match="amg="):
        fn.solve(problem, h=0.3, amg="gmres")
    with pytest.raises(fn.ProblemError, match="monotone="):
        fn.solve(problem, h=0.3, monotone="yes")


BALL = fn.World3D(fn.ball((0, 0, 0), 1.0), goals={"goal": fn.ball((0, 0, 0), 0.3)})


def ball_value(r, lam, alpha, wall, a=0.3, b=1.0):
    """Exact V(r) of the screened ball shell a < r < b (σ = 1, φ(a) = 0, φ(b) = wall):
    Ψ = (a/r)[sinh κ(b − r) + (b/a) e^{−wall/λ} sinh κ(r − a)] / sinh κ(b − a)."""
    k = np.sqrt(2 * alpha / lam)
    r = np.clip(r, a, b)
    psi = (a / r) * (np.sinh(k * (b - r)) + (b / a) * np.exp(-wall / lam) * np.sinh(k * (r - a)))
    return -lam * np.log(psi / np.sinh(k * (b - a)))


def test_local_repair_of_the_maximum_principle():
    """3D TetGen meshes are not Delaunay: the P1 matrix keeps positive off-diagonals and
    a screened solve (κh ≈ 3) loses positivity. monotone=False raises; "auto" repairs
    the 1-ring of the offending DOFs (warning, ≤ 5 % of the DOFs) and True the whole
    matrix; both give Ψ > 0 and V close to the exact radial solution."""
    from femnav.mesh import mesh_world3d

    lam, alpha, wall = 0.1, 20.0, 1.0
    problem = fn.NavigationProblem(BALL, sigma=1.0, lam=lam, alpha=alpha,
                                   costs={"goal": 0.0, "wall": wall})
    mesh = mesh_world3d(BALL, 0.15)
    with pytest.raises(fn.SolverError, match="positivity"):
        fn.solve(problem, mesh=mesh, fitted=False, monotone=False)
    with pytest.warns(fn.FemnavWarning, match="repaired the maximum principle"):
        auto = fn.solve(problem, mesh=mesh, fitted=False)
    full = fn.solve(problem, mesh=mesh, fitted=False, monotone=True)
    n = mesh.mesh.nvertices
    assert 0 < auto.info["monotone_repaired"] <= 0.05 * n
    assert "monotone_repaired" not in full.info
    Vex = ball_value(np.linalg.norm(mesh.mesh.p.T, axis=1), lam, alpha, wall)
    err = {}
    for name, f in (("auto", auto), ("full", full)):
        assert np.all(np.isfinite(f.V)) and np.all(f.psi > 0)
        e = np.abs(f.V - Vex)
        assert e.max() < 0.3 * np.ptp(Vex), (name, e.max())
        err[name] = np.median(e) / np.ptp(Vex)
    # measured 0.045 and 0.093: the global fix is first-order everywhere it acts
    assert err["auto"] < 0.07 and err["full"] < 0.15 and err["auto"] < err["full"], err
    A = S.assemble(problem, full.basis, monotone=True).tocoo()
    assert A.data[A.row != A.col].max() <= 0  # what monotone=True guarantees
