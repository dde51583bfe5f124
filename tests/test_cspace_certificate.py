"""A C-space mesh that cannot resolve its collision cost says so: a warning at the solve
(the wall layer next to the C-obstacles against the labelling resolution ρ) and a
"fails" verdict of :func:`femnav.certify`; a resolved one neither warns nor fails.

The gripper-and-nut world of ``tests/test_field_protocol.py`` on a coarse mesh
(h = 0.5, n_θ = 8). Measured there: φ = 10 gives V(−2, −2, 0) = 0.46 but a closed-loop
cost of 263 ± 40 over the exited paths (65 % timeouts); φ = 0.3 gives V = 0.285 and a
cost of 0.281 ± 0.014.
"""

import warnings

import numpy as np
import pytest

import femnav as fn
from gripper import gripper_problem

X0 = np.array([[-2.0, -2.0, 0.0]])


def problem(cost):
    return gripper_problem(cost)


def certify(field, **kw):
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        cert = fn.certify(field, X0, n_paths=24, seed=2, feynman_kac=False, **kw)
    return cert, [str(x.message) for x in w if issubclass(x.category, fn.FemnavWarning)]


def test_an_unresolved_collision_cost_warns_and_certify_fails():
    with pytest.warns(fn.FemnavWarning, match="cannot resolve the collision cost") as rec:
        field = fn.solve(problem(10.0), 0.5, n_theta=8)
    msg = str(rec[0].message)
    assert "h ≈" in msg and "n_theta ≈" in msg
    layer = field.info["wall_layer"]
    assert not layer["resolved"] and layer["width"] < layer["resolution"]
    assert layer["h_needed"] < 0.5 and layer["n_theta_needed"] > 8
    assert fn.descend(field, X0)[0].reason == "goal"  # the field itself looks fine
    cert, msgs = certify(field, t_max=1.0)  # short: timeouts no longer hide the verdict
    assert cert.verdict()[0] == "fails", str(cert)
    assert cert.cost_lower[0] - 3 * cert.cost_lower_stderr[0] > cert.value[0]
    assert any("does not resolve the wall layer" in m for m in msgs), msgs


def test_a_resolved_collision_cost_is_quiet_and_certify_holds():
    with warnings.catch_warnings():
        warnings.simplefilter("error", fn.FemnavWarning)
        field = fn.solve(problem(0.3), 0.5, n_theta=8)
    assert field.info["wall_layer"]["resolved"]
    cert, msgs = certify(field)
    assert cert.verdict()[0] == "holds", str(cert)
    assert not msgs


def test_the_check_can_be_turned_off_and_keeps_its_numbers():
    with warnings.catch_warnings():
        warnings.simplefilter("error", fn.FemnavWarning)
        field = fn.solve(problem(10.0), 0.5, n_theta=8, check_layer=False)
    assert not field.info["wall_layer"]["resolved"]


def test_the_warning_names_a_collision_cost_the_mesh_resolves():
    """The unresolved warning's ``cost_resolved`` (median of V_f + λℓ/ρ) is within 20 % of
    the cost the same mesh resolves: solved again at 0.8 of it the layer check is quiet,
    at 1.2 of it not (measured: resolved at 0.6, not at 0.69; the estimate from φ = 10 is
    0.74, V_f being higher there). 10 is far out of reach (ratio < 0.1), and the message
    says to lower the cost rather than refine."""
    with pytest.warns(fn.FemnavWarning, match="beyond reach: lower the cost") as rec:
        field = fn.solve(problem(10.0), 0.5, n_theta=8)
    layer = field.info["wall_layer"]
    assert 0.3 < layer["cost_resolved"] < 10.0 and f"{layer['cost_resolved']:.2g}" in str(rec[0].message)
    with warnings.catch_warnings():
        warnings.simplefilter("error", fn.FemnavWarning)
        ok = fn.solve(problem(0.8 * layer["cost_resolved"]), 0.5, n_theta=8)
    assert ok.info["wall_layer"]["resolved"]
    with pytest.warns(fn.FemnavWarning, match="cannot resolve"):
        fn.solve(problem(1.2 * layer["cost_resolved"]), 0.5, n_theta=8)
