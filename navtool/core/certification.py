"""What ``navtool certify`` reports: closed-loop success per leg and for the mission.

For a plan (legs with placed tables) and the mission start, :func:`certify` computes

* per leg, the closed-loop success probability with the saturated law (paper §IV;
  docs/design.md §2), two ways by Monte Carlo:

  (a) from the arrival states of the previous leg in the end-to-end run (what the
      mission actually sees), with a two-sided Clopper–Pearson interval;
  (b) from the worst start on ∂G_{i−1} (leg 1: the mission start): M candidate starts
      on the sphere/circle ∂G_{i−1} (car: × headings) are screened with a few paths
      each, the ``worst_few`` lowest are sampled afresh, and the leg's bound is the
      smallest of their one-sided lower bounds, each at level α_leg/(k·K) (Bonferroni
      over the k sampled candidates and the K looks), so all k intervals hold
      simultaneously and the minimum is a lower bound of min_j p_j. The search is over
      the M candidates: the continuum ∂G_{i−1} is represented by them;

  plus the expected control cost, time to goal, largest input and share of time on the
  input bound, and, independently, the grid's closed-loop h (the linear PDE with the
  saturated drift) through an injected solver;
* for the mission, the simulated end-to-end success with its interval and the rigorous
  bound Π_i L_i (strong Markov property), which holds at confidence ≥ 1 − α with
  α_leg = α/N (Bonferroni over legs); see :mod:`navtool.core.stats`;
* with ``require = P``: PASS if Π L_i ≥ P, FAIL if Π U_i < P (U_i the smallest of the
  candidates' one-sided upper bounds at the same levels), else sample more, by the
  group-sequential rule of :class:`navtool.core.stats.SequentialTest`; each error
  probability is ≤ α. The looks double up to ``paths`` per candidate.

Random streams: ``SeedSequence(seed)`` with fixed spawn keys — (0,) end-to-end,
(1, i) screening of leg i, (2, i, j) candidate j of leg i — so every number is
reproducible from the seed and does not depend on the thread count.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from navtool.core.models import DubinsCar, car_kappa
from navtool.core.simulate import BLOCK, SimulationResult, default_dt, simulate
from navtool.core.stats import (
    ProportionEstimate,
    SequentialTest,
    clopper_pearson_lower,
    clopper_pearson_upper,
    geometric_looks,
    mean_interval,
    mission_lower_bound,
    per_leg_confidence,
)
from navtool.core.tables import PlacedTable, Table

__all__ = ["Certificate", "LegReport", "certify", "boundary_candidates"]

ClosedLoopGrid = Callable[[PlacedTable], "Table | None"]


def _fibonacci_sphere(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    phi = np.pi * (1.0 + 5**0.5) * i
    r = np.sqrt(1.0 - z * z)
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def boundary_candidates(previous: PlacedTable, n_positions: int | None = None,
                        n_headings: int = 8) -> np.ndarray:
    """Candidate worst starts on ∂G_{i−1}, the goal sphere of the previous leg (world).

    1-D: the two end points; 2-D: ``n_positions`` (default 16) equally spaced angles;
    3-D: a Fibonacci sphere of ``n_positions`` (default 26) points; car: 8 positions ×
    ``n_headings`` headings.
    """
    centre, radius = previous.goal()
    d = centre.shape[0]
    if d == 1:
        return np.array([[centre[0] - radius], [centre[0] + radius]])
    if d == 3:
        dirs = _fibonacci_sphere(n_positions or 26)
        return centre + radius * dirs
    n = n_positions or (8 if isinstance(previous.model, DubinsCar) else 16)
    ang = 2.0 * np.pi * np.arange(n) / n
    pos = centre + radius * np.column_stack([np.cos(ang), np.sin(ang)])
    if not isinstance(previous.model, DubinsCar):
        return pos
    heads = 2.0 * np.pi * np.arange(n_headings) / n_headings
    return np.array([[p[0], p[1], h] for p in pos for h in heads])


@dataclass(frozen=True)
class LegReport:
    """Everything certify reports about one leg (see the module notes)."""

    index: int
    table_id: str
    from_arrivals: ProportionEstimate
    worst_start: ProportionEstimate
    worst_start_lower: float
    worst_start_upper: float
    worst_start_state: list[float]
    bound_confidence: float
    candidates: dict
    cost: dict
    time_to_goal: dict
    max_input: float
    saturated_share: float
    grid: dict | None = None
    kappa: dict | None = None

    def to_json(self) -> dict:
        """JSON-ready form."""
        return {
            "index": self.index,
            "table": self.table_id,
            "success_from_arrivals": self.from_arrivals.to_json(),
            "success_worst_start": self.worst_start.to_json(),
            "worst_start_lower_bound": self.worst_start_lower,
            "worst_start_upper_bound": self.worst_start_upper,
            "worst_start_state": self.worst_start_state,
            "bound_confidence": self.bound_confidence,
            "candidates": self.candidates,
            "control_cost": self.cost,
            "time_to_goal": self.time_to_goal,
            "max_input": self.max_input,
            "saturated_share": self.saturated_share,
            "grid_closed_loop": self.grid,
            "kappa": self.kappa,
        }


@dataclass(frozen=True)
class Certificate:
    """The result of :func:`certify`."""

    legs: list[LegReport]
    mission: ProportionEstimate
    mission_lower_bound: float
    bound_confidence: float
    decision: str | None
    required: float | None
    paths_used: int
    settings: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        """JSON-ready form."""
        return {
            "mission": {
                "success_end_to_end": self.mission.to_json(),
                "lower_bound": self.mission_lower_bound,
                "lower_bound_confidence": self.bound_confidence,
                "lower_bound_method": "product of legs' worst-start one-sided "
                                      "Clopper-Pearson bounds (strong Markov property), "
                                      "Bonferroni over legs, candidates and looks",
                "required": self.required,
                "decision": self.decision,
                "paths_used": self.paths_used,
            },
            "legs": [leg.to_json() for leg in self.legs],
            "settings": self.settings,
        }


def _leg_stats(res: SimulationResult, i: int, confidence: float) -> tuple[dict, dict,
                                                                           float, float]:
    started = res.outcome[:, i] != 0
    ok = res.outcome[:, i] == 1
    m, lo, up = mean_interval(res.cost[started, i], confidence)
    cost = {"mean": m, "lower": lo, "upper": up, "interval": "student-t (CLT)",
            "paths": int(np.count_nonzero(started))}
    t = res.time[ok, i]
    if t.size:
        q = np.quantile(t, [0.5, 0.9, 0.99])
        times = {"mean": float(t.mean()), "q50": float(q[0]), "q90": float(q[1]),
                 "q99": float(q[2]), "paths": int(t.size)}
    else:
        times = {"mean": None, "q50": None, "q90": None, "q99": None, "paths": 0}
    umax = float(res.max_input[started, i].max()) if np.any(started) else 0.0
    total = float(res.time[started, i].sum())
    share = float(res.saturated_time[started, i].sum() / total) if total > 0 else 0.0
    return cost, times, umax, share


def certify(legs: Sequence[PlacedTable], start_state, *, control_rate: float, paths: int,
            seed: int, confidence: float = 0.95, require: float | None = None,
            workers: int | None = None, closed_loop_grid: ClosedLoopGrid | None = None,
            progress: Callable[[int, int], None] | None = None, dt: float | None = None,
            time_cap: float | Sequence[float] | None = None, worst_few: int = 3,
            screen_paths: int | None = None, looks: int = 5,
            n_positions: int | None = None, n_headings: int = 8) -> Certificate:
    """Certify a plan by closed-loop Monte Carlo (and the grid, if a solver is given).

    Parameters
    ----------
    legs
        The plan's placed tables, in order.
    start_state
        World start state (the centre of G_0).
    control_rate
        Controller rate (zero-order hold).
    paths
        End-to-end paths, and the maximum paths per worst-start candidate.
    seed
        Root seed; every stream is a fixed child of ``SeedSequence(seed)``.
    confidence
        C = 1 − α: two-sided intervals at C; the mission bound at ≥ C.
    require
        P_req: decide PASS/FAIL on the mission bound with the sequential rule.
    workers
        Threads (results do not depend on it).
    closed_loop_grid
        ``placed -> Table | None``: the grid's closed-loop success h for a leg.
    progress
        ``callable(done, total)`` in paths.
    dt, time_cap
        Passed to :func:`navtool.core.simulate.simulate` (defaults there).
    worst_few
        Candidates sampled afresh after the screening (k).
    screen_paths
        Screening paths per candidate (default max(64, paths/16): with 16 candidates
        the screening costs about one ``paths``).
    looks
        K, looks of the sequential rule (only with ``require``).
    n_positions, n_headings
        Candidate counts on ∂G_{i−1} (see :func:`boundary_candidates`).

    Returns
    -------
    Certificate
    """
    if paths < 1:
        raise ValueError("paths must be >= 1")
    n_legs = len(legs)
    alpha = 1.0 - confidence
    leg_conf = per_leg_confidence(confidence, n_legs)
    if dt is None:
        dt = default_dt(legs, control_rate)
    x0 = np.asarray(start_state, dtype=float).ravel()
    root = np.random.SeedSequence(seed)

    def child(*key: int) -> np.random.SeedSequence:
        return np.random.SeedSequence(root.entropy, spawn_key=(*root.spawn_key, *key))

    n_screen = int(screen_paths or max(64, paths // 16))
    schedule = geometric_looks(paths, looks, BLOCK) if require is not None else (paths,)
    n_looks = len(schedule)
    # candidates per leg
    cands: list[np.ndarray] = [x0[None, :]]
    for i in range(1, n_legs):
        cands.append(boundary_candidates(legs[i - 1], n_positions, n_headings))
    total = sum(len(c) * n_screen for c in cands[1:] if len(c) > worst_few)
    total += sum(min(len(c), worst_few) for c in cands) * schedule[-1] + schedule[-1]
    done = 0

    def tick(n: int) -> None:
        nonlocal done
        done += n
        if progress is not None:
            progress(done, total)

    common = dict(control_rate=control_rate, dt=dt, time_cap=time_cap, workers=workers)
    # screening: keep the k lowest estimates
    selected: list[np.ndarray] = []
    screen_info: list[dict] = []
    for i, c in enumerate(cands):
        if len(c) <= worst_few:
            selected.append(np.arange(len(c)))
            screen_info.append({"count": len(c), "screen_paths": 0})
            continue
        starts = np.repeat(c, n_screen, axis=0)
        res = simulate(legs, starts, seed=child(1, i), first_leg=i, last_leg=i, **common)
        tick(starts.shape[0])
        ok = (res.outcome[:, i] == 1).reshape(len(c), n_screen).mean(axis=1)
        order = np.argsort(ok, kind="stable")[:worst_few]
        selected.append(np.sort(order))
        screen_info.append({"count": len(c), "screen_paths": n_screen,
                            "screen_estimates": [float(v) for v in ok]})
    # final stage, sequential looks
    level = 1.0 - alpha / n_legs / (max(len(s) for s in selected) * n_looks)
    k_ok = [np.zeros(len(s), dtype=np.int64) for s in selected]
    n_done = 0
    decision: str | None = None
    test = SequentialTest(require, confidence, schedule) if require is not None else None
    lows = np.zeros(n_legs)
    ups = np.zeros(n_legs)
    worst_j = np.zeros(n_legs, dtype=np.int64)
    look_used = n_looks - 1
    for look, n_k in enumerate(schedule):
        add = n_k - n_done
        for i in range(n_legs):
            for jj, j in enumerate(selected[i]):
                starts = np.repeat(cands[i][j][None, :], add, axis=0)
                res = simulate(legs, starts, seed=child(2, i, int(j)), first_leg=i,
                               last_leg=i, first_path=n_done, **common)
                tick(add)
                k_ok[i][jj] += int(np.count_nonzero(res.outcome[:, i] == 1))
        n_done = n_k
        for i in range(n_legs):
            lo_j = clopper_pearson_lower(k_ok[i], n_done, level)
            up_j = clopper_pearson_upper(k_ok[i], n_done, level)
            worst_j[i] = int(np.argmin(lo_j))
            lows[i] = float(np.min(lo_j))
            ups[i] = float(np.min(up_j))
        if test is not None:
            decision = test.decide_bounds(float(np.prod(lows)), float(np.prod(ups)), look)
            if decision != "CONTINUE":
                look_used = look
                break
    n_final = schedule[look_used]
    # end-to-end run
    e2e = simulate(legs, np.repeat(x0[None, :], n_final, axis=0), seed=child(0), **common)
    tick(n_final)
    reports = []
    for i, placed in enumerate(legs):
        counts = e2e.leg_counts(i)
        from_arr = ProportionEstimate.from_counts(counts["success"], counts["started"],
                                                  confidence, counts["timeout"])
        jw = int(selected[i][worst_j[i]])
        worst = ProportionEstimate.from_counts(int(k_ok[i][worst_j[i]]), n_final, confidence)
        cost, times, umax, share = _leg_stats(e2e, i, confidence)
        grid = None
        if closed_loop_grid is not None:
            h_table = closed_loop_grid(placed)
            if h_table is not None:
                hp = PlacedTable(h_table, placed.transform, placed.model)
                h_c = hp.success(cands[i])
                if i == 0:
                    arr = x0[None, :]
                else:
                    a = e2e.arrival[:, i - 1]
                    arr = a[np.all(np.isfinite(a), axis=1)]
                grid = {
                    "success_worst_candidate": float(np.min(h_c)),
                    "success_at_candidates": [float(v) for v in h_c],
                    "success_mean_over_arrivals": float(np.mean(hp.success(arr)))
                    if len(arr) else None,
                    "table": {k: v for k, v in h_table.meta.items()
                              if isinstance(v, (int, float, str, bool))},
                }
        kappa = None
        if isinstance(placed.model, DubinsCar):
            kappa = {"leg": car_kappa(placed.model.speed, placed.model.sigma,
                                      placed.transform.scale),
                     "table": placed.table.leg.kappa}
        info = dict(screen_info[i])
        info.update({"selected": [int(j) for j in selected[i]],
                     "final_paths": n_final, "final_successes": [int(v) for v in k_ok[i]],
                     "bonferroni": {"legs": n_legs, "candidates": len(selected[i]),
                                    "looks": n_looks, "level_each": level}})
        reports.append(LegReport(
            index=i, table_id=placed.table.id, from_arrivals=from_arr, worst_start=worst,
            worst_start_lower=float(lows[i]), worst_start_upper=float(ups[i]),
            worst_start_state=[float(v) for v in cands[i][jw]],
            bound_confidence=leg_conf, candidates=info, cost=cost, time_to_goal=times,
            max_input=umax, saturated_share=share, grid=grid, kappa=kappa))
    if progress is not None and done < total:
        progress(done, done)  # stopped early: the work is complete
    bound, bound_conf = mission_lower_bound(lows, leg_conf)
    mission = ProportionEstimate.from_counts(int(np.count_nonzero(e2e.success())), n_final,
                                             confidence,
                                             int(np.count_nonzero(e2e.outcome == 3)))
    settings = {"seed": int(seed), "paths": int(paths), "dt": float(e2e.dt),
                "control_rate": float(control_rate), "confidence": float(confidence),
                "time_cap": [float(v) for v in e2e.time_cap], "looks": list(schedule),
                "worst_few": int(worst_few), "block": BLOCK,
                "generator": "xoshiro256** + ziggurat, one stream per block of paths"}
    return Certificate(legs=reports, mission=mission, mission_lower_bound=bound,
                       bound_confidence=float(bound_conf), decision=decision,
                       required=require, paths_used=int(done), settings=settings)
