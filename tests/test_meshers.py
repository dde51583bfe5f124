"""The meshers behind one interface: ``mesher="triangle" | "cdt" | "gmsh"`` (2D),
``"tetgen" | "gmsh"`` (3D), and ``fn.solve(..., mesher=...)``.

Each 2D mesher must mesh the README world with every part name on the facets
that lie on that part (checked geometrically), a mesh Delaunay in the Σ⁻¹
metric (so the P1 stiffness of Σ, assembled here with scikit-fem, has no
positive off-diagonal), and values that agree with the other meshers within
the discretisation error: the scale is the change of Triangle's V from h to
h/2, and on the exact annulus each mesher's error must fall at rate ≈ 2 and
stay within a small factor of Triangle's. In 3D, gmsh must keep the part names
of the spherical shell and reach TetGen's error scale on its exact solution.
A missing package is a :class:`MeshError` that says what to install.
"""

import importlib

import numpy as np
import pytest
import skfem
from exact import annulus_log_psi
from scipy.spatial import cKDTree
from skfem import BilinearForm, Functional
from skfem.helpers import dot

import femnav as fn
import femnav.geometry as g3
from femnav.errors import MeshError
from femnav.mesh import MESHERS_2D, mesh_world, mesh_world3d

import gmsh  # noqa: E402,F401  the optional meshers are test dependencies (pyproject "test")
import pythoncdt  # noqa: E402,F401  (PyPI name PythonCDT)

WORLD = fn.World(domain=fn.box((0, 0), (10, 10)),
                 obstacles={"pillar": fn.disc((3, 4), 1.0), "wall_a": fn.rectangle((5, 0), (6, 6))},
                 goals={"dock": fn.disc((9, 9), 0.3)})
COSTS = {"dock": 0.0, "obstacle": 20.0, "wall": 20.0}
SIGMA = np.array([[2.0, 0.6], [0.6, 1.0]])


def _on_part(name, x, tol):
    """Whether the points ``x`` lie on the boundary of part ``name`` of WORLD."""
    if name == "pillar":
        return np.abs(np.linalg.norm(x - [3, 4], axis=1) - 1.0) < tol
    if name == "dock":
        return np.abs(np.linalg.norm(x - [9, 9], axis=1) - 0.3) < tol
    lo, hi = ((0, 0), (10, 10)) if name == "wall" else ((5, 0), (6, 6))
    inside = np.all((x > np.array(lo) - tol) & (x < np.array(hi) + tol), axis=1)
    edge = np.min(np.abs(np.c_[x - lo, x - hi]), axis=1) < tol
    return inside & edge


def _angles_in_metric(p, t, S):
    """Smallest angle (degrees) of each triangle in the metric Σ⁻¹."""
    w, Q = np.linalg.eigh(S)
    y = p @ (Q @ np.diag(w ** -0.5) @ Q.T).T
    P = y[t]
    out = []
    for i in range(3):
        u, v = P[:, (i + 1) % 3] - P[:, i], P[:, (i + 2) % 3] - P[:, i]
        c = np.einsum("ij,ij->i", u, v) / np.linalg.norm(u, axis=1) / np.linalg.norm(v, axis=1)
        out.append(np.degrees(np.arccos(np.clip(c, -1, 1))))
    return np.min(out, axis=0)


@pytest.mark.parametrize("mesher", MESHERS_2D)
def test_2d_mesher_keeps_part_names_and_is_delaunay_in_the_metric(mesher):
    wm = mesh_world(WORLD, 0.3, goal_h=0.1, sigma=SIGMA, mesher=mesher)
    m = wm.mesh
    assert wm.stats["mesher"] == mesher
    assert set(m.boundaries) == set(WORLD.part_names)
    bf = m.boundary_facets()
    named = np.concatenate(list(m.boundaries.values()))
    assert len(named) == len(bf) and set(named) == set(bf)  # each boundary facet: one name
    for name, f in m.boundaries.items():
        a, b = m.p[:, m.facets[0, f]].T, m.p[:, m.facets[1, f]].T
        # both ends on the part (vertices projected onto curves) and the midpoint
        # within the chord's sagitta of it
        assert np.all(_on_part(name, a, 1e-9) & _on_part(name, b, 1e-9)), name
        assert np.all(_on_part(name, (a + b) / 2, 0.02)), name
    # Delaunay in Σ⁻¹ ⇔ the P1 stiffness of div(Σ∇·) has no positive off-diagonal in an
    # interior row (2D)
    K = BilinearForm(lambda u, v, w: dot(np.einsum("ij,j...->i...", SIGMA, u.grad), v.grad))
    A = K.assemble(skfem.Basis(m, skfem.ElementTriP1())).tocoo()
    inner = np.ones(m.nvertices, bool)
    inner[m.facets[:, bf].ravel()] = False
    off = (A.row != A.col) & inner[A.row]  # the rows the solve uses (boundary ones are data)
    assert A.data[off].max() <= 1e-10 * np.abs(A.diagonal()).max()
    ang = _angles_in_metric(m.p.T, m.t.T, SIGMA)
    # Triangle and CDT refine to 30° (boundary vertices projected onto the curves
    # afterwards: measured ≥ 30° for Triangle, 25.3° for CDT at the graded goal);
    # gmsh's Frontal-Delaunay has no bound but measured ≥ 30°
    assert ang.min() >= (24.0 if mesher != "gmsh" else 20.0), ang.min()
    assert np.mean(ang < 30.0) < 0.01


def test_2d_meshers_refine_at_the_goal():
    for mesher in MESHERS_2D:
        coarse = mesh_world(WORLD, 0.4, mesher=mesher).mesh
        fine = mesh_world(WORLD, 0.4, goal_h=0.05, mesher=mesher).mesh
        f = fine.boundaries["dock"]
        L = np.linalg.norm(fine.p[:, fine.facets[0, f]] - fine.p[:, fine.facets[1, f]], axis=0)
        assert L.max() < 1.5 * 0.05, (mesher, L.max())
        assert len(f) > 2.5 * len(coarse.boundaries["dock"])


A, B = 0.5, 2.0
ANNULUS = fn.World(fn.disc((0, 0), B), goals={"goal": fn.disc((0, 0), A)})


def _annulus_error(mesher, h):
    problem = fn.NavigationProblem(ANNULUS, sigma=1.0, lam=1.0,
                                   costs={"goal": 0.0, "wall": 1.0})
    field = fn.solve(problem, h=h, mesher=mesher)
    assert field.info["mesh"]["mesher"] == mesher and field.info["m_matrix"]
    basis = field.basis
    X = np.asarray(basis.global_coordinates())
    r = np.clip(np.sqrt(X[0] ** 2 + X[1] ** 2), A, B)
    ex = np.exp(annulus_log_psi(r, A, B, 0.0, 1.0, 1.0, 0.0))
    return np.sqrt(Functional(lambda w: (w.u - w.ex) ** 2).assemble(
        basis, u=basis.interpolate(field.psi), ex=ex))


@pytest.fixture(scope="module")
def annulus_errors():
    return {m: [_annulus_error(m, h) for h in (0.2, 0.1)] for m in MESHERS_2D}


@pytest.mark.parametrize("mesher", MESHERS_2D)
def test_2d_mesher_error_on_the_exact_annulus(mesher, annulus_errors):
    e = annulus_errors[mesher]
    assert 1.7 < np.log2(e[0] / e[1]) < 2.4, e  # P1 rate 2 in L2
    ref = annulus_errors["triangle"]
    assert all(x < 2.0 * r for x, r in zip(e, ref)), (e, ref)


@pytest.fixture(scope="module")
def demo_values():
    """V of the README world with each mesher at h = 0.2, Triangle's at 0.1, on
    points of the free space at least 0.3 from every boundary."""
    coarse = mesh_world(WORLD, 0.5).mesh
    bv = coarse.p[:, np.unique(coarse.facets[:, coarse.boundary_facets()])].T
    x = coarse.p.T
    x = x[cKDTree(bv).query(x)[0] > 0.3]
    problem = fn.NavigationProblem(WORLD, sigma=2.0, lam=1.0, costs=COSTS)
    out = {m: fn.solve(problem, h=0.2, mesher=m).value(x) for m in MESHERS_2D}
    out["fine"] = fn.solve(problem, h=0.1, mesher="triangle").value(x)
    return out


@pytest.mark.parametrize("mesher", ["cdt", "gmsh"])
def test_2d_meshers_agree_on_the_demo_world(mesher, demo_values):
    v = demo_values
    scale = np.max(np.abs(v["triangle"] - v["fine"]))  # Triangle's error at h ≈ this
    assert np.all(np.isfinite(v[mesher]))
    diff = np.max(np.abs(v[mesher] - v["triangle"]))
    assert diff < 2.0 * scale, (diff, scale)
    # and the mesher's own error is of that scale too
    assert np.max(np.abs(v[mesher] - v["fine"])) < 2.0 * scale


SHELL = g3.World3D(g3.ball((0, 0, 0), 1.0), goals={"goal": g3.ball((0, 0, 0), 0.5)})


def _shell_error(mesher, h):
    from test_3d import l2_error, shell_problem

    wm = mesh_world3d(SHELL, h, mesher=mesher)
    field = fn.solve(shell_problem(0.0), mesh=wm)
    return wm, l2_error(field.basis, field.psi, 0.0)


@pytest.mark.filterwarnings("ignore:the P1 matrix is not an M-matrix")
def test_gmsh_3d_keeps_part_names_and_reaches_tetgen_error():
    errs = {}
    for mesher in ("tetgen", "gmsh"):
        errs[mesher] = []
        for h in (0.2, 0.14):
            wm, e = _shell_error(mesher, h)
            errs[mesher].append(e)
            m = wm.mesh
            assert set(m.boundaries) == {"wall", "goal"} and wm.stats["mesher"] == mesher
            assert len(np.concatenate(list(m.boundaries.values()))) == len(m.boundary_facets())
            for name, rad in (("wall", 1.0), ("goal", 0.5)):
                r = np.linalg.norm(m.p[:, m.facets[:, m.boundaries[name]]], axis=0)
                assert np.all(np.abs(r - rad) < 0.05 * rad), name
    g, t = errs["gmsh"], errs["tetgen"]
    assert g[1] < g[0] * (0.14 / 0.2) ** 1.5, g  # converging (P1 rate ≈ 2 in h)
    # TetGen's points on curved facets are projected onto the spheres, gmsh keeps the
    # input surface triangles (h): measured 1.7x / 1.45x TetGen's error at h = 0.2 / 0.14
    assert all(x < 2.0 * y for x, y in zip(g, t)), (g, t)


def test_unknown_mesher_names_the_accepted_ones():
    with pytest.raises(MeshError, match="'cdt' \\(MPL-2.0\\)"):
        mesh_world(WORLD, 0.5, mesher="delaunay")
    with pytest.raises(MeshError, match="not a 3D mesher.*'tetgen'"):
        mesh_world3d(SHELL, 0.3, mesher="cdt")
    problem = fn.NavigationProblem(WORLD, sigma=2.0, lam=1.0, costs=COSTS)
    with pytest.raises(MeshError, match="mesher='tetgen' is not a 2D mesher"):
        fn.solve(problem, h=0.5, mesher="tetgen")


@pytest.mark.parametrize("mesher,pip,licence", [("cdt", "PythonCDT", "MPL-2.0"),
                                                ("gmsh", "gmsh", "GPL-2.0-or-later"),
                                                ("triangle", "triangle", "not for commercial")])
def test_missing_package_says_what_to_install(monkeypatch, mesher, pip, licence):
    import femnav.mesh._backends as backends

    real = importlib.import_module
    module = backends.LICENCES[mesher][0]

    def fake(name, *a, **k):
        if name == module:
            raise ImportError(f"No module named {name!r}")
        return real(name, *a, **k)

    monkeypatch.setattr(backends.importlib, "import_module", fake)
    with pytest.raises(MeshError, match=f"pip install {pip} \\(licence: [^)]*{licence}") as err:
        mesh_world(WORLD, 0.5, mesher=mesher)
    if mesher != "triangle":  # an extra: both spellings (an index, and a checkout)
        assert f"pip install 'femnav[{mesher}]'" in str(err.value)
        assert f'pip install -e ".[{mesher}]"' in str(err.value)
    if mesher == "gmsh":
        with pytest.raises(MeshError, match="pip install gmsh"):
            mesh_world3d(SHELL, 0.3, mesher="gmsh")


def test_gmsh_leaves_a_callers_gmsh_session_alone():
    gmsh.initialize(readConfigFiles=False, interruptible=False)
    try:
        gmsh.option.setNumber("Mesh.MeshSizeMax", 123.0)
        gmsh.model.add("mine")
        models = gmsh.model.list()
        mesh_world(WORLD, 0.5, mesher="gmsh")
        assert gmsh.isInitialized()
        assert gmsh.option.getNumber("Mesh.MeshSizeMax") == 123.0
        assert gmsh.model.list() == models and gmsh.model.getCurrent() == "mine"
    finally:
        gmsh.finalize()


def test_gmsh_from_threads_matches_serial():
    from concurrent.futures import ThreadPoolExecutor

    serial = [mesh_world(WORLD, h, mesher="gmsh").mesh.nelements for h in (0.5, 0.4)]
    with ThreadPoolExecutor(2) as ex:
        threaded = list(ex.map(lambda h: mesh_world(WORLD, h, mesher="gmsh").mesh.nelements,
                               (0.5, 0.4, 0.5, 0.4)))
    assert threaded == serial * 2


def test_gmsh_leaves_sigpipe_ignored():
    """gmsh's initialize/finalize reset SIGPIPE to "terminate": after a gmsh mesh a write to
    a closed pipe killed the process (the docs' browser test died with exit 141 after the
    gmsh mesher tests). femnav restores Python's "ignore", so the write raises
    BrokenPipeError instead. Run in a child process, which a regression would kill."""
    import subprocess
    import sys

    code = ("import os, femnav as fn\n"
            "w = fn.World(fn.box((0, 0), (1, 1)), {}, {'g': fn.disc((0.5, 0.5), 0.1)})\n"
            "fn.mesh_world(w, 0.2, mesher='gmsh')\n"
            "r, wr = os.pipe(); os.close(r)\n"
            "try:\n    os.write(wr, b'x')\nexcept BrokenPipeError:\n    print('raised')\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0 and "raised" in run.stdout, (run.returncode, run.stderr[-2000:])
