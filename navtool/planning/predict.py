r"""A fast predictor of each leg's closed-loop success: a small seeded Monte Carlo per leg.

``plan --require`` asks, before it certifies anything, which legs are likely to lose
paths, so that their margins are raised before the first (expensive) round. The
predictor simulates every leg on its own — the real law, hold, bound and exit test,
the compiled simulator — from one start on the previous goal set (the point of ∂G_{i−1}
on the route: the route passes there, and for the car with the route's heading), with
a few hundred paths on a seed stream of its own. Its answer is a proportion with its
Clopper–Pearson interval; its error against certify's per-leg success (from the states
the previous leg hands over) is measured on the shipped missions (make bench:
benchmarks/results/plan_require.json) and stated in tests/test_plan_require.py.

Why not the closed-loop grid PDE: it is a continuous-time answer, blind to the hold
that causes most losses, and on grids affordable at plan time it cannot resolve the
law's margin (a 12 mm margin is below one cell of a 96-cell grid on a 2 m leg); there it
predicted 0.19 … 0.99 for legs that lose nothing (two_disks, docs/law.md).
"""

from __future__ import annotations

import numpy as np

from navtool.core.simulate import simulate
from navtool.core.stats import ProportionEstimate

__all__ = ["PREDICT_PATHS", "predict_legs"]

#: Paths per leg of the predictor.
PREDICT_PATHS = 256
#: Spawn key of the predictor's streams under the root seed (certify uses 0 and 2).
_STREAM = 7


def predict_legs(legs, start_state, route_points, control_rate: float, *,
                 paths: int = PREDICT_PATHS, seed: int = 1,
                 route_headings=None) -> list[ProportionEstimate]:
    """Each leg's predicted success, simulated on its own (module notes).

    Parameters
    ----------
    legs
        Placed legs of the plan.
    start_state
        The mission start (leg 1 starts there).
    route_points, route_headings
        The route's points (and the car's headings): leg i ≥ 2 starts at the route
        point nearest ∂G_{i−1} on the far side from the domain's goal, projected onto
        the sphere ∂G_{i−1}.
    control_rate, paths, seed
        The controller's rate, paths per leg and the root seed.
    """
    out = []
    x0 = np.asarray(start_state, dtype=float)
    pts = np.asarray(route_points, dtype=float)
    for i, placed in enumerate(legs):
        if i == 0:
            start = x0
        else:
            centre, radius = legs[i - 1].goal()
            d = np.linalg.norm(pts - centre, axis=1)
            k = int(np.argmin(np.abs(d - radius)))
            v = pts[k] - centre
            nv = float(np.linalg.norm(v))
            pos = centre + radius * (v / nv if nv > 0 else np.eye(len(centre))[0])
            start = pos
            if placed.table.leg.model == "dubins":
                head = 0.0 if route_headings is None else float(np.asarray(route_headings)[k])
                start = np.append(pos, head)
        res = simulate(legs, np.repeat(np.atleast_2d(start), paths, axis=0),
                       control_rate=control_rate,
                       seed=np.random.SeedSequence(seed, spawn_key=(_STREAM, i)),
                       first_leg=i, last_leg=i)
        ok = int(np.count_nonzero(res.outcome[:, i] == 1))
        out.append(ProportionEstimate.from_counts(
            ok, paths, 0.95, int(np.count_nonzero(res.outcome[:, i] == 3))))
    return out
