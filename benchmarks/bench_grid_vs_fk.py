"""Grid vs Feynman–Kac at equal accuracy, in one run (tables issue benchmarks).

* The paper's 1-D problem (σ² = 10, D = (0, 4), G = [0.9, 1.1]): seconds to the optimal
  law on the grid, beside the paper's 17.32 s and the path-integral method's ~5000 s
  (reported there, on their machine), and beside this project's Feynman–Kac reaching
  ±0.01 at one point.
* 2-D superellipse (p = 4, semi-axes (1, 0.5)): the grid table at 129 cells (its error
  estimate ≪ 0.01) against Feynman–Kac sampling g to a half-width ≤ 0.01 at 20 points
  (every value of the table costs the grid nothing more; Monte Carlo pays per point).
"""

from __future__ import annotations

import time

import numpy as np


def _fk_until(leg, point, halfwidth, dt, seed):
    from navtool.core.feynman_kac import estimate_success

    rng = np.random.default_rng(seed)
    n = 1024
    t0 = time.perf_counter()
    while True:
        est = estimate_success(leg, point[None], n, dt, rng)[0]
        if (est.upper - est.lower) / 2 <= halfwidth:
            return time.perf_counter() - t0, n, est
        n *= 2


def run() -> dict:
    from navtool.core.pde_integrator import solve_integrator
    from navtool.core.tables import CanonicalLeg
    from navtool.paper import particle_half_space

    one_d = particle_half_space(n_paths=512, starts=(3.0,))
    leg = CanonicalLeg("single-integrator", 2, (1.0, 0.5), 4.0, (0.55, 0.0), 0.06)
    t0 = time.perf_counter()
    table = solve_integrator(leg, 128, error_estimate=True)
    grid_s = time.perf_counter() - t0
    rng = np.random.default_rng(7)
    pts = []
    while len(pts) < 20:
        p = rng.uniform([-0.9, -0.4], [0.4, 0.4])
        if leg.domain().contains(p[None])[0] and np.hypot(p[0] - 0.55, p[1]) > 0.1:
            pts.append(p)
    fk_total, fk_paths, worst_gap = 0.0, 0, 0.0
    for k, p in enumerate(pts):
        s, n, est = _fk_until(leg, p, 0.01, 1e-4, k)
        fk_total += s
        fk_paths += n
        worst_gap = max(worst_gap, abs(est.estimate - table.evaluate(p[None])[0][0]))
    return {
        "one_d": {"grid_seconds": one_d["solve"]["seconds"],
                  "grid_max_abs_error": one_d["solve"]["g_max_abs_error"],
                  "fk_seconds": one_d["feynman_kac"].get("seconds"),
                  "fk_paths": one_d["feynman_kac"]["paths"],
                  "ratio_fk_over_grid": one_d["speedup"],
                  "paper_seconds": one_d["paper"]["ours_seconds"],
                  "path_integral_seconds": one_d["paper"]["path_integral_seconds"],
                  "note": one_d["paper"]["note"]},
        "superellipse_2d": {
            "grid_seconds": grid_s, "grid_cells": 128,
            "grid_error_estimate": table.meta["error_estimate"],
            "fk_seconds_20_points": fk_total, "fk_paths": fk_paths,
            "ratio_fk_over_grid": fk_total / grid_s,
            "max_abs_grid_minus_fk": worst_gap,
        },
    }


def summary(result: dict) -> list[tuple[str, object]]:
    r = result["superellipse_2d"]
    o = result["one_d"]
    return [
        ("paper 1-D: grid solve [s] (paper 17.32, path integral ~5000)", o["grid_seconds"]),
        ("paper 1-D: Feynman–Kac ±0.01 / grid", o["ratio_fk_over_grid"]),
        ("2-D superellipse grid solve [s]", r["grid_seconds"]),
        ("Feynman–Kac ±0.01 at 20 points [s]", r["fk_seconds_20_points"]),
        ("ratio FK / grid", r["ratio_fk_over_grid"]),
    ]


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=1, default=str))
