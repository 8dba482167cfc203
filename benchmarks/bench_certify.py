"""Paths and seconds for `certify` to decide a requirement on the shipped 2-D mission."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _certify(legs, start, rate, require, paths, seed=1):
    from navtool.core.certification import certify

    t0 = time.perf_counter()
    cert = certify(legs, start, control_rate=rate, paths=paths, seed=seed, confidence=0.95,
                   require=require)
    seconds = time.perf_counter() - t0
    return {
        "required": require,
        "decision": cert.decision,
        "paths_used": cert.paths_used,
        "seconds": seconds,
        "mission_lower_bound": cert.mission_lower_bound,
        "end_to_end": cert.mission.to_json(),
    }


def run() -> dict:
    from navtool.io.catalog_file import Catalog
    from navtool.io.mission import load_mission
    from navtool.io.plan_file import load_placed_legs, write_plan
    from navtool.planning import plan_mission

    mission = load_mission(ROOT / "missions" / "two_disks.toml")
    result = plan_mission(mission, Catalog.open())
    with tempfile.TemporaryDirectory() as tmp:
        plan_path = Path(tmp) / "plan.json"
        write_plan(result.plan, plan_path)
        plan, model, rate, legs = load_placed_legs(plan_path)
    out = {"mission": "missions/two_disks.toml", "legs": len(legs), "runs": []}
    for require in (0.99, 0.8):
        out["runs"].append(_certify(legs, plan["start"], rate, require, paths=1024))
    return out


def summary(result: dict) -> list[tuple[str, object]]:
    rows = [("two_disks legs", result["legs"])]
    for r in result["runs"]:
        rows.append((f"require {r['required']}: decision", r["decision"]))
        rows.append((f"require {r['required']}: paths / seconds",
                     f"{r['paths_used']} / {r['seconds']:.1f}"))
    return rows


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=1))
