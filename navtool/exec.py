"""Execution engines: where navtool's seeded tasks run — in-process threads or Dask.

Certification is cut into pure tasks (:class:`navtool.core.sampling.SimTask`: seeded
blocks of paths; results folded in block order), a catalog build into one task per
table. An engine runs them and hands results back as they finish; no number depends on
which engine ran them, on how many workers it had, or on the order they finished.

* :class:`ThreadEngine` — this process, the simulation kernel on ``threads`` numba
  threads, tasks one after another (no start-up cost; the engine on a one-core machine).
* :class:`navtool.io.dask_engine.DaskEngine` — Dask distributed: an embedded
  ``LocalCluster`` of one single-threaded worker process per core, started and closed
  by the command, or the workers of an existing ``dask scheduler`` (docs/distributed.md).
  Dask is imported only there (and only when that engine is chosen).

:func:`open_engine` picks one from the command line's choices. An engine is opened once
per command and reused by every ``certify`` call in it (``plan --require`` certifies in
a loop), then closed::

    with open_engine("auto") as engine:
        runner = engine.runner(legs, plan_bytes, tables_dir)
        cert = certify(legs, start, ..., runner=runner, **engine.certify_options(len(legs)))
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # light at import: the command line reads ENGINES for --help
    from navtool.core.sampling import Runner
    from navtool.core.tables import PlacedTable

__all__ = [
    "ENGINES",
    "SCHEDULER_ENV",
    "Engine",
    "ThreadEngine",
    "available_cores",
    "open_engine",
]

#: Engine names of ``--engine``: ``auto`` is Dask on a LocalCluster when the machine
#: has more than one core (and more than one worker is asked for), else threads.
ENGINES = ("auto", "threads", "dask")

#: Environment variable naming an existing Dask scheduler (same as ``--scheduler``).
SCHEDULER_ENV = "NAVTOOL_SCHEDULER"


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity; ``os.cpu_count()`` elsewhere)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


class Engine:
    """Where tasks run. Use as a context manager (or call :meth:`close`)."""

    #: Short name (``threads`` or ``dask``).
    name = "engine"

    @property
    def slots(self) -> int:
        """Tasks that run at the same time."""
        raise NotImplementedError

    def describe(self) -> str:
        """One line for people: the engine and its size."""
        raise NotImplementedError

    def runner(self, legs: Sequence[PlacedTable], plan_bytes: bytes | None = None,
               tables_dir: str | Path | None = None) -> Runner:
        """A :data:`~navtool.core.sampling.Runner` of simulation tasks for one plan.

        Parameters
        ----------
        legs
            The plan's placed legs (the in-process engine simulates these).
        plan_bytes
            The plan.json bytes (as :func:`navtool.io.plan_file.write_plan` writes
            them); remote workers rebuild the legs from them and ``tables_dir``.
        tables_dir
            The catalog folder the legs were loaded from (``None``: the default one,
            resolved on each worker).
        """
        raise NotImplementedError

    def certify_options(self, n_legs: int) -> dict:
        """``window`` and ``chunk`` for :func:`navtool.core.certification.certify`.

        They size the work in flight for this engine; the certificate does not depend
        on them.
        """
        raise NotImplementedError

    def map(self, fn: Callable[[Any], Any], items: Iterable[Any]
            ) -> Iterator[tuple[int, Any]]:
        """``(index, fn(item))`` for every item, as they finish (any order)."""
        raise NotImplementedError

    def close(self) -> None:
        """Release the engine's resources (a cluster it started is shut down)."""

    def __enter__(self) -> Engine:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class ThreadEngine(Engine):
    """In this process: tasks one after another, each kernel call on ``threads`` threads.

    Parameters
    ----------
    threads
        numba threads of the simulation kernel (default: numba's, i.e. every core).
    """

    name = "threads"

    def __init__(self, threads: int | None = None):
        self.threads = threads

    @property
    def slots(self) -> int:
        """One task at a time (its blocks spread over the threads)."""
        return 1

    def describe(self) -> str:
        """E.g. ``2 threads``."""
        n = self.threads or available_cores()
        return f"{n} thread{'s' if n != 1 else ''}"

    def runner(self, legs, plan_bytes=None, tables_dir=None) -> Runner:
        """:func:`navtool.core.sampling.local_runner` on the given legs."""
        from navtool.core.sampling import local_runner

        return local_runner(legs, self.threads)

    def certify_options(self, n_legs: int) -> dict:
        """One end-to-end block per thread in flight, tasks not cut."""
        return {"window": max(2, self.threads or 2), "chunk": None}

    def map(self, fn, items):
        """In order, in this process."""
        for i, item in enumerate(items):
            yield i, fn(item)


def open_engine(kind: str = "auto", scheduler: str | None = None,
                workers: int | None = None) -> Engine:
    """The engine for the command line's ``--engine``, ``--scheduler`` and ``--workers``.

    Parameters
    ----------
    kind
        ``"threads"``, ``"dask"`` or ``"auto"`` (Dask when a scheduler is given, or when
        this machine has more than one core and ``workers`` is not 1; else threads).
    scheduler
        Address of an existing Dask scheduler (``tcp://host:8786``): its workers run
        the tasks. ``None``: an embedded LocalCluster (for Dask).
    workers
        Threads (threads engine) or worker processes of the embedded LocalCluster
        (default: the cores of this machine). Not used with a scheduler.

    Raises
    ------
    navtool.errors.EngineError
        The scheduler cannot be reached, or the cluster does not start.
    """
    if kind not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}")
    if scheduler is not None and kind == "threads":
        raise ValueError("a scheduler address needs the dask engine")
    cores = available_cores()
    if kind == "auto":
        kind = "dask" if scheduler is not None or (cores > 1 and workers != 1) else "threads"
    if kind == "threads":
        return ThreadEngine(workers)
    from navtool.io.dask_engine import DaskEngine

    if scheduler is not None:
        return DaskEngine.connect(scheduler)
    return DaskEngine.local(workers or cores)
