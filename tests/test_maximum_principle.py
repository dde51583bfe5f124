"""Discrete maximum principle in 2D: femnav's P1 matrix is checked after assembly
(``info["m_matrix"]``) and, for Laplace, every nodal V lies between the boundary costs."""

import warnings

import numpy as np
import pytest
import scipy.sparse as sp

import femnav as fn


def test_two_hundred_overlapping_discs():
    rng = np.random.default_rng(0)
    c = rng.uniform(0.5, 3.5, (200, 2))
    world = fn.World(fn.box((0, 0), (4, 4)),
                     obstacles={f"d{i}": fn.disc(tuple(p), 0.05) for i, p in enumerate(c)},
                     goals={"goal": fn.disc((3.8, 3.8), 0.1)})
    costs = {"goal": 0.0, "obstacle": 20.0, "wall": 15.0}
    problem = fn.NavigationProblem(world, sigma=1.0, lam=1.0, costs=costs)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        field = fn.solve(problem, h=0.1)
    # 2D meshes femnav makes are Delaunay in the Σ⁻¹ metric (flipped after the boundary
    # vertices are put on the curves): an M-matrix, no warning, V within the costs
    assert field.info["m_matrix"] is True
    assert not any("maximum principle is not guaranteed" in str(w.message) for w in caught)
    assert field.V.min() >= -1e-9 and field.V.max() <= 20.0 + 1e-9


def test_warning_where_the_matrix_is_not_an_m_matrix():
    """3D tetrahedra are not Delaunay-monotone: the record says so. With monotone=False (a
    loss of positivity would be an error) a warning says it at assembly; under the default
    "auto" it is said at most once, by the repair if one was needed."""
    import femnav.geometry as g3

    world = g3.World3D(g3.box3((0, 0, 0), (2, 2, 2)), goals={"g": g3.ball((1.5, 1.5, 1.5), 0.2)})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        field = fn.solve(fn.NavigationProblem(world), h=0.3,
                         options=fn.SolverOptions(monotone=False))
    assert field.info["m_matrix"] is False
    assert any("maximum principle is not guaranteed" in str(w.message) for w in caught)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        field = fn.solve(fn.NavigationProblem(world), h=0.3)
    assert field.info["m_matrix"] is False
    said = [w for w in caught if "M-matrix" in str(w.message)]
    assert len(said) <= 1, [str(w.message) for w in said]


# -- over random worlds ----------------------------------------------------------------
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


def p1_laplace_matrix(field):
    """The P1 matrix of −∇·(Σ/2 ∇Ψ), assembled here with skfem from the field's mesh
    (independent of femnav's assembly and of its own ``m_matrix`` record)."""
    from skfem import Basis, BilinearForm, ElementTriP1, asm
    from skfem.helpers import dot, grad

    S = field.problem.sigma

    @BilinearForm
    def a(u, v, w):
        gu = grad(u)
        return 0.5 * dot((S[0, 0] * gu[0] + S[0, 1] * gu[1], S[1, 0] * gu[0] + S[1, 1] * gu[1]),
                         grad(v))

    return asm(a, Basis(field.mesh, ElementTriP1())).tocsr()


@st.composite
def crowded_world(draw):
    """Many small overlapping discs, rectangles touching at edges or corners, anisotropic Σ."""
    n = draw(st.integers(5, 40))
    xy = st.floats(0.3, 3.7)
    discs = [((draw(xy), draw(xy)), draw(st.floats(0.02, 0.25))) for _ in range(n)]
    x0, y0, w = draw(xy), draw(xy), draw(st.floats(0.1, 0.6))
    touch = draw(st.sampled_from(["edge", "corner", "none"]))
    rects = [((x0, y0), (x0 + w, y0 + w))]
    if touch == "edge":
        rects.append(((x0 + w, y0), (x0 + 2 * w, y0 + w / 2)))
    elif touch == "corner":
        rects.append(((x0 + w, y0 + w), (x0 + 2 * w, y0 + 2 * w)))
    ratio = draw(st.sampled_from([1.0, 10.0, 100.0]))
    th = draw(st.floats(0, np.pi))
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    sigma = R @ np.diag([1.0, 1.0 / ratio]) @ R.T
    costs = {"goal": draw(st.floats(0, 3)), "obstacle": draw(st.floats(5, 20)),
             "wall": draw(st.floats(5, 20))}
    h = draw(st.sampled_from([0.1, 0.15, 0.25]))
    return discs, rects, sigma, costs, h


@pytest.mark.slow
@settings(max_examples=25, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(crowded_world())
def test_random_crowded_worlds_keep_the_maximum_principle(sc):
    discs, rects, sigma, costs, h = sc
    obstacles = {f"d{i}": fn.disc(c, r) for i, (c, r) in enumerate(discs)}
    obstacles.update({f"r{i}": fn.rectangle(lo, hi) for i, (lo, hi) in enumerate(rects)})
    try:  # a rectangle may cover the goal: World says so
        world = fn.World(fn.box((0, 0), (4, 4)), obstacles=obstacles,
                         goals={"goal": fn.disc((3.85, 3.85), 0.1)})
        problem = fn.NavigationProblem(world, sigma=sigma, lam=1.0, costs=costs)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            field = fn.solve(problem, h=h)
    except fn.FemnavError as e:  # e.g. the goal covered or sealed off: said, not solved
        assert str(e)
        return
    A = p1_laplace_matrix(field)
    interior = np.setdiff1d(np.arange(A.shape[0]), field.mesh.boundary_nodes())
    off = (A - sp.diags(A.diagonal())).tocsr()[interior].tocoo()  # rows of the unknowns
    d = A.diagonal()
    worst = (off.data / np.sqrt(d[interior][off.row] * d[off.col])).max(initial=0.0)
    assert worst <= 1e-9, f"positive off-diagonal a_ij/sqrt(a_ii a_jj) = {worst:.3g}"
    assert field.info["m_matrix"] is True
    assert not any("maximum principle" in str(w.message) for w in caught)
    lo, hi = min(costs.values()), max(costs.values())
    assert field.V.min() >= lo - 1e-9 and field.V.max() <= hi + 1e-9, (field.V.min(), field.V.max())


@pytest.mark.slow
@pytest.mark.parametrize("angle", [0.0, 30.0, 45.0, 60.0])
def test_extreme_anisotropy_keeps_v_between_the_costs(angle):
    """Σ eigenvalue ratio 1e6 at h = 0.3 (the issue's case: a node got V = −0.538 and the
    direct solve failed "Factor is exactly singular" — a vertex of the mesher's list that
    no triangle used, a DOF with an empty row). Every node between the least and the
    largest boundary cost, by LU and by multigrid (to its tolerance)."""
    a = np.radians(angle)
    Q = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    world = fn.World(domain=fn.box((0, 0), (4, 4)), obstacles={"d": fn.disc((2, 2), 0.5)},
                     goals={"g": fn.disc((3.3, 3.3), 0.3)})
    pr = fn.NavigationProblem(world, sigma=Q @ np.diag([1.0, 1e-6]) @ Q.T, lam=1.0,
                              costs={"g": 0.0, "obstacle": 5.0, "wall": 5.0})
    cases = (("direct", 1e-9), ("amg", 1e-6)) if angle == 45.0 else (("direct", 1e-9),)
    for solver, tol in cases:
        f = fn.solve(pr, 0.3, options=fn.SolverOptions(solver=solver))
        assert f.V.min() >= -tol and f.V.max() <= 5.0 + tol, (solver, f.V.min(), f.V.max())


def _shell_error(h, monotone):
    """Max nodal |V − V_exact| (interior nodes) on the 3D shell 0.5 < r < 2, goal inside
    (φ = 0), wall φ = 5, Laplace, λ = 0.5: Ψ = A + B/r exactly."""
    world = fn.World(fn.ball((0, 0, 0), 2.0), {}, {"goal": fn.ball((0, 0, 0), 0.5)})
    lam, cost = 0.5, 5.0
    prob = fn.NavigationProblem(world, sigma=1.0, lam=lam, costs={"goal": 0.0, "wall": cost})
    mesh = fn.mesh_world3d(world, h)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fn.FemnavWarning)
        field = fn.solve(prob, mesh=mesh, options=fn.SolverOptions(monotone=monotone))
    p = mesh.mesh.p.T
    inner = np.setdiff1d(np.arange(len(p)), mesh.mesh.boundary_nodes())
    r = np.linalg.norm(p[inner], axis=1)
    w = np.exp(-cost / lam)
    B = (1 - w) / (1 / 0.5 - 1 / 2.0)
    exact = -lam * np.log((w - B / 2.0) + B / r)
    V = field.V[inner] if len(field.V) == len(p) else field.value(p[inner])
    assert V.min() >= -1e-9 and V.max() <= cost + 1e-9  # the maximum principle, either way
    return np.abs(V - exact).max()


def test_3d_default_keeps_galerkin_accuracy_where_enforcing_everywhere_does_not():
    """Why 3D's default is ``monotone="auto"`` (tests/benchmarks/monotone_3d.py measures
    more h, α and costs): on TetGen meshes (≈3.3 positive off-diagonals per row) the local
    repair is never needed on the shell and the error falls with h, while removing every
    positive entry (``monotone=True``) leaves an O(1) inconsistency that does not."""
    auto = [_shell_error(h, "auto") for h in (0.4, 0.2)]
    forced = [_shell_error(h, True) for h in (0.4, 0.2)]
    assert auto[1] < 0.7 * auto[0] and auto[1] < 0.05, auto
    assert min(forced) > 5 * max(auto), (forced, auto)
