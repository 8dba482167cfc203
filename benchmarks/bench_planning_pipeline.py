"""Planning pipeline benchmark: ``plan_mission`` per shipped mission, OMPL vs fitting.

``run() -> dict`` (JSON-ready; ``python benchmarks/bench_planning_pipeline.py`` prints
it): for every ``missions/*.toml`` whose model has tables in the shipped catalog, the
time to load the mission (TOML, map, free space and its checks), the OMPL time and the
domain-fitting time as :class:`navtool.planning.PlanResult` reports them, and the
number of legs. Missions whose model has no tables yet are listed under ``skipped``.
Times are wall-clock on a shared machine: compare them side by side within one run.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run() -> dict:
    from navtool.io.catalog_file import Catalog
    from navtool.io.mission import load_mission
    from navtool.planning import plan_mission

    catalog = Catalog.open()
    models = {e.leg.model for e in catalog.entries}
    missions: dict[str, dict] = {}
    skipped: dict[str, str] = {}
    for path in sorted((ROOT / "missions").glob("*.toml")):
        t0 = time.perf_counter()
        mission = load_mission(path)
        t1 = time.perf_counter()
        model = mission.vehicle.name
        if model not in models:
            skipped[path.stem] = f"no {model} tables in the catalog"
            continue
        result = plan_mission(mission, catalog)
        t2 = time.perf_counter()
        plan = result.plan
        missions[path.stem] = {
            "model": model,
            "dim": mission.dim,
            "planner": mission.planner.name,
            "iterations": mission.planner.iterations,
            "seed": mission.planner.seed,
            "load_seconds": t1 - t0,
            "ompl_seconds": result.ompl_seconds,
            "fitting_seconds": result.fitting_seconds,
            "total_seconds": t2 - t1,
            "legs": len(plan["legs"]),
            "fitting_seconds_per_leg": result.fitting_seconds / len(plan["legs"]),
            "path_length": plan["planner"]["path_length"],
            "shapes_considered": plan["catalog"]["shapes_considered"],
        }
    return {"missions": missions, "skipped": skipped}


def summary(result: dict) -> list[tuple[str, str]]:
    rows = []
    for name, m in result["missions"].items():
        rows.append((f"plan {name}",
                     f"{m['total_seconds']:.1f} s (OMPL {m['ompl_seconds']:.1f} s, fitting "
                     f"{m['fitting_seconds']:.1f} s), {m['legs']} legs"))
    for name, why in result["skipped"].items():
        rows.append((f"plan {name}", f"skipped: {why}"))
    return rows


if __name__ == "__main__":
    print(json.dumps(run(), indent=1))
