"""Planning benchmark (OMPL part): load + plan time per shipped mission.

``run() -> dict`` (JSON-ready). Each mission is loaded (TOML, map, free space and its
checks) and planned with its own planner, budget and seed; times are wall-clock on a
shared machine, so compare them side by side rather than across runs.
"""

from __future__ import annotations

import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MISSIONS = ("two_disks", "car_corridor", "particle_1d", "indoor_office")


def run() -> dict:
    from navtool.io.mission import load_mission
    from navtool.io.ompl_planner import plan_path

    out = {}
    for name in MISSIONS:
        t0 = time.perf_counter()
        m = load_mission(ROOT / "missions" / f"{name}.toml")
        space = m.free_space()
        t1 = time.perf_counter()
        p = plan_path(space, m.start[:m.dim], m.goal, planner=m.planner.name,
                      iterations=m.planner.iterations, seed=m.planner.seed,
                      goal_tolerance=0.0)
        t2 = time.perf_counter()
        out[name] = {"load_seconds": t1 - t0, "ompl_seconds": t2 - t1,
                     "planner": p.planner, "iterations": m.planner.iterations,
                     "iterations_used": p.iterations_used, "seed": m.planner.seed,
                     "waypoints": int(len(p.waypoints)), "path_length": p.length}
    return out


def summary(result: dict) -> list[tuple[str, str]]:
    return [(f"plan {k} (load + OMPL)",
             f"{v['load_seconds']:.2f} s + {v['ompl_seconds']:.2f} s, {v['planner']} "
             f"{v['iterations']} it, length {v['path_length']:.2f}")
            for k, v in result.items()]


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=1))
