"""Shared test set-up: ``tests/`` on the path, the Agg backend, and the slow lane.

Fast lane: ``python -m pytest -m "not slow"`` (under 3 minutes on 2 shared cores);
the full ``python -m pytest`` still runs everything. The ``slow`` marker is declared
in pyproject.toml. Besides the tests that mark themselves (``@pytest.mark.slow`` in
test_certificates, test_compare, test_dynamics, test_examples, test_maximum_principle,
test_properties, test_rollout_speed), :func:`pytest_collection_modifyitems` marks the
modules and tests listed below.

How the lists were chosen: ``python -m pytest --durations=0 -q`` on the 2-core
machine while another test run shared it (full run 17 min 46 s wall; the sum of all
test durations 1048 s, of which 801 s were in tests not yet marked). Whole modules
where most of the time is in slow tests; single tests (all their parameters) else.
The seconds are those measured (call + setup), to re-measure when a test changes.
Tests failing since the re-slicing end early; for those the durations come from the
same command on the commit before it (47f602e). With these lists the fast lane took
116 s wall (745 tests, 119 deselected; load average about 2).
"""

import os
import sys
import warnings

import pytest

sys.path.insert(0, os.path.dirname(__file__))


def require(module: str):
    """Import ``module`` or fail the test saying why (a component the test extra installs
    must not be skipped in silence)."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        pytest.fail(f"{module} cannot be imported ({exc}); it comes with the test extra: "
                    'pip install -e ".[test]"', pytrace=False)
os.environ.setdefault("MPLBACKEND", "Agg")

#: whole modules in the slow lane: module total, tests, the slowest
SLOW_MODULES = {
    "test_examples.py",  # 317 s, 14 examples: ex11 133 s, ex12 97 s, ex13 33 s, ex09 24 s
    "test_implicit_boundary.py",  # 73 s, 10 tests: 4D collisions 35 s, five more 6.9–8.8 s
    "test_implicit_closed_loop.py",  # 48 s, 5 tests: Brownian bridge 36 s, costly wall 8.5 s
    "test_3d.py",  # 45 s, 20 tests (median 1.5 s): shell P1 rate 8.3 s, CSG names 6.3 s
    "test_wall_noise.py",  # 26 s, 4 tests: grid ball 13.7 s, mesh disc 10.7 s
    "test_rollout_speed.py",  # 29 s, 11 tests (median 1.4 s), two already marked
    "test_mppi.py",  # 20 s, 3 tests: 13.2 s, 6.7 s
    "test_min_time.py",  # 13 s, 3 tests: the maze fixture 9.1 s, shared by two of them
    "test_compare.py",  # 21 s at 47f602e, 5 tests: the sphere_run fixture 16.9 s, used by 3
    "test_horizon.py",  # 68 s, 9 tests: Feynman-Kac 12 s, closed loop ~30 s, rates 5 s each
    # (beside other jobs: Feynman-Kac 37 s, closed loop 35 s, rates 3.5 s)
    # the documentation: every python block of README.md and docs/ in its own process
    # (about 35 blocks, 3–40 s each beside other jobs), and the Sphinx build with part of
    # the gallery plus headless Chromium (3–6 min)
    "test_docs_snippets.py",
    "test_docs_build.py",
    "test_floor_plan.py",  # 124 s, 5 tests: descent vs geodesic 44 s, certificate 36 s, CLI 34 s
}

#: single tests in the slow lane (``module::function``, every parameter): seconds
SLOW_TESTS = {
    "test_cli_warm.py::test_warm_then_demo_compiles_nothing",  # a cold compile: 30-90 s
    "test_cli_robust.py::test_signals_one_line_and_no_temporary_files",  # 12.6 + 8.7
    "test_voxels.py::test_voxelised_box_keeps_its_faces_and_matches_the_exact_box_world",  # 26
    "test_voxels.py::test_voxelised_sphere_matches_the_exact_shell_within_a_voxel",  # 13.6
    "test_progress.py::test_cli_forced_progress",  # 14.3
    "test_implicit.py::test_closed_loop_in_four_dimensions_checks_the_users_functions",  # 11.8
    "test_simulate.py::test_optimality_certificate",  # 11.6
    "test_implicit_sl.py::test_transport_along_a_diagonal_is_exact",  # 8.3 + 4.8
    "test_implicit_sl.py::test_a_front_between_lattice_directions",  # 6.2
    "test_superposition.py::test_underflow",  # 6.5 + 0.5
    "test_superposition.py::test_probabilities_monte_carlo",  # 4.9 + 4.3
    "test_scene3d.py::test_femnav_solve_runs_a_3d_scene",  # 8.1
    "test_sweep.py::test_sweep_on_local_cluster_equals_serial_loop",  # 7.8 (a dask cluster)
    "test_cspace_protocol.py::test_simulate_is_the_shared_kernel",  # 7.1
    "test_solver_regimes.py::test_failed_chain_raises_early_naming_the_remedies",  # 6.0
    # 4–9 s each: margin for when other jobs share the cores
    "test_p2_multigrid.py::test_p2_amg_equals_lu",  # 4.7 + 4.1
    "test_sa.py::test_pyamg_sa_in_csr",  # 5.8 + 0.6 + 0.4
    "test_pointwise_cg.py::test_every_entry_to_its_relative_accuracy",  # 5.7
    "test_adapt_mesh.py::test_a_p1_solve_on_the_fine_mesh_keeps_the_maximum_principle",  # 5.2
    "test_manufactured.py::test_manufactured_rate",  # 4.5 + 0.7
    "test_implicit_sl.py::test_a_double_integrator_on_a_disc_moving_in_has_the_cost_of_the_disc",  # 5.1
    # this round's new tests (seconds measured beside other jobs)
    "test_field_protocol.py::test_descend_simulate_and_certify_through_the_facade",  # 30
    "test_field_protocol.py::test_save_and_load_give_the_same_field",  # 8
    "test_cli_options.py::test_monotone_option_and_one_line_warnings",  # 12 (3D, twice)
    "test_adapt.py::test_the_readme_world_converges_with_the_default_margin",  # 15
    "test_mesh_valid.py::test_outlines_that_touch_mesh_validly",  # 30 (21 meshes × 2)
    "test_maximum_principle.py::test_3d_default_keeps_galerkin_accuracy_where_enforcing_everywhere_does_not",  # 18
    "test_ros_node.py::test_node_over_dds",  # ~60 over DDS (+ ~8 min to build the ROS venv once)
    # failing since the re-slicing (so fast now); seconds measured at 47f602e, before it
    "test_adapt.py::test_adaptive_beats_uniform_with_the_same_unknowns",  # 33.3
    "test_adapt.py::test_mean_norm_reaches_its_tolerance_against_the_exact_mean_error",  # 16.1
    "test_store_cspace.py::test_box_domain_round_trip",  # 8.8
    # the grid route over a horizon (beside three other jobs)
    "test_horizon_grid.py::test_closed_loop_certificate_and_the_person_avoided",  # 78
    "test_horizon_grid.py::test_feynman_kac_with_a_moving_implicit_obstacle",  # 10
}


def _stale():
    """Listed modules or tests that no longer exist (a renamed test would silently leave
    the slow lane)."""
    here = os.path.dirname(__file__)
    stale = []
    for entry in sorted(SLOW_MODULES | SLOW_TESTS):
        module, _, test = entry.partition("::")
        path = os.path.join(here, module)
        if not os.path.exists(path):
            stale.append(entry)
        elif test:
            with open(path, encoding="utf-8") as f:
                if f"def {test}(" not in f.read():
                    stale.append(entry)
    return stale


@pytest.hookimpl(tryfirst=True)  # before -m deselects
def pytest_collection_modifyitems(config, items):
    for item in items:
        module = item.path.name
        if module in SLOW_MODULES or f"{module}::{getattr(item, 'originalname', item.name)}" in SLOW_TESTS:
            item.add_marker(pytest.mark.slow)
    stale = _stale()
    if stale:
        warnings.warn(pytest.PytestWarning(f"tests/conftest.py lists slow tests that do not exist "
                                           f"(renamed?): {stale}"))
