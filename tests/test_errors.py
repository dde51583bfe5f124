"""Bad input gets a clear femnav error naming the field, and writes nothing."""

import numpy as np
import pytest

import femnav as fn

DOMAIN = fn.box((0, 0), (4, 4))
GOAL = {"g": fn.disc((3, 3), 0.3)}


def world(**kw):
    args = {"domain": DOMAIN, "obstacles": {"o": fn.disc((1, 1), 0.5)}, "goals": GOAL}
    args.update(kw)
    return fn.World(**args)


@pytest.mark.parametrize("make,match", [
    (lambda: world(goals={"g": fn.disc((1, 1), 0.2)}), r"goals\['g'\].*inside an obstacle"),
    (lambda: world(goals={"g": fn.disc((5, 5), 0.3)}), r"goals\['g'\].*outside the domain"),
    (lambda: world(obstacles={"big": fn.rectangle((-1, -1), (5, 5))}),
     r"goals\['g'\].*inside an obstacle|no free space"),
    (lambda: fn.World(DOMAIN, obstacles={"a": fn.rectangle((-1, -1), (5, 2.5)),
                                         "b": fn.rectangle((-1, 2.4), (5, 5))},
                      goals={}), "no free space"),
    (lambda: fn.NavigationProblem(fn.World(DOMAIN, goals={})), "goals is empty.*horizon"),
    (lambda: fn.disc((0, 0), 0.0), "radius"),
    (lambda: fn.polygon([[0, 0], [1, 1]]), "n >= 3"),
    (lambda: fn.polygon([[0, 0], [1, 1], [1, 0], [0, 1]]), "self-intersecting"),
    (lambda: fn.disc((0, np.nan), 1.0), "finite"),
    (lambda: fn.rectangle((0, 0), (0, 1)), "upper"),
    (lambda: fn.star((0, 0), 1.0, 2.0, 5), "r_inner"),
])
def test_geometry_errors(make, match):
    with pytest.raises(fn.GeometryError, match=match):
        make()


def test_obstacles_cover_domain():
    with pytest.raises(fn.GeometryError, match="no free space|inside an obstacle"):
        fn.World(DOMAIN, obstacles={"all": fn.rectangle((-1, -1), (5, 5)) - fn.disc((3, 3), 0.3)},
                 goals=GOAL)


@pytest.mark.parametrize("kw,match", [
    ({"lam": 0.0}, "lam=0.0 must be > 0"),
    ({"lam": -1.0}, "lam"),
    ({"lam": float("nan")}, "lam"),
    ({"sigma": [[1.0, 2.0], [2.0, 1.0]]}, "not positive definite"),
    ({"sigma": [[1.0, 0.5], [0.0, 1.0]]}, "not symmetric"),
    ({"sigma": np.eye(3)}, r"\(2, 2\)"),
    ({"sigma": -1.0}, "positive definite"),
    ({"alpha": -0.5}, "alpha"),
    ({"costs": {"dokc": 0.0}}, "dokc"),
    ({"costs": {"wall": float("inf")}}, r"costs\['wall'\]"),
    ({"drift": 3.0}, "drift must be a callable"),
])
def test_problem_errors(kw, match):
    with pytest.raises(fn.ProblemError, match=match):
        fn.NavigationProblem(world(), **kw)


def test_callable_errors():
    bad_shape = fn.NavigationProblem(world(), drift=lambda x: x[:, :1])
    with pytest.raises(fn.ProblemError, match="drift returned shape"):
        fn.solve(bad_shape, h=0.5)
    nan_q = fn.NavigationProblem(world(), q=lambda x: np.where(x[:, 0] > 2, np.nan, 1.0))
    with pytest.raises(fn.ProblemError, match="q returned non-finite"):
        fn.solve(nan_q, h=0.5)
    neg_q = fn.NavigationProblem(world(), q=lambda x: x[:, 0] - 2)
    with pytest.raises(fn.ProblemError, match="negative"):
        fn.solve(neg_q, h=0.5)


@pytest.mark.parametrize("text,match", [
    ("[domain\nbox = 1", "malformed TOML"),
    ('[domain]\nbox = { lower = [0, 0], upper = [1, 1] }\n[goals.g]\n'
     'disc = { center = [0.5, 0.5], radius = 0.1 }\n[mesh]\nh = "fine"\n', r"line 6.*mesh.h.*str"),
    ('[domain]\nbox = { lower = [0, 0], upper = [1, 1] }\n[goals.g]\n'
     'disk = { center = [0.5, 0.5], radius = 0.1 }\n', r"line 4.*disk.*unknown key"),
    ('[domain]\nbox = { lower = [0, 0], upper = [1, 1] }\n[goals.g]\n'
     'disc = { center = [0.5, 0.5], radius = -0.1 }\n', r"goals\.g\.disc.*radius"),
    ('[domain]\nbox = { lower = [0, 0], upper = [1, 1] }\n[goals.g]\n'
     'disc = { center = [0.5, 0.5], radius = 0.1 }\n[extra]\na = 1\n', r"line 5.*extra"),
    ('[goals.g]\ndisc = { center = [0.5, 0.5], radius = 0.1 }\n', r"missing \[domain\]"),
])
def test_scene_errors(text, match):
    with pytest.raises(fn.SceneError, match=match):
        fn.parse_scene(text, "scene.toml")


def test_unreadable_scene(tmp_path):
    with pytest.raises(fn.SceneError, match="does not exist"):
        fn.load_scene(tmp_path / "nope.toml")
    binary = tmp_path / "b.toml"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(fn.SceneError):
        fn.load_scene(binary)


def test_order_and_solver_errors():
    p = fn.NavigationProblem(world())
    with pytest.raises(fn.ProblemError, match="order"):
        fn.solve(p, h=0.5, order=3)
    with pytest.raises(fn.ProblemError, match="solver"):
        fn.solve(p, h=0.5, solver="magic")


# -- the catalogue behind the table "What happens when…" (docs/reference/bad_inputs.md)
import re  # noqa: E402
from pathlib import Path  # noqa: E402

from bad_inputs import BAD_INPUTS, markdown_table, outcome  # noqa: E402


@pytest.mark.parametrize("what,thunk,exc", BAD_INPUTS, ids=[b[0] for b in BAD_INPUTS])
def test_bad_input_catalogue(what, thunk, exc, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    msg = outcome(thunk, exc)
    assert len(msg) > 15
    assert not list(tmp_path.iterdir())  # nothing written


def test_docs_table_is_current():
    def norm(s):
        return re.sub(r"[-+]?\d[\d.e+-]*", "#", s)

    page = Path(__file__).resolve().parents[1] / "docs" / "reference" / "bad_inputs.md"
    m = re.search(r"<!-- bad-inputs:start -->\n(.*?)\n<!-- bad-inputs:end -->", page.read_text(), re.S)
    assert m, f"{page} lacks the bad-inputs table markers"
    assert norm(m.group(1).strip()) == norm(markdown_table().strip()), \
        f"the table in {page} is stale: regenerate with `python tests/bad_inputs.py`"
