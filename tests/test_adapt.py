"""solve_adaptive(): estimate → mark → re-mesh → solve, against exact solutions.

The annulus has a small goal (radius 0.1 in a disc of radius 3) and a costly
wall (φ/λ ≈ 29), the case uniform meshes waste unknowns on: V's error sits at
the goal (V″ ~ λ/(r² log(b/a))) and in the wall's log layer (first order
there). True errors are against the exact V (tests/exact.py) at random points
at least 0.01 from the outer wall (closer, P1's straight chords dominate:
V is off by λ·gap/d; see femnav/pde/_adapt.py).
"""

import numpy as np
import pytest
from exact import annulus_log_psi

import femnav as fn
import femnav.fem
from femnav.fem import solve_adaptive

A, B, LAM, S2, PHI = 0.1, 3.0, 0.7, 1.5, 20.0
WORLD = fn.World(fn.disc((0, 0), B), goals={"goal": fn.disc((0, 0), A)})


def problem(world=WORLD, sigma=S2, alpha=0.0):
    return fn.NavigationProblem(world, sigma=sigma, lam=LAM, alpha=alpha,
                                costs={"goal": 0.0, "wall": PHI})


def sample(band=0.01, n=60000, seed=0):
    """Radii ``(N,)`` and random points ``(N, 2)`` of the annulus at least ``band`` inside
    r = B: area-uniform, plus geometric bands at both ends."""
    rng = np.random.default_rng(seed)
    r = np.r_[np.sqrt(rng.uniform(A**2, (B - band) ** 2, n)), A + np.geomspace(1e-5, 0.3, n // 4),
              B - band - np.geomspace(1e-5, 0.3, n // 4)]
    t = rng.uniform(0, 2 * np.pi, r.size)
    return r, np.c_[r * np.cos(t), r * np.sin(t)]


def errors(field, x, r, kappa=0.0):
    v = field.value(x)
    ok = np.isfinite(v)
    assert ok.mean() > 0.999  # the points are in the mesh
    return float(np.max(np.abs(v[ok] + LAM * annulus_log_psi(r[ok], A, B, 0.0, PHI, LAM, kappa))))


def off_diagonals_nonpositive(wm, sigma):
    """P1 stiffness of div(Σ∇·): every interior edge's entry −½Σ cot (in the Σ⁻¹ metric) ≤ 0,
    computed here from the angles (not by femnav's assembly)."""
    w, Q = np.linalg.eigh(np.atleast_2d(sigma) * np.eye(2))
    y = wm.mesh.p.T @ (Q @ np.diag(w ** -0.5) @ Q.T).T  # coordinates where Σ is isotropic
    t = wm.mesh.t.T
    weight = {}
    inner = np.ones(wm.mesh.nvertices, bool)
    inner[wm.mesh.boundary_nodes()] = False
    for i in range(3):
        o, a, b = t[:, i], t[:, (i + 1) % 3], t[:, (i + 2) % 3]
        u, v = y[a] - y[o], y[b] - y[o]
        cot = np.einsum("ij,ij->i", u, v) / np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
        for key, c, keep in zip(map(tuple, np.sort(np.c_[a, b], axis=1)), cot,
                                inner[a] | inner[b]):
            if keep:  # an edge between two boundary (Dirichlet) nodes enters no equation
                weight[key] = weight.get(key, 0.0) + c
    return min(weight.values()) >= -1e-9


def test_adaptive_beats_uniform_with_the_same_unknowns():
    steps = []
    f = solve_adaptive(problem(), 0.3, tol=0.004, margin=0.0,  # the max error up to the walls
                       callback=lambda fld, e: steps.append(fld))
    assert f.info["adapt"]["stopped"] == "tol"
    assert len(steps) >= 2 and steps[-1] is f
    r, x = sample()
    err = errors(f, x, r)
    n = f.mesh.nvertices
    # the uniform mesh with at least as many unknowns
    h = 0.3
    while (u := fn.solve(problem(), h=h)).mesh.nvertices < n:
        h /= 1.25
    err_u = errors(u, x, r)
    # measured: 21k unknowns, 2.7e-3 (at r = 2.99) against 3.7e-3 (uniform, 32k, at the
    # goal); before curved chords were split to the size field (mesh_world) the loop
    # stopped one mesh later, 29k and 1.6e-3. (2.4e-3 without the curved-wall shift of
    # V between the nodes, on by default since 0.3: at 0.01 from the wall the chord's
    # sagitta is 2e-5 and the shift moves V by ~λ·sagitta/d, here against the log
    # layer's own first-order error)
    assert err < 0.75 * err_u, (n, err, u.mesh.nvertices, err_u)
    # the error fell along the sequence and the estimate tracks it (effectivity band)
    first = errors(steps[0], x, r)
    assert err < 0.2 * first
    # (on the first, uniform h = 0.3 mesh the goal's 7-gon pollutes V everywhere and
    # the estimate is 0.26 of the error: geometry, which no estimator of V_h sees)
    eff = f.error_estimate()["estimate"] / err
    assert 0.7 <= eff <= 8.0, eff
    # each mesh keeps the part names
    for fld in steps:
        assert set(fld.mesh.boundaries) == {"wall", "goal"}


def test_elliptic_annulus_meshes_keep_the_m_matrix_and_names():
    """Σ anisotropic: every adapted mesh is Delaunay in the Σ⁻¹ metric."""
    D = np.diag([1.6, 0.7])
    world = fn.World(fn.ellipse((0, 0), (B * 1.6, B * 0.7)),
                     goals={"goal": fn.ellipse((0, 0), (A * 1.6, A * 0.7))})
    sigma = S2 * D @ D
    steps = []
    f = solve_adaptive(problem(world, sigma), 0.3, tol=0.03, max_steps=3,
                       callback=lambda fld, e: steps.append(fld.wmesh))
    assert len(steps) >= 2
    for wm in steps:
        assert off_diagonals_nonpositive(wm, sigma)
        assert set(wm.mesh.boundaries) == {"wall", "goal"}
    # against the exact solution mapped by D (the annulus' image)
    r, x = sample(n=20000)
    v = f.value(x @ D)
    ok = np.isfinite(v)
    err = np.max(np.abs(v[ok] + LAM * annulus_log_psi(r[ok], A, B, 0.0, PHI, LAM, 0.0)))
    assert f.error_estimate()["estimate"] / err >= 0.7


def test_obstacle_names_and_screened_problem():
    world = fn.World(fn.box((0, 0), (4, 3)), obstacles={"disc": fn.disc((2.5, 1.5), 0.5)},
                     goals={"goal": fn.disc((0.8, 1.5), 0.1)})
    p = fn.NavigationProblem(world, sigma=1.0, lam=0.5, alpha=1.0,
                             costs={"goal": 0.0, "obstacle": 10.0, "wall": 10.0})
    with pytest.warns(fn.FemnavWarning, match="max_steps"):
        f = solve_adaptive(p, 0.3, tol=1e-6, max_steps=1)
    assert set(f.mesh.boundaries) == {"wall", "disc", "goal"}
    h = f.info["adapt"]["history"]
    assert len(h) == 2 and h[1]["unknowns"] > h[0]["unknowns"]
    assert h[1]["estimate"] < h[0]["estimate"]


def test_curvature_tol_grades_the_wall():
    f = solve_adaptive(problem(), 0.3, tol=1.0, curvature_tol=1e-4)  # tol met at once
    assert len(f.info["adapt"]["history"]) == 1
    m = f.mesh
    e = m.p[:, m.facets[:, m.boundaries["wall"]]]
    chord = np.linalg.norm(e[:, 0] - e[:, 1], axis=0)
    # gap h²/(8R) ≤ curvature_tol on most edges; Triangle refines by cell area, which
    # leaves some boundary edges one bisection long (measured: 6 % at 2.3e-4), against
    # 0.3²/24 = 3.8e-3 without the option
    gap = chord ** 2 / (8 * B)
    assert np.mean(gap <= 1.05e-4) >= 0.9 and gap.max() <= 4.2e-4, np.sort(gap)[-5:]


@pytest.mark.parametrize("kw,match", [
    ({"norm": "L1"}, "norm"), ({"order": 2}, "P1 only"), ({"mesh": None}, "do not pass"),
    ({"theta": 1.5}, "theta"), ({"tol": -1.0}, "tol"), ({"callback": 3}, "callback"),
    ({"curvature_tol": 0.0}, "curvature_tol"),
])
def test_bad_arguments(kw, match):
    args = {"tol": 0.1} | kw
    with pytest.raises(fn.ProblemError, match=match):
        solve_adaptive(problem(), 0.3, **args)


def test_3d_is_refused():
    import femnav.geometry as g3

    w = g3.World3D(g3.ball((0, 0, 0), 1.0), goals={"goal": g3.ball((0, 0, 0), 0.3)})
    p = fn.NavigationProblem(w, sigma=1.0, lam=1.0)
    with pytest.raises(fn.ProblemError, match="2D"):
        solve_adaptive(p, 0.3, tol=0.1)


def test_energy_norm_doerfler_refines_where_the_error_is():
    """Dörfler (θ = 0.5) halves the size of the cells holding half of Σ η²: near the goal
    and the wall, not in between; the energy estimate falls."""
    steps = []
    with pytest.warns(fn.FemnavWarning, match="max_steps"):
        solve_adaptive(problem(), 0.3, tol=1e-9, norm="energy", max_steps=2,
                       callback=lambda fld, e: steps.append((fld, e["estimate"])))
    (f0, e0), (f1, e1), (f2, e2) = steps
    assert e2 < e1 < e0
    # not a uniform refinement (×16); measured ×6.1 (the wall's chords split to the size)
    assert f2.mesh.nvertices < 8 * f0.mesh.nvertices
    c = np.linalg.norm(f2.mesh.p.T[f2.mesh.t.T].mean(axis=1), axis=1)
    e = f2.mesh.p.T[f2.mesh.t.T[:, 1:]] - f2.mesh.p.T[f2.mesh.t.T[:, :1]]
    area = 0.5 * np.abs(e[:, 0, 0] * e[:, 1, 1] - e[:, 0, 1] * e[:, 1, 0])
    assert np.median(area[c < 0.3]) < 0.1 * np.median(area[(c > 1.0) & (c < 2.0)])


def test_solve_adapt_keyword_is_solve_adaptive():
    """fn.solve(adapt=...) is the adaptive loop: the same sequence as solve_adaptive."""
    world = fn.World(fn.disc((0, 0), 3.0), goals={"g": fn.disc((0, 0), 0.5)})
    problem = fn.NavigationProblem(world, sigma=1.0, lam=0.7, costs={"g": 0.0, "wall": 3.0})
    a = fn.solve(problem, h=0.5, adapt={"tol": 0.05, "max_steps": 2})
    b = fn.fem.solve_adaptive(problem, 0.5, tol=0.05, max_steps=2)
    assert [r["unknowns"] for r in a.info["adapt"]["history"]] == \
        [r["unknowns"] for r in b.info["adapt"]["history"]]
    np.testing.assert_array_equal(a.V, b.V)
    with pytest.raises(fn.ProblemError, match="tol"):
        fn.solve(problem, h=0.5, adapt={"max_steps": 2})
    with pytest.raises(fn.ProblemError, match="mesh"):
        fn.solve(problem, mesh=fn.mesh_world(world, 0.5), adapt={"tol": 0.1})


def test_mean_norm_reaches_its_tolerance_against_the_exact_mean_error():
    """norm="mean": the estimate is the mean of |V − V_h| over the mesh; the sizes minimise
    it for the unknowns (C h^{p+2} equidistributed). The true mean error (area-uniform
    points) is within a small factor of the estimate, below the uniform mesh's with the
    same unknowns. Measured: 636 → 12k → 32k unknowns, estimate 4.3e−4 against a true
    mean 2.7e−4; the uniform mesh with 38k unknowns 3.2e−4."""
    f = solve_adaptive(problem(), 0.3, tol=1e-3, norm="mean", max_steps=4)
    assert f.info["adapt"]["stopped"] == "tol" and f.info["adapt"]["norm"] == "mean"
    rng = np.random.default_rng(3)
    r = np.sqrt(rng.uniform(A ** 2, (B - 0.01) ** 2, 200_000))
    t = rng.uniform(0, 2 * np.pi, r.size)
    x = np.c_[r * np.cos(t), r * np.sin(t)]

    def mean_error(fld):
        v = fld.value(x)
        ok = np.isfinite(v)
        return float(np.mean(np.abs(v[ok] + LAM * annulus_log_psi(r[ok], A, B, 0.0, PHI, LAM,
                                                                    0.0))))

    err = mean_error(f)
    est = f.error_estimate("mean")["estimate"]
    # effectivity 1.5 with current dependencies, 7.4 with the oldest pinned ones: the same
    # 4.3e−4 estimate, a true mean of 2.9e−4 against 5.8e−5. The meshes differ from the
    # first step (636 against 627 vertices at h = 0.3, the same at h = 0.1), and most of
    # the current mean is a near-constant offset (median 2.9e−4) — the goal polygon's chord
    # error, which no estimator of the discrete solution sees
    assert 0.3 <= est / err <= 10.0, (est, err)
    n, h = f.mesh.nvertices, 0.3
    while (u := fn.solve(problem(), h=h)).mesh.nvertices < n:
        h /= 1.1
    assert err < mean_error(u), (n, err, u.mesh.nvertices, mean_error(u))


def test_margin_lets_the_loop_past_the_corners_of_a_costly_wall():
    """A box with a square obstacle (four reentrant corners, walls cost 10): next to the
    corners V's error per cell stays λ·O(1) at every h (tests/test_error_estimate_corner.py),
    so tol = 0.1 is met only with a margin; the cells within it keep their size. Measured:
    margin 0.1 meets it at the 4th mesh (2.9k unknowns); without a margin the estimate
    stays at 0.24–0.40 for 7 meshes (to 6.7k)."""
    world = fn.World(fn.box((0, 0), (4, 3)), obstacles={"sq": fn.rectangle((1.5, 1.0), (2.5, 2.0))},
                     goals={"goal": fn.disc((3.5, 1.5), 0.2)})
    p = fn.NavigationProblem(world, sigma=1.0, lam=0.5, costs={"goal": 0.0, "obstacle": 10.0,
                                                                "wall": 10.0})
    f = solve_adaptive(p, 0.3, tol=0.1, margin=0.1, max_steps=6)
    assert f.info["adapt"]["stopped"] == "tol" and f.info["adapt"]["margin"] == 0.1
    e = fn.fem.error_estimate(f, "max", margin=0.1)
    assert e["estimate"] <= 0.1 and e["excluded"].any()
    with pytest.raises(fn.ProblemError, match="margin"):
        solve_adaptive(p, 0.3, tol=0.1, margin=-0.5)


def test_the_readme_world_converges_with_the_default_margin():
    """The README's world at tol = 0.1 (the issue's case): ≤ 6 rounds with the default
    margin (h0); with margin = 0 the corners of its costly walls keep the estimate up,
    and the loop says so and stops instead of re-meshing 10 times."""
    world = fn.World(domain=fn.box((0, 0), (10, 10)),
                     obstacles={"pillar": fn.disc((3, 4), 1.0), "wall_a": fn.rectangle((5, 0), (6, 6))},
                     goals={"dock": fn.disc((9, 9), 0.3)})
    pr = fn.NavigationProblem(world, sigma=2.0, lam=1.0,
                              costs={"dock": 0.0, "obstacle": 20.0, "wall": 20.0})
    f = fn.solve(pr, adapt={"tol": 0.1})
    a = f.info["adapt"]
    assert a["stopped"] == "tol" and len(a["history"]) <= 6, a["history"]
    with pytest.warns(fn.FemnavWarning, match="stopped falling"):
        g = fn.solve(pr, adapt={"tol": 0.1, "margin": 0.0})
    assert g.info["adapt"]["stopped"] == "stalled"
    assert len(g.info["adapt"]["history"]) < 10
