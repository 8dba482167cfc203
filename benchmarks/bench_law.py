"""Per-leg loss of the hold-aware law against the paper's law, on the shipped missions.

For each case one leg is simulated from a fixed start with the same seed under several
laws: the paper's law (δ = 0, no cap), the default hold-aware law (δ = 2σ√T + 2σ²/B_eff,
input capped at 2σ/√T), and margins around it. The figure of merit is the leg's loss
1 − success, with its Clopper–Pearson interval; cost and time are reported beside it.
"""

from __future__ import annotations

import math
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

CASES = [
    # (mission, leg index (0-based; None: the leg of the narrowest domain), paths,
    #  margins as multiples of σ√T (None: default))
    ("missions/particle_1d.toml", 0, 20000, (0.5, 1.0, 2.0, None)),
    ("missions/two_disks.toml", None, 4096, (1.0, None)),
    ("missions/two_disks_noisy.toml", None, 8192, (1.0, 2.0, None)),
]


def _plan(mission_file: Path, paper_law: bool):
    from navtool.io.catalog_file import Catalog
    from navtool.io.mission import LawChoice, load_mission
    from navtool.io.plan_file import load_placed_legs, write_plan
    from navtool.planning import plan_mission

    mission = load_mission(mission_file)
    if paper_law:
        mission = replace(mission, law=LawChoice(0.0, math.inf))
    result = plan_mission(mission, Catalog.open())
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "plan.json"
        write_plan(result.plan, path)
        plan, model, rate, legs = load_placed_legs(path)
    return mission, plan, model, rate, legs


def _with_margin(legs, i, model, margin, cap):
    from navtool.core.control import margin_leg, max_margin
    from navtool.core.tables import PlacedTable
    from navtool.io.table_cache import solved_table

    p = legs[i]
    margin = min(margin, max_margin(p.table.leg, p.transform.scale))
    law_leg, lam = margin_leg(p.table.leg, p.transform.scale, margin)
    from navtool.core.control import law_cells

    cells = law_cells(law_leg, p.transform.scale / lam, model.sigma,
                      min(model.input_bound, cap))
    table, _ = solved_table(law_leg, cells)
    out = [replace(q, input_cap=cap) for q in legs]
    out[i] = PlacedTable(p.table, p.transform, model, table, lam, cap)
    return out, margin


def _run(legs, i, start, rate, n):
    from navtool.core.simulate import simulate
    from navtool.core.stats import clopper_pearson

    t0 = time.perf_counter()
    res = simulate(legs, np.repeat(np.atleast_2d(start), n, axis=0), control_rate=rate,
                   seed=1, first_leg=i, last_leg=i)
    o = res.outcome[:, i]
    k = int(np.count_nonzero(o == 1))
    lo, up = clopper_pearson(k, n, 0.95)
    ok = o == 1
    return {"paths": n, "successes": k, "loss": 1 - k / n, "loss_interval": [1 - up, 1 - lo],
            "exits": int(np.count_nonzero(o == 2)), "timeouts": int(np.count_nonzero(o == 3)),
            "mean_cost": float(res.cost[:, i].mean()),
            "median_time": float(np.median(res.time[ok, i])) if ok.any() else None,
            "seconds": time.perf_counter() - t0}


def run() -> dict:
    from navtool.core.control import hold_bound

    out = {"cases": []}
    for mission_file, i, n, multiples in CASES:
        mission, plan, model, rate, paper_legs = _plan(ROOT / mission_file, True)
        _, plan_d, _, _, default_legs = _plan(ROOT / mission_file, False)
        if i is None:  # the hardest leg: the narrowest domain of the paper-law plan
            i = min(range(len(plan["legs"])),
                    key=lambda k: min(plan["legs"][k]["domain"]["semi_axes"]))
        s = model.sigma * math.sqrt(1.0 / rate)
        cap = hold_bound(model, rate)
        start = (np.asarray(plan["start"]) if i == 0
                 else paper_legs[i - 1].goal()[0]
                 + paper_legs[i - 1].goal()[1] * np.eye(model.spatial_dim)[0])
        case = {"mission": mission_file, "leg": i + 1, "sigma_sqrt_T": s,
                "sigma2_over_B": model.sigma**2 / model.input_bound, "input_cap": cap,
                "laws": []}
        r = _run(paper_legs, i, start, rate, n)
        case["laws"].append({"law": "paper (δ = 0, no cap)", "margin": 0.0, **r})
        for k in multiples:
            if k is None:
                legs = default_legs
                margin = plan_d["legs"][i]["law"]["margin"]
                name = "default (2σ√T + 2σ²/B_eff, capped)"
                if plan_d["legs"][i]["table"]["id"] != plan["legs"][i]["table"]["id"]:
                    name += " — on its own plan's leg"
                start_k = (np.asarray(plan_d["start"]) if i == 0
                           else default_legs[i - 1].goal()[0]
                           + default_legs[i - 1].goal()[1] * np.eye(model.spatial_dim)[0])
            else:
                legs, margin = _with_margin(paper_legs, i, model, k * s, cap)
                name = f"δ = {k:g} σ√T, capped"
                start_k = start
            r = _run(legs, i, start_k, rate, n)
            case["laws"].append({"law": name, "margin": margin, **r})
        out["cases"].append(case)
    return out


def summary(result: dict) -> list[tuple[str, object]]:
    rows = []
    for case in result["cases"]:
        name = Path(case["mission"]).stem
        for law in case["laws"]:
            lo, up = law["loss_interval"]
            rows.append((f"{name} leg {case['leg']}: {law['law']} (δ = {law['margin']:.3g})",
                         f"loss {law['loss']:.4f} [{lo:.4f}, {up:.4f}], cost "
                         f"{law['mean_cost']:.3g}"))
    return rows


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=1))
