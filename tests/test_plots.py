"""Figures a person reads: representative paths, one colorbar per comparison panel, labels."""

from types import SimpleNamespace

import matplotlib

matplotlib.use("Agg")
import numpy as np  # noqa: E402

from femnav.io import representative_paths  # noqa: E402


def _fake(start, outcome):
    return SimpleNamespace(paths=[np.zeros((2, 2))] * len(start), start=np.asarray(start),
                           outcome=np.asarray(outcome))


def test_representative_paths_cover_every_start_and_the_rare_outcomes():
    start = np.repeat([0, 1, 2], 20)
    outcome = np.array(["goal"] * 60, dtype=object)
    outcome[[45, 50]] = "collision"
    outcome[7] = "timeout"
    idx = representative_paths(_fake(start, outcome), 6)
    assert len(idx) <= 6 and len(set(idx)) == len(idx)
    assert set(start[idx]) == {0, 1, 2}
    assert {"collision", "timeout"} <= set(outcome[idx])


def test_representative_paths_small_cases():
    assert representative_paths(_fake([], []), 5).size == 0
    assert representative_paths(_fake([0, 0, 0], ["goal"] * 3), 0).size == 0
    assert list(representative_paths(_fake([0, 0, 0], ["goal"] * 3), 10)) == [0, 1, 2]
