r"""The paper's §V experiments, as functions returning plain dicts (``make paper``).

Application layer (no terminal output, no click): ``scripts/reproduce_paper.py`` runs
these, writes ``docs/paper-results.md`` and draws the figures; ``tests/test_paper.py``
runs their reduced versions against exact oracles. Every random quantity is drawn
from a stream of ``numpy.random.SeedSequence(seed)`` and the seed is part of the
result.

Experiments (paper §V):

* :func:`particle_half_space` — §V.A, dX = u dt + σ dW, σ² = 10, D = (0, 4),
  G = [0.9, 1.1]. The exact success function is linear on each side of G,
  g = x/0.9 (x < 0.9), (4 − x)/2.9 (x > 1.1), the optimal law u* = σ² g'/g (eq. 5)
  and the expected cost of the unbounded law from x₀ is V(x₀) = −log g(x₀) (eq. 2
  with Φ of eq. 8).
* :func:`optimality_gap` — §V.B, the 2-D single integrator of eq. (14) between two
  disks: the waypoint law against the globally optimal law on one obstacle-free disk.
* :func:`stochastic_car` — §V.C, the car of eq. (15) in the corridor of Fig. 4 under
  several turn-rate bounds.
* :func:`higher_dimensions` — the cost of one 3-D table solve (the "up to six states"
  claim of §I/§VI).

Costs are the paper's functional ∫ ½ uᵀ(ΣΣᵀ)⁻¹u dt (eq. 2; for the integrator with
Σ = σI, ∫ |u|²/(2σ²) dt, a dimensionless number although the paper prints m²/s).
Means carry Student-t intervals (:func:`navtool.core.stats.mean_interval`), proportions
exact Clopper–Pearson ones.
"""

from __future__ import annotations

import math
import time
import tracemalloc
from pathlib import Path

import numpy as np

from navtool.core.feynman_kac import estimate_success
from navtool.core.models import SingleIntegrator
from navtool.core.pde_integrator import solve_integrator
from navtool.core.simulate import BLOCK, default_dt, simulate
from navtool.core.stats import ProportionEstimate, mean_interval
from navtool.core.tables import CanonicalLeg, PlacedTable, Table
from navtool.core.transforms import Similarity

__all__ = [
    "PARTICLE_SIGMA2",
    "PARTICLE_DOMAIN",
    "PARTICLE_GOAL",
    "particle_leg",
    "particle_transform",
    "particle_exact_g",
    "particle_exact_input",
    "particle_half_space",
    "plan_and_place",
    "disk_problem",
    "optimality_gap",
    "stochastic_car",
    "higher_dimensions",
    "mean_json",
]

#: §V.A: σ² = 10, D = (0, 4), G = [0.9, 1.1].
PARTICLE_SIGMA2 = 10.0
PARTICLE_DOMAIN = (0.0, 4.0)
PARTICLE_GOAL = (0.9, 1.1)


def mean_json(samples: np.ndarray, confidence: float = 0.95) -> dict:
    """Mean of finite samples with its Student-t interval, as a JSON-ready dict."""
    m, lo, hi = mean_interval(np.asarray(samples, dtype=float), confidence)
    return {"mean": m, "lower": lo, "upper": hi, "n": int(np.isfinite(samples).sum()),
            "confidence": confidence, "interval": "student-t"}


def _prop_json(k: int, n: int, confidence: float = 0.95) -> dict:
    return ProportionEstimate.from_counts(int(k), int(n), confidence).to_json()


def _blocks(n: int) -> int:
    """Round a path count up to whole random-stream blocks."""
    return int(math.ceil(n / BLOCK) * BLOCK)


# --------------------------------------------------------------------------- §V.A


def particle_leg() -> CanonicalLeg:
    """The canonical leg of §V.A: the interval (−1, 1), goal ball at 0.5 of radius 0.05.

    Placed by :func:`particle_transform` (x = 2 − 2c) it is D = (0, 4), G = [0.9, 1.1];
    it is the catalog's ``si1-c0p5-e0p05``.
    """
    return CanonicalLeg("single-integrator", 1, (1.0,), 2.0, (0.5,), 0.05)


def particle_transform() -> Similarity:
    """The map x = 2 + 2·(−1)·c: canonical (−1, 1) onto (0, 4), the goal onto 1.0."""
    return Similarity.from_matrix(np.array([2.0]), 2.0, -np.eye(1))


def particle_exact_g(x: np.ndarray) -> np.ndarray:
    r"""Exact success function of §V.A (Δg = 0 in 1-D: linear on each side of G).

    .. math:: g(x) = \begin{cases} x/0.9 & 0 < x < 0.9\\ 1 & x \in G\\
              (4 - x)/2.9 & 1.1 < x < 4 \end{cases}
    """
    x = np.asarray(x, dtype=float)
    lo, hi = PARTICLE_GOAL
    a, b = PARTICLE_DOMAIN
    g = np.where(x < lo, (x - a) / (lo - a), np.where(x > hi, (b - x) / (b - hi), 1.0))
    return np.where((x <= a) | (x >= b), 0.0, g)


def particle_exact_input(x: np.ndarray) -> np.ndarray:
    r"""Exact optimal law u* = σ² g'/g (eq. 5): σ²/x left of G, −σ²/(4 − x) right of it."""
    x = np.asarray(x, dtype=float)
    lo, hi = PARTICLE_GOAL
    a, b = PARTICLE_DOMAIN
    return np.where(x < lo, PARTICLE_SIGMA2 / (x - a),
                    np.where(x > hi, -PARTICLE_SIGMA2 / (b - x), 0.0))


def _timed_solve(leg: CanonicalLeg, cells: int, repeats: int = 3) -> tuple[Table, float]:
    """Best of ``repeats`` wall-clock times of ``solve_integrator`` (after a warm-up)."""
    solve_integrator(leg, 8)
    best, table = math.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        table = solve_integrator(leg, cells)
        best = min(best, time.perf_counter() - t0)
    return table, best


def particle_half_space(*, cells: int = 256, starts=(0.3, 0.6, 2.0, 3.0, 3.7),
                        n_paths: int = 4096, dt: float = 2.5e-5, seed: int = 1,
                        fk_point: float = 3.0, fk_halfwidth: float = 0.01,
                        fk_dt: float = 1e-4, confidence: float = 0.95,
                        catalog_table: Table | None = None) -> dict:
    r"""§V.A: grid solution against the exact g, Monte Carlo cost, time to solve.

    Parameters
    ----------
    cells
        Grid cells of the direct solve on (0, 4) (the catalog resolution is 256).
    starts
        World starts x₀ of the cost runs (the paper's x₀ = 1 lies inside G).
    n_paths
        Paths per start (rounded up to whole blocks).
    dt
        Euler–Maruyama step (world seconds); the law is re-evaluated every step
        (control rate 1/dt), approximating the continuous-time law of eq. (5).
    seed
        Root seed of the cost runs (the Feynman–Kac run uses ``seed + 1``).
    fk_point
        World point of the Feynman–Kac baseline.
    fk_halfwidth
        Half-width of the two-sided Clopper–Pearson interval the baseline must reach:
        it runs n = ⌈z² · ¼ / w²⌉ paths (rounded to blocks), enough for any g.
    fk_dt
        Canonical step of the baseline (σ = 1, the interval (−1, 1)).
    confidence
        Coverage of every interval.
    catalog_table
        The shipped ``si1-c0p5-e0p05`` table; when given, its error against the exact g
        is reported and it drives the cost runs (else the direct solve does).

    Returns
    -------
    dict
        ``solve`` (seconds, cells, solver, max errors of g and u* against the exact
        law), ``starts`` (per start: exact −log g, Monte Carlo mean cost with interval,
        success, mean time), ``feynman_kac`` (estimate, interval, paths, seconds) and
        ``speedup`` (Feynman–Kac seconds / grid seconds).
    """
    from scipy.stats import norm

    leg = particle_leg()
    tr = particle_transform()
    model = SingleIntegrator(1, math.sqrt(PARTICLE_SIGMA2))
    table, seconds = _timed_solve(leg, cells)
    probe = np.linspace(0.02, 3.98, 1981)
    probe = probe[(probe < PARTICLE_GOAL[0] - 0.02) | (probe > PARTICLE_GOAL[1] + 0.02)]
    out: dict = {"sigma2": PARTICLE_SIGMA2, "domain": list(PARTICLE_DOMAIN),
                 "goal": list(PARTICLE_GOAL), "seed": seed, "confidence": confidence}

    def errors(tab: Table) -> dict:
        placed = PlacedTable(tab, tr, model)
        g = placed.success(probe[:, None])
        inner = probe[(probe > 0.1) & (probe < 3.9)]
        u = placed.optimal_input(inner[:, None])[:, 0]
        ue = particle_exact_input(inner)
        return {"g_max_abs_error": float(np.max(np.abs(g - particle_exact_g(probe)))),
                "u_max_rel_error": float(np.max(np.abs(u / ue - 1.0))),
                "u_probe": "x in [0.1, 3.9] outside G"}

    out["solve"] = {"cells": cells, "seconds": seconds, "solver": table.meta["solver"],
                    "unknowns": table.meta["unknowns"], **errors(table)}
    used = table
    if catalog_table is not None:
        out["catalog_table"] = {"id": catalog_table.id,
                                "cells": catalog_table.meta.get("cells"),
                                **errors(catalog_table)}
        used = catalog_table
    placed = PlacedTable(used, tr, model)
    xs = np.asarray(starts, dtype=float)
    n = _blocks(n_paths)
    res = simulate([placed], np.repeat(xs[:, None], n, axis=0), control_rate=1.0 / dt,
                   dt=dt, seed=seed, unbounded=True)
    cost = res.cost[:, 0].reshape(len(xs), n)
    ok = (res.outcome[:, 0] == 1).reshape(len(xs), n)
    tau = res.time[:, 0].reshape(len(xs), n)
    rows = []
    for k, x0 in enumerate(xs):
        rows.append({"x0": float(x0), "g_exact": float(particle_exact_g(x0)),
                     "expected_cost": float(-np.log(particle_exact_g(x0))),
                     "table_cost": float(-np.log(placed.success(np.array([[x0]]))[0])),
                     "u_star": float(particle_exact_input(x0)),
                     "cost": mean_json(cost[k], confidence),
                     "success": _prop_json(ok[k].sum(), n, confidence),
                     "time": mean_json(tau[k], confidence)})
    out["starts"] = rows
    out["simulation"] = {"paths_per_start": n, "dt": res.dt, "control_rate": 1.0 / dt,
                         "unbounded": True, "boundary": "bridge", "seed": seed,
                         "table": used.id if catalog_table is not None else "direct solve"}
    # Feynman–Kac baseline at one point, to ±fk_halfwidth
    z = norm.ppf(0.5 + confidence / 2.0)
    n_fk = _blocks(math.ceil(z * z * 0.25 / fk_halfwidth**2))
    c_point = tr.to_canonical(np.array([[fk_point]]))
    rng = np.random.default_rng(seed + 1)
    estimate_success(leg, c_point, BLOCK, fk_dt, np.random.default_rng(0))  # compile
    t0 = time.perf_counter()
    est = estimate_success(leg, c_point, n_fk, fk_dt, rng, confidence=confidence)[0]
    fk_seconds = time.perf_counter() - t0
    out["feynman_kac"] = {"x0": fk_point, "g_exact": float(particle_exact_g(fk_point)),
                          "estimate": est.to_json(), "paths": n_fk, "dt_canonical": fk_dt,
                          "half_width": float((est.upper - est.lower) / 2.0),
                          "seconds": fk_seconds, "seed": seed + 1}
    out["speedup"] = fk_seconds / seconds
    out["paper"] = {"ours_seconds": 17.32, "path_integral_seconds": 5000.0,
                    "note": "measured on the authors' machine, not here"}
    return out


# --------------------------------------------------------------------------- plans


def plan_and_place(mission_path: str | Path, tables_dir: str | Path | None = None,
                   input_bound: float | None = None):
    """Plan a mission with the shipped catalog and place its tables on its legs.

    Returns
    -------
    (mission, plan_result, legs)
        ``legs`` are :class:`PlacedTable` objects in mission order; with
        ``input_bound`` the vehicle's bound is replaced by it.
    """
    from navtool.io.catalog_file import Catalog
    from navtool.io.mission import load_mission
    from navtool.planning import plan_mission

    mission = load_mission(mission_path)
    catalog = Catalog.open(tables_dir)
    result = plan_mission(mission, catalog)
    return mission, result, place_legs(result.plan, catalog, mission.vehicle, input_bound)


def place_legs(plan: dict, catalog, model, input_bound: float | None = None
               ) -> list[PlacedTable]:
    """PlacedTables of a plan dict, with an optional replacement input bound."""
    from dataclasses import replace

    if input_bound is not None:
        model = replace(model, input_bound=float(input_bound))
    legs = []
    for leg in plan["legs"]:
        t = leg["table"]
        table = catalog.load(t["id"], t["sha256"])
        tj = t["transform"]
        if "rotation" in tj:
            tr = Similarity.from_matrix(tj["offset"], tj["scale"], np.asarray(tj["rotation"]))
        else:
            tr = Similarity.from_angle(tj["offset"], tj["scale"], tj["angle"])
        legs.append(PlacedTable(table, tr, model))
    return legs


# --------------------------------------------------------------------------- §V.B


def disk_problem(start, goal, goal_radius: float, center, radius: float
                 ) -> tuple[CanonicalLeg, Similarity]:
    """One obstacle-free disk D = B(center, radius) with the goal ball at ``goal``.

    The canonical leg is the unit disk with the goal on the +x axis at
    |goal − center|/radius; the similarity is centred at ``center`` and turned so that
    canonical +x points at the goal. The start must lie in D.
    """
    c = np.asarray(center, dtype=float)
    gvec = np.asarray(goal, dtype=float) - c
    dist = float(np.linalg.norm(gvec))
    angle = math.atan2(gvec[1], gvec[0]) if dist > 0 else 0.0
    leg = CanonicalLeg("single-integrator", 2, (1.0, 1.0), 2.0, (dist / radius, 0.0),
                       goal_radius / radius)
    tr = Similarity.from_angle(c, radius, angle)
    if np.linalg.norm(np.asarray(start, dtype=float) - c) >= radius:
        raise ValueError("the start is not inside the disk")
    return leg, tr


def _representative(cost: np.ndarray, ok: np.ndarray, n_rec: int) -> int:
    """Index (< n_rec) of the successful recorded path whose cost is nearest the median."""
    good = np.flatnonzero(ok[:n_rec])
    if good.size == 0:
        return 0
    med = float(np.median(cost[ok]))
    return int(good[np.argmin(np.abs(cost[good] - med))])


def optimality_gap(mission_path: str | Path, *, n_paths: int = 1024, seed: int = 1,
                   disk_cells: int = 256, record: int = 16, confidence: float = 0.95,
                   tables_dir: str | Path | None = None) -> dict:
    r"""§V.B: waypoint navigation cost against the globally optimal law on one disk.

    Both laws run unbounded (the paper's comparison) and are re-evaluated at every
    Euler–Maruyama step (control rate 1/dt, dt = :func:`default_dt` of the legs), an
    approximation of the continuous-time law of eq. (5).

    The waypoint law is the plan's: leg i's table from the mission start through every
    G_i. Its per-leg oracle (the unbounded-law identity, docs/design.md §2) is
    E[cost_i − (−log g_i(q(t_{i−1})))] = 0, with q(t_{i−1}) the arrival on ∂G_{i−1}.

    The global law: D = the disk circumscribing the workspace's bounding box (centre
    the box centre, radius half its diagonal; it holds start and goal, and has the
    "same radius" as the workspace in the paper's sense), G = the mission's goal ball;
    its table is solved here with ``solve_integrator`` at ``disk_cells`` cells.

    Returns
    -------
    dict
        ``waypoint`` and ``global`` (cost, time, success with intervals, the solve
        seconds of the disk), ``legs`` (per-leg identity check), ``records`` (input
        histories of a representative path of each, as arrays; not JSON).
    """
    mission, result, legs = plan_and_place(mission_path, tables_dir)
    model = mission.vehicle
    start = np.asarray(mission.start, dtype=float)
    goal = np.asarray(mission.goal, dtype=float)
    n = _blocks(n_paths)
    out: dict = {"mission": str(mission_path), "seed": seed, "confidence": confidence,
                 "sigma": model.sigma, "paths": n,
                 "plan": {"legs": len(legs), "ompl_seconds": result.ompl_seconds,
                          "fitting_seconds": result.fitting_seconds,
                          "tables": [pt.table.id for pt in legs]}}
    dt_w = default_dt(legs, 1.0)
    res = simulate(legs, np.repeat(start[None], n, axis=0), control_rate=1.0 / dt_w,
                   dt=dt_w, seed=seed, unbounded=True, record=record)
    ok = res.success()
    total = res.cost.sum(axis=1)
    tau = res.time.sum(axis=1)
    leg_rows = []
    for i, pt in enumerate(legs):
        started = res.outcome[:, i] != 0
        q0 = np.repeat(start[None], n, axis=0) if i == 0 else res.arrival[:, i - 1]
        v0 = np.full(n, np.nan)
        if started.any():
            v0[started] = -np.log(pt.success(q0[started]))
        diff = np.where(started, res.cost[:, i] - v0, np.nan)
        leg_rows.append({"leg": i + 1, "table": pt.table.id,
                         "started": int(started.sum()),
                         "success": _prop_json((res.outcome[:, i] == 1).sum(),
                                               max(int(started.sum()), 1), confidence),
                         "cost": mean_json(np.where(started, res.cost[:, i], np.nan),
                                           confidence),
                         "expected_cost": mean_json(v0, confidence),
                         "cost_minus_expected": mean_json(diff, confidence)})
    rep = _representative(total, ok, len(res.trajectories))
    tw = res.trajectories[rep] if res.trajectories else None
    out["waypoint"] = {"cost": mean_json(total[ok], confidence),
                       "cost_all_paths": mean_json(total, confidence),
                       "time": mean_json(tau[ok], confidence),
                       "success": _prop_json(ok.sum(), n, confidence),
                       "planned_expected_cost": float(sum(
                           leg["expected_cost"] or 0.0 for leg in result.plan["legs"])),
                       "dt": res.dt, "representative": {"path": rep,
                                                        "cost": float(total[rep]),
                                                        "time": float(tau[rep])}}
    out["legs"] = leg_rows
    # the globally optimal law on one obstacle-free disk
    lo, hi = mission.free_space().bounding_box()
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    center = 0.5 * (lo + hi)
    radius = 0.5 * float(np.linalg.norm(hi - lo))
    dleg, dtr = disk_problem(start, goal, mission.goal_radius, center, radius)
    dtab, dsec = _timed_solve(dleg, disk_cells, repeats=1)
    dplaced = PlacedTable(dtab, dtr, SingleIntegrator(2, model.sigma))
    dt_g = default_dt([dplaced], 1.0)
    gres = simulate([dplaced], np.repeat(start[None], n, axis=0), control_rate=1.0 / dt_g,
                    dt=dt_g, seed=seed + 1, unbounded=True, record=record)
    gok = gres.success()
    gcost = gres.cost[:, 0]
    gtau = gres.time[:, 0]
    grep = _representative(gcost, gok, len(gres.trajectories))
    v_disk = float(-np.log(dplaced.success(start[None])[0]))
    out["global"] = {"disk": {"center": center.tolist(), "radius": radius,
                              "cells": disk_cells, "solve_seconds": dsec,
                              "solver": dtab.meta["solver"],
                              "error_estimate": dtab.meta["error_estimate"]},
                     "expected_cost": v_disk,
                     "cost": mean_json(gcost[gok], confidence),
                     "cost_all_paths": mean_json(gcost, confidence),
                     "cost_minus_expected": mean_json(gcost - v_disk, confidence),
                     "time": mean_json(gtau[gok], confidence),
                     "success": _prop_json(gok.sum(), n, confidence),
                     "dt": gres.dt, "seed": seed + 1,
                     "representative": {"path": grep, "cost": float(gcost[grep]),
                                        "time": float(gtau[grep])}}
    out["paper"] = {"waypoint_one_path": 6.2, "global_mean": 5.9, "global_pm": 0.9,
                    "global_paths": 50}
    out["records"] = {"waypoint": tw,
                      "global": gres.trajectories[grep] if gres.trajectories else None,
                      "waypoint_paths": [t.states for t in res.trajectories],
                      "plan": result.plan, "free_geometry": result.free_geometry,
                      "disk": (center, radius), "disk_placed": dplaced}
    return out


# --------------------------------------------------------------------------- §V.C


def stochastic_car(mission_path: str | Path, *, bounds=(0.5, 1.0, 2.0, 4.0),
                   n_paths: int = 1024, seed: int = 1, record: int = 32,
                   confidence: float = 0.95, tables_dir: str | Path | None = None) -> dict:
    r"""§V.C: the car of eq. (15) in the corridor, success and effort per turn bound.

    The mission is planned once (with its own bound); for every ω_max in ``bounds``
    two laws run at the mission's control rate (zero-order hold), from the mission's
    start, end to end: navtool's (each leg's law table, solved at its own κ in the
    domain shrunk by the plan's margin δ, docs/law.md) and the paper's
    ω = sat(σ² ∂θ log g) read from the catalog table at the nearest κ (δ = 0).

    Returns
    -------
    dict
        ``rows`` (per law and bound: mission success with its Clopper–Pearson interval, mean
        effort ∫ ω²/(2σ²) dt and time of the successful paths, saturated-time
        fraction), ``plan`` facts and ``records`` (paths at the mission's own bound;
        arrays, not JSON).
    """
    from dataclasses import replace

    from navtool.io.catalog_file import Catalog
    from navtool.io.plan_file import place_legs as place_plan_legs

    mission, result, _ = plan_and_place(mission_path, tables_dir)
    catalog = Catalog.open(tables_dir)
    model = mission.vehicle
    start = np.asarray(mission.start, dtype=float)
    n = _blocks(n_paths)
    rows = []
    records = {}
    _, _, own = place_plan_legs(result.plan, tables_dir)
    for law in ("navtool", "paper"):
        for w in bounds:
            if law == "paper":
                legs = place_legs(result.plan, catalog, model, w)
            else:
                legs = [replace(p, model=replace(p.model, input_bound=float(w)))
                        for p in own]
            t0 = time.perf_counter()
            res = simulate(legs, np.repeat(start[None], n, axis=0),
                           control_rate=mission.control_rate, seed=seed, record=record)
            sec = time.perf_counter() - t0
            ok = res.success()
            effort = res.cost.sum(axis=1)
            tau = res.time.sum(axis=1)
            sat = res.saturated_time.sum(axis=1) / np.maximum(tau, 1e-300)
            rows.append({"law": law, "omega_max": float(w),
                         "success": _prop_json(ok.sum(), n, confidence),
                         "effort": mean_json(effort[ok], confidence),
                         "time": mean_json(tau[ok], confidence),
                         "saturated_fraction": mean_json(sat, confidence),
                         "legs": [res.leg_counts(i) for i in range(len(legs))],
                         "dt": res.dt, "seconds": sec})
            if law == "navtool" and (math.isclose(w, model.input_bound) or not records):
                rep = _representative(effort, ok, len(res.trajectories))
                records = {"omega_max": float(w), "paths": res.trajectories,
                           "representative": rep}
    legs_json = [{"leg": leg["index"], "table": leg["table"]["id"],
                  "kappa_leg": leg["table"].get("kappa_leg"),
                  "kappa_table": leg["table"].get("kappa_table")}
                 for leg in result.plan["legs"]]
    return {"mission": str(mission_path), "seed": seed, "paths": n,
            "confidence": confidence, "speed": model.speed, "sigma": model.sigma,
            "control_rate": mission.control_rate, "mission_bound": model.input_bound,
            "legs": legs_json, "rows": rows,
            "records": {**records, "plan": result.plan,
                        "free_geometry": result.free_geometry}}


# --------------------------------------------------------------------------- §I/§VI


def higher_dimensions(table_id: str = "si3-b1-p2", cells=(48, 96),
                      tables_dir: str | Path | None = None) -> dict:
    """Cost of solving one 3-D integrator table at several resolutions.

    Seconds are wall-clock of one ``solve_integrator`` call (with its Richardson
    half-resolution solve); memory is the ``tracemalloc`` peak of a second, identical
    call (numpy, scipy and pyamg allocate their arrays through Python's allocator
    hooks; tracing slows the call, so time and memory come from separate calls).
    """
    from navtool.io.catalog_file import Catalog

    leg = Catalog.open(tables_dir).entry(table_id).leg
    rows = []
    for c in cells:
        t0 = time.perf_counter()
        tab = solve_integrator(leg, int(c))
        sec = time.perf_counter() - t0
        tracemalloc.start()
        solve_integrator(leg, int(c))
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        rows.append({"cells": int(c), "cells_per_axis": tab.meta["cells_per_axis"],
                     "unknowns": tab.meta["unknowns"], "seconds": sec,
                     "peak_mib": peak / 2**20, "solver": tab.meta["solver"],
                     "iterations": tab.meta["iterations"],
                     "error_estimate": tab.meta["error_estimate"],
                     "table_bytes_float32": int(4 * (1 + leg.dim) * tab.g.size)})
    return {"table": table_id, "leg": leg.to_json(), "rows": rows}
