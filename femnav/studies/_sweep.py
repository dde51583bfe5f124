"""Parameter sweeps: every combination of parameters solved and measured as one task.

Tasks run on a ``dask.distributed`` cluster (a ``LocalCluster`` on this machine
by default, or any scheduler), or in this process with ``client="serial"``;
the table is the same either way. Each task gets its own random stream, spawned
from one ``numpy.random.SeedSequence`` by the task's index, so Monte Carlo
measurements are independent across tasks and reproducible whatever runs them.
"""

from __future__ import annotations

import inspect
import itertools
import time
from typing import TYPE_CHECKING, Any, Callable, Mapping

import numpy as np

from .._progress import stage
from .._validate import count, seed_sequence
from ..errors import FemnavError, InputError, install_hint

if TYPE_CHECKING:  # pandas comes with the dask extra; sweep imports it when it runs
    import pandas as pd

__all__ = ["sweep"]


def _solve_keywords() -> frozenset:
    """The keywords of :func:`femnav.solve`: its own, every discretisation's, and the solver
    options (gathered into one ``options=SolverOptions(...)`` per task)."""
    from ..facade import DISCRETISATION_KEYWORDS, solve
    from ..linalg import SOLVER_OPTION_NAMES

    own = {p for p, v in inspect.signature(solve).parameters.items()
           if p != "problem" and v.kind is not inspect.Parameter.VAR_KEYWORD}
    return frozenset(own | set(SOLVER_OPTION_NAMES)
                     | {k for ks in DISCRETISATION_KEYWORDS.values() for k in ks})


def _user_call(what, fn, combo, *args):
    """``fn(*args)``, a user's function: any exception becomes a FemnavError naming it and
    the task's parameters."""
    try:
        return fn(*args)
    except FemnavError:
        raise
    except Exception as exc:  # the user's code: any exception is the user's
        raise InputError(f"sweep: {what} raised {type(exc).__name__}: {exc} (for "
                         f"{combo})") from exc


#: seconds to wait for a dask scheduler given by address
CONNECT_TIMEOUT = 10.0


def _task(make_problem, measure, combo, solve_kwargs, seed, index):
    """One combination: build, solve, measure. Runs on a worker; returns one table row."""
    from ..facade import solve

    solve_keys = _solve_keywords()
    kw_problem = {k: v for k, v in combo.items() if k not in solve_keys}
    kw_solve = {**solve_kwargs, **{k: v for k, v in combo.items() if k in solve_keys}}
    from ..linalg import SOLVER_OPTION_NAMES, SolverOptions

    opts = {k: kw_solve.pop(k) for k in SOLVER_OPTION_NAMES if k in kw_solve}
    if opts:
        kw_solve["options"] = (kw_solve.get("options") or SolverOptions()).replace(**opts)
    t0 = time.perf_counter()
    problem = _user_call("make_problem", lambda: make_problem(**kw_problem), combo)
    field = solve(problem, **kw_solve)
    t1 = time.perf_counter()
    rng = np.random.default_rng(seed_sequence(seed).spawn(index + 1)[index])
    out = _user_call("measure", measure, combo, field, rng) if measure is not None else {}
    if not isinstance(out, Mapping):
        out = {"value": out}
    row = {**combo, **{str(k): v for k, v in out.items()}}
    basis = getattr(field, "basis", None)
    row.setdefault("n_dofs", int(basis.N) if basis is not None else int(np.size(field.V)))
    row["solve_seconds"] = t1 - t0
    row["measure_seconds"] = time.perf_counter() - t1
    return row


def sweep(make_problem: Callable[..., Any], params: Mapping[str, list], *,
          solve: Mapping[str, Any] | None = None,
          measure: Callable[[Any, np.random.Generator], Any] | None = None,
          replicates: int = 1, client: Any = None, seed: int = 0) -> pd.DataFrame:
    """Solve and measure every combination of ``params``; return one table row each.

    Parameters
    ----------
    make_problem : callable
        ``make_problem(**p) -> NavigationProblem`` for one combination ``p`` of the
        parameters that are not :func:`femnav.solve` keywords.
    params : dict of str to list
        The values of each parameter; the sweep is their Cartesian product (in the
        order given). Names of keyword arguments of :func:`femnav.solve` (``h``,
        ``order``, ``solver``, ...) go to the solve instead of ``make_problem``.
    solve : dict, optional
        Keyword arguments of :func:`femnav.solve` common to all tasks.
    measure : callable, optional
        ``measure(field, rng) -> dict`` (or a number, stored as ``value``): what to
        record of each solved field; ``rng`` is the task's own
        ``numpy.random.Generator``. It runs on the worker, so only its results travel.
    replicates : int
        Tasks per combination (column ``replicate``), each with its own random
        stream: Monte Carlo estimates split across workers.
    client : None, "serial", str or distributed.Client
        ``None``: start a ``dask.distributed.LocalCluster`` (one worker process per
        core) for this call; a string other than ``"serial"``: the address of a
        running scheduler; a ``Client``: use it; ``"serial"``: run here, one task
        after another.
    seed : int
        Root of the task streams: task ``k`` uses ``SeedSequence(seed).spawn(k+1)[k]``.

    Returns
    -------
    pandas.DataFrame
        One row per task, in the order of the product: the parameters,
        ``replicate``, the measured values, ``n_dofs``, ``solve_seconds``,
        ``measure_seconds``.

    Examples
    --------
    >>> import femnav as fn                                  # doctest: +SKIP
    >>> world = fn.corridor_world(1.5)
    >>> table = fn.sweep(lambda lam: fn.NavigationProblem(world, sigma=2.0, lam=lam),
    ...                  {"lam": [0.5, 1.0], "h": [0.2, 0.1]},
    ...                  measure=lambda f, rng: {"V0": float(f.value([1.0, 1.0]))})
    """
    if not callable(make_problem):
        raise InputError(f"make_problem={make_problem!r} must be callable")
    if measure is not None and not callable(measure):
        raise InputError(f"measure={measure!r} must be callable or None")
    if not isinstance(params, Mapping) or not params:
        raise InputError(f"params={params!r} must be a non-empty dict name -> list of values")
    for name, values in params.items():
        if not isinstance(name, str) or isinstance(values, (str, bytes)) or not hasattr(
                values, "__len__") or len(values) == 0:
            raise InputError(f"params[{name!r}]={values!r} must be a non-empty list of values")
    replicates = count("replicates", replicates, 1, InputError)
    solve_kwargs = dict(solve or {})
    unknown = set(solve_kwargs) - _solve_keywords()
    if unknown:
        raise FemnavError(f"solve={solve_kwargs!r}: unknown keyword(s) {sorted(unknown)} of "
                          f"femnav.solve; accepted: {sorted(_solve_keywords())}")
    seed_sequence(seed, error=FemnavError)  # validates
    try:
        import pandas as pd
    except ImportError:  # pragma: no cover - pandas comes with the dask extra
        raise FemnavError("femnav.sweep returns a pandas DataFrame: "
                          + install_hint("dask")) from None

    names = list(params)
    combos = [dict(zip(names, vals)) | {"replicate": r}
              for vals in itertools.product(*(params[n] for n in names))
              for r in range(replicates)]

    def args(k, combo):
        c = {n: v for n, v in combo.items() if n != "replicate"}
        return make_problem, measure, c, solve_kwargs, seed, k

    if client == "serial":
        rows = [_task(*args(k, c)) for k, c in enumerate(combos)]
    else:
        rows = _run_distributed(client, [args(k, c) for k, c in enumerate(combos)])
    for row, combo in zip(rows, combos):
        row["replicate"] = combo["replicate"]
    cols = names + ["replicate"] + [c for c in rows[0] if c not in names and c != "replicate"]
    return pd.DataFrame(rows, columns=list(dict.fromkeys(
        cols + [c for r in rows for c in r])))


def _run_distributed(client, task_args):
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise FemnavError("femnav.sweep runs its tasks on dask.distributed: "
                          + install_hint("dask") + ", or pass client='serial'") from None
    own = None
    if client is None:
        import os

        own = LocalCluster(n_workers=max(1, min(os.cpu_count() or 1, len(task_args))),
                           threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(own)
    elif isinstance(client, str):
        try:
            client = Client(client, timeout=CONNECT_TIMEOUT)
        except (OSError, TimeoutError) as exc:
            raise InputError(f"client={client!r}: no dask scheduler answered there within "
                             f"{CONNECT_TIMEOUT:g} s ({type(exc).__name__}); start one, or "
                             "pass client=None (a local cluster) or 'serial'") from None
        own = client
    try:
        from distributed import as_completed

        futures = [client.submit(_task, *a, pure=False) for a in task_args]
        with stage("sweep", total=len(futures), unit="task") as bar:
            for _ in as_completed(futures):
                bar.update()
        return client.gather(futures)
    finally:
        if own is not None:
            if own is not client:
                client.close()
            own.close()
