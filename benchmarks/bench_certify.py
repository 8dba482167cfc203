"""Paths and seconds for `certify` to decide a requirement on the shipped 2-D mission.

Both rules on the same plan and seed, side by side: the current one (verdict from the
end-to-end confidence sequence, composable bound beside it) and the previous one
(benchmarks/legacy_rule.py: product of screened worst-start bounds).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REQUIREMENTS = (0.99, 0.9)
BUDGET = 40960  # end-to-end paths (the rule stops at the first block that decides)
LEGACY_PATHS = 1024  # the previous benchmark's setting


def _current(legs, start, rate, require, composable):
    from navtool.core.certification import certify

    t0 = time.perf_counter()
    cert = certify(legs, start, control_rate=rate, paths=BUDGET, seed=1, confidence=0.95,
                   require=require, composable=composable)
    seconds = time.perf_counter() - t0
    cand = sum(c.trials for leg in cert.state.candidates for c in leg)
    return {
        "required": require, "composable": composable, "decision": cert.decision,
        "end_to_end_paths": cert.paths, "candidate_paths": cand, "seconds": seconds,
        "lower_bound": cert.mission.lower, "upper_bound": cert.mission.upper,
        "estimate": cert.mission.estimate,
        "composable_lower_bound": cert.composable_lower_bound,
    }


def _legacy(legs, start, rate, require):
    from legacy_rule import legacy_certify

    t0 = time.perf_counter()
    out = legacy_certify(legs, start, control_rate=rate, paths=LEGACY_PATHS, seed=1,
                         confidence=0.95, require=require)
    out.update({"required": require, "seconds": time.perf_counter() - t0})
    return out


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
    out = {"mission": "missions/two_disks.toml", "legs": len(legs), "budget": BUDGET,
           "current": [], "current_verdict_only": [], "previous": []}
    for require in REQUIREMENTS:
        out["current"].append(_current(legs, plan["start"], rate, require, True))
        out["current_verdict_only"].append(_current(legs, plan["start"], rate, require,
                                                    False))
        out["previous"].append(_legacy(legs, plan["start"], rate, require))
    return out


def summary(result: dict) -> list[tuple[str, object]]:
    if "current" not in result:  # a result file of the previous benchmark layout
        return []
    rows = [("two_disks legs", result["legs"])]
    for cur, only, old in zip(result["current"], result["current_verdict_only"],
                              result["previous"], strict=True):
        p = cur["required"]
        rows.append((f"require {p}: verdict / paths (e2e + candidates) / s",
                     f"{cur['decision']} / {cur['end_to_end_paths']} + "
                     f"{cur['candidate_paths']} / {cur['seconds']:.1f}"))
        rows.append((f"require {p}: verdict only (--no-composable) / paths / s",
                     f"{only['decision']} / {only['end_to_end_paths']} / "
                     f"{only['seconds']:.1f}"))
        rows.append((f"require {p}: success [L, U] (e2e, anytime 95%)",
                     f"{cur['estimate']:.4f} [{cur['lower_bound']:.4f}, "
                     f"{cur['upper_bound']:.4f}]"))
        rows.append((f"require {p}: previous rule verdict / paths / s",
                     f"{old['decision']} / {old['paths_used']} / {old['seconds']:.1f}"))
    return rows


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=1))
