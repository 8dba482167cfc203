"""The time-aware law against the paper's on two_disks, in one run (issue 16).

missions/two_disks.toml (q = 0: the paper's cost, navtool's default hold-aware law) and
missions/two_disks_fast.toml (the same mission with ``[law] nominal_speed = 0.2``,
q = v²/(2σ²) = 8 per second). For each: the plan (seconds, law-table seconds), then
``certify`` on the same budget and seed (end-to-end stream only, no grid): wall
seconds, success and its anytime-valid lower bound, mission-time quantiles, and per leg
the input effort (mean energy ∫½|u|²/σ² dt), the mean time, the saturated share and
the largest input. Then ``plan --require 0.99`` on the fast mission (rounds, paths,
verdict, seconds). Last, the car corridor with and without a time cost
(missions/car_corridor.toml, car_corridor_fast.toml: q = 0.1 per second), certified
the same way.
"""

from __future__ import annotations

import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MISSIONS = {"q=0 (paper's cost)": "missions/two_disks.toml",
            "v=0.2 m/s (q=8/s)": "missions/two_disks_fast.toml"}
CAR_MISSIONS = {"car q=0": "missions/car_corridor.toml",
                "car q=0.1/s": "missions/car_corridor_fast.toml"}
PATHS = 2048
SEED = 1


def _one(mission_file: str) -> dict:
    import numpy as np

    from navtool.core.certification import certify
    from navtool.io.catalog_file import Catalog
    from navtool.io.mission import load_mission
    from navtool.io.plan_file import place_legs
    from navtool.planning import plan_mission

    mission = load_mission(ROOT / mission_file)
    t0 = time.perf_counter()
    result = plan_mission(mission, Catalog.open())
    plan_seconds = time.perf_counter() - t0
    plan = result.plan
    _model, rate, legs = place_legs(plan)
    t0 = time.perf_counter()
    cert = certify(legs, plan["start"], control_rate=rate, paths=PATHS, seed=SEED,
                   confidence=0.95, composable=False, workers=2)
    seconds = time.perf_counter() - t0
    q = float(plan["law"].get("time_cost", 0.0))
    per_leg = []
    for leg, rep in zip(plan["legs"], cert.legs, strict=True):
        energy = float(rep.cost["mean"])
        t_mean = float(rep.time_to_goal["mean"])
        per_leg.append({"index": leg["index"], "expected_cost": leg["expected_cost"],
                        "energy": energy, "time_mean": t_mean,
                        "total_cost": energy + q * t_mean,
                        "saturated_share": rep.saturated_share,
                        "max_input": rep.max_input,
                        "law_cells": (leg["law"]["table"] or {}).get("cells")})
    mt = cert.mission_time
    return {
        "mission": mission_file, "time_cost": q, "legs": len(legs),
        "plan_seconds": plan_seconds, "law_table_seconds": result.tables_seconds,
        "certify_seconds": seconds, "paths": cert.paths, "step": cert.settings["dt"],
        "success": cert.mission.estimate, "lower_bound": cert.mission.lower,
        "mission_time_q50": mt.get("q50"), "mission_time_q90": mt.get("q90"),
        "mission_time_q99": mt.get("q99"),
        "energy_total": float(np.sum([p["energy"] for p in per_leg])),
        "saturated_share_max": float(max(p["saturated_share"] for p in per_leg)),
        "max_input": float(max(p["max_input"] for p in per_leg)),
        "per_leg": per_leg,
    }


def _require() -> dict:
    from navtool.io.catalog_file import Catalog
    from navtool.io.mission import load_mission
    from navtool.planning.require import plan_for_requirement

    mission = load_mission(ROOT / MISSIONS["v=0.2 m/s (q=8/s)"])
    t0 = time.perf_counter()
    res = plan_for_requirement(mission, Catalog.open(), 0.99, 0.95, paths=4096, seed=1,
                               workers=2)
    return {"required": 0.99, "decision": res.decision, "rounds": len(res.rounds),
            "lower_bound": res.best_lower_bound,
            "paths": int(res.certificate.paths) if res.certificate is not None else 0,
            "seconds": time.perf_counter() - t0}


def run() -> dict:
    laws = {name: _one(path) for name, path in MISSIONS.items()}
    slow, fast = (laws[k] for k in MISSIONS)
    return {"paths": PATHS, "seed": SEED, "laws": laws,
            "median_time_ratio": fast["mission_time_q50"] / slow["mission_time_q50"],
            "certify_seconds_ratio": fast["certify_seconds"] / slow["certify_seconds"],
            "require_fast": _require(),
            "car": {name: _one(path) for name, path in CAR_MISSIONS.items()}}


def summary(result: dict) -> list[tuple[str, object]]:
    rows = []
    for name, r in result["laws"].items():
        rows.append((f"{name}: median / q90 mission time [s]",
                     f"{r['mission_time_q50']:.1f} / {r['mission_time_q90']:.1f}"))
        rows.append((f"{name}: certify {r['paths']} paths [s] / success / lower bound",
                     f"{r['certify_seconds']:.1f} / {r['success']:.4f} / "
                     f"{r['lower_bound']:.4f}"))
        rows.append((f"{name}: input effort (sum of leg energies) / max saturated share",
                     f"{r['energy_total']:.3g} / {r['saturated_share_max']:.2g}"))
    rows.append(("median mission time, v=0.2 / q=0", f"{result['median_time_ratio']:.4f}"))
    for name, r in result.get("car", {}).items():
        rows.append((f"{name}: median / q90 mission time [s], success [lower bound]",
                     f"{r['mission_time_q50']:.1f} / {r['mission_time_q90']:.1f}, "
                     f"{r['success']:.4f} [{r['lower_bound']:.4f}]"))
    req = result["require_fast"]
    rows.append(("two_disks_fast plan --require 0.99: verdict / rounds / paths / s",
                 f"{req['decision']} / {req['rounds']} / {req['paths']} / "
                 f"{req['seconds']:.1f}"))
    return rows
