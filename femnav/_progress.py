"""Progress and stage timings: the ``femnav`` logger and optional progress bars.

Every stage that can take seconds runs inside :func:`stage`: its wall time is
logged at INFO on the standard :mod:`logging` logger ``"femnav"`` (silent
unless the application configures logging, e.g.
``logging.basicConfig(level=logging.INFO)``), and, while progress display is
on, a `tqdm <https://tqdm.github.io>`_ bar on stderr shows it (a counter when
the stage knows its total, else the stage's name and elapsed time). Display
is off by default in Python; turn it on for a block with
``with femnav.progress():`` (or ``progress(False)`` to silence one); the
``femnav`` command turns it on when stderr is a terminal (``--progress`` /
``--no-progress`` force it). The setting is a context variable: threads and
dask tasks start with it off.
"""

from __future__ import annotations

import contextlib
import contextvars
import logging
import sys
import time
from collections.abc import Iterator
from typing import Any

__all__ = ["advance", "logger", "progress", "progress_enabled", "stage"]

logger = logging.getLogger("femnav")
_SHOW: contextvars.ContextVar[bool] = contextvars.ContextVar("femnav_progress", default=False)
_CURRENT: contextvars.ContextVar[_Stage | None] = contextvars.ContextVar(
    "femnav_stage", default=None)


@contextlib.contextmanager
def progress(enabled: bool = True) -> Iterator[None]:
    """Show (or hide) progress bars on stderr inside the block.

    Parameters
    ----------
    enabled : bool
    """
    token = _SHOW.set(bool(enabled))
    try:
        yield
    finally:
        _SHOW.reset(token)


def progress_enabled() -> bool:
    """Whether progress bars are shown here."""
    return _SHOW.get()


class _Stage:
    """What :func:`stage` yields: ``update(n)`` advances a counted stage."""

    def __init__(self, bar: Any) -> None:
        self._bar = bar

    def update(self, n: int = 1, **postfix: Any) -> None:
        if self._bar is not None:
            self._bar.update(n)
            if postfix:
                self._bar.set_postfix(postfix, refresh=False)


def advance(n: int = 1, **postfix: Any) -> None:
    """Advance the innermost running :func:`stage` (a no-op outside one or with
    progress off): lets inner loops (sweeps, iterations) show they are alive."""
    st = _CURRENT.get()
    if st is not None:
        st.update(n, **postfix)


@contextlib.contextmanager
def stage(name: str, total: int | None = None, unit: str = "it") -> Iterator[_Stage]:
    """Time a stage; log it and, when progress is on, show a bar.

    Parameters
    ----------
    name : str
        What is running (``"mesh"``, ``"solve: sweeps"``, ``"rollouts"``, …).
    total : int, optional
        Number of steps the stage will report with ``update``.
    unit : str

    Yields
    ------
    object
        With ``update(n=1, **postfix)``.
    """
    bar = None
    if _SHOW.get():
        from tqdm import tqdm

        bar = tqdm(total=total, desc=f"femnav {name}", unit=unit, file=sys.stderr,
                   leave=False, dynamic_ncols=True, mininterval=0.5,
                   bar_format=None if total else "{desc}: {elapsed}{postfix}")
    t0 = time.perf_counter()
    logger.debug("%s: started", name)
    st = _Stage(bar)
    token = _CURRENT.set(st)
    try:
        yield st
    finally:
        _CURRENT.reset(token)
        seconds = time.perf_counter() - t0
        if bar is not None:
            bar.close()
            if seconds >= 0.5:
                print(f"femnav {name}: {seconds:.2f} s", file=sys.stderr)
        logger.info("%s: %.3f s", name, seconds)
