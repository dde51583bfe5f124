"""femnav's own field file: save, load without the World, identical queries."""

import warnings

import numpy as np
import pytest

import femnav as fn

WORLD = fn.World(fn.box((0, 0), (6, 4)), obstacles={"pillar": fn.disc((3, 2), 0.8)},
                 goals={"dock": fn.disc((5.3, 3.3), 0.3)})
RNG = np.random.default_rng(3)
PTS = np.c_[RNG.uniform(0, 6, 400), RNG.uniform(0, 4, 400)]


@pytest.mark.parametrize("order", [1, 2])
def test_round_trip_identical_queries(tmp_path, order):
    problem = fn.NavigationProblem(WORLD, sigma=[[1.5, 0.3], [0.3, 1.0]], lam=0.7, alpha=0.5,
                                   costs={"dock": 0.0, "pillar": 12.0, "wall": 15.0})
    f = fn.solve(problem, h=0.3, order=order)
    path = f.save(tmp_path / "f.npz")
    g = fn.load_field(path)
    assert g.order == order and g.basis.N == f.basis.N
    assert set(g.mesh.boundaries) == set(f.mesh.boundaries)
    for name in f.mesh.boundaries:  # the same facets carry the same names
        a = np.sort(np.sort(f.wmesh.facets[:, f.mesh.boundaries[name]], axis=0), axis=1)
        b = np.sort(np.sort(g.wmesh.facets[:, g.mesh.boundaries[name]], axis=0), axis=1)
        assert np.array_equal(a, b)
    for q in ("value", "desirability", "gradient", "control", "contains"):
        np.testing.assert_array_equal(getattr(g, q)(PTS), getattr(f, q)(PTS), err_msg=q)
    # rollouts and descents work without the World; same outcomes from the same seed where the
    # classification does not depend on the shapes (paths that end at the dock)
    x0 = np.array([[1.0, 1.0], [0.5, 3.5]])
    d_f, d_g = f.descend(x0), g.descend(x0)
    for a, b in zip(d_f, d_g):
        np.testing.assert_allclose(a.path, b.path)
    r_f = f.simulate(x0, n_paths=50, seed=1)
    r_g = g.simulate(x0, n_paths=50, seed=1)
    np.testing.assert_allclose(r_g.exit_time, r_f.exit_time)
    assert np.mean(r_g.outcome == r_f.outcome) > 0.95


def test_callables_are_named_not_stored(tmp_path):
    problem = fn.NavigationProblem(WORLD, sigma=1.0, lam=1.0, drift=lambda x: 0.1 * np.ones_like(x),
                                   costs={"dock": 0.0, "pillar": lambda x: 10 + x[:, 0]})
    f = fn.solve(problem, h=0.4)
    with pytest.warns(fn.FemnavWarning, match="drift"):
        path = f.save(tmp_path / "f.npz")
    g = fn.load_field(path)
    assert "drift" in g.problem.missing and "cost of 'pillar'" in g.problem.missing
    np.testing.assert_array_equal(g.value(PTS), f.value(PTS))  # queries need no callable
    with pytest.raises(fn.FemnavError, match="drift"):
        g.simulate([1.0, 1.0], n_paths=5)


def test_bad_files(tmp_path):
    with pytest.raises(fn.FemnavError, match="does not exist"):
        fn.load_field(tmp_path / "none.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"\x00" * 100)
    with pytest.raises(fn.FemnavError, match="not a femnav field file"):
        fn.load_field(junk)
    other = tmp_path / "other.npz"
    np.savez(other, a=np.zeros(3))
    with pytest.raises(fn.FemnavError, match="not a femnav field file"):
        fn.load_field(other)
    with pytest.raises(fn.FemnavError, match="must be a file name"):
        fn.load_field(None)


def _read_pgm(path):
    data = path.read_bytes()
    parts = data.split(b"\n", 3)
    assert parts[0] == b"P5" and parts[2] == b"255"
    w, h = map(int, parts[1].split())
    return np.frombuffer(parts[3], np.uint8).reshape(h, w)


def test_grid_and_costmap_exports_read_back(tmp_path, capsys):
    from femnav.cli import main
    from femnav.io import LETHAL

    problem = fn.NavigationProblem(WORLD, sigma=1.0, lam=1.0,
                                   costs={"dock": 0.0, "pillar": 20.0, "wall": 20.0})
    f = fn.solve(problem, h=0.25)
    field_file = f.save(tmp_path / "f.npz")
    assert main(["export", str(field_file), "-o", str(tmp_path / "g.npz"), "--grid", "0.1",
                 "--costmap", str(tmp_path / "map.yaml")]) == 0, capsys.readouterr().err
    g = np.load(tmp_path / "g.npz")
    direct = f.to_grid(0.1)
    np.testing.assert_array_equal(direct["V"], g["V"])
    X, Y = np.meshgrid(g["x"], g["y"])
    assert g["V"].shape == X.shape == (40, 60)
    assert np.allclose(g["x"][:2], [0.05, 0.15]) and np.allclose(g["y"][-1], 3.95)
    pts = np.c_[X.ravel(), Y.ravel()]
    np.testing.assert_array_equal(g["V"].ravel(), f.value(pts))  # the field itself, cell centres
    inside = np.linalg.norm(pts - [3, 2], axis=1) < 0.7  # well inside the pillar
    assert np.all(np.isnan(g["V"].ravel()[inside])) and not g["free"].ravel()[inside].any()
    fr = g["free"].ravel()
    np.testing.assert_allclose(g["control"].reshape(-1, 2)[fr], f.control(pts[fr]))
    np.testing.assert_allclose(g["grad_V"].reshape(-1, 2)[fr], f.gradient(pts[fr]))
    assert np.all(np.isnan(g["grad_V"].reshape(-1, 2)[~fr]))
    # costmap: the YAML a map server reads, and the image: lethal exactly off the free space,
    # cost increasing with V elsewhere
    meta = dict(line.split(": ", 1) for line in (tmp_path / "map.yaml").read_text().splitlines()
                if ": " in line and not line.startswith("#"))
    assert meta["image"] == "map.pgm" and meta["mode"] == "raw"
    assert float(meta["resolution"]) == 0.1 and meta["origin"].startswith("[0, 0")
    img = _read_pgm(tmp_path / "map.pgm")[::-1]  # back to row = y upward
    free = g["free"]
    assert np.all(np.isin(img[~free], [LETHAL, 255])) and np.all(img[free] < LETHAL)
    assert np.all(img.ravel()[inside] == LETHAL)
    v = g["V"][free]
    order = np.argsort(v)
    assert np.all(np.diff(img[free][order].astype(int)) >= 0)  # monotone in V
    vmin, span = v.min(), v.max() - v.min()  # the documented scaling, from the grid's V
    assert np.array_equal(img[free], np.clip(np.rint(99 * (v - vmin) / span), 0, 99))


# -- .vtu loads back ----------------------------------------------------------------------
def _vtu_world():
    return fn.World(fn.box((0, 0), (4, 3)), obstacles={"post": fn.disc((2, 1.5), 0.5)},
                    goals={"dock": fn.disc((3.5, 2.5), 0.3)})


def test_vtu_round_trip_answers_as_the_original(tmp_path):
    problem = fn.NavigationProblem(_vtu_world(), sigma=[[1.0, 0.2], [0.2, 0.6]], lam=0.7,
                                   alpha=0.5, costs={"dock": 0.0, "post": 8.0, "wall": 6.0})
    field = fn.solve(problem, h=0.2)
    path = field.save(tmp_path / "f.vtu")
    import meshio

    assert "V" in meshio.read(path).point_data  # still a plain VTU for ParaView
    back = fn.load_field(path)
    x = np.random.default_rng(0).uniform((0, 0), (4, 3), (500, 2))
    assert np.array_equal(np.isnan(field.value(x)), np.isnan(back.value(x)))
    ok = np.isfinite(field.value(x))
    assert np.allclose(field.value(x)[ok], back.value(x)[ok], rtol=0, atol=1e-12)
    assert np.allclose(field.control(x)[ok], back.control(x)[ok], rtol=0, atol=1e-9)
    assert set(back.mesh.boundaries) == set(field.mesh.boundaries)
    assert back.lam == field.lam and np.allclose(back.problem.sigma, problem.sigma)


def test_vtu_of_a_p2_field_loads_as_p1_and_says_so(tmp_path):
    problem = fn.NavigationProblem(_vtu_world(), sigma=1.0, costs={"dock": 0.0, "post": 8.0})
    field = fn.solve(problem, h=0.3, order=2)
    back = fn.load_field(field.save(tmp_path / "f.vtu"))
    assert back.order == 1 and "P1 from the vertex values of a P2" in back.info["loaded_as"]
    nv = field.mesh.nvertices
    assert np.allclose(back.V, field.V[:nv])


@pytest.mark.parametrize("suffix", [".vtu", ".npz"])
def test_3d_round_trip(tmp_path, suffix):
    import femnav.geometry as g3

    world = g3.World3D(g3.box3((0, 0, 0), (2, 2, 2)), goals={"g": g3.ball((1.5, 1.5, 1.5), 0.3)})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fn.FemnavWarning)
        field = fn.solve(fn.NavigationProblem(world), h=0.4)
    back = fn.load_field(field.save(tmp_path / f"f3{suffix}"))
    x = np.random.default_rng(1).uniform(0.1, 1.9, (200, 3))
    assert np.allclose(field.value(x), back.value(x), equal_nan=True)
    if suffix == ".npz":  # femnav's own file is exact
        for q in ("value", "gradient", "control", "contains"):
            np.testing.assert_array_equal(getattr(back, q)(x), getattr(field, q)(x), err_msg=q)


def test_a_foreign_vtu_is_refused_clearly(tmp_path):
    import meshio

    p = tmp_path / "other.vtu"
    meshio.write(p, meshio.Mesh(np.random.rand(3, 3), [("triangle", np.array([[0, 1, 2]]))]))
    with pytest.raises(fn.FemnavError, match="no femnav field data"):
        fn.load_field(p)
