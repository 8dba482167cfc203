"""An independent checker of a plan (format ``navtool.plan/2``) against its mission.

Nothing here uses :mod:`navtool.core.free_space` or :mod:`navtool.core.domains`: the
obstacles are rebuilt from the mission's parsed primitives (circles, boxes, polygons,
intervals, the bounds polygon and the raw map cells), every distance is computed
directly (circles exactly by centre distance, polygons and cells with shapely), and the
domain boundaries are sampled from the plan's own numbers.

What is checked (paper §II–III: D_i ⊂ P, G_{i−1} ∪ G_i ⊂ D_i, eq. 13), for 2-D plans:

* **D_i inside the free space.** ∂D_i = {x : Σ_k |y_k/a_k|^p = 1}, y = Rᵀ(x − c), is
  sampled by its polar form x(φ) = c + R r(φ)(cos φ, sin φ),
  r(φ) = (|cos φ/a₁|^p + |sin φ/a₂|^p)^(−1/p), on a φ grid refined until every chord is
  ≤ s·cos(α/2), α twice the largest turning angle between consecutive chords (a bound
  on the tangent's turning over any one arc). A convex arc with turning α is at most
  chord/cos(α/2) long, so consecutive samples are at most s
  apart along the curve and **every point of the true curve lies within s/2 of a
  sample**. Each sample must lie inside the workspace polygon and at distance
  ≥ c − s/2 from its outline and from every obstacle (circles exactly, polygons, boxes
  and map cells with shapely's exact point–polygon distance; no circle is polygonised).
  Distance is 1-Lipschitz, so the true curve is then at distance ≥ c − s > 0 from
  every obstacle and wall (s ≤ c/4 by default): ∂D_i meets no obstacle and honours the
  clearance up to s. D_i is bounded by ∂D_i, so it holds an obstacle only if it holds
  all of it — which the next check excludes — and lies inside the (simple) workspace
  polygon because its boundary does.
* **No obstacle inside a domain.** No circle centre and no vertex of a box, polygon or
  map-cell rectangle satisfies F < 1.
* **Start and goal sets inside the domain.** Both closed balls G_{i−1}, G_i: their
  centres and n = 720 points on each circle have F < 1. (The arcs between the samples
  deviate from the inscribed 720-gon by r(1 − cos(π/720)) ≈ 9.5e−6 r; that sliver is
  not verified.)
* **Goal sets disjoint and in order.** |q_i − q_{i−1}| > r_{i−1} + r_i; leg i's start
  set is leg i−1's goal set; G₀ = B(start, start_radius); the last goal set lies in the
  mission's goal ball; waypoints[0] = start, waypoints[−1] = goal; the path runs from
  start to goal and every path segment, sampled at spacing s, is at distance
  ≥ c − s/2 from every obstacle and wall.
* **Tables.** Every leg's table id is in the catalog with the sha256 the plan records,
  and :func:`navtool.io.plan_file.load_placed_legs` (which re-hashes the arrays)
  places each table onto exactly the plan's domain and goal set (relative 1e−9); the
  recorded ``expected_cost`` is −log g_δ of the leg's law at its start waypoint (car:
  heading along the leg), relative 1e−9. The law's table solves the margin-shrunk
  domain: in world units its semi-axes are ℓa_k − δ_i, its goal ball is the leg's,
  λ_i = ℓ/ℓ_δ, and 0 ≤ δ_i ≤ the plan's margin.

1-D plans are checked exactly with interval arithmetic: (c − a, c + a) ⊂ [lo + c, hi − c]
and disjoint from every (a_o − c, b_o + c); [q − r, q + r] ⊂ (c − a, c + a). 3-D plans
are not supported (no 3-D mission is shipped).
"""

from __future__ import annotations

import json
import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import shapely

__all__ = ["CheckReport", "check_plan", "assert_plan_ok", "leg_margins",
           "superellipse_boundary"]

#: Points on each goal/start circle tested against F < 1.
CIRCLE_SAMPLES = 720


@dataclass
class CheckReport:
    """What the checker found.

    Attributes
    ----------
    problems
        One line per violated requirement (empty when the plan passes).
    spacing
        The arc-length sample spacing s used on ∂D_i.
    samples
        Number of boundary samples tested.
    min_margin
        Smallest (distance − clearance) over all boundary samples; ≥ −s/2 for a pass.
    """

    problems: list[str] = field(default_factory=list)
    spacing: float = 0.0
    samples: int = 0
    min_margin: float = math.inf


# ----------------------------------------------------------------- domain helpers
def _rotation(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def _level(domain: dict, points: np.ndarray) -> np.ndarray:
    """F(x) = Σ |y_k/a_k|^p with y = Rᵀ(x − c), from the plan's domain object."""
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    center = np.asarray(domain["center"], dtype=float)
    axes = np.asarray(domain["semi_axes"], dtype=float)
    if len(center) == 1:
        return ((pts[:, 0] - center[0]) / axes[0]) ** 2
    y = (pts - center) @ _rotation(float(domain["angle"]))
    return np.sum(np.abs(y / axes) ** float(domain["exponent"]), axis=1)


def superellipse_boundary(domain: dict, spacing: float, max_points: int = 1 << 20
                          ) -> np.ndarray:
    """Samples of ∂D no farther than ``spacing`` apart along the curve.

    Parameters
    ----------
    domain
        The plan's ``domain`` object (2-D): center, semi_axes, exponent p, angle.
    spacing
        Arc-length bound s between consecutive samples.
    max_points
        Refinement cap (an error beyond it).

    Returns
    -------
    numpy.ndarray
        ``(M, 2)`` world points, closed curve order (the last joins the first).

    Notes
    -----
    Polar form r(φ) = (|cos φ/a₁|^p + |sin φ/a₂|^p)^(−1/p). The grid doubles until every
    chord is ≤ s·cos(α/2) with α = 2·(largest turning between consecutive chords). On a
    convex curve the tangent angle is monotone and every chord is parallel to the
    tangent somewhere on its arc, so the tangent turns by at most α over any one arc;
    such an arc lies in the triangle of its chord and end tangents and is therefore at
    most chord / cos(α/2) ≤ s long.
    """
    a1, a2 = (float(v) for v in domain["semi_axes"])
    p = float(domain["exponent"])
    rot = _rotation(float(domain["angle"]))
    center = np.asarray(domain["center"], dtype=float)
    m = max(64, int(4 * math.ceil(4 * (a1 + a2) / spacing)))
    while True:
        phi = np.linspace(0.0, 2 * math.pi, m, endpoint=False)
        c, s = np.cos(phi), np.sin(phi)
        r = (np.abs(c / a1) ** p + np.abs(s / a2) ** p) ** (-1.0 / p)
        body = np.column_stack([r * c, r * s])
        chords = np.roll(body, -1, axis=0) - body
        length = np.linalg.norm(chords, axis=1)
        heading = np.arctan2(chords[:, 1], chords[:, 0])
        turn = np.abs(np.angle(np.exp(1j * (np.roll(heading, -1) - heading))))
        alpha = min(2.0 * float(turn.max()), 0.5 * math.pi)
        if length.max() <= spacing * math.cos(alpha / 2):
            return center + body @ rot.T
        m *= 2
        if m > max_points:
            raise ValueError(f"cannot sample the boundary at spacing {spacing:g} "
                             f"with ≤ {max_points} points")


def _circle_points(center, radius: float, n: int = CIRCLE_SAMPLES) -> np.ndarray:
    t = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    return np.asarray(center, dtype=float) + radius * np.column_stack([np.cos(t), np.sin(t)])


# ------------------------------------------------------------ obstacles (2-D)
@dataclass
class _Obstacles2D:
    """Obstacles and walls of a 2-D mission, rebuilt from its parsed primitives."""

    clearance: float
    outline: shapely.Polygon
    centers: np.ndarray            # (K, 2) circle centres
    radii: np.ndarray              # (K,)
    polygons: list                 # shapely polygons: boxes, polygons, map-cell runs
    tree: shapely.STRtree | None
    vertices: np.ndarray           # (V, 2) every polygon vertex

    @classmethod
    def of_mission(cls, mission) -> _Obstacles2D:
        centers, radii, polys = [], [], []
        for o in mission.obstacles:
            if o.kind == "circle":
                centers.append(o.center)
                radii.append(o.radius)
            elif o.kind == "box":
                polys.append(shapely.box(o.min[0], o.min[1], o.max[0], o.max[1]))
            elif o.kind == "polygon":
                polys.append(shapely.Polygon(o.vertices))
            else:
                raise ValueError(f"unexpected 2-D obstacle {o.kind!r}")
        if mission.occupancy is not None:
            polys.extend(_cell_runs(mission.occupancy, mission.unknown_is_occupied))
        if getattr(mission, "vector_map", None) is not None:  # GeoJSON polygons
            blocked = mission.vector_map.obstacle_geometry(mission.boundary)
            polys.extend(shapely.get_parts(blocked).tolist())
        verts = [np.asarray(shapely.get_coordinates(p)) for p in polys]
        return cls(
            clearance=float(mission.clearance),
            outline=mission.boundary,
            centers=np.asarray(centers, dtype=float).reshape(-1, 2),
            radii=np.asarray(radii, dtype=float),
            polygons=polys,
            tree=shapely.STRtree(polys) if polys else None,
            vertices=np.concatenate(verts) if verts else np.zeros((0, 2)),
        )

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Distance from each point to the nearest obstacle or wall (0 inside one;
        negative inside a circle; negative −1 outside the workspace)."""
        pts = np.atleast_2d(points)
        d = shapely.distance(self.outline.exterior, shapely.points(pts))
        inside = shapely.contains_xy(self.outline, pts[:, 0], pts[:, 1])
        d = np.where(inside, d, -1.0)
        if len(self.radii):
            dc = np.linalg.norm(pts[:, None, :] - self.centers[None], axis=2) - self.radii
            d = np.minimum(d, dc.min(axis=1))
        if self.tree is not None:
            (src, _), dist = self.tree.query_nearest(shapely.points(pts),
                                                    return_distance=True, all_matches=False)
            near = np.full(len(pts), np.inf)
            np.minimum.at(near, src, dist)
            d = np.minimum(d, near)
        return d


def _cell_runs(grid, unknown_is_occupied: bool) -> list:
    """Blocked map cells as per-row runs of squares (world polygons), exactly."""
    data = np.asarray(grid.data)
    blocked = data == 100 if not unknown_is_occupied else data != 0
    out = []
    for row in range(blocked.shape[0]):
        line = np.concatenate([[False], blocked[row], [False]]).astype(np.int8)
        edges = np.flatnonzero(np.diff(line))
        for c0, c1 in zip(edges[::2], edges[1::2], strict=True):
            corners = np.array([[c0, row], [c1, row], [c1, row + 1], [c0, row + 1]], float)
            out.append(shapely.Polygon(grid.to_world(corners)))
    return out


# -------------------------------------------------------------------- the check
def check_plan(plan: dict, mission, *, tables_dir: str | Path | None = None,
               spacing: float | None = None) -> CheckReport:
    """Check a plan dict against the mission it was made for.

    Parameters
    ----------
    plan
        The plan (``PlanResult.plan`` or a parsed plan.json).
    mission
        The :class:`navtool.io.mission.Mission` (only its parsed primitives are used).
    tables_dir
        Catalog folder (default: the shipped tables).
    spacing
        Arc-length sample spacing s on ∂D_i (default min(c/4, perimeter bound/2000)).

    Returns
    -------
    CheckReport
        ``problems`` is empty when every requirement holds.
    """
    rep = CheckReport()
    bad = rep.problems.append
    d = int(mission.dim)
    legs = plan["legs"]
    wps = np.asarray(plan["waypoints"], dtype=float)
    start = np.asarray(mission.start, dtype=float)
    goal = np.asarray(mission.goal, dtype=float)
    if plan.get("format") != "navtool.plan/2":
        bad(f"format is {plan.get('format')!r}")
    if not np.array_equal(np.asarray(plan["start"], dtype=float), start):
        bad(f"plan start {plan['start']} differs from the mission's {start.tolist()}")
    if not np.array_equal(wps[0], start[:d]):
        bad(f"waypoints[0] = {wps[0].tolist()} is not the start {start[:d].tolist()}")
    if not np.array_equal(wps[-1], goal):
        bad(f"waypoints[-1] = {wps[-1].tolist()} is not the goal {goal.tolist()}")
    if len(legs) != len(wps) - 1:
        bad(f"{len(legs)} legs for {len(wps)} waypoints")
    if not (np.array_equal(plan["goal"]["center"], goal)
            and plan["goal"]["radius"] == mission.goal_radius):
        bad("plan goal differs from the mission's goal ball")

    # -- the chain of goal sets ----------------------------------------------------
    for i, leg in enumerate(legs):
        where = f"legs[{i}]"
        if leg["index"] != i + 1:
            bad(f"{where}.index = {leg['index']}")
        s_c, s_r = np.asarray(leg["start"]["center"]), float(leg["start"]["radius"])
        g_c, g_r = np.asarray(leg["goal"]["center"]), float(leg["goal"]["radius"])
        if i < len(wps) - 1 and not (np.array_equal(s_c, wps[i])
                                     and np.array_equal(g_c, wps[i + 1])):
            bad(f"{where}: start/goal centres are not waypoints {i} and {i + 1}")
        if i == 0 and not (np.array_equal(s_c, start[:d]) and s_r == mission.start_radius):
            bad(f"{where}.start is not B(start, start_radius = {mission.start_radius})")
        if i > 0 and (leg["start"] != legs[i - 1]["goal"]):
            bad(f"{where}.start is not legs[{i - 1}].goal")
        if not (s_r > 0 and g_r > 0):
            bad(f"{where}: radii must be > 0")
        gap = float(np.linalg.norm(g_c - s_c))
        if not gap > s_r + g_r:
            bad(f"{where}: start and goal sets meet (|Δq| = {gap:.6g} ≤ {s_r + g_r:.6g})")
    if legs:
        last = legs[-1]["goal"]
        reach = float(np.linalg.norm(np.asarray(last["center"]) - goal)) + last["radius"]
        if not reach <= mission.goal_radius * (1 + 1e-12):
            bad(f"last goal set reaches {reach:.9g} from the goal, beyond goal_radius "
                f"{mission.goal_radius:g}")

    # -- geometry --------------------------------------------------------------------
    if d == 1:
        _check_1d(plan, mission, rep)
    elif d == 2:
        _check_2d(plan, mission, rep, spacing)
    else:
        bad(f"{d}-D plans are not supported by this checker")

    # -- tables -----------------------------------------------------------------------
    _check_tables(plan, rep, tables_dir)
    return rep


def _check_1d(plan: dict, mission, rep: CheckReport) -> None:
    bad = rep.problems.append
    c = float(mission.clearance)
    lo, hi = float(mission.bounds[0, 0]), float(mission.bounds[1, 0])
    path = np.asarray(plan["path"], dtype=float)[:, 0]
    for o in mission.obstacles:
        if np.any((path > o.lo - c) & (path < o.hi + c)) or \
                np.any((np.minimum(path[:-1], path[1:]) < o.hi + c)
                       & (np.maximum(path[:-1], path[1:]) > o.lo - c)):
            bad(f"path crosses obstacle [{o.lo}, {o.hi}] inflated by {c}")
    for i, leg in enumerate(plan["legs"]):
        dom = leg["domain"]
        a = float(dom["semi_axes"][0])
        left, right = float(dom["center"][0]) - a, float(dom["center"][0]) + a
        if left < lo + c or right > hi - c:
            bad(f"legs[{i}].domain ({left:.9g}, {right:.9g}) leaves [{lo + c}, {hi - c}]")
        for o in mission.obstacles:
            if not (right <= o.lo - c or left >= o.hi + c):
                bad(f"legs[{i}].domain ({left:.9g}, {right:.9g}) meets obstacle "
                    f"[{o.lo}, {o.hi}] inflated by {c}")
        for key in ("start", "goal"):
            q, r = float(leg[key]["center"][0]), float(leg[key]["radius"])
            if not (left < q - r and q + r < right):
                bad(f"legs[{i}].{key} [{q - r:.9g}, {q + r:.9g}] not inside the domain")
        rep.min_margin = min(rep.min_margin, left - lo - c, hi - c - right)


def _check_2d(plan: dict, mission, rep: CheckReport, spacing: float | None) -> None:
    bad = rep.problems.append
    obs = _Obstacles2D.of_mission(mission)
    c = obs.clearance
    legs = plan["legs"]
    if spacing is None:
        longest = max(4.0 * sum(leg["domain"]["semi_axes"]) for leg in legs)
        spacing = longest / 2000.0 if c == 0 else min(c / 4.0, longest / 2000.0)
    rep.spacing = spacing
    for i, leg in enumerate(legs):
        where = f"legs[{i}]"
        dom = leg["domain"]
        if dom.get("shape") != "superellipse" or float(dom["exponent"]) < 2:
            bad(f"{where}.domain is not a superellipse with p ≥ 2: {dom}")
            continue
        pts = superellipse_boundary(dom, spacing)
        rep.samples += len(pts)
        dist = obs.distance(pts)
        margin = float(dist.min()) - c
        rep.min_margin = min(rep.min_margin, margin)
        if margin < -spacing / 2:
            k = int(np.argmin(dist))
            bad(f"{where}.domain boundary at {pts[k].round(6).tolist()} is {dist[k]:.6g} "
                f"from an obstacle or wall (clearance {c:g}, sample spacing {spacing:.3g})")
        inside = [obs.centers, obs.vertices]
        for kind, arr in zip(("circle centre", "obstacle vertex"), inside, strict=True):
            if len(arr):
                f = _level(dom, arr)
                if np.any(f < 1.0):
                    bad(f"{where}.domain holds a {kind} at "
                        f"{arr[int(np.argmin(f))].round(6).tolist()}")
        for key in ("start", "goal"):
            ball = leg[key]
            pts_b = np.vstack([ball["center"],
                               _circle_points(ball["center"], float(ball["radius"]))])
            f = _level(dom, pts_b)
            if not np.all(f < 1.0):
                bad(f"{where}.{key} set is not inside the domain (max F = {f.max():.9g})")
    path = np.asarray(plan["path"], dtype=float)
    if not (np.array_equal(path[0], np.asarray(mission.start[:2], dtype=float))
            and np.array_equal(path[-1], np.asarray(mission.goal, dtype=float))):
        bad("the path does not run from the start to the goal")
    for a, b in zip(path[:-1], path[1:], strict=True):
        n = max(2, int(math.ceil(np.linalg.norm(b - a) / spacing)) + 1)
        seg = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
        dist = obs.distance(seg)
        if float(dist.min()) < c - spacing / 2:
            k = int(np.argmin(dist))
            bad(f"path segment {a.round(4).tolist()}→{b.round(4).tolist()} comes within "
                f"{dist[k]:.6g} of an obstacle at {seg[k].round(6).tolist()}")


def _check_tables(plan: dict, rep: CheckReport, tables_dir) -> None:
    from navtool.io.catalog_file import Catalog
    from navtool.io.plan_file import load_placed_legs

    bad = rep.problems.append
    catalog = Catalog.open(tables_dir)
    ids = {e.id: e for e in catalog.entries}
    missing = False
    for i, leg in enumerate(plan["legs"]):
        t = leg["table"]
        if t["id"] not in ids:
            bad(f"legs[{i}].table {t['id']!r} is not in the catalog")
            missing = True
        elif ids[t["id"]].sha256 != t["sha256"]:
            bad(f"legs[{i}].table.sha256 differs from the catalog's")
            missing = True
    if missing:
        return
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "plan.json"
        path.write_text(json.dumps(plan, allow_nan=False))
        try:
            _, _, _, placed = load_placed_legs(path, tables_dir)
        except Exception as exc:  # noqa: BLE001 - report, don't hide
            bad(f"load_placed_legs failed: {type(exc).__name__}: {exc}")
            return
    for i, (leg, pt) in enumerate(zip(plan["legs"], placed, strict=True)):
        dom = pt.domain()
        want = leg["domain"]
        scale = max(want["semi_axes"])
        ok = (np.allclose(dom.center, want["center"], rtol=0, atol=1e-9 * scale)
              and np.allclose(dom.semi_axes, want["semi_axes"], rtol=1e-9, atol=0)
              and math.isclose(dom.exponent, want["exponent"], rel_tol=1e-12))
        if "angle" in want and len(want["center"]) == 2:
            ok = ok and abs(math.remainder(dom.angle - want["angle"], 2 * math.pi)) < 1e-9
        if not ok:
            bad(f"legs[{i}]: the placed table's domain differs from the plan's")
        cost = leg.get("expected_cost")
        q0 = np.asarray(leg["start"]["center"], dtype=float)
        if pt.table.leg.model == "dubins":  # the car starts facing along the leg
            q0 = np.append(q0, pt.transform.angle)
        law = leg["law"]
        if not 0.0 <= law["margin"] <= plan["law"]["margin"] * (1 + 1e-12):
            bad(f"legs[{i}].law.margin = {law['margin']} outside [0, plan margin]")
        if law["table"] is not None:
            lt = pt.law.leg
            ell_law = pt.transform.scale / pt.law_scale
            world_axes = np.asarray(lt.semi_axes) * ell_law
            want_axes = np.asarray(dom.semi_axes) - law["margin"]
            goal_world = pt.transform.offset + ell_law * (
                pt.transform.matrix @ np.asarray(lt.goal_center))
            gc0, gr0 = pt.goal()
            if not (np.allclose(world_axes, want_axes, rtol=1e-9, atol=1e-12 * scale)
                    and np.allclose(goal_world, gc0, rtol=0, atol=1e-9 * scale)
                    and math.isclose(lt.goal_radius * ell_law, gr0, rel_tol=1e-9)):
                bad(f"legs[{i}]: the law table is not the margin-shrunk domain")
        g0 = float(pt.law_success(q0[None])[0])
        want_cost = -math.log(g0) if g0 > 0 else None
        if not ((cost is None and want_cost is None) or (
                cost is not None and want_cost is not None
                and math.isclose(cost, want_cost, rel_tol=1e-9, abs_tol=1e-12))):
            bad(f"legs[{i}].expected_cost = {cost} but −log g_δ at the start waypoint is "
                f"{want_cost}")
        gc, gr = pt.goal()
        if not (np.allclose(gc, leg["goal"]["center"], rtol=0, atol=1e-9 * scale)
                and math.isclose(gr, leg["goal"]["radius"], rel_tol=1e-9)):
            bad(f"legs[{i}]: the placed table's goal set differs from the plan's")


def leg_margins(plan: dict, mission, spacing: float) -> list[float]:
    """Per leg of a 2-D plan: min over ∂D_i samples of (distance to obstacles − c)."""
    obs = _Obstacles2D.of_mission(mission)
    return [float(obs.distance(superellipse_boundary(leg["domain"], spacing)).min())
            - obs.clearance for leg in plan["legs"]]


def assert_plan_ok(plan: dict, mission, **kwargs) -> CheckReport:
    """:func:`check_plan`, raising ``AssertionError`` that lists every problem."""
    rep = check_plan(plan, mission, **kwargs)
    assert not rep.problems, "plan fails the independent check:\n  " + "\n  ".join(
        rep.problems)
    return rep
