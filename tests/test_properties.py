"""Property tests over random worlds (hypothesis).

Random discs, rectangles, stars and polygons in a 10 × 10 box, a random goal,
random Σ (eigenvalues 0.2–3, any orientation), λ ∈ [0.1, 5], α ∈ [0, 20]:

* ``solve`` either returns a field or raises a ``FemnavError`` — never another
  exception — and at least :data:`MIN_SOLVED` of the worlds return a field;
* V is finite on every node and ≥ the smallest boundary cost; Ψ = e^{−V/λ} is
  in (0, 1] wherever it is representable (all costs ≥ 0);
* for the Navigation PDE (α = 0, obstacle and wall costs ≥ 40λ, goal cost ≤ 2)
  gradient flow never ends in a collision from random free starts whose V is
  below the obstacle and wall costs (V decreases along the flow).

Profiles: ``ci`` (200 worlds, the default) and ``long`` (2000 worlds):
``FEMNAV_HYPOTHESIS_PROFILE=long python -m pytest tests/test_properties.py``.
"""

import os
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import femnav as fn

settings.register_profile("ci", max_examples=200, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("long", max_examples=2000, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("FEMNAV_HYPOTHESIS_PROFILE", "ci"))

coord = st.floats(0.5, 9.5)
size = st.floats(0.3, 2.0)


@st.composite
def obstacle(draw):
    """A shape *recipe* (built inside the test, so a bad one meets its try block)."""
    kind = draw(st.sampled_from(["disc", "rect", "star", "poly"]))
    c = (draw(coord), draw(coord))
    r = draw(size)
    if kind == "disc":
        return lambda: fn.disc(c, r)
    if kind == "rect":
        w, h = draw(size), draw(size)
        return lambda: fn.rectangle((c[0] - w / 2, c[1] - h / 2), (c[0] + w / 2, c[1] + h / 2))
    if kind == "star":
        ri, n, ang = r * draw(st.floats(0.3, 0.9)), draw(st.integers(3, 7)), draw(st.floats(0, 360))
        return lambda: fn.star(c, r, ri, n, angle=ang)
    n = draw(st.integers(3, 8))  # star-shaped about c, hence (nearly always) simple
    ang = np.sort(np.array(draw(st.lists(st.floats(0, 2 * np.pi), min_size=n, max_size=n,
                                         unique=True))))
    rad = np.array(draw(st.lists(st.floats(0.3, 1.0), min_size=n, max_size=n))) * r
    return lambda: fn.polygon(np.c_[c[0] + rad * np.cos(ang), c[1] + rad * np.sin(ang)])


@st.composite
def scenario(draw):
    obs = draw(st.lists(obstacle(), min_size=0, max_size=5))
    goal = fn.disc((draw(coord), draw(coord)), draw(st.floats(0.2, 0.8)))
    ev = draw(st.lists(st.floats(0.2, 3.0), min_size=2, max_size=2))
    th = draw(st.floats(0, np.pi))
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    sigma = R @ np.diag(ev) @ R.T
    lam = draw(st.floats(0.1, 5.0))
    alpha = draw(st.sampled_from([0.0, 0.0, draw(st.floats(0.0, 20.0))]))
    # for the Navigation PDE, obstacles and walls cost ≥ 40λ: the classical setting in
    # which every start is better off heading for the goal (with cheap obstacles,
    # crashing can be optimal far from the goal — then a "collision" is no bug)
    lo = 40 * lam if alpha == 0 else 3.0
    costs = {"goal": draw(st.floats(0, 2)), "obstacle": draw(st.floats(lo, lo + 40)),
             "wall": draw(st.floats(lo, lo + 40))}
    seed = draw(st.integers(0, 2**31 - 1))
    return obs, goal, sigma, lam, alpha, costs, seed


#: share of the generated worlds that must solve (the rest raise a FemnavError: a
#: self-intersecting polygon, a goal inside an obstacle or partly outside the box).
#: Measured with the ``ci`` profile: 174 of 200 worlds solved (87 %); without this
#: floor the test would pass if every world raised.
MIN_SOLVED = 0.75


@pytest.mark.slow
def test_random_worlds():
    outcomes = []  # per generated world: did it solve?

    @given(scenario())
    def one_world(sc):
        outcomes.append(check_world(sc))

    one_world()
    tried, solved = len(outcomes), sum(outcomes)
    assert tried >= settings.default.max_examples // 2, tried
    assert solved >= MIN_SOLVED * tried, f"only {solved} of {tried} worlds solved"


def check_world(sc):
    """Solve one generated world and check its field; False when it raised a FemnavError."""
    obs, goal, sigma, lam, alpha, costs, seed = sc
    try:
        world = fn.World(fn.box((0, 0), (10, 10)),
                         obstacles={f"o{i}": make() for i, make in enumerate(obs)},
                         goals={"g": goal})
        problem = fn.NavigationProblem(world, sigma=sigma, lam=lam, alpha=alpha, costs=costs)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", fn.FemnavWarning)
            field = fn.solve(problem, h=0.6)
    except fn.FemnavError:
        return False
    V = field.V
    assert np.all(np.isfinite(V))
    assert V.min() >= min(costs.values()) - 1e-9 * max(1.0, np.abs(V).max())
    psi = field.psi
    assert np.all(psi <= 1.0 + 1e-12)
    assert np.all(psi[V / lam < 700] > 0)
    if alpha == 0.0:
        # V decreases along the flow and V = φ on an obstacle or the wall, so from
        # a start with V(x0) below every obstacle and wall cost the flow cannot end
        # on one (where V(x0) is that high, the solution itself says crashing is as
        # good as going on: a pocket sealed off, or a gap the mesh does not resolve)
        rng = np.random.default_rng(seed)
        x0 = rng.uniform(0.2, 9.8, (40, 2))
        x0 = x0[field.contains(x0)]
        x0 = x0[field.value(x0) < min(costs["obstacle"], costs["wall"]) - lam][:5]
        for d in (field.descend(x0) if len(x0) else []):
            assert d.reason != "collision", (d.reason, d.part, d.path[0])
    return True
