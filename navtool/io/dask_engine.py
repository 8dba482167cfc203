"""The Dask engine: navtool's seeded tasks on a LocalCluster or on an existing scheduler.

The one module (with the command line) that imports Dask. What travels
(docs/distributed.md):

* to every worker, once per plan: the plan.json bytes and the catalog folder's path, in
  a worker plugin (:class:`PlanPlugin`) that the scheduler also hands to workers that
  join later (a worker restarted after a crash, a new SLURM job). A worker writes the
  bytes to its scratch folder and rebuilds the placed legs with
  :func:`navtool.io.plan_file.load_placed_legs` — reading the tables from its own disk,
  checked against the plan's sha256 — once, cached by the plan's sha256
  (:func:`worker_legs`); compiled kernels and tables never travel;
* per task: a :class:`navtool.core.sampling.SimTask` (block indices, starts, settings:
  a few hundred bytes); back: one :class:`~navtool.core.sampling.BlockSummary` per block;
* for ``tables build``: a :class:`navtool.core.catalog.TableSpec` out, the solved table
  back (the command writes the files).

Every worker first runs a warm-up task (one one-step path per plan) that rebuilds the
legs and loads or compiles the simulation kernel, so the first real tasks do not queue
behind a compile and a worker that cannot load the plan's tables says so at once. Tasks
run on one numba thread each (``threads_per_task``); the embedded LocalCluster starts
one single-threaded worker process per core with ``NUMBA_NUM_THREADS=1``.

A worker that dies mid-run loses its tasks and the results it held: the scheduler runs
them again elsewhere (a task that kills
``distributed.scheduler.allowed-failures`` workers fails the run), and a task that raises
is retried :data:`RETRIES` times. The tasks are pure, so a re-run gives the same numbers,
and certification folds them in block order: the certificate is the same bytes.
"""

from __future__ import annotations

import concurrent.futures
import hashlib
import logging
import os
import threading
from collections import OrderedDict
from dataclasses import replace
from pathlib import Path

from distributed import Client, KilledWorker, LocalCluster, WorkerPlugin, as_completed

from navtool.core.sampling import BlockSummary, Runner, SimTask, run_task
from navtool.core.simulate import BLOCK
from navtool.errors import EngineError, NavtoolError
from navtool.exec import Engine
from navtool.io.atomic import atomic_write_bytes

__all__ = [
    "RETRIES",
    "DaskEngine",
    "PlanPlugin",
    "plan_key",
    "worker_legs",
    "warm_up",
    "run_chunk",
]

#: Re-runs of a task that raised (a dead worker's tasks are re-run by the scheduler).
RETRIES = 2
#: Seconds to reach a scheduler, and to wait for its first worker.
CONNECT_TIMEOUT = 10.0
WORKER_TIMEOUT = 60.0
#: End-to-end blocks in flight per task slot: enough that a round's last tasks leave
#: little idle time, few enough that a decided run wastes at most a round.
WINDOW_PER_SLOT = 4
#: Tasks per end-to-end block's work (paths × legs) when a round's tasks are cut.
CHUNK_PER_BLOCK = 4
#: Plans whose legs a worker keeps (``plan --require`` certifies several).
LEGS_CACHE = 4

_PLANS: dict[str, tuple[bytes, str | None]] = {}
_LEGS: OrderedDict[str, list] = OrderedDict()
_LOCK = threading.Lock()


def plan_key(plan_bytes: bytes, tables_dir: str | None) -> str:
    """The plan's sha256, with a short hash of the catalog folder when one is given."""
    key = hashlib.sha256(plan_bytes).hexdigest()
    if tables_dir is not None:
        key += "-" + hashlib.sha256(tables_dir.encode("utf-8")).hexdigest()[:12]
    return key


class PlanPlugin(WorkerPlugin):
    """Hands a plan's bytes and catalog folder to every worker, present and future.

    Parameters
    ----------
    key
        :func:`plan_key` of the plan.
    plan_bytes
        The plan.json bytes.
    tables_dir
        The catalog folder as the workers see it (``None``: each worker's default).
    """

    def __init__(self, key: str, plan_bytes: bytes, tables_dir: str | None):
        self.key = key
        self.plan_bytes = plan_bytes
        self.tables_dir = tables_dir

    def setup(self, worker) -> None:
        """Keep the bytes in this worker process (the legs are built on first use)."""
        _PLANS[self.key] = (self.plan_bytes, self.tables_dir)

    def teardown(self, worker) -> None:
        """Forget the plan and its legs."""
        with _LOCK:
            _PLANS.pop(self.key, None)
            _LEGS.pop(self.key, None)


def _scratch() -> Path:
    try:
        from distributed import get_worker

        return Path(get_worker().local_directory)
    except ValueError:  # not inside a worker (tests call the task functions directly)
        import tempfile

        return Path(tempfile.gettempdir())


def worker_legs(key: str) -> list:
    """The placed legs of plan ``key`` in this worker, rebuilt once from its bytes."""
    with _LOCK:
        legs = _LEGS.get(key)
        if legs is not None:
            _LEGS.move_to_end(key)
            return legs
        if key not in _PLANS:
            raise EngineError(f"this worker ({os.getpid()}) was not given plan {key[:12]}…")
        data, tables_dir = _PLANS[key]
        from navtool.io.plan_file import load_placed_legs

        path = _scratch() / "navtool-plans" / f"{key}.plan.json"
        if not path.is_file():
            atomic_write_bytes(path, data)
        legs = load_placed_legs(path, tables_dir)[3]
        _LEGS[key] = legs
        while len(_LEGS) > LEGS_CACHE:
            _LEGS.popitem(last=False)
        return legs


def warm_up(key: str, task: SimTask) -> dict:
    """Rebuild the legs and run one one-step path of ``task``'s shape (loads the kernel).

    Returns the worker's pid and numba threads (``NUMBA_NUM_THREADS`` and the layer).
    """
    import numba

    legs = worker_legs(key)
    settings = task.settings
    tiny = SimTask(task.blocks[:1], 1, task.first_leg, task.first_leg,
                   replace(settings, time_caps=tuple(settings.dt for _ in settings.time_caps)))
    run_task(legs, tiny, 1)
    return {"pid": os.getpid(), "numba_threads": int(numba.config.NUMBA_NUM_THREADS),
            "threading_layer": str(numba.threading_layer())}


def run_chunk(key: str, task: SimTask, threads: int | None = 1) -> list[BlockSummary]:
    """Run one task on this worker: :func:`navtool.core.sampling.run_task` on the plan's legs."""
    return run_task(worker_legs(key), task, threads)


def _follow_navtool_logging() -> None:
    """Dask's loggers say INFO by default; keep them to warnings (INFO with ``-vv``)."""
    root = logging.getLogger().getEffectiveLevel()
    level = logging.INFO if root <= logging.DEBUG else max(root, logging.WARNING)
    for name in ("distributed", "dask"):
        logging.getLogger(name).setLevel(level)


def _engine_error(exc: BaseException) -> EngineError:
    if isinstance(exc, KilledWorker):
        return EngineError(f"Dask workers died running the same task too often ({exc}); "
                           "look at the workers' logs (memory limit?)")
    return EngineError(f"the Dask cluster failed ({type(exc).__name__}: {exc})")


#: Failures of the cluster itself (not of a task's own code), made EngineErrors.
_CLUSTER_ERRORS = (KilledWorker, concurrent.futures.CancelledError, OSError, TimeoutError)


class DaskEngine(Engine):
    """Tasks on a Dask cluster: an embedded LocalCluster, or an existing scheduler.

    Parameters
    ----------
    client
        A connected ``distributed.Client``.
    cluster
        The LocalCluster this engine started (closed with it), if any.
    threads_per_task
        numba threads of one task's kernel call (default 1: one task per worker thread).

    Use :meth:`local` or :meth:`connect` to build one.
    """

    name = "dask"

    def __init__(self, client: Client, cluster: LocalCluster | None = None,
                 threads_per_task: int | None = 1):
        _follow_navtool_logging()
        self.client = client
        self.cluster = cluster
        self.threads_per_task = threads_per_task
        self._plugins: dict[str, str] = {}
        self._warm: dict[str, set[str]] = {}
        self.worker_info: dict[str, dict] = {}

    @classmethod
    def local(cls, workers: int) -> DaskEngine:
        """Start a LocalCluster of ``workers`` single-threaded processes on loopback."""
        _follow_navtool_logging()
        try:
            # loopback only; the scheduler's HTTP routes on a free port, not 8787
            cluster = LocalCluster(n_workers=int(workers), threads_per_worker=1,
                                   processes=True, host="127.0.0.1",
                                   dashboard_address="127.0.0.1:0",
                                   silence_logs=logging.ERROR,
                                   env={"NUMBA_NUM_THREADS": "1"})
        except (OSError, TimeoutError, RuntimeError) as exc:
            raise EngineError(f"could not start a local Dask cluster ({exc})") from None
        try:
            client = Client(cluster, set_as_default=False)
        except BaseException:
            cluster.close()
            raise
        return cls(client, cluster)

    @classmethod
    def connect(cls, address: str) -> DaskEngine:
        """Use the scheduler at ``address`` (waits up to a minute for a first worker)."""
        try:
            client = Client(address, timeout=CONNECT_TIMEOUT, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise EngineError(f"cannot reach the Dask scheduler at {address} "
                              f"({type(exc).__name__}: {exc})") from None
        try:
            client.wait_for_workers(1, timeout=WORKER_TIMEOUT)
        except TimeoutError:
            client.close()
            raise EngineError(f"no Dask worker joined the scheduler at {address} within "
                              f"{WORKER_TIMEOUT:.0f} s (start some with `dask worker "
                              f"{address}`)") from None
        return cls(client)

    @property
    def slots(self) -> int:
        """Worker threads of the cluster now."""
        return max(1, sum(self.client.nthreads().values()))

    def describe(self) -> str:
        """E.g. ``dask, 2 local workers`` or ``dask at tcp://10.0.0.5:8786, 8 workers``."""
        workers = len(self.client.nthreads())
        plural = "s" if workers != 1 else ""
        if self.cluster is not None:
            return f"dask, {workers} local worker{plural}"
        threads = "" if self.slots == workers else f" ({self.slots} threads)"
        return f"dask at {self.client.scheduler.address}, {workers} worker{plural}{threads}"

    def certify_options(self, n_legs: int) -> dict:
        """Four end-to-end blocks per worker thread in flight, tasks cut to a quarter block.

        An end-to-end task stays one block (the smallest piece); a leg's candidate
        blocks are cut to a quarter of an end-to-end block's paths × legs, so the last
        tasks of a round are small and the workers finish it together.
        """
        return {"window": WINDOW_PER_SLOT * self.slots,
                "chunk": max(1, BLOCK * max(1, n_legs) // CHUNK_PER_BLOCK)}

    def runner(self, legs, plan_bytes=None, tables_dir=None) -> Runner:
        """Register the plan with the workers; return a runner of its tasks."""
        if plan_bytes is None:
            raise ValueError("the Dask engine needs the plan bytes")
        tables = None if tables_dir is None else str(Path(tables_dir).resolve())
        key = plan_key(bytes(plan_bytes), tables)
        if key not in self._plugins:
            name = f"navtool-plan-{key}"
            try:
                self.client.register_plugin(PlanPlugin(key, bytes(plan_bytes), tables),
                                            name=name)
            except _CLUSTER_ERRORS as exc:
                raise _engine_error(exc) from None
            self._plugins[key] = name
            self._warm[key] = set()

        def run(tasks):
            tasks = list(tasks)
            if not tasks:
                return
            self._warm_up(key, tasks[0])
            yield from self._run(key, tasks)

        return run

    def _warm_up(self, key: str, task: SimTask) -> None:
        """One warm-up task on every worker that has not had one for this plan."""
        try:
            todo = [w for w in self.client.nthreads() if w not in self._warm[key]]
            futures = [self.client.submit(warm_up, key, task, workers=[w],
                                          allow_other_workers=True, pure=False,
                                          retries=RETRIES)
                       for w in todo]
            for w, future in zip(todo, futures, strict=True):
                try:
                    info = future.result()
                except NavtoolError as exc:  # e.g. this worker's tables are others
                    raise EngineError(f"the Dask worker {w} cannot load the plan: "
                                      f"{exc}") from None
                self._warm[key].add(w)
                self.worker_info[w] = info
        except _CLUSTER_ERRORS as exc:
            raise _engine_error(exc) from None

    def _run(self, key: str, tasks: list[SimTask]):
        futures = self.client.map(run_chunk, [key] * len(tasks), tasks,
                                  [self.threads_per_task] * len(tasks), retries=RETRIES,
                                  pure=False)
        yield from self._as_completed(futures)

    def _as_completed(self, futures):
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            # results in batches of what has finished: one gather per batch
            for batch in as_completed(futures, loop=self.client.loop).batches():
                for future, result in zip(batch, self.client.gather(batch), strict=True):
                    yield index[future.key], result
        except _CLUSTER_ERRORS as exc:
            raise _engine_error(exc) from None
        finally:
            pending = [f for f in futures if not f.done()]
            if pending:
                self.client.cancel(pending)

    def map(self, fn, items):
        """One Dask task per item (retried as simulation tasks are)."""
        futures = self.client.map(fn, list(items), retries=RETRIES, pure=False)
        yield from self._as_completed(futures)

    def close(self) -> None:
        """Unregister the plans, close the client and any cluster this engine started."""
        try:
            for name in self._plugins.values():
                try:
                    self.client.unregister_worker_plugin(name)
                except Exception:  # noqa: BLE001 — the cluster may already be gone
                    pass
            self._plugins.clear()
            self.client.close()
        finally:
            if self.cluster is not None:
                self.cluster.close()
                self.cluster = None
