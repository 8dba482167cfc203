"""`plan --require 0.99 --confidence 0.95` on the shipped missions and on map routes.

Per case: the verdict (PASS, or the infeasibility line), the rounds, the last bound, the
seconds of `plan --require` beside the seconds of one plain plan plus one certify at the
same path budget (the issue's ratio ≤ 3), and the predictor's error leg by leg (the
small seeded Monte Carlo of navtool/planning/predict.py against the last round's
per-leg success from the arrivals).
"""

from __future__ import annotations

import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

REQUIRED, CONFIDENCE, PATHS = 0.99, 0.95, 4096
SHIPPED = ("particle_1d", "two_disks", "two_disks_noisy", "two_disks_noisy_fast",
           "indoor_office")


def _map_cases(folder: Path) -> list[tuple[str, Path]]:
    from bench_planning_maps import SHARED, _free_cell_near, _mission

    from navtool.io.maps import load_map, load_movingai_scen, movingai_cell_center

    out = []
    if not SHARED.is_dir():
        return out
    tb3 = SHARED / "turtlebot3_world" / "map.yaml"
    for k, (s, g) in enumerate((((-2.4, 0.0), (2.2, -0.5)), ((-0.9, -2.2), (-0.8, 2.2)),
                                ((-2.0, -1.2), (1.8, 1.4)))):
        s, g = (_free_cell_near(tb3, t, 0.3) for t in (s, g))
        out.append((f"turtlebot3-{k + 1}", _mission(folder, f"tb3-{k}", f'map = "{tb3}"\n'
                                                    "clearance = 0.1", s, g, 0.1)))
    depot = SHARED / "nav2_depot" / "depot.yaml"
    for k, (s, g) in enumerate((((3.0, 3.0), (10.0, 8.0)), ((18.0, 12.0), (25.0, 5.0)),
                                ((3.0, 12.0), (24.0, 11.0)))):
        s, g = (_free_cell_near(depot, t, 0.5) for t in (s, g))
        out.append((f"depot-{k + 1}", _mission(folder, f"depot-{k}", f'map = "{depot}"\n'
                                               "clearance = 0.15", s, g, 0.15)))
    arena = SHARED / "movingai_arena" / "arena.map"
    grid = load_map(arena)
    scen = load_movingai_scen(arena.with_name("arena.map.scen"))
    for k in (24, 72, 120):
        s = movingai_cell_center(grid, *scen[k].start)
        g = movingai_cell_center(grid, *scen[k].goal)
        out.append((f"arena-scen{k}", _mission(folder, f"arena-{k}", f'map = "{arena}"\n'
                                               "clearance = 0.1", s, g, 0.2)))
    return out


def _case(name: str, mission_file: Path, timed: bool) -> dict:
    from navtool.core.certification import certify
    from navtool.io.catalog_file import Catalog
    from navtool.io.mission import load_mission
    from navtool.io.plan_file import place_legs
    from navtool.planning import plan_for_requirement, plan_mission

    catalog = Catalog.open()
    mission = load_mission(mission_file)

    def plain_run() -> None:
        plain = plan_mission(mission, catalog)
        _, rate, legs = place_legs(plain.plan)
        certify(legs, plain.plan["start"], control_rate=rate, paths=PATHS, seed=1,
                confidence=CONFIDENCE, require=REQUIRED, composable=False, workers=2,
                window=2)

    if timed:  # warm-up: compiled kernels and cached law tables ready for both timings
        plain_run()
    t0 = time.perf_counter()
    res = plan_for_requirement(mission, catalog, REQUIRED, CONFIDENCE, paths=PATHS, seed=1,
                               workers=2)
    t_require = time.perf_counter() - t0
    row = {"name": name, "decision": res.decision, "rounds": len(res.rounds),
           "legs": len(res.plan["legs"]), "lower_bound": res.certificate.mission.lower,
           "estimate": res.certificate.mission.estimate,
           "paths": res.certificate.paths, "infeasible": res.infeasible,
           "require_seconds": t_require}
    pred = [p.estimate for p in res.predicted]
    cert = [leg.from_arrivals.estimate for leg in res.certificate.legs]
    errs = [abs(a - b) for a, b in zip(pred, cert, strict=True)
            if b == b and a == a]  # skip NaN (legs no path reached)
    row["predictor_max_error"] = max(errs) if errs else None
    row["predictor_mean_error"] = float(np.mean(errs)) if errs else None
    if timed:  # one plain plan and one certify at the same budget, same machine
        t1 = time.perf_counter()
        plain_run()
        row["plan_plus_certify_seconds"] = time.perf_counter() - t1
        row["ratio"] = t_require / row["plan_plus_certify_seconds"]
    return row


def run() -> dict:
    rows = []
    for name in SHIPPED:
        rows.append(_case(name, ROOT / "missions" / f"{name}.toml", timed=True))
        print(rows[-1], flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        for name, path in _map_cases(Path(tmp)):
            rows.append(_case(name, path, timed=False))
            print(rows[-1], flush=True)
    return {"required": REQUIRED, "confidence": CONFIDENCE, "paths": PATHS, "cases": rows}


def summary(result: dict) -> list[tuple[str, object]]:
    out = []
    for r in result["cases"]:
        ratio = f", ×{r['ratio']:.2f} of plan + certify" if "ratio" in r else ""
        what = (f"PASS ≥ {r['lower_bound']:.4f}" if r["decision"] == "PASS"
                else f"{r['decision']}: {str(r['infeasible'])[:70]}")
        err = r.get("predictor_max_error")
        out.append((f"plan --require 0.99 {r['name']}",
                    f"{what} ({r['rounds']} rounds, {r['legs']} legs, "
                    f"{r['require_seconds']:.0f} s{ratio}; predictor max error "
                    f"{'n/a' if err is None or math.isnan(err) else f'{err:.3f}'})"))
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=1))
