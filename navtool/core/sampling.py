"""Seeded blocks of closed-loop paths as pure tasks, and their mergeable summaries.

Certification samples many independent *streams* of paths (the end-to-end stream from
the mission start, one stream per candidate start on every ∂G_{i−1}). A stream is cut
into blocks of a fixed number of paths; block b of stream s draws its random numbers
from ``SeedSequence(seed, spawn_key=(*s, b))`` (:func:`navtool.core.simulate.stream_state`),
so a block's result depends on nothing but (seed, stream, block, settings, plan).

A :class:`SimTask` is a batch of such blocks that share the simulated legs; running it
(:func:`run_task`) is a pure function of the placed legs and the task, and returns one
:class:`BlockSummary` per block. Summaries add exactly (integer counts, float sums in
block order, maxima, log-binned time histograms), so folding them in block order gives
the same numbers however the blocks were distributed over threads, processes or
machines, and a run can be checkpointed and resumed by keeping the folded totals only.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np

from navtool.core.simulate import simulate_blocks, stream_state
from navtool.core.stats import log_histogram_bins
from navtool.core.tables import PlacedTable

__all__ = [
    "MISSION_STREAM",
    "candidate_stream",
    "BlockSpec",
    "SimSettings",
    "SimTask",
    "split_task",
    "BlockSummary",
    "run_task",
    "Runner",
    "local_runner",
]

#: Spawn key of the end-to-end stream (all legs, from the mission start).
MISSION_STREAM: tuple[int, ...] = (0,)


def candidate_stream(leg: int, candidate: int) -> tuple[int, ...]:
    """Spawn key of candidate ``candidate`` on ∂G_{leg−1} (leg ≥ 1, 0-based legs)."""
    return (2, int(leg), int(candidate))


@dataclass(frozen=True)
class BlockSpec:
    """One block: ``size`` paths of one stream, all from one start state."""

    stream: tuple[int, ...]
    block: int
    start: tuple[float, ...]


@dataclass(frozen=True)
class SimSettings:
    """Everything but the plan that a block's numbers depend on."""

    seed: int
    control_rate: float
    dt: float
    time_caps: tuple[float, ...]
    boundary: str = "bridge"

    def to_json(self) -> dict:
        """JSON-ready form."""
        return {"seed": self.seed, "control_rate": self.control_rate, "dt": self.dt,
                "time_caps": list(self.time_caps), "boundary": self.boundary}


@dataclass(frozen=True)
class SimTask:
    """Blocks of ``block_size`` paths that simulate legs ``first_leg … last_leg``."""

    blocks: tuple[BlockSpec, ...]
    block_size: int
    first_leg: int
    last_leg: int
    settings: SimSettings

    @property
    def paths(self) -> int:
        """Number of paths in the task."""
        return len(self.blocks) * self.block_size


def split_task(task: SimTask, max_leg_paths: int | None) -> list[SimTask]:
    """Cut ``task`` into consecutive pieces of at most ``max_leg_paths`` paths × legs.

    The work of a block is about its paths times the legs it simulates; every piece
    holds at least one block, and the pieces' blocks, concatenated in order, are the
    task's. Running the pieces and concatenating their summaries gives exactly
    ``run_task(legs, task)`` (blocks do not share random numbers), so a runner with many
    workers can spread one big task without changing a number. ``None``: no cut.
    """
    if max_leg_paths is None:
        return [task]
    legs = task.last_leg - task.first_leg + 1
    per = max(1, int(max_leg_paths) // (task.block_size * legs))
    if per >= len(task.blocks):
        return [task]
    return [SimTask(task.blocks[i:i + per], task.block_size, task.first_leg, task.last_leg,
                    task.settings) for i in range(0, len(task.blocks), per)]


def _hist(values: np.ndarray) -> dict[int, int]:
    if values.size == 0:
        return {}
    keys, counts = np.unique(log_histogram_bins(values), return_counts=True)
    return {int(k): int(c) for k, c in zip(keys, counts, strict=True)}


def _add_hist(acc: dict[int, int], other: dict[int, int]) -> None:
    for k, c in other.items():
        acc[k] = acc.get(k, 0) + c


@dataclass
class BlockSummary:
    """Mergeable per-leg statistics of one block (or of a folded run of blocks).

    Arrays have one entry per leg of the plan; legs outside the simulated range stay 0.

    Attributes
    ----------
    paths
        Paths simulated.
    started, success, exits, timeouts
        Per leg: paths that started the leg, reached G_i, left D_i, hit the time cap.
    cost_sum, cost_sq
        Per leg: Σ and Σ² of the control cost ∫½uᵀ(ΣΣᵀ)⁻¹u dt over started paths.
    time_sum, time_hist
        Per leg: Σ of the time to goal over successful paths, and its log-binned
        histogram (:func:`navtool.core.stats.log_histogram_bins`).
    max_input
        Per leg: the largest applied input norm.
    saturated_time, total_time
        Per leg: time on the input bound, and all time, over started paths.
    mission_success
        Paths that succeeded on every simulated leg.
    mission_time_hist
        Histogram of the total time of those paths.
    """

    paths: int
    started: np.ndarray
    success: np.ndarray
    exits: np.ndarray
    timeouts: np.ndarray
    cost_sum: np.ndarray
    cost_sq: np.ndarray
    time_sum: np.ndarray
    time_hist: list[dict[int, int]]
    max_input: np.ndarray
    saturated_time: np.ndarray
    total_time: np.ndarray
    mission_success: int
    mission_time_hist: dict[int, int] = field(default_factory=dict)

    @classmethod
    def empty(cls, n_legs: int) -> BlockSummary:
        """The zero summary (the neutral element of :meth:`add`)."""
        zi = np.zeros(n_legs, dtype=np.int64)
        zf = np.zeros(n_legs)
        return cls(0, zi.copy(), zi.copy(), zi.copy(), zi.copy(), zf.copy(), zf.copy(),
                   zf.copy(), [{} for _ in range(n_legs)], zf.copy(), zf.copy(), zf.copy(), 0,
                   {})

    def add(self, other: BlockSummary) -> None:
        """Fold ``other`` in (in place). Fold blocks in block order for exact sums."""
        self.paths += other.paths
        for name in ("started", "success", "exits", "timeouts", "cost_sum", "cost_sq",
                     "time_sum", "saturated_time", "total_time"):
            setattr(self, name, getattr(self, name) + getattr(other, name))
        self.max_input = np.maximum(self.max_input, other.max_input)
        for acc, h in zip(self.time_hist, other.time_hist, strict=True):
            _add_hist(acc, h)
        self.mission_success += other.mission_success
        _add_hist(self.mission_time_hist, other.mission_time_hist)

    def to_json(self) -> dict:
        """JSON-ready form (floats round-trip exactly through JSON)."""
        return {
            "paths": self.paths,
            "started": self.started.tolist(), "success": self.success.tolist(),
            "exits": self.exits.tolist(), "timeouts": self.timeouts.tolist(),
            "cost_sum": self.cost_sum.tolist(), "cost_sq": self.cost_sq.tolist(),
            "time_sum": self.time_sum.tolist(),
            "time_hist": [{str(k): v for k, v in sorted(h.items())} for h in self.time_hist],
            "max_input": self.max_input.tolist(),
            "saturated_time": self.saturated_time.tolist(),
            "total_time": self.total_time.tolist(),
            "mission_success": self.mission_success,
            "mission_time_hist": {str(k): v for k, v in sorted(self.mission_time_hist.items())},
        }

    @classmethod
    def from_json(cls, data: dict, n_legs: int) -> BlockSummary:
        """Inverse of :meth:`to_json`; raises ``ValueError`` on a malformed record."""
        def ints(key):
            arr = np.asarray(data[key], dtype=np.int64)
            if arr.shape != (n_legs,) or np.any(arr < 0):
                raise ValueError(f"{key}: expected {n_legs} counts")
            return arr

        def floats(key):
            arr = np.asarray(data[key], dtype=float)
            if arr.shape != (n_legs,) or not np.all(np.isfinite(arr)):
                raise ValueError(f"{key}: expected {n_legs} finite numbers")
            return arr

        def hist(obj):
            if not isinstance(obj, dict):
                raise ValueError("expected a histogram object")
            return {int(k): int(v) for k, v in obj.items()}

        th = data["time_hist"]
        if not isinstance(th, list) or len(th) != n_legs:
            raise ValueError(f"time_hist: expected {n_legs} histograms")
        return cls(int(data["paths"]), ints("started"), ints("success"), ints("exits"),
                   ints("timeouts"), floats("cost_sum"), floats("cost_sq"),
                   floats("time_sum"), [hist(h) for h in th], floats("max_input"),
                   floats("saturated_time"), floats("total_time"),
                   int(data["mission_success"]), hist(data["mission_time_hist"]))


def _summaries(res, n_blocks: int, size: int, first: int, last: int) -> list[BlockSummary]:
    n_legs = res.outcome.shape[1]
    out = []
    for b in range(n_blocks):
        sl = slice(b * size, (b + 1) * size)
        o = res.outcome[sl]
        s = BlockSummary.empty(n_legs)
        s.paths = int(o.shape[0])
        started = o != 0
        ok = o == 1
        s.started = np.count_nonzero(started, axis=0).astype(np.int64)
        s.success = np.count_nonzero(ok, axis=0).astype(np.int64)
        s.exits = np.count_nonzero(o == 2, axis=0).astype(np.int64)
        s.timeouts = np.count_nonzero(o == 3, axis=0).astype(np.int64)
        cost = np.where(started, res.cost[sl], 0.0)
        s.cost_sum = cost.sum(axis=0)
        s.cost_sq = (cost * cost).sum(axis=0)
        t = res.time[sl]
        s.time_sum = np.where(ok, t, 0.0).sum(axis=0)
        s.time_hist = [_hist(t[ok[:, i], i]) for i in range(n_legs)]
        s.max_input = np.where(started, res.max_input[sl], 0.0).max(axis=0)
        s.saturated_time = np.where(started, res.saturated_time[sl], 0.0).sum(axis=0)
        s.total_time = np.where(started, t, 0.0).sum(axis=0)
        whole = np.all(ok[:, first:last + 1], axis=1)
        s.mission_success = int(np.count_nonzero(whole))
        s.mission_time_hist = _hist(t[whole][:, first:last + 1].sum(axis=1))
        out.append(s)
    return out


def run_task(legs: Sequence[PlacedTable], task: SimTask, workers: int | None = None
             ) -> list[BlockSummary]:
    """Simulate every block of ``task`` in one kernel call; one summary per block, in order.

    Pure: the result depends only on ``legs`` and ``task`` (not on ``workers``).
    """
    size = task.block_size
    seeds = np.stack([stream_state(task.settings.seed, b.stream, b.block)
                      for b in task.blocks])
    starts = np.repeat(np.asarray([b.start for b in task.blocks], dtype=float), size, axis=0)
    res = simulate_blocks(legs, starts, seeds, block=size,
                          control_rate=task.settings.control_rate, dt=task.settings.dt,
                          time_cap=task.settings.time_caps, workers=workers,
                          first_leg=task.first_leg, last_leg=task.last_leg,
                          boundary=task.settings.boundary)
    return _summaries(res, len(task.blocks), size, task.first_leg, task.last_leg)


#: A runner executes tasks and yields ``(task index, summaries)`` as tasks finish, in
#: any order; certification folds them in block order, so the order cannot matter.
Runner = Callable[[Sequence[SimTask]], Iterator[tuple[int, list[BlockSummary]]]]


def local_runner(legs: Sequence[PlacedTable], workers: int | None = None) -> Runner:
    """Run tasks one after another in this process, each on ``workers`` numba threads."""

    def run(tasks: Sequence[SimTask]) -> Iterator[tuple[int, list[BlockSummary]]]:
        for i, task in enumerate(tasks):
            yield i, run_task(legs, task, workers)

    return run
