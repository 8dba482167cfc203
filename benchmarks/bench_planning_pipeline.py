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
    return {"missions": missions, "skipped": skipped, "success": _success_before_after()}


#: Missions whose certificates are compared before and after the fast planner.
SUCCESS_MISSIONS = ("two_disks", "indoor_office")
SUCCESS_PATHS = 1024


def _success_before_after() -> dict:
    """End-to-end success of the plans of the previous planner and of the current one.

    "before": exact dual bounds throughout and a cost cap of 3 per leg (the previous
    defaults); "after": the current defaults (certified raster, no cost cap). Both with
    the current law, certified end to end with the same paths and seed.
    """
    from dataclasses import replace

    from navtool.core.certification import certify
    from navtool.io.catalog_file import Catalog
    from navtool.io.mission import load_mission
    from navtool.io.plan_file import place_legs
    from navtool.planning.pipeline import assemble_plan, route_and_fit

    catalog = Catalog.open()
    out = {}
    for name in SUCCESS_MISSIONS:
        base = load_mission(ROOT / "missions" / f"{name}.toml")
        rows = {}
        for label, mission, fast in (
                ("before", replace(base, planner=replace(base.planner, max_leg_cost=3.0)),
                 False),
                ("after", base, True)):
            t0 = time.perf_counter()
            fitted = route_and_fit(mission, catalog, fast=fast)
            plan, _ = assemble_plan(mission, catalog, fitted)
            t1 = time.perf_counter()
            _, rate, legs = place_legs(plan)
            cert = certify(legs, plan["start"], control_rate=rate, paths=SUCCESS_PATHS,
                           seed=1, composable=False)
            rows[label] = {"legs": len(legs), "plan_seconds": t1 - t0,
                           "fitting_seconds": fitted.fitting_seconds,
                           "success": cert.mission.to_json()}
        out[name] = rows
    return out


def summary(result: dict) -> list[tuple[str, str]]:
    rows = []
    for name, m in result["missions"].items():
        rows.append((f"plan {name}",
                     f"{m['total_seconds']:.1f} s (OMPL {m['ompl_seconds']:.1f} s, fitting "
                     f"{m['fitting_seconds']:.1f} s), {m['legs']} legs"))
    for name, why in result["skipped"].items():
        rows.append((f"plan {name}", f"skipped: {why}"))
    for name, r in result.get("success", {}).items():
        for label in ("before", "after"):
            m = r[label]
            s = m["success"]
            rows.append((f"{name} {label}: legs, fitting s, success [anytime 95 %]",
                         f"{m['legs']}, {m['fitting_seconds']:.1f}, {s['estimate']:.4f} "
                         f"[{s['lower']:.4f}, {s['upper']:.4f}] ({s['trials']} paths)"))
    return rows


if __name__ == "__main__":
    print(json.dumps(run(), indent=1))
