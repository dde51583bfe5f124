"""``fn.compare``'s result: a short repr, ``table`` as a property (the 0.2 method still
works, deprecated), and default starts spread over the free space, away from the goal."""

import numpy as np
import pytest

import femnav as fn

WORLD = fn.World(fn.box((0, 0), (10, 10)), obstacles={"pillar": fn.disc((5, 5), 1.0)},
                 goals={"dock": fn.disc((9, 9), 0.4)})


@pytest.fixture(scope="module")
def result():
    return fn.compare(WORLD, methods=("femnav",), n_starts=8, n_paths=8, h=0.5, sigma=1.0,
                      lam=1.0, costs={"goal": 0.0, "obstacle": 20.0, "wall": 20.0})


def test_repr_is_short_and_names_each_method(result):
    text = repr(result)
    assert len(text) < 400 and text.count("\n") == len(result.methods)
    assert "femnav: success" in text and ".table" in text


def test_table_is_a_property_and_the_old_call_warns(result):
    table = result.table
    assert isinstance(table, str) and table.count("| femnav |") == 1
    assert "mean J" in table.splitlines()[2]
    with pytest.warns(fn.FemnavDeprecationWarning, match=r"table\(\) is deprecated"):
        assert result.table() == table


def test_default_starts_spread_over_the_free_space(result):
    """Farthest-point starts: none near the goal, none near another. Eight uniform random
    points in a 10 × 10 box come within 1.0 of each other with probability ≈ 0.6, and of
    the goal's centre within 3 with ≈ 0.9; the spread starts keep > 2 and > 4."""
    x0 = result.x0
    assert x0.shape == (8, 2)
    assert np.all(WORLD.part_at(x0) == -1)
    assert np.min(np.linalg.norm(x0 - [9, 9], axis=1)) > 4.0
    d = np.linalg.norm(x0[:, None] - x0[None], axis=2)
    assert np.min(d[np.triu_indices(8, 1)]) > 2.0
