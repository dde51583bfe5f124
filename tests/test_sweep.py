"""Parameter sweeps: a real dask LocalCluster gives exactly the serial loop's table."""

import numpy as np
import pytest

import femnav as fn
from conftest import require

WORLD = fn.World(fn.box((0, 0), (4, 4)), obstacles={"o": fn.disc((2, 2), 0.6)},
                 goals={"g": fn.disc((3.4, 3.4), 0.3)})
X0 = np.array([[0.5, 0.5], [1.0, 3.0]])


def make_problem(lam, sigma):
    return fn.NavigationProblem(WORLD, sigma=sigma, lam=lam)


def measure(field, rng):
    """V at two starts and a Monte Carlo draw that depends on the task's stream."""
    v = field.value(X0)
    return {"V_a": float(v[0]), "V_b": float(v[1]), "draw": float(rng.random())}


def test_sweep_on_local_cluster_equals_serial_loop():
    require("distributed")
    from distributed import Client, LocalCluster

    params = {"lam": [0.5, 1.0], "sigma": [1.0, 2.0]}
    serial = fn.sweep(make_problem, params, solve={"h": 0.25}, measure=measure,
                      client="serial", seed=7)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        assert len(client.scheduler_info()["workers"]) == 2
        dist = fn.sweep(make_problem, params, solve={"h": 0.25}, measure=measure,
                        client=client, seed=7)
    cols = ["lam", "sigma", "replicate", "V_a", "V_b", "draw", "n_dofs"]
    assert serial[cols].equals(dist[cols])
    assert list(serial["lam"]) == [0.5, 0.5, 1.0, 1.0]
    assert list(serial["sigma"]) == [1.0, 2.0, 1.0, 2.0]
    # each row is the plain solve of its combination (checked independently)
    for _, row in serial.iterrows():
        f = fn.solve(make_problem(row["lam"], row["sigma"]), h=0.25)
        assert row["V_a"] == float(f.value(X0[0]))
    # independent streams: no two tasks drew the same number
    assert serial["draw"].nunique() == len(serial)


def test_sweep_routes_solve_keywords_and_replicates():
    table = fn.sweep(lambda lam: fn.NavigationProblem(WORLD, sigma=1.0, lam=lam),
                     {"lam": [1.0], "h": [0.4, 0.2]}, replicates=3,
                     measure=lambda f, rng: rng.normal(), client="serial")
    assert len(table) == 6 and list(table["replicate"]) == [0, 1, 2, 0, 1, 2]
    n = table.groupby("h")["n_dofs"].first()
    assert n[0.2] > 2 * n[0.4]  # h went to the mesh, not to the problem
    assert table["value"].nunique() == 6


@pytest.mark.parametrize("kwargs, match", [
    ({"params": {}}, "non-empty dict"),
    ({"params": {"lam": []}}, "non-empty list"),
    ({"params": {"lam": [1.0]}, "solve": {"hh": 0.1}}, "unknown keyword"),
    ({"params": {"lam": [1.0]}, "replicates": 0}, "replicates"),
    ({"params": {"lam": [1.0]}, "seed": -1}, "seed"),
])
def test_sweep_bad_arguments(kwargs, match):
    with pytest.raises(fn.FemnavError, match=match):
        fn.sweep(lambda lam: None, client="serial", **kwargs)


def test_sweep_command(tmp_path, capsys):
    import pandas as pd

    from femnav.cli import main

    scene = tmp_path / "s.toml"
    scene.write_text("""[domain]
box = { lower = [0, 0], upper = [4, 4] }
[goals.dock]
disc = { center = [3.4, 3.4], radius = 0.3 }
[problem]
sigma = 1.0
lam = 1.0
[mesh]
h = 0.3
""")
    out = tmp_path / "sweep.csv"
    code = main(["sweep", str(scene), "--param", "lam=0.5,1", "--param", "cost.wall=5,20",
                 "--scheduler", "serial", "--starts", "1,1", "-o", str(out)])
    assert code == 0, capsys.readouterr().err
    table = pd.read_csv(out)
    assert len(table) == 4 and {"lam", "cost.wall", "V(1,1)", "V_max"} <= set(table.columns)
    # the wall cost bounds V from above (maximum principle, Laplace)
    assert np.all(table["V_max"] <= table["cost.wall"] + 1e-9)
    lo, hi = table[table["cost.wall"] == 5.0], table[table["cost.wall"] == 20.0]
    assert np.all(hi["V(1,1)"].to_numpy() >= lo["V(1,1)"].to_numpy())
    assert main(["sweep", str(scene), "--param", "bogus=1", "-o", str(out)]) == 2


def test_user_functions_that_raise_and_a_scheduler_that_does_not_answer():
    import time

    world = fn.corridor_world(1.5)

    def make(lam):
        if lam > 0.7:
            raise RuntimeError("no problem for you")
        return fn.NavigationProblem(world, sigma=2.0, lam=lam)

    with pytest.raises(fn.FemnavError, match=r"make_problem raised RuntimeError.*lam"):
        fn.sweep(make, {"lam": [0.5, 1.0], "h": [0.4]}, client="serial")
    with pytest.raises(fn.FemnavError, match="measure raised ZeroDivisionError"):
        fn.sweep(make, {"lam": [0.5], "h": [0.4]}, client="serial",
                 measure=lambda f, rng: 1 / 0)
    t0 = time.perf_counter()
    with pytest.raises(fn.FemnavError, match="no dask scheduler answered"):
        fn.sweep(make, {"lam": [0.5], "h": [0.4]}, client="tcp://127.0.0.1:9")
    assert time.perf_counter() - t0 < 30


def test_solver_options_as_sweep_parameters_go_into_options():
    world = fn.corridor_world(1.5)
    t = fn.sweep(lambda lam: fn.NavigationProblem(world, sigma=2.0, lam=lam),
                 {"lam": [1.0], "h": [0.4], "tol": [1e-8, 1e-12]}, client="serial",
                 measure=lambda f, rng: {"V0": float(f.value([1.0, 1.0]))})
    assert len(t) == 2 and abs(t["V0"][0] - t["V0"][1]) < 1e-5


def test_missing_dask_names_both_install_spellings(monkeypatch):
    """Without dask.distributed the message says how to install it from an index and in a
    checkout (where ``pip install 'femnav[dask]'`` fails)."""
    import builtins

    real = builtins.__import__

    def no_distributed(name, *args, **kwargs):
        if name == "distributed" or name.startswith("distributed."):
            raise ImportError(f"No module named {name!r}")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_distributed)
    world = fn.corridor_world(1.5)
    with pytest.raises(fn.FemnavError) as err:
        fn.sweep(lambda lam: fn.NavigationProblem(world, lam=lam), {"lam": [1.0], "h": [1.0]},
                 measure=lambda field, rng: {})
    assert "pip install 'femnav[dask]'" in str(err.value)
    assert 'pip install -e ".[dask]"' in str(err.value)
