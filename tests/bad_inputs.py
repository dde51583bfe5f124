"""The catalogue of bad inputs and the errors they get.

``test_errors.py`` checks every row; the table "What happens when…" of
``docs/reference/bad_inputs.md`` is generated from it::

    python tests/bad_inputs.py        # prints the Markdown table

and ``test_docs_table_is_current`` fails when the page's copy is stale.
"""

import warnings

import numpy as np

import femnav as fn

BOX = fn.box((0, 0), (4, 4))
GOAL = {"g": fn.disc((3, 3), 0.3)}
WORLD = fn.World(BOX, obstacles={"o": fn.disc((1, 1), 0.5)}, goals=GOAL)
SCENE = '[domain]\nbox = {{ lower = [0, 0], upper = [4, 4] }}\n[goals.g]\n' \
        'disc = {{ center = [3, 3], radius = 0.3 }}\n{extra}'


def _problem(**kw):
    return fn.NavigationProblem(WORLD, **kw)


def _solve(**kw):
    return lambda: fn.solve(_problem(**kw), h=0.5)


def _warn_unreachable():
    ring = fn.disc((1.5, 1.5), 1.0) - fn.disc((1.5, 1.5), 0.6)
    w = fn.World(BOX, obstacles={"ring": ring}, goals=GOAL)
    with warnings.catch_warnings():
        warnings.simplefilter("error", fn.FemnavWarning)
        fn.solve(fn.NavigationProblem(w), h=0.2)


#: (what, thunk, expected exception or warning class)
BAD_INPUTS = [
    ("a disc of radius 0", lambda: fn.disc((0, 0), 0.0), fn.GeometryError),
    ("a polygon with 2 vertices", lambda: fn.polygon([[0, 0], [1, 1]]), fn.GeometryError),
    ("a self-intersecting polygon", lambda: fn.polygon([[0, 0], [1, 1], [1, 0], [0, 1]]),
     fn.GeometryError),
    ("a NaN coordinate", lambda: fn.disc((0, np.nan), 1.0), fn.GeometryError),
    ("a star with r_inner ≥ r_outer", lambda: fn.star((0, 0), 1.0, 2.0, 5), fn.GeometryError),
    ("no goal (a first-exit problem)",
     lambda: fn.NavigationProblem(fn.World(BOX, obstacles={}, goals={})), fn.GeometryError),
    ("a goal inside an obstacle",
     lambda: fn.World(BOX, obstacles={"o": fn.disc((1, 1), 0.5)},
                      goals={"g": fn.disc((1, 1), 0.2)}), fn.GeometryError),
    ("a goal outside the domain", lambda: fn.World(BOX, goals={"g": fn.disc((5, 5), 0.3)}),
     fn.GeometryError),
    ("obstacles that cover the domain",
     lambda: fn.World(BOX, obstacles={"all": fn.rectangle((-1, -1), (5, 5))
                                      - fn.disc((3, 3), 0.3)}, goals=GOAL), fn.GeometryError),
    ("a piece of free space that reaches no goal", _warn_unreachable, fn.FemnavWarning),
    ("lam = 0", lambda: _problem(lam=0.0), fn.ProblemError),
    ("lam = inf", lambda: _problem(lam=float("inf")), fn.ProblemError),
    ("a sigma that is not positive definite", lambda: _problem(sigma=[[1.0, 2.0], [2.0, 1.0]]),
     fn.ProblemError),
    ("a sigma that is not symmetric", lambda: _problem(sigma=[[1.0, 0.5], [0.0, 1.0]]),
     fn.ProblemError),
    ("a 3 × 3 sigma in 2D", lambda: _problem(sigma=np.eye(3)), fn.ProblemError),
    ("alpha < 0", lambda: _problem(alpha=-0.5), fn.ProblemError),
    ("both alpha and q", lambda: _problem(alpha=1.0, q=lambda x: x[:, 0]), fn.ProblemError),
    ("a q that is negative somewhere", _solve(q=lambda x: x[:, 0] - 2), fn.ProblemError),
    ("a q that returns NaN", _solve(q=lambda x: np.where(x[:, 0] > 2, np.nan, 1.0)),
     fn.ProblemError),
    ("a drift of the wrong shape", _solve(drift=lambda x: x[:, :1]), fn.ProblemError),
    ("a drift that raises", _solve(drift=lambda x: 1 / 0), fn.ProblemError),
    ("a cost naming no part", lambda: _problem(costs={"dokc": 0.0}), fn.ProblemError),
    ("a non-finite cost", lambda: _problem(costs={"wall": float("nan")}), fn.ProblemError),
    ("h so small the mesh would exceed max_elements",
     lambda: fn.solve(_problem(), h=0.001, max_elements=100_000), fn.MeshError),
    ("h ≤ 0", lambda: fn.solve(_problem(), h=-1.0), fn.ProblemError),
    ("order = 3", lambda: fn.solve(_problem(), h=0.5, order=3), fn.ProblemError),
    ("scheme='semi-lagrangian' on a mesh (ImplicitWorld grids only)",
     lambda: fn.solve(_problem(), h=0.5, scheme="semi-lagrangian"), fn.ProblemError),
    ("an AMG solve that does not converge",
     lambda: fn.solve(_problem(alpha=1.0), h=0.2,
                     options=fn.SolverOptions(solver="amg", maxiter=1)), fn.SolverError),
    ("a mesh file that does not exist", lambda: fn.load_mesh("missing.msh"), fn.MeshError),
    ("a scene with an unknown key",
     lambda: fn.parse_scene(SCENE.format(extra="[problem]\nlam = 1.0\nsgima = 2.0\n"),
                            "scene.toml"), fn.SceneError),
    ("a scene value of the wrong type",
     lambda: fn.parse_scene(SCENE.format(extra='[mesh]\nh = "fine"\n'), "scene.toml"),
     fn.SceneError),
    ("a scene shape with a bad value",
     lambda: fn.parse_scene(SCENE.format(extra="[obstacles.o]\ndisc = { center = [1, 1], "
                                               "radius = -1 }\n"), "scene.toml"),
     fn.SceneError),
    ("malformed TOML", lambda: fn.parse_scene("[domain\nbox = 1", "scene.toml"), fn.SceneError),
]


_FIELD = []


def _field():
    """One coarse solved field, shared by the rows on paths (built on first use)."""
    if not _FIELD:
        _FIELD.append(fn.solve(_problem(), h=0.5))
    return _FIELD[0]


def _gap_world(gap):
    return fn.World(BOX, obstacles={"a": fn.rectangle((1, 0.5), (2, 3)),
                                    "b": fn.rectangle((2 + gap, 0.5), (3, 3))}, goals=GOAL)


def _tiny_discs():
    rng = np.random.default_rng(0)
    return fn.World(BOX, obstacles={f"d{i}": fn.disc(rng.uniform(0.2, 2.5, 2), 0.001)
                                    for i in range(300)}, goals=GOAL)


DISC = fn.disc((0, 0), 1.0)

#: the adversarial rows of issue 17: hangs, raw exceptions, silent acceptance
BAD_INPUTS += [
    # -- unbounded work --------------------------------------------------------
    ("a star with 100k points", lambda: fn.star((2, 2), 1.0, 0.5, 100_000), fn.GeometryError),
    ("a polygon with 50k vertices",
     lambda: fn.polygon(np.c_[np.cos(np.arange(50_000) * 2e-4 * np.pi),
                              np.sin(np.arange(50_000) * 2e-4 * np.pi)]), fn.GeometryError),
    ("300 discs of radius 0.001 over a budget of 20000",
     lambda: fn.mesh_world(_tiny_discs(), 0.3, max_elements=20_000), fn.MeshError),
    ("a 1e-3 gap that needs more triangles than max_elements",
     lambda: fn.mesh_world(_gap_world(1e-3), 0.3, max_elements=2000), fn.MeshError),
    ("min_angle = 40", lambda: fn.mesh_world(WORLD, 0.5, min_angle=40), fn.MeshError),
    ("max_elements = 0", lambda: fn.mesh_world(WORLD, 0.5, max_elements=0), fn.MeshError),
    ("mesher = 'delaunay'", lambda: fn.mesh_world(WORLD, 0.5, mesher="delaunay"), fn.MeshError),
    ("descend(t_max=nan)", lambda: _field().descend((0.5, 3.0), t_max=float("nan")),
     fn.ProblemError),
    ("simulate(t_max=inf)", lambda: _field().simulate((0.5, 3.0), t_max=float("inf")),
     fn.ProblemError),
    # -- wrong types and values -------------------------------------------------
    ("rotate(inf)", lambda: DISC.rotate(float("inf")), fn.GeometryError),
    ("rotate('abc')", lambda: DISC.rotate("abc"), fn.GeometryError),
    ("offset(None)", lambda: DISC.offset(None), fn.GeometryError),
    ("scale((1, 2, 3)) in 2D", lambda: DISC.scale((1, 2, 3)), fn.GeometryError),
    ("scale(1e300)", lambda: DISC.scale(1e300), fn.GeometryError),
    ("ellipse(angle=nan)", lambda: fn.ellipse((0, 0), (1, 2), angle=float("nan")),
     fn.GeometryError),
    ("a disc centre of complex numbers", lambda: fn.disc((1j, 0), 1.0), fn.GeometryError),
    ("a star with 2.5 points", lambda: fn.star((0, 0), 1.0, 0.5, 2.5), fn.GeometryError),
    ("goal_h = '0.1'", lambda: fn.mesh_world(WORLD, 0.5, goal_h="0.1"), fn.MeshError),
    ("h = True", lambda: fn.mesh_world(WORLD, True), fn.MeshError),
    ("load_mesh(None)", lambda: fn.load_mesh(None), fn.MeshError),
    ("mesh_from_file(None)", lambda: fn.mesh_from_file(None), fn.GeometryError),
    ("RigidRobot(parts=None)", lambda: fn.RigidRobot(parts=None), fn.GeometryError),
    ("a cost callable returning strings",
     _solve(q=lambda x: np.array(["a"] * len(x))), fn.ProblemError),
    ("simulate(n_paths=None)", lambda: _field().simulate((0.5, 3.0), n_paths=None),
     fn.ProblemError),
    ("simulate(dt='a')", lambda: _field().simulate((0.5, 3.0), dt="a"), fn.ProblemError),
    ("simulate(record='all')", lambda: _field().simulate((0.5, 3.0), record="all"),
     fn.ProblemError),
    ("simulate(seed=1.5)", lambda: _field().simulate((0.5, 3.0), seed=1.5), fn.ProblemError),
    ("simulate(seed=-1)", lambda: _field().simulate((0.5, 3.0), seed=-1), fn.ProblemError),
    ("descend(speed=0)", lambda: _field().descend((0.5, 3.0), speed=0), fn.ProblemError),
    ("descend(speed=-1)", lambda: _field().descend((0.5, 3.0), speed=-1), fn.ProblemError),
    ("a policy that raises",
     lambda: _field().simulate((0.5, 3.0), n_paths=5, policy=lambda x: 1 / 0), fn.ProblemError),
    # -- accepted silently before -----------------------------------------------
    ("a NaN start", lambda: _field().simulate((np.nan, 3.0), n_paths=5), fn.GeometryError),
    ("a NaN start of a descent", lambda: _field().descend((np.nan, 3.0)), fn.GeometryError),
    ("a complex start", lambda: _field().simulate((0.5 + 1j, 3.0), n_paths=5),
     fn.GeometryError),
    ("a policy returning NaN",
     lambda: _field().simulate((0.5, 3.0), n_paths=5, policy=lambda x: np.full_like(x, np.nan)),
     fn.ProblemError),
    ("drift_step = -1", lambda: _field().simulate((0.5, 3.0), n_paths=5, drift_step=-1),
     fn.ProblemError),
    ("a complex drift", _solve(drift=lambda x: x * 1j), fn.ProblemError),
    ("a wall cost of 1e300", lambda: _problem(costs={"wall": 1e300}), fn.ProblemError),
    # -- messages that misled -----------------------------------------------------
    ("a repeated polygon vertex", lambda: fn.polygon([[0, 0], [1, 0], [1, 0], [0, 1]]),
     fn.GeometryError),
    ("sigma = diag(1e6, 1e-6)", lambda: _problem(sigma=np.diag([1e6, 1e-6])), fn.ProblemError),
]


def _tmp_file(name, data):
    """A file outside the working directory (the catalogue test checks that nothing is
    written there)."""
    import tempfile
    from pathlib import Path
    folder = Path(tempfile.gettempdir()) / "femnav-bad-inputs"  # a fixed name: the docs page
    folder.mkdir(exist_ok=True)                                   # table quotes the path
    path = folder / name
    path.write_bytes(data)
    return path


def _flat_stl():
    import trimesh
    tm = trimesh.creation.box((1, 1, 1))
    tm.vertices[:, 2] = 0.0
    return _tmp_file("flat.stl", tm.export(file_type="stl"))


WORLD3 = fn.World3D(fn.box3((0, 0, 0), (2, 2, 2)), goals={"g": fn.ball((1.8, 1.8, 1.8), 0.1)})
GAP3 = fn.World3D(fn.box3((0, 0, 0), (2, 2, 2)),
                  obstacles={"a": fn.box3((0.3, 0.3, 0.3), (1, 1.7, 1.7)),
                             "b": fn.box3((1.002, 0.3, 0.3), (1.7, 1.7, 1.7))},
                  goals={"g": fn.ball((1.8, 1.8, 1.8), 0.1)})


def _gripper(k=1.0):
    from femnav.cspace import RigidRobot
    parts = [fn.rectangle((-0.3, -1.05), (0.0, 1.05)), fn.rectangle((0.0, 0.75), (1.2, 1.05)),
             fn.rectangle((0.0, -1.05), (1.2, -0.75))]
    return RigidRobot([p.scale(k) for p in parts], grasp=fn.rectangle((0, -0.75), (1.2, 0.75))
                      .scale(k))


def _cspace(robot, domain, target, **kw):
    from femnav.cspace import CSpace
    nut = fn.rectangle((-0.55, -0.55), (0.55, 0.55))
    space = CSpace(robot, domain, obstacles={"nut": nut}, target=target)
    return fn.solve(fn.NavigationProblem(space, **kw), 0.3, n_theta=12)


#: issue 17, second pass: Monte Carlo without meaning, empty C-goals, misleading messages
BAD_INPUTS += [
    ("feynman_kac where almost no path reaches the goal",
     lambda: fn.feynman_kac(_field(), (0.5, 0.5), n_paths=5), fn.FemnavWarning),
    ("certify with t_max far below the exit time",
     lambda: fn.certify(_field(), (0.5, 3.0), n_paths=20, t_max=1e-4, feynman_kac=False),
     fn.FemnavWarning),
    ("a C-space target out of the grasp's reach",
     lambda: _cspace(_gripper(), ((-3, -3), (3, 3)), fn.rectangle((10, 10), (11, 11))),
     fn.GeometryError),
    ("a C-space robot that overlaps the obstacle at every pose",
     lambda: _cspace(_gripper(6.0), ((-1, -1), (1, 1)), "nut"), fn.GeometryError),
    ("an STL file of random bytes",
     lambda: fn.mesh_from_file(_tmp_file("r.stl", np.random.default_rng(0).bytes(2000))),
     fn.GeometryError),
    ("a closed STL surface of zero thickness (flat box)",
     lambda: fn.mesh_from_file(_flat_stl()), fn.GeometryError),
    ("from_dynamics with G = 1e200·I",
     lambda: fn.from_dynamics(WORLD, G=1e200 * np.eye(2)), fn.ProblemError),
    ("mesh_world3d(min_ratio=1)", lambda: fn.mesh_world3d(WORLD3, 0.5, min_ratio=1.0),
     fn.MeshError),
    ("mesh_world3d(min_dihedral=30)", lambda: fn.mesh_world3d(WORLD3, 0.5, min_dihedral=30),
     fn.MeshError),
    ("a 2e-3 gap in 3D that needs more tetrahedra than max_elements",
     lambda: fn.mesh_world3d(GAP3, 0.3, max_elements=4000), fn.MeshError),
]


def outcome(thunk, expected):
    """Run ``thunk``; return the message of the expected error or warning."""
    try:
        with warnings.catch_warnings():
            if issubclass(expected, Warning):
                warnings.simplefilter("error", expected)
            thunk()
    except expected as exc:
        return str(exc)
    raise AssertionError(f"expected {expected.__name__}, nothing raised")


def markdown_table():
    rows = ["| What happens when… | Exception | Message |", "|---|---|---|"]
    for what, thunk, exc in BAD_INPUTS:
        msg = outcome(thunk, exc).replace("|", "\\|").replace("\n", " ")
        rows.append(f"| {what} | `{exc.__name__}` | {msg} |")
    return "\n".join(rows)



def _zip_bomb():
    import zipfile

    path = _tmp_file("bomb.npz", b"")
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("V.npy", b"\0" * (300 << 20))
    return fn.load_field(path)


def _grid_world_goal_far():
    world = fn.ImplicitWorld(bounds=[(-1, 1)] * 2, obstacles={},
                             goals={"goal": lambda X: np.linalg.norm(X - 5.0, axis=1) - 0.3})
    return fn.solve(fn.NavigationProblem(world, costs={"goal": 0.0, "wall": 3.0}), 0.2)


def _scene_outside():
    path = _tmp_file("outside.toml", ("[domain]\nbox3 = { lower = [0, 0, 0], upper = [2, 2, 2] }\n"
                                      "[goals.g]\nball = { center = [1, 1, 1], radius = 0.2 }\n"
                                      "[obstacles.o]\nmesh = { file = \"/etc/passwd\" }\n").encode())
    return fn.load_scene(path)


# this round's additions: the readers and front doors an independent check tried
BAD_INPUTS += [
    ("fn.solve(world) instead of a problem", lambda: fn.solve(WORLD, 0.5), fn.ProblemError),
    ("a C-space keyword on a World", lambda: fn.solve(_problem(), 0.5, n_theta=4),
     fn.ProblemError),
    ("adapt= with an unknown key", lambda: fn.solve(_problem(), 0.5, adapt={"tol": 0.1, "x": 1}),
     fn.ProblemError),
    ("a SolverOptions tolerance ≤ 0", lambda: fn.SolverOptions(tol=0.0), fn.ProblemError),
    ("solve_basis(parts=5)", lambda: fn.solve_basis(_problem(), 0.5, parts=5), fn.ProblemError),
    ("from_dynamics(q='abc')", lambda: fn.from_dynamics(WORLD, q="abc"), fn.ProblemError),
    ("a control matrix callable that raises",
     lambda: _field().with_control_matrix(lambda x: 1 / 0).control([2.0, 3.0]), fn.ProblemError),
    ("an ImplicitWorld goal that holds no grid node", _grid_world_goal_far, fn.ProblemError),
    ("field.save(None)", lambda: _field().save(None), fn.FemnavError),
    ("to_grid at a resolution whose arrays exceed the memory budget",
     lambda: _field().to_grid(1e-5), fn.FemnavError),
    ("a .vtu of random bytes (meshio would exit Python)",
     lambda: fn.load_field(_tmp_file("r.vtu", np.random.default_rng(0).bytes(2000))),
     fn.FemnavError),
    ("a .vtu that declares XML entities",
     lambda: fn.load_field(_tmp_file("e.vtu", b'<?xml version="1.0"?><!DOCTYPE l [<!ENTITY a "a">]>'
                                              b"<VTKFile>&a;</VTKFile>")), fn.FemnavError),
    ("a 300 MiB zip bomb as a field file", _zip_bomb, fn.FemnavError),
    ("a scene mesh file outside the scene's folder", _scene_outside, fn.SceneError),
    ("mppi_rollouts(control_dt=1e-7)",
     lambda: __import__("femnav.baselines", fromlist=["x"]).mppi_rollouts(
         _field(), [1.0, 1.0], n_episodes=1, control_dt=1e-7), fn.ProblemError),
]


_MAP_YAML = dict(image="m.pgm", resolution="0.1", origin="[0.0, 0.0, 0.0]", negate="0",
                 occupied_thresh="0.65", free_thresh="0.196")


def _load_map(pgm=None, goal=(0.15, 0.15, 0.05), data=None, **over):
    """fn.load_map on a map written beside the catalogue (the map: 6 x 6 free cells unless
    ``pgm`` is given as rows of pixel values, or ``data`` as the image file's bytes)."""
    keys = {**_MAP_YAML, **over}
    if data is None:
        rows = np.full((6, 6), 254) if pgm is None else np.asarray(pgm)
        data = f"P5\n{rows.shape[1]} {rows.shape[0]}\n255\n".encode() + \
            rows.astype(np.uint8).tobytes()
    _tmp_file("m.pgm", data)
    text = "".join(f"{k}: {v}\n" for k, v in keys.items() if v is not None)
    return fn.load_map(_tmp_file("m.yaml", text.encode()), goals={"g": goal})


def _cut_off():
    rows = np.full((6, 6), 254)
    rows[:, 3] = 0
    return rows


def _non_utf8_yaml():
    return fn.load_map(_tmp_file("m.yaml", b"image: m\xe9.pgm\n"), goals={"g": (0, 0, 1)})


#: issue 33: ROS map files
BAD_INPUTS += [
    ("a map YAML without `resolution`", lambda: _load_map(resolution=None), fn.FemnavError),
    ("a map YAML whose image is missing", lambda: _load_map(image="gone.pgm"),
     fn.FemnavError),
    ("a map YAML with mode: fancy", lambda: _load_map(mode="fancy"), fn.FemnavError),
    ("a map YAML with occupied_thresh: 1.5", lambda: _load_map(occupied_thresh="1.5"),
     fn.FemnavError),
    ("a map YAML with free_thresh ≥ occupied_thresh", lambda: _load_map(free_thresh="0.7"),
     fn.FemnavError),
    ("a map YAML with resolution: 0", lambda: _load_map(resolution="0"), fn.FemnavError),
    ("a map YAML with resolution: .nan", lambda: _load_map(resolution=".nan"), fn.FemnavError),
    ("an all-occupied map", lambda: _load_map(np.zeros((6, 6))), fn.GeometryError),
    ("a map whose free space is cut off from the goal", lambda: _load_map(_cut_off()),
     fn.GeometryError),
    ("a map goal outside the map", lambda: _load_map(goal=(2.0, 0.2, 0.05)), fn.GeometryError),
    ("a map goal in an occupied cell", lambda: _load_map(_cut_off(), goal=(0.35, 0.2, 0.05)),
     fn.GeometryError),
    ("a map goal in an unknown cell",
     lambda: _load_map(np.where(np.arange(6) >= 3, 205, 254)[None].repeat(6, 0),
                       goal=(0.35, 0.2, 0.05)), fn.GeometryError),
    ("a map image over the size budget (checked before decoding)",
     lambda: _load_map(data=b"P5\n20000 10000\n255\n"), fn.FemnavError),
    ("a truncated PGM", lambda: _load_map(data=b"P5\n6 6\n255\n\x00\x00"), fn.FemnavError),
    ("a corrupt PNG", lambda: _load_map(data=b"\x89PNG\r\n\x1a\n" + bytes(40)),
     fn.FemnavError),
    ("a 16-bit PGM with maxval 65536",
     lambda: _load_map(data=b"P5\n2 2\n65536\n" + bytes(8)), fn.FemnavError),
    ("a map YAML that is not UTF-8", _non_utf8_yaml, fn.FemnavError),
]


if __name__ == "__main__":
    print(markdown_table())
