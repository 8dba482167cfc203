"""Certify throughput on the Dask engine: 1 worker and a LocalCluster of 2, in one run.

The shipped 2-D mission (two_disks) is certified with a fixed budget and no
requirement (so every run simulates the same paths) on

* a LocalCluster of 1 single-threaded worker process;
* a LocalCluster of 2 single-threaded worker processes.

Throughput is path-steps per second (Euler–Maruyama steps of every simulated path,
end-to-end and candidate streams; Σ time on each leg / dt). The overhead per task is
measured with tasks of one one-step path: their wall time per worker thread on the
cluster, less the same tasks' time on the in-process engine (one thread). Cluster
start, warm-up (two tiny tasks per worker first) and shutdown are timed apart. The two
certificates must be equal. Done-when (issue 15): 2 workers ≥ 1.7 × 1 worker on this
2-core machine — run it on a quiet machine (the load averages before and after are
recorded).
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PATHS = 2048  # end-to-end paths of the timed runs (8 blocks of 256)
SEED = 1
TINY_TASKS = 200  # one-path one-step tasks that measure the cost of a task


def _counting(runner, dt, tally):
    """Wrap a runner: count tasks and path-steps of the summaries it hands back."""

    def run(tasks):
        tally["tasks"] += len(tasks)
        for k, summaries in runner(tasks):
            tally["path_steps"] += sum(float(s.total_time.sum()) for s in summaries) / dt
            yield k, summaries

    return run


def _tiny_tasks(legs, plan, rate, dt, n):
    """``n`` tasks of one one-step path each: what a task costs beyond its kernel time."""
    from navtool.core.sampling import MISSION_STREAM, BlockSpec, SimSettings, SimTask

    settings = SimSettings(SEED, float(rate), float(dt), tuple(dt for _ in legs))
    start = tuple(float(v) for v in plan["start"])
    return [SimTask((BlockSpec(MISSION_STREAM, b, start),), 1, 0, 0, settings)
            for b in range(n)]


def _timed(engine, legs, plan, rate, plan_bytes, dt, options, paths=PATHS):
    from navtool.core.certification import certify

    # warm-up: every worker loads the plan and the kernel before the clock starts
    t0 = time.perf_counter()
    runner = engine.runner(legs, plan_bytes)
    for _ in runner(_tiny_tasks(legs, plan, rate, dt, 2 * engine.slots)):
        pass
    warm = time.perf_counter() - t0
    # the cost of a task beyond its kernel time: tiny tasks, one call
    tiny = _tiny_tasks(legs, plan, rate, dt, TINY_TASKS)
    t0 = time.perf_counter()
    for _ in runner(tiny):
        pass
    per_task = (time.perf_counter() - t0) / len(tiny) * engine.slots
    tally = {"tasks": 0, "path_steps": 0.0}
    t0 = time.perf_counter()
    if not paths:
        return None, {"seconds_per_tiny_task_per_slot": per_task}
    cert = certify(legs, plan["start"], control_rate=rate, paths=paths, seed=SEED, dt=dt,
                   runner=_counting(runner, dt, tally), **options)
    seconds = time.perf_counter() - t0
    return cert, {"seconds": seconds, "warm_up_seconds": warm, "tasks": tally["tasks"],
                  "path_steps": tally["path_steps"],
                  "path_steps_per_s": tally["path_steps"] / seconds,
                  "seconds_per_tiny_task_per_slot": per_task,
                  "window": options["window"], "chunk": options["chunk"]}


def run() -> dict:
    from navtool.core.simulate import BLOCK, default_dt
    from navtool.exec import ThreadEngine
    from navtool.io.catalog_file import Catalog
    from navtool.io.dask_engine import DaskEngine
    from navtool.io.mission import load_mission
    from navtool.io.plan_file import load_placed_legs, write_plan
    from navtool.planning import plan_mission

    load_before = os.getloadavg()
    mission = load_mission(ROOT / "missions" / "two_disks.toml")
    result = plan_mission(mission, Catalog.open())
    out = {"mission": "missions/two_disks.toml", "paths": PATHS, "seed": SEED,
           "load_average_before": list(load_before)}
    certs = {}
    with tempfile.TemporaryDirectory() as tmp:
        plan_path = Path(tmp) / "plan.json"
        write_plan(result.plan, plan_path)
        plan, _, rate, legs = load_placed_legs(plan_path)
        plan_bytes = plan_path.read_bytes()
        dt = default_dt(legs, rate)
        out["legs"] = len(legs)
        runs = {}
        for workers in (1, 2):
            t0 = time.perf_counter()
            engine = DaskEngine.local(workers)
            start = time.perf_counter() - t0
            try:
                options = engine.certify_options(len(legs))
                certs[workers], runs[f"dask_{workers}"] = _timed(
                    engine, legs, plan, rate, plan_bytes, dt, options)
                runs[f"dask_{workers}"]["numba_threads"] = sorted(
                    w["numba_threads"] for w in engine.worker_info.values())
            finally:
                t0 = time.perf_counter()
                engine.close()
                close = time.perf_counter() - t0
            runs[f"dask_{workers}"].update({"start_seconds": start, "close_seconds": close})
        _, base = _timed(ThreadEngine(1), legs, plan, rate, plan_bytes, dt, options, 0)
    same = len({json.dumps(c.to_json()) for c in certs.values()}) == 1
    one, two = runs["dask_1"], runs["dask_2"]
    out.update({
        "runs": runs,
        "same_certificate": same,
        "blocks": PATHS // BLOCK,
        "ratio_2_over_1_worker": two["path_steps_per_s"] / one["path_steps_per_s"],
        "in_process_seconds_per_tiny_task": base["seconds_per_tiny_task_per_slot"],
        "overhead_per_task_ms": 1e3 * (one["seconds_per_tiny_task_per_slot"]
                                       - base["seconds_per_tiny_task_per_slot"]),
        "load_average_after": list(os.getloadavg()),
    })
    if not same:
        raise AssertionError("the engines gave different certificates")
    return out


def summary(result: dict) -> list[tuple[str, object]]:
    runs = result["runs"]
    return [
        ("two_disks certify, path-steps/s: Dask 1 worker / LocalCluster of 2",
         f"{runs['dask_1']['path_steps_per_s']:.3g} / "
         f"{runs['dask_2']['path_steps_per_s']:.3g}"),
        ("ratio 2 workers / 1 worker", f"{result['ratio_2_over_1_worker']:.2f}"),
        ("Dask overhead per task [ms] (tasks of one path, one step)",
         f"{result['overhead_per_task_ms']:.1f}"),
        ("LocalCluster start / close [s] (2 workers)",
         f"{runs['dask_2']['start_seconds']:.1f} / {runs['dask_2']['close_seconds']:.1f}"),
        ("load average before / after", f"{result['load_average_before'][0]:.2f} / "
                                        f"{result['load_average_after'][0]:.2f}"),
    ]
