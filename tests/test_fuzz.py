"""Fuzz profile over the public API (issue 17): random argument *types* and values.

Every call must return a valid result or raise a :class:`FemnavError` (warnings
must be :class:`FemnavWarning`), within a time bound. The default profile takes
a few seconds; ``FEMNAV_FUZZ=long`` runs the long one (``FEMNAV_FUZZ_EXAMPLES``
examples per target, default 2000). Counts tried / passing are printed at the end
of the long run (``pytest -s``).
"""

import math
import os
import time
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

import femnav as fn

LONG = os.environ.get("FEMNAV_FUZZ") == "long"
N = int(os.environ.get("FEMNAV_FUZZ_EXAMPLES", "2000")) if LONG else 40
FUZZ = settings(max_examples=N, deadline=None, derandomize=not LONG, database=None, phases=[Phase.explicit, Phase.generate],
                suppress_health_check=list(HealthCheck))
TIME_LIMIT = 20.0  # seconds per call

# anything a caller might pass: numbers of every kind, strings, containers, junk
scalars = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**30, 10**30),
    st.booleans(), st.none(), st.text(max_size=4), st.complex_numbers(),
    st.sampled_from([np.float32(0.3), np.int64(3), np.float64("nan"), np.bool_(True),
                     np.complex128(1 + 1j), 1e-300, 1e300, -0.0, 0.5, 2, 3.5]))
anything = st.one_of(scalars, st.lists(scalars, max_size=4), st.tuples(scalars, scalars),
                     st.dictionaries(st.text(max_size=3), scalars, max_size=2))
vec2 = st.one_of(anything, st.tuples(st.floats(-10, 10), st.floats(-10, 10)))
small = st.one_of(anything, st.floats(0.05, 3.0))

BOX = fn.box((0, 0), (4, 4))
GOAL = {"g": fn.disc((3, 3), 0.3)}
WORLD = fn.World(BOX, obstacles={"o": fn.disc((1, 1), 0.5)}, goals=GOAL)
COUNTS = {}
_FIELD = []


def field():
    if not _FIELD:
        _FIELD.append(fn.solve(fn.NavigationProblem(WORLD), h=0.5))
    return _FIELD[0]


def check(name, thunk):
    """The contract: a result or a FemnavError, FemnavWarnings only, in bounded time."""
    tried, ok = COUNTS.get(name, (0, 0))
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as ws:
        warnings.simplefilter("always")
        try:
            thunk()
        except fn.FemnavError:
            pass
    dt = time.perf_counter() - t0
    bad = [w for w in ws if not issubclass(w.category, fn.FemnavWarning)]
    COUNTS[name] = (tried + 1, ok + (not bad and dt < TIME_LIMIT))
    assert not bad, f"{name}: non-femnav warning {bad[0].category.__name__}: {bad[0].message}"
    assert dt < TIME_LIMIT, f"{name} took {dt:.1f} s"


@FUZZ
@given(center=vec2, radius=small)
def test_fuzz_disc(center, radius):
    check("disc", lambda: fn.disc(center, radius).section(0.1))


@FUZZ
@given(c=vec2, a=vec2, angle=anything)
def test_fuzz_ellipse(c, a, angle):
    check("ellipse", lambda: fn.ellipse(c, a, angle=angle))


@FUZZ
@given(lo=vec2, hi=vec2)
def test_fuzz_rectangle(lo, hi):
    check("rectangle", lambda: fn.rectangle(lo, hi))


@FUZZ
@given(v=st.one_of(anything, st.lists(st.tuples(st.floats(-5, 5), st.floats(-5, 5)),
                                      max_size=8)))
def test_fuzz_polygon(v):
    check("polygon", lambda: fn.polygon(v))


@FUZZ
@given(c=vec2, ro=small, ri=small, n=st.one_of(anything, st.integers(-3, 40)), angle=anything)
def test_fuzz_star(c, ro, ri, n, angle):
    check("star", lambda: fn.star(c, ro, ri, n, angle))


@FUZZ
@given(op=st.sampled_from(["rotate", "translate", "scale", "offset"]), arg=anything)
def test_fuzz_transforms(op, arg):
    check(op, lambda: getattr(fn.disc((2, 2), 0.5), op)(arg).section(0.1))


@FUZZ
@given(h=st.one_of(anything, st.floats(0.2, 2.0)), goal_h=st.one_of(st.none(), anything),
       min_angle=st.one_of(anything, st.floats(0, 40)),
       max_elements=st.one_of(anything, st.integers(-5, 3000)))
def test_fuzz_mesh_world(h, goal_h, min_angle, max_elements):
    check("mesh_world", lambda: fn.mesh_world(WORLD, h, goal_h=goal_h, min_angle=min_angle,
                                              max_elements=max_elements))


@FUZZ
@given(kw=st.dictionaries(st.sampled_from(["lam", "sigma", "alpha", "costs", "drift"]),
                          anything, max_size=3))
def test_fuzz_problem(kw):
    check("NavigationProblem", lambda: fn.NavigationProblem(WORLD, **kw))


@FUZZ
@given(x0=vec2, kw=st.dictionaries(
    st.sampled_from(["n_paths", "dt", "t_max", "seed", "record", "drift_step", "controlled"]),
    anything, max_size=3))
def test_fuzz_simulate(x0, kw):
    kw.setdefault("n_paths", 4)
    if isinstance(kw["n_paths"], (int, np.integer)) and not isinstance(kw["n_paths"], bool) \
            and kw["n_paths"] > 50:
        kw["n_paths"] = 50  # the budget of a fuzz call, not a hang
    for k in ("t_max", "dt"):  # finite huge times are honest long runs: cap them
        v = kw.get(k)
        if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) \
                and v > 50:
            kw[k] = 50.0
    if isinstance(kw.get("dt"), (int, float)) and 0 < kw["dt"] < 1e-3:
        kw["dt"] = 1e-3
    check("simulate", lambda: field().simulate(x0, **kw))


@FUZZ
@given(x0=vec2, kw=st.dictionaries(st.sampled_from(["step", "t_max", "speed", "tol",
                                                    "max_steps"]), anything, max_size=3))
def test_fuzz_descend(x0, kw):
    for k in ("step",):
        if isinstance(kw.get(k), (int, float)) and 0 < kw[k] < 1e-3:
            kw[k] = 1e-3
    if isinstance(kw.get("max_steps"), int) and kw["max_steps"] > 10**5:
        kw["max_steps"] = 10**5
    check("descend", lambda: field().descend(x0, **kw))


@FUZZ
@given(path=anything)
def test_fuzz_readers(path):
    check("load_mesh", lambda: fn.load_mesh(path))
    check("mesh_from_file", lambda: fn.mesh_from_file(path))


def test_fuzz_counts():
    """Runs last in this file: every fuzz target was tried and all passed."""
    if not COUNTS:
        pytest.fail("no fuzz target ran: run test_fuzz_counts together with the fuzz tests "
                    "of this file")
    print("\nfuzz tried / passing:", {k: f"{t}/{p}" for k, (t, p) in sorted(COUNTS.items())},
          "total", sum(t for t, _ in COUNTS.values()), "/", sum(p for _, p in COUNTS.values()))
    assert all(t == p for t, p in COUNTS.values())
