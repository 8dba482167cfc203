"""The ``plan`` pipeline: mission → OMPL path → waypoints and maximal domains → tables.

Application layer (no terminal, no click): used by ``navtool plan``, the tests and the
benchmarks. Data flow (docs/design.md §5): io.mission → io.ompl_planner → core.domains →
core.catalog/tables → the plan dict written by io.plan_file.

Objective of "maximal" (docs/plan-format.md): for every leg and every catalog shape the
largest scale at which the placed shape fits the free space with both goal sets inside
(paper eq. 13); among the shapes, the one whose expected optimal control cost
−log g at the leg's start waypoint is least — the cost the robot pays (docs/design.md §2:
the expected cost of the unbounded optimal law from q₀ is −log g(q₀)). For the car the
cost is read from the table of the shape whose κ is nearest the one the leg would have.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from navtool import __version__
from navtool.core.control import (
    TIME_COST_MAX_RATE_CELL,
    LawSpec,
    default_margin,
    hold_bound,
    law_cells,
    margin_leg,
    max_margin,
    time_cost_resolution,
    wall_push,
)
from navtool.core.models import DubinsCar, car_kappa
from navtool.core.tables import PlacedTable
from navtool.core.time_cost import canonical_mu, fit_cost_bound, goal_distance
from navtool.io.plan_file import PLAN_FORMAT, vehicle_to_json
from navtool.io.table_file import table_sha256

__all__ = ["PlanResult", "Fitted", "plan_mission", "route_and_fit", "assemble_plan", "law_spec",
           "leg_laws", "start_margin"]

_log = logging.getLogger("navtool.planning")


@dataclass
class PlanResult:
    """A plan and the facts about how it was made."""

    plan: dict
    free_geometry: object | None
    ompl_seconds: float
    fitting_seconds: float
    tables_seconds: float = 0.0


def law_spec(mission) -> LawSpec:
    """The mission's law: ``[law]`` values, or the documented defaults (core/control.py)."""
    model, rate = mission.vehicle, mission.control_rate
    choice = mission.law
    q = float(choice.time_cost)
    cap = hold_bound(model, rate) if choice.input_cap is None else float(choice.input_cap)
    if choice.margin is not None:
        return LawSpec(float(choice.margin), cap, "mission file [law] margin", q)
    if isinstance(model, DubinsCar):
        return LawSpec(default_margin(model, rate), cap,
                       "car: 2 v / omega_max + v T (two turning radii and one hold)", q)
    return LawSpec(default_margin(model, rate, cap), cap,
                   "2 sigma sqrt(T) + 2 sigma^2 / min(B, input_cap)", q)


def leg_laws(placements, model, spec: LawSpec, workers: int = 2,
             margins: list[float] | None = None) -> list[dict]:
    """Per leg: its margin δ_i = min(δ, what the leg admits), law table and lookup scale.

    ``placements`` are (canonical leg, Similarity) pairs; ``margins`` (one per leg)
    replaces δ leg by leg. Law tables come from the table cache or are solved now
    (:mod:`navtool.io.table_cache`), ``workers`` at a time.
    Returns dicts with ``margin``, ``scale`` (λ), ``table`` (a Table or None for δ = 0),
    ``spec`` (the law leg, cells) and ``cache_hit``.
    """
    from concurrent.futures import ThreadPoolExecutor

    from navtool.io.table_cache import solved_table

    jobs = []
    for k, (leg, tr) in enumerate(placements):
        want = spec.margin if margins is None else float(margins[k])
        margin = max(0.0, min(want, max_margin(leg, tr.scale)))
        if margin <= 0.0 and spec.time_cost == 0.0:
            jobs.append((0.0, None, 1.0, 0, 0.0))
            continue
        law_leg, lam = margin_leg(leg, tr.scale, margin, model, spec.time_cost)
        bound = min(float(model.input_bound), spec.input_cap)
        cells = law_cells(law_leg, tr.scale / lam, model.sigma, bound)
        if time_cost_resolution(law_leg, cells) > TIME_COST_MAX_RATE_CELL:
            from navtool.errors import PlanningError

            if isinstance(model, DubinsCar):
                length, what = model.speed / spec.time_cost, "v/q"
            else:
                length, what = model.sigma / math.sqrt(2.0 * spec.time_cost), "sigma^2/v"
            raise PlanningError(
                f"leg {k + 1}: its law table cannot resolve the time cost: psi falls by "
                f"e^-{time_cost_resolution(law_leg, cells):.3g} per cell at {cells} cells "
                f"(at most e^-{TIME_COST_MAX_RATE_CELL:g}; the decay length {what} = "
                f"{length:.3g} m against a cell of "
                f"{2.0 * tr.scale / lam / cells:.3g} m); lower [law] "
                + ("time_cost" if isinstance(model, DubinsCar)
                   else "nominal_speed or time_cost"))
        push = 0.0 if isinstance(model, DubinsCar) else \
            wall_push(model.sigma, bound, tr.scale / lam)
        jobs.append((margin, law_leg, lam, cells, push))

    def solve(job):
        margin, law_leg, lam, cells, push = job
        if law_leg is None:
            return None, False
        heading = cells // 2 if law_leg.model == "dubins" else 0
        return solved_table(law_leg, cells, heading, wall_push=push)

    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        solved = list(pool.map(solve, jobs))
    out = []
    for (margin, law_leg, lam, cells, push), (table, hit) in zip(jobs, solved, strict=True):
        out.append({"margin": margin, "scale": lam, "table": table, "cache_hit": hit,
                    "spec": None if law_leg is None else
                    {"leg": law_leg.to_json(), "cells": cells,
                     "heading_cells": cells // 2 if law_leg.model == "dubins" else 0,
                     "wall_push": push}})
    return out


def _cost_function(catalog, shapes, model, time_cost: float = 0.0
                   ) -> Callable[..., np.ndarray]:
    """cost(k, canonical points[, scale]) = −log g of shape k's table at those points.

    With a time cost q > 0 the cost takes the placement's scale ℓ and is
    max(−log g, V_free,μ) with μ = 2qℓ²/σ² (navtool.core.time_cost.fit_cost_bound: a
    lower bound of −log ψ_μ, exact in both limits). For the car it is
    max(−log g, q ℓ d_G/v), d_G the canonical distance to the goal disk: the car moves
    at its fixed speed v, so its hitting time is at least ℓ d_G/v and ψ ≤ e^{−qℓd_G/v}
    (the simplest valid lower bound of −log ψ; the heading is not used).
    """
    tables = []
    for shape in shapes:
        if shape.model == "dubins":
            kappa = car_kappa(model.speed, model.sigma, 1.0)
            entry, _ = catalog.select(shape, kappa)
        else:
            entry, _ = catalog.select(shape)
        tables.append(catalog.load(entry.id, entry.sha256))

    def cost(k: int, points: np.ndarray) -> np.ndarray:
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        table = tables[k]
        if table.leg.model == "dubins" and pts.shape[1] == 2:
            # no route heading given: the car leaves its start facing along the leg
            pts = np.column_stack([pts[:, :2], np.zeros(len(pts))])
        g, _ = table.evaluate(pts)
        with np.errstate(divide="ignore"):
            return -np.log(np.clip(g, 1e-300, 1.0))

    if time_cost <= 0:
        return cost

    def combined(k: int, points: np.ndarray, scale: float) -> np.ndarray:
        leg = tables[k].leg
        if leg.model == "dubins":
            # the car runs at its fixed speed v: τ ≥ (distance to the goal disk)/v, so
            # ψ ≤ min(g, e^{−q τ_min}) and −log ψ ≥ max(−log g, q ℓ d_G / v)
            d_g = goal_distance(leg.goal_center, leg.goal_radius,
                                np.atleast_2d(np.asarray(points, dtype=float))[:, :2])
            return np.maximum(cost(k, points), time_cost * scale * d_g / model.speed)
        mu = canonical_mu(time_cost, scale, model.sigma)
        return fit_cost_bound(cost(k, points), mu, leg.dim, leg.goal_center,
                              leg.goal_radius, points)

    combined.uses_scale = True  # type: ignore[attr-defined]
    return combined


#: Extra domain rotations tried for the car (radians): a domain turned toward the
#: heading the car arrives with can hold its turn.
CAR_ANGLE_OFFSETS = (0.0, -0.35, 0.35, -0.7, 0.7)


@dataclass
class Fitted:
    """The route and the fitted legs of a mission (before the law is chosen)."""

    path: object
    fitted_legs: list
    waypoints: object
    shapes: list
    ompl_seconds: float
    fitting_seconds: float


def route_and_fit(mission, catalog, *, progress: Callable[[str], None] | None = None,
                  start_margin_value: float | None = None, fast: bool = True) -> Fitted:
    """Route with OMPL and fit every leg's maximal domain (docs/domains.md)."""
    from navtool.core.domains import fit_legs

    say = progress or (lambda _msg: None)
    model = mission.vehicle
    d = model.spatial_dim
    space = mission.free_space()
    start = np.asarray(mission.start, dtype=float)
    goal = np.asarray(mission.goal, dtype=float)
    say("planning a path with OMPL")
    t0 = time.perf_counter()
    turning = None
    if isinstance(model, DubinsCar) and math.isfinite(model.input_bound):
        turning = model.speed / model.input_bound
    kind = planning_space(mission)
    path = _route(mission, space, start[:d], goal[:d], turning, kind,
                  float(start[2]) if isinstance(model, DubinsCar) else 0.0)
    t1 = time.perf_counter()
    say("fitting domains")
    shapes = catalog.shapes(model.name, d)
    if not shapes:
        from navtool.errors import TableError

        raise TableError(f"the catalog has no tables for the {d}-D {model.name} model "
                         "(run `navtool tables build`)",
                         file=str(catalog.directory / "catalog.json"))
    cost = _cost_function(catalog, shapes, model, mission.law.time_cost)
    margin = start_margin(mission) if start_margin_value is None else start_margin_value
    fitted_legs, waypoints = fit_legs(
        space, np.asarray(path.waypoints, dtype=float), start[:d], goal[:d],
        start_radius=mission.start_radius, goal_radius=mission.goal_radius,
        shapes=shapes, cost=cost, max_leg_cost=mission.planner.max_leg_cost,
        start_margin=margin, progress=progress, fast=fast,
        headings=getattr(path, "headings", None),
        angle_offsets=CAR_ANGLE_OFFSETS if isinstance(model, DubinsCar) else (0.0,),
    )
    t2 = time.perf_counter()
    return Fitted(path, fitted_legs, waypoints, shapes, t1 - t0, t2 - t1)


def assemble_plan(mission, catalog, fitted: Fitted, *, margins: list[float] | None = None,
                  progress: Callable[[str], None] | None = None) -> tuple[dict, float]:
    """The plan dict of fitted legs with their laws; returns (plan, law-table seconds).

    ``margins`` overrides the law's margin per leg (each still capped by what the leg
    admits); ``None`` uses the mission's law for every leg.
    """
    say = progress or (lambda _msg: None)
    model = mission.vehicle
    d = model.spatial_dim
    start = np.asarray(mission.start, dtype=float)
    goal = np.asarray(mission.goal, dtype=float)
    shapes = fitted.shapes
    say("solving the law tables")
    t2 = time.perf_counter()
    spec = law_spec(mission)
    laws = leg_laws([(shapes[fl.shape_index], fl.transform) for fl in fitted.fitted_legs],
                    model, spec, margins=margins)
    t3 = time.perf_counter()
    legs = []
    for fl, law in zip(fitted.fitted_legs, laws, strict=True):
        shape = shapes[fl.shape_index]
        kappa_leg = None
        if isinstance(model, DubinsCar):
            kappa_leg = car_kappa(model.speed, model.sigma, fl.transform.scale)
            entry, ratio = catalog.select(shape, kappa_leg)
        else:
            entry, ratio = catalog.select(shape)
        table_json = {"id": entry.id, "sha256": entry.sha256,
                      "transform": fl.transform.to_json()}
        table = catalog.load(entry.id, entry.sha256)
        placed = PlacedTable(table, fl.transform, model, law["table"], law["scale"],
                             spec.input_cap)
        q0 = np.asarray(fl.start_center, dtype=float)
        if kappa_leg is not None:
            # facing along the leg: canonical θ = 0
            q0 = np.array([q0[0], q0[1], fl.transform.angle])
            table_json.update({"kappa_leg": kappa_leg, "kappa_table": entry.leg.kappa,
                               "kappa_ratio": ratio})
        # the law's own cost oracle: −log g_δ at the start waypoint (docs/design.md §2);
        # with a time cost, −log ψ_δ: energy plus q × time
        expected_cost = float(placed.law_value(q0[None, :])[0])
        law_json = {"margin": law["margin"], "scale": law["scale"], "table": None}
        if law["table"] is not None:
            law_json["table"] = {**law["spec"], "id": law["table"].id,
                                 "sha256": table_sha256(law["table"])}
        legs.append({
            "index": len(legs) + 1,
            "start": {"center": list(map(float, fl.start_center)),
                      "radius": float(fl.start_radius)},
            "goal": {"center": list(map(float, fl.goal_center)),
                     "radius": float(fl.goal_radius)},
            "domain": fl.domain.to_json(),
            "table": table_json,
            "law": law_json,
            "expected_cost": _finite(expected_cost),
            "domain_area": fl.domain.area(),
        })
    path = fitted.path
    law_json = spec.to_json()
    if margins is not None:
        law_json["rule"] += "; margins raised per leg by plan --require"
    plan = {
        "format": PLAN_FORMAT,
        "navtool_version": __version__,
        "mission": {"file": str(mission.source), "sha256": mission.sha256,
                    "name": mission.name},
        "vehicle": vehicle_to_json(model, mission.control_rate),
        "law": law_json,
        "start": list(map(float, start)),
        "goal": {"center": list(map(float, goal[:d])), "radius": float(mission.goal_radius)},
        "waypoints": [list(map(float, w)) for w in fitted.waypoints],
        "path": [list(map(float, p)) for p in np.asarray(path.waypoints)],
        "legs": legs,
        "planner": {"name": mission.planner.name, "iterations": mission.planner.iterations,
                    "seed": mission.planner.seed, "path_length": float(path.length),
                    "space": getattr(path, "space_kind", "position"),
                    "used": getattr(path, "planner", mission.planner.name)},
        "catalog": {"objective": "min expected cost -log g at the start waypoint"
                    if spec.time_cost == 0 else
                    ("min expected cost at the start waypoint, max(-log g, q l d_G / v) "
                     "(the car's least time to the goal; a lower bound of -log psi)"
                     if isinstance(model, DubinsCar) else
                     "min expected cost at the start waypoint, max(-log g, free-space "
                     "-log psi_mu) with mu = 2 q l^2 / sigma^2 (a lower bound of "
                     "-log psi_mu)"),
                    "shapes_considered": len(shapes)},
    }
    return plan, t3 - t2


def plan_mission(mission, catalog, *, progress: Callable[[str], None] | None = None) -> PlanResult:
    """Plan a mission end to end; return the plan dict (format ``navtool.plan/2``)."""
    fitted = route_and_fit(mission, catalog, progress=progress)
    plan, tables_seconds = assemble_plan(mission, catalog, fitted, progress=progress)
    space = mission.free_space()
    geom = getattr(space, "geometry", None) if mission.vehicle.spatial_dim == 2 else None
    return PlanResult(plan, geom, fitted.ompl_seconds, fitted.fitting_seconds,
                      tables_seconds)


def planning_space(mission) -> str:
    """``planner.space``, else "dubins" for a car with a bounded turn rate, else "position"."""
    if mission.planner.space is not None:
        return mission.planner.space
    model = mission.vehicle
    if isinstance(model, DubinsCar) and math.isfinite(model.input_bound):
        return "dubins"
    return "position"


def _route(mission, space, start, goal, turning, kind="position", heading=0.0):
    """The OMPL path, planned with extra clearance where the free space allows.

    The shortest path hugs obstacles at exactly the clearance, where no domain of useful
    size fits. So the path is first planned in the free space of the obstacles inflated
    by a routing margin m on top of the clearance c — m = 4%, 2%, 1% of the workspace
    diagonal, 2c, c, c/2, then 0, largest first — and the first margin that gives a path
    is used (its start and goal must be free there too, and a margin is tried only
    where the clearance raster proves a way through, so OMPL never spends its budget
    on an impassable margin; without any margin, a raster that proves start and goal
    apart ends the search with a "no route" line). The route at the larger margin
    avoids narrow gaps where a wider way exists. Then (``planner.center``, planar
    routes) the path is pushed toward the middle of the free space
    (:mod:`navtool.core.path_centering`; a Dubins route keeps its curvature bound,
    :func:`_centred`). The path is always free in the true free
    space; the domains are fitted against the true free space.
    """
    from dataclasses import replace

    from navtool.errors import PlanningError
    from navtool.io.ompl_planner import plan_path

    lo, hi = space.bounding_box()
    diag = float(np.linalg.norm(np.asarray(hi) - np.asarray(lo)))
    if hasattr(space, "clearance_raster"):
        space.clearance_raster(start)  # certified cells answer most point and motion checks
    last_error = None
    c = float(mission.clearance)
    extras = sorted({0.04 * diag, 0.02 * diag, 0.01 * diag, 2.0 * c, c, 0.5 * c, 0.0},
                    reverse=True)
    for extra_m in extras:
        if extra_m > 0:
            extra = mission.clearance + extra_m
            routed = space.with_clearance(extra) if hasattr(space, "with_clearance") \
                else replace(mission, clearance=extra).free_space()
            if not (routed.is_free(start[None])[0] and routed.is_free(goal[None])[0]):
                _log.info("routing margin %.3g m: start or goal not free with it, "
                          "relaxing", extra_m)
                continue
            if hasattr(routed, "surely_connected") \
                    and not routed.surely_connected(start, goal):
                _log.info("routing margin %.3g m: the clearance raster does not prove a "
                          "way through, relaxing", extra_m)
                continue
        else:
            routed = space
            if hasattr(routed, "may_connect") and not routed.may_connect(start, goal):
                raise PlanningError(
                    f"no route: the start {tuple(np.round(start, 4))} and the goal "
                    f"{tuple(np.round(goal, 4))} are in parts of the free space that no "
                    f"path at clearance {c:g} m joins (every passage between them is "
                    f"narrower than {2 * c:g} m)")
        t0 = time.perf_counter()
        try:
            path = plan_path(routed, start, goal, planner=mission.planner.name,
                             iterations=mission.planner.iterations, seed=mission.planner.seed,
                             goal_tolerance=0.0, turning_radius=turning,
                             time_limit=mission.planner.time_limit / 4, space_kind=kind,
                             start_heading=heading)
        except PlanningError as exc:
            path = _grid_seed(routed, start, goal, kind, t0, exc)
            if path is None:
                _log.info("routing margin %.3g m: no path (%s), relaxing", extra_m, exc)
                last_error = exc
                continue
        _log.info("routed with margin %.3g m on top of the clearance (%s)", extra_m,
                  path.planner)
        if mission.planner.center and hasattr(space, "clearance_raster"):
            path = _centred(path, space, kind, turning, heading)
        return path
    raise last_error


def _centred(path, space, kind: str, turning: float | None, heading: float):
    """The route moved to the middle of the free space (:mod:`navtool.core.path_centering`).

    A Dubins route is then smoothed until its curvature is at most 1/ρ again (ρ the
    turning radius, the turn away from the start heading included) and its headings are
    the centred polyline's tangents; if the bound cannot be met without leaving the
    free space, the Dubins route is kept as OMPL gave it.
    """
    from dataclasses import replace

    from navtool.core.path_centering import center_route, limit_curvature, polyline_headings

    pts = center_route(np.asarray(path.waypoints), space)
    headings = None
    if kind == "dubins":
        if not turning:
            return path
        pts, ok = limit_curvature(pts, 1.0 / turning, space, start_heading=heading)
        if not ok:
            _log.info("centred Dubins route exceeds curvature 1/%.3g m: kept as planned",
                      turning)
            return path
        headings = polyline_headings(pts, heading)
    length = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
    return replace(path, waypoints=pts, length=length, headings=headings)


def _grid_seed(routed, start, goal, kind: str, t0: float, exc):
    """Where OMPL found nothing but the raster proves a way: the certified-cell route.

    Breadth-first through certified cells
    (:meth:`navtool.core.free_space.FreeSpace2D.certified_route`), shortened by
    shortcuts (:func:`navtool.core.path_centering.shortcut_polyline`); every segment is
    free. Position routes only (a Dubins route must be drivable); None otherwise.
    """
    if kind != "position" or not hasattr(routed, "certified_route"):
        return None
    seed = routed.certified_route(start, goal)
    if seed is None:
        return None
    from navtool.core.path_centering import shortcut_polyline
    from navtool.io.ompl_planner import PlannedPath

    pts = shortcut_polyline(seed, routed)
    _log.info("OMPL found no path (%s); using the grid search through certified cells "
              "(%d cells, %d vertices after shortcuts)", exc, len(seed), len(pts))
    length = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
    return PlannedPath(waypoints=pts, planner="grid search (certified cells)",
                       iterations_used=0, seconds=time.perf_counter() - t0, length=length)


def start_margin(mission) -> float:
    """Least distance from a leg's start set to its domain's wall.

    ``planner.start_margin`` if given; otherwise, for the integrator, δ + 2σ²/B_eff with
    δ the law's margin and B_eff = min(B, input cap): the start set must lie inside the
    margin-shrunk domain the law is optimal for, and there clear of its saturated wall
    layer (near a wall the input σ²|∇log g| ≈ σ²/d reaches B_eff where d < σ²/B_eff,
    and a path started D away comes within d with probability ≈ d/D, the Bessel-3
    picture). For the car, two turning radii 2v/ω_max (it cannot turn away from a wall
    in less). Unbounded inputs and no margin: 0.
    """
    spec = mission.planner.start_margin
    if spec is not None:
        return float(spec)
    model = mission.vehicle
    law = law_spec(mission)
    if isinstance(model, DubinsCar):
        return 2.0 * model.speed / model.input_bound if math.isfinite(model.input_bound) \
            else 0.0
    bound = min(float(model.input_bound), law.input_cap)
    return law.margin + (2.0 * model.sigma**2 / bound if math.isfinite(bound) else 0.0)


def _finite(x) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None

