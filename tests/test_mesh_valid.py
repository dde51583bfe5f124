"""Valid meshes where outlines meet: no flat, folded or overlapping cell, for every 2D mesher.

Facts checked (not numbers from the code under test): across an interior edge the two
opposite vertices lie on opposite sides; the angles at an interior vertex sum to 2π;
the cells' areas add up to the free space's area; and a mesh folded on purpose is
refused. Before the projection onto curves was guarded, 13 of 36 crowded worlds
(20–80 discs and rectangles, Σ ratio 1–100) had folded cells.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import femnav as fn
from femnav.mesh import MESHERS_2D, check_valid, fold_report

BOX = fn.box((0, 0), (4, 4))
GOAL = {"g": fn.disc((0.3, 0.3), 0.15)}


def _independent_fold_count(p, t):
    """Folded interior edges and overlapping vertices, computed here from scratch."""
    e = np.concatenate([t[:, [1, 2]], t[:, [2, 0]], t[:, [0, 1]]])
    o = np.concatenate([t[:, 0], t[:, 1], t[:, 2]])
    es = np.sort(e, axis=1)
    key = es[:, 0] * (len(p) + 1) + es[:, 1]
    order = np.argsort(key, kind="stable")
    ks = key[order]
    pr = np.flatnonzero(ks[1:] == ks[:-1])
    e1, e2 = order[pr], order[pr + 1]
    a, b = p[es[e1, 0]], p[es[e1, 1]]

    def side(q):
        return (b[:, 0] - a[:, 0]) * (q[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (q[:, 0] - a[:, 0])

    folded = int(np.sum(side(p[o[e1]]) * side(p[o[e2]]) >= 0))
    ang = np.zeros(len(p))
    for i in range(3):
        u, v, w = t[:, i], t[:, (i + 1) % 3], t[:, (i + 2) % 3]
        d1, d2 = p[v] - p[u], p[w] - p[u]
        c = np.einsum("ij,ij->i", d1, d2) / np.linalg.norm(d1, axis=1) / np.linalg.norm(d2, axis=1)
        np.add.at(ang, u, np.arccos(np.clip(c, -1, 1)))
    uniq, cnt = np.unique(es, axis=0, return_counts=True)
    inner = np.setdiff1d(np.unique(t), np.unique(uniq[cnt == 1]))
    overlap = int(np.sum(np.abs(ang[inner] - 2 * np.pi) > 1e-6))
    return folded, overlap


def _assert_valid(wm, world):
    p, t = wm.mesh.p.T, wm.mesh.t.T
    assert fold_report(p, t)["valid"]
    assert _independent_fold_count(p, t) == (0, 0)
    a, b, c = p[t[:, 0]], p[t[:, 1]], p[t[:, 2]]
    area = 0.5 * np.abs((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1])
                        - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])).sum()
    # no overlap: the cells cover the free space once (chords of curves cut a little off)
    free = world.free_space(0.01).area()
    assert abs(area - free) < 0.02 * free, (area, free)


TOUCHING = {
    "corners touch at a point": {"a": fn.rectangle((1, 1), (2, 2)),
                                 "b": fn.rectangle((2, 2), (3, 3))},
    "disc touches a square": {"a": fn.disc((1.5, 2.0), 0.5), "b": fn.rectangle((2.0, 1.0), (3.0, 3.0))},
    "two tangent discs": {"a": fn.disc((1.5, 2.0), 0.5), "b": fn.disc((2.5, 2.0), 0.5)},
    "disc tangent to the wall": {"a": fn.disc((2.0, 3.5), 0.5)},
    "near-touching discs (gap 1e-6 h)": {"a": fn.disc((1.5, 2.0), 0.5),
                                         "b": fn.disc((2.5 + 2e-7, 2.0), 0.5)},
    "near-touching squares (gap 1e-6 h)": {"a": fn.rectangle((1, 1), (2, 2)),
                                           "b": fn.rectangle((2 + 2e-7, 1.2), (3, 2.8))},
    "disc through a square's corner": {"a": fn.rectangle((1, 1), (2, 2)),
                                       "b": fn.disc((2.3, 2.3), 0.4243)},
}


@pytest.mark.parametrize("mesher", MESHERS_2D)
@pytest.mark.parametrize("name", sorted(TOUCHING))
def test_outlines_that_touch_mesh_validly(name, mesher):
    world = fn.World(domain=BOX, obstacles=TOUCHING[name], goals=GOAL)
    for h, sigma in ((0.2, None), (0.13, np.diag([1.0, 30.0]))):
        _assert_valid(fn.mesh_world(world, h, sigma=sigma, mesher=mesher), world)


def test_the_check_refuses_a_mesh_folded_on_purpose():
    world = fn.World(domain=BOX, goals=GOAL)
    wm = fn.mesh_world(world, 0.5)
    p, t = wm.mesh.p.T.copy(), wm.mesh.t.T
    assert fold_report(p, t)["valid"]
    # an interior vertex pushed across the far edge of one of its triangles
    edges = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
    u, cnt = np.unique(edges, axis=0, return_counts=True)
    inner = np.setdiff1d(np.arange(len(p)), u[cnt == 1].ravel())
    k = inner[0]
    cell = t[np.flatnonzero((t == k).any(axis=1))[0]]
    a, b = (v for v in cell if v != k)
    mid = 0.5 * (p[a] + p[b])
    p[k] = mid + 1.5 * (mid - p[k])
    r = fold_report(p, t)
    assert not r["valid"] and len(r["folded"]) > 0
    assert _independent_fold_count(p, t)[0] > 0
    with pytest.raises(fn.MeshError, match="folded facets"):
        check_valid(p, t, "the probe")


def _crowded(draw_params):
    rng = np.random.default_rng(draw_params["seed"])
    obs = {}
    centres = []
    for k in range(draw_params["n"]):
        if centres and rng.random() < 0.3:  # touch, be tangent or nearly touch another disc
            c0, r0 = centres[rng.integers(len(centres))]
            r = rng.uniform(0.08, 0.3)
            ang = rng.uniform(0, 2 * np.pi)
            gap = rng.choice([0.0, 1e-7, 1e-3 * draw_params["h"], -0.02])
            c = c0 + (r0 + r + gap) * np.array([np.cos(ang), np.sin(ang)])
            if np.all((c - r > 0.05) & (c + r < 3.95)):
                obs[f"t{k}"] = fn.disc(tuple(c), r)
                centres.append((c, r))
            continue
        c = rng.uniform(0.6, 3.6, 2)
        if rng.random() < 0.5:
            r = rng.uniform(0.08, 0.35)
            obs[f"d{k}"] = fn.disc(tuple(c), r)
            centres.append((c, r))
        else:
            w = rng.uniform(0.05, 0.3, 2)
            obs[f"r{k}"] = fn.rectangle(tuple(c - w), tuple(c + w))
    return obs


@pytest.mark.slow
@settings(max_examples=210, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(5, 30),
       h=st.sampled_from([0.12, 0.2, 0.3]), ratio=st.sampled_from([1.0, 10.0, 100.0]),
       mesher=st.sampled_from(MESHERS_2D))
def test_crowded_worlds_mesh_validly(seed, n, h, ratio, mesher):
    obs = _crowded({"seed": seed, "n": n, "h": h})
    try:
        world = fn.World(domain=BOX, obstacles=obs, goals=GOAL)
    except fn.GeometryError:
        return  # the goal covered or cut off by the drawn obstacles
    sigma = None if ratio == 1.0 else np.diag([1.0, ratio])
    _assert_valid(fn.mesh_world(world, h, sigma=sigma, mesher=mesher), world)
    CROWDED_MESHED.append(1)


CROWDED_MESHED: list[int] = []


@pytest.mark.slow
def test_enough_crowded_worlds_were_meshed():
    """The property above ran on at least 200 worlds (not skipped by GeometryError)."""
    if not CROWDED_MESHED:
        pytest.fail("run together with test_crowded_worlds_mesh_validly")
    assert len(CROWDED_MESHED) >= 200, len(CROWDED_MESHED)


@pytest.mark.parametrize("ratio", [10.0, 100.0])
def test_anisotropic_goal_refinement_on_a_cluttered_world_solves(ratio):
    """h = 0.3, goal_h = 0.03, Σ ratio 10 and 100 (was: "1 DOFs are not connected to any boundary":
    Triangle's list kept a duplicate input vertex that no triangle used)."""
    rng = np.random.default_rng(1)
    obs = {}
    for k in range(20):
        c = rng.uniform(0.5, 9.5, 2)
        if rng.random() < 0.5:
            obs[f"d{k}"] = fn.disc(tuple(c), rng.uniform(0.1, 0.6))
        else:
            w = rng.uniform(0.1, 0.8, 2)
            obs[f"r{k}"] = fn.rectangle(tuple(c - w), tuple(c + w))
    world = fn.World(domain=fn.box((0, 0), (10, 10)), obstacles=obs,
                     goals={"g": fn.disc((0.4, 0.4), 0.2)})
    pr = fn.NavigationProblem(world, sigma=np.diag([1.0, ratio]), lam=1.0,
                              costs={"g": 0.0, "obstacle": 10.0, "wall": 10.0})
    field = fn.solve(pr, h=0.3, goal_h=0.03)
    used = np.zeros(field.mesh.nvertices, bool)
    used[field.mesh.t.ravel()] = True
    assert used.all()
    assert field.V.min() >= -1e-9 and field.V.max() <= 10.0 + 1e-6
