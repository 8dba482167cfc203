"""The car corridor's losses, cause by cause: tables, κ, hold, bound, margin, route.

missions/car_corridor.toml (v = 0.02 m/s, Σ = 0.25, ω_max = 0.5 rad/s, 20 Hz). Each row
certifies one variant end to end (1024 paths, seed 1, no composable bound) and reports
the success with its two-sided Clopper–Pearson interval (95 %) and the per-leg losses:

* the route: OMPL in position space (straight segments) or in the Dubins space;
* the tables: the catalog's nearest κ, or each leg's own κ (solved at plan time);
* the law: the paper's (δ = 0) or with a margin δ; the input bounded or not; the
  control rate 20 Hz or 200 Hz (the hold).
"""

from __future__ import annotations

import math
import tempfile
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PATHS = 1024


def _plan(space: str, margin: float | None, center: bool = True):
    from navtool.io.catalog_file import Catalog
    from navtool.io.mission import LawChoice, load_mission
    from navtool.io.plan_file import load_placed_legs, write_plan
    from navtool.planning import plan_mission

    m = load_mission(ROOT / "missions" / "car_corridor.toml")
    m = replace(m, planner=replace(m.planner, space=space, center=center),
                law=LawChoice(margin, math.inf) if margin is not None else m.law)
    result = plan_mission(m, Catalog.open())
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "plan.json"
        write_plan(result.plan, path)
        plan, model, rate, legs = load_placed_legs(path)
    return plan, model, rate, legs


def _kappa_exact(legs, model):
    from navtool.core.models import car_kappa
    from navtool.core.tables import PlacedTable
    from navtool.io.table_cache import solved_table

    out = []
    for p in legs:
        if p.law_table is not None:  # a margin law is already at the leg's own κ
            out.append(p)
            continue
        k = car_kappa(model.speed, model.sigma, p.transform.scale)
        table, _ = solved_table(replace(p.table.leg, kappa=k), 128, 64)
        out.append(PlacedTable(p.table, p.transform, model, table, 1.0, p.input_cap))
    return out


def _certify(name, plan, legs, rate):
    from navtool.core.certification import certify
    from navtool.core.stats import clopper_pearson

    t0 = time.perf_counter()
    cert = certify(legs, plan["start"], control_rate=rate, paths=PATHS, seed=1,
                   composable=False)
    m = cert.mission
    lo, up = clopper_pearson(m.successes, m.trials, 0.95)
    return {"variant": name, "success": m.estimate, "cp_lower": float(lo),
            "cp_upper": float(up), "paths": m.trials, "legs": len(legs),
            "losses": [leg.from_arrivals.trials - leg.from_arrivals.successes
                       for leg in cert.legs],
            "seconds": time.perf_counter() - t0}


def run() -> dict:
    rows = []
    plan_p, model, rate, legs_p = _plan("position", 0.0)
    rows.append(_certify("position route, nearest-κ tables, δ = 0", plan_p, legs_p, rate))
    plan_d, model, rate, legs_d = _plan("dubins", 0.0)
    rows.append(_certify("Dubins route, nearest-κ tables, δ = 0", plan_d, legs_d, rate))
    exact = _kappa_exact(legs_d, model)
    rows.append(_certify("Dubins, κ-exact tables, δ = 0", plan_d, exact, rate))
    free = [replace(p, model=replace(model, input_bound=math.inf)) for p in exact]
    rows.append(_certify("Dubins, κ-exact, δ = 0, input unbounded", plan_d, free, rate))
    rows.append(_certify("Dubins, κ-exact, δ = 0, 200 Hz", plan_d, exact, 10 * rate))
    for cm in (1, 2, 3, 4, 6):
        plan_m, _, _, legs_m = _plan("dubins", cm / 100)
        rows.append(_certify(f"Dubins, κ-exact, δ = {cm} cm", plan_m, legs_m, rate))
    plan_x, _, _, legs_x = _plan("dubins", None)
    rows.append(_certify(f"Dubins, default law (δ = {plan_x['law']['margin'] * 100:.2g} cm)",
                         plan_x, legs_x, rate))
    plan_u, _, _, legs_u = _plan("dubins", None, center=False)
    rows.append(_certify("Dubins route not centred, default law", plan_u, legs_u, rate))
    plan_y, _, _, legs_y = _plan("position", None)
    rows.append(_certify("position route, default law", plan_y, legs_y, rate))
    return {"mission": "missions/car_corridor.toml", "rows": rows,
            "require_0p99": _require(0.99), "depot": _depot()}


def _depot() -> dict | None:
    """A Dubins car on the Nav2 depot map (tests/test_car_depot.py's mission): plan,
    certify (1024 paths, seed 1), and the firmware's table flash in both storages."""
    import sys

    sys.path.insert(0, str(ROOT / "tests"))
    from test_car_depot import DEPOT, MISSION

    from navtool.firmware.figures import firmware_figures
    from navtool.firmware.generate import generate_firmware
    from navtool.io.catalog_file import Catalog
    from navtool.io.mission import load_mission
    from navtool.io.plan_file import load_placed_legs, write_plan
    from navtool.planning import plan_mission

    if not DEPOT.is_file():
        return None
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "m.toml").write_text(MISSION)
        t0 = time.perf_counter()
        result = plan_mission(load_mission(Path(tmp) / "m.toml"), Catalog.open())
        plan_seconds = time.perf_counter() - t0
        path = Path(tmp) / "plan.json"
        write_plan(result.plan, path)
        plan, _, rate, legs = load_placed_legs(path)
    row = _certify("Dubins car on nav2_depot, default law", plan, legs, rate)
    files = generate_firmware(legs, control_rate=rate)
    fig = firmware_figures(legs, files, None, measure=False)
    row.update({"plan_seconds": plan_seconds, "space": plan["planner"]["space"],
                "table_bytes_by_storage": fig["table_bytes_by_storage"],
                "distinct_tables": fig["tables"]})
    return row


def _require(p: float) -> dict:
    """``plan --require p`` on the shipped mission (4096 paths per round, seed 1)."""
    from navtool.io.catalog_file import Catalog
    from navtool.io.mission import load_mission
    from navtool.planning import plan_for_requirement

    t0 = time.perf_counter()
    res = plan_for_requirement(load_mission(ROOT / "missions" / "car_corridor.toml"),
                               Catalog.open(), p, 0.95, paths=4096, seed=1)
    return {"required": p, "decision": res.decision, "rounds": len(res.rounds),
            "lower": res.best_lower_bound, "line": res.infeasible,
            "seconds": time.perf_counter() - t0}


def summary(result: dict) -> list[tuple[str, object]]:
    rows = [(r["variant"], f"{r['success']:.3f} [{r['cp_lower']:.3f}, {r['cp_upper']:.3f}] "
                           f"({r['paths']} paths, {r['legs']} legs)")
            for r in result["rows"]]
    dep = result.get("depot")
    if dep:
        by = dep["table_bytes_by_storage"]
        rows.append((dep["variant"], f"{dep['success']:.3f} [{dep['cp_lower']:.3f}, "
                     f"{dep['cp_upper']:.3f}] ({dep['paths']} paths, {dep['legs']} legs); "
                     f"tables float32 / u16: {by['float32']:,} / {by['u16']:,} bytes"))
    req = result.get("require_0p99")
    if req:
        rows.append(("plan --require 0.99", f"{req['decision']} after {req['rounds']} "
                     f"round(s), lower bound {req['lower']:.4f} ({req['seconds']:.0f} s)"))
    return rows


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=1))
