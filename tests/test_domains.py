"""Waypoints and maximal domains (navtool.core.domains).

The fitted legs are checked independently of the code that fits them: domains against
the obstacles by dense boundary samples with exact point distances (a sample closer
than c proves a violation; the resolution of that check is the largest chord between
samples), goal sets against domains by dense samples of the ball boundaries, and the
chain of waypoints and radii against the placement rule.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from navtool.core.domains import (
    DEFAULT_MAX_GOAL_FACTOR,
    ball_vertices,
    dedupe_shapes,
    fit_legs,
    place_leg,
)
from navtool.core.free_space import FreeSpace1D, FreeSpace2D, FreeSpace3D
from navtool.core.superellipse import Superellipse
from navtool.core.tables import CanonicalLeg
from navtool.errors import GeometryError

BOX = shapely.box(0.0, 0.0, 10.0, 10.0)


def shapes_2d():
    return [CanonicalLeg("single-integrator", 2, (1.0, b), p, (0.5, 0.0), 0.1)
            for b in (0.4, 0.7) for p in (2.0, 4.0)]


def polar_boundary(domain: Superellipse, n: int) -> np.ndarray:
    phi = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    a, b = domain.semi_axes
    p = domain.exponent
    r = (np.abs(np.cos(phi) / a) ** p + np.abs(np.sin(phi) / b) ** p) ** (-1.0 / p)
    return np.asarray(domain.center) + np.column_stack(
        [r * np.cos(phi), r * np.sin(phi)]) @ np.asarray(domain.rotation).T


def check_legs(free, legs, waypoints, start, goal, r0, r_n, r_max, obstacle_points):
    """Independent checks of a fitted mission (see the module docstring)."""
    c = free.clearance
    assert np.allclose(waypoints[0], start, atol=0) and np.allclose(waypoints[-1], goal,
                                                                    atol=0)
    assert len(waypoints) == len(legs) + 1
    assert legs[0].start_radius == r0
    for i, leg in enumerate(legs):
        assert leg.index == i + 1
        assert np.array_equal(leg.start_center, waypoints[i])
        assert np.array_equal(leg.goal_center, waypoints[i + 1])
        if i > 0:
            assert leg.start_radius == legs[i - 1].goal_radius
        cap = r_n if i == len(legs) - 1 else r_max
        assert 0 < leg.goal_radius <= cap * (1 + 1e-12)
        # consecutive goal sets are disjoint (closures)
        gap = np.linalg.norm(np.subtract(leg.goal_center, leg.start_center))
        assert gap > leg.start_radius + leg.goal_radius
        dom = leg.domain
        # D ⊂ free: no boundary sample closer than c (resolution: the largest chord h)
        if dom.dim == 2:
            pts = polar_boundary(dom, 4000)
            assert np.all(free.distance_to_obstacles(pts) >= c)
            h = np.max(np.linalg.norm(np.roll(pts, -1, axis=0) - pts, axis=1))
            assert h < 0.02
            if len(obstacle_points):
                assert not np.any(dom.contains(obstacle_points))
            t = np.linspace(0, 2 * np.pi, 720, endpoint=False)
            ring = np.column_stack([np.cos(t), np.sin(t)])
        else:
            ring = ball_vertices(dom.dim) / np.linalg.norm(ball_vertices(dom.dim), axis=1,
                                                           keepdims=True)
        # G_{i−1} ∪ G_i ⊂ D on dense samples of both spheres
        for ctr, rad in ((leg.start_center, leg.start_radius),
                         (leg.goal_center, leg.goal_radius)):
            assert np.all(dom.level(np.asarray(ctr) + rad * ring) < 1.0)
            assert dom.contains(np.asarray(ctr)[None])[0]
        # the placement maps the canonical goal centre onto the waypoint
        assert np.allclose(leg.transform.to_world(np.array([[0.5] + [0.0] * (dom.dim - 1)])),
                           np.asarray(leg.goal_center)[None], rtol=0, atol=1e-12)


# ----------------------------------------------------------------- property test
@st.composite
def workspaces(draw):
    k = draw(st.integers(2, 4))
    path = np.array([[draw(st.floats(0.8, 9.2)), draw(st.floats(0.8, 9.2))]
                     for _ in range(k)])
    c = draw(st.floats(0.0, 0.2))
    raw = draw(st.lists(st.tuples(st.floats(0.3, 9.7), st.floats(0.3, 9.7),
                                  st.floats(0.1, 1.0), st.booleans()),
                        min_size=0, max_size=7))
    return path, c, raw


@settings(max_examples=30, deadline=None, derandomize=True)
@given(ws=workspaces())
def test_fitted_legs_are_safe_on_random_workspaces(ws):
    path, c, raw = ws
    if np.linalg.norm(path[-1] - path[0]) < 1.0:
        return  # start and goal sets (nearly) overlap: a degenerate mission
    circles, boxes = [], []
    for x, y, r, is_box in raw:
        geom = shapely.box(x - r, y - r / 2, x + r, y + r / 2) if is_box else \
            shapely.Point(x, y).buffer(r)
        # keep only obstacles that leave the polyline free with some room
        if shapely.distance(geom, shapely.LineString(path)) > c + 0.3:
            (boxes if is_box else circles).append(geom if is_box else ((x, y), r))
    free = FreeSpace2D(BOX, circles, boxes, c)
    if not all(free.segment_free(path[i], path[i + 1]) for i in range(len(path) - 1)):
        return  # the polyline touches the outer wall's clearance: not a valid input
    r0, r_n = 0.1, 0.15
    legs, wps = fit_legs(free, path, path[0], path[-1], r0, r_n, shapes_2d())
    pts = [np.array([ctr]) for ctr, _ in circles] + \
        [np.asarray(b.exterior.coords) for b in boxes]
    check_legs(free, legs, wps, path[0], path[-1], r0, r_n,
               DEFAULT_MAX_GOAL_FACTOR * r_n,
               np.concatenate(pts) if pts else np.zeros((0, 2)))


# -------------------------------------------------------------- waypoint counts
def test_open_space_needs_fewer_legs_than_clutter():
    path = np.array([[1.0, 5.0], [9.0, 5.0]])
    open_space = FreeSpace2D(BOX, [], [], 0.1)
    clutter = FreeSpace2D(BOX, [((x, 5.0 + s * 0.75), 0.3)
                                for x, s in ((3.0, 1), (5.0, -1), (7.0, 1))], [], 0.1)
    assert clutter.segment_free(path[0], path[1])
    kw = dict(start_radius=0.1, goal_radius=0.2, shapes=shapes_2d())
    legs_open, wp_open = fit_legs(open_space, path, path[0], path[1], **kw)
    legs_clut, wp_clut = fit_legs(clutter, path, path[0], path[1], **kw)
    check_legs(open_space, legs_open, wp_open, path[0], path[1], 0.1, 0.2, 0.4,
               np.zeros((0, 2)))
    check_legs(clutter, legs_clut, wp_clut, path[0], path[1], 0.1, 0.2, 0.4,
               np.array([[3.0, 5.75], [5.0, 4.25], [7.0, 5.75]]))
    assert len(legs_open) < len(legs_clut)


def test_narrow_passage_raises_geometry_error():
    # a slot of width 0.4 through a wall; clearance 0.15 leaves 0.1 of free width,
    # less than the start set's diameter 0.3: nothing can hold G₀ there.
    wall = [shapely.box(4.0, 0.0, 6.0, 4.8), shapely.box(4.0, 5.2, 6.0, 10.0)]
    free = FreeSpace2D(BOX, [], wall, 0.15)
    start, goal = np.array([4.5, 5.0]), np.array([9.0, 5.0])
    assert free.segment_free(start, goal)
    with pytest.raises(GeometryError, match=r"no domain fits the passage near \(4.5, 5\)"):
        fit_legs(free, np.array([start, goal]), start, goal, 0.15, 0.15, shapes_2d())
    # from outside the slot: with legs no shorter than 0.5 none can cross the wall
    start = np.array([1.0, 5.0])
    with pytest.raises(GeometryError, match="free width"):
        fit_legs(free, np.array([start, goal]), start, goal, 0.15, 0.15, shapes_2d(),
                 min_leg_length=0.5)


def test_single_leg_when_goal_is_in_reach_and_maximality():
    free = FreeSpace2D(BOX, [((5.0, 7.5), 1.0)], [], 0.1)
    start, goal = np.array([3.0, 5.0]), np.array([6.0, 5.0])
    legs, wps = fit_legs(free, np.array([start, goal]), start, goal, 0.1, 0.3, shapes_2d())
    assert len(legs) == 1
    leg = legs[0]
    # maximal: the chosen domain is the largest area among the shapes' largest domains
    groups = dedupe_shapes(shapes_2d())
    areas = []
    for gi, grp in enumerate(groups):
        for pl in place_leg(free, grp, gi, start, 0.1, goal, 0.3):
            areas.append(pl.domain(grp.leg).area())
            # and each is the largest of its shape: 1 % more scale no longer fits
            bigger = Superellipse.make(
                pl.transform.offset, tuple(1.01 * pl.transform.scale * a
                                           for a in grp.leg.semi_axes),
                grp.leg.exponent, rotation=pl.transform.matrix)
            binding = pl.transform.scale * 1.01 * grp.leg.goal_radius > 0.3 or \
                not free.contains_domain(bigger)
            assert binding
    assert leg.objective == pytest.approx(max(areas), rel=1e-12)
    assert leg.objective_kind == "area"


def test_cost_objective_picks_the_cheapest_start():
    free = FreeSpace2D(BOX, [((4.5, 7.0), 0.5)], [], 0.1)
    start, goal = np.array([3.0, 5.0]), np.array([6.0, 5.0])
    shapes = shapes_2d()
    calls = []

    def cost(i, y):
        calls.append(i)
        g0 = np.asarray(shapes[i].goal_center)
        return np.linalg.norm(y - g0, axis=1) * (1.0 + 0.1 * i)  # a stand-in for −log g

    legs, _ = fit_legs(free, np.array([start, goal]), start, goal, 0.1, 0.3, shapes,
                       cost=cost)
    assert len(legs) == 1
    leg = legs[0]
    assert leg.objective_kind == "cost"
    groups = dedupe_shapes(shapes)
    best = math.inf
    for gi, grp in enumerate(groups):
        for pl in place_leg(free, grp, gi, start, 0.1, goal, 0.3):
            y = pl.transform.to_canonical(start[None])
            best = min(best, float(cost(grp.indices[0], y)[0]))
    assert leg.objective == pytest.approx(best, rel=1e-12)
    assert set(calls) <= set(range(len(shapes)))
    # the area objective would have chosen differently here (the cost favours index 0)
    legs_area, _ = fit_legs(free, np.array([start, goal]), start, goal, 0.1, 0.3, shapes)
    assert legs_area[0].shape_index != leg.shape_index


def test_dedupe_by_geometry_keeps_every_table_index():
    car = [CanonicalLeg("dubins", 2, (1.0, 0.6), 4.0, (0.5, 0.0), 0.1, kappa=k)
           for k in (0.5, 1.0, 2.0)]
    groups = dedupe_shapes(car + [CanonicalLeg("dubins", 2, (1.0, 0.4), 4.0, (0.5, 0.0),
                                               0.1, kappa=1.0)])
    assert [g.indices for g in groups] == [(0, 1, 2), (3,)]
    with pytest.raises(ValueError, match="goal ball"):
        dedupe_shapes([CanonicalLeg("single-integrator", 2, (1.0, 0.2), 2.0, (0.5, 0.0),
                                    0.19)])


# --------------------------------------------------------------------- 1-D, 3-D
def test_one_dimensional_legs():
    free = FreeSpace1D(0.0, 10.0, [(6.0, 6.5)], 0.1)
    shapes = [CanonicalLeg("single-integrator", 1, (1.0,), 2.0, (0.5,), 0.1)]
    legs, wps = fit_legs(free, np.array([[1.0], [5.5]]), 1.0, 5.5, 0.05, 0.1, shapes)
    assert wps[0, 0] == 1.0 and wps[-1, 0] == 5.5
    for leg in legs:
        lo = leg.domain.center[0] - leg.domain.semi_axes[0]
        hi = leg.domain.center[0] + leg.domain.semi_axes[0]
        assert lo >= 0.1 and hi <= 5.9  # inside the free interval [0.1, 5.9]
        for ctr, rad in ((leg.start_center[0], leg.start_radius),
                         (leg.goal_center[0], leg.goal_radius)):
            assert lo < ctr - rad and ctr + rad < hi
    with pytest.raises(GeometryError):
        fit_legs(free, np.array([[1.0], [9.0]]), 1.0, 9.0, 0.05, 0.1, shapes)


@pytest.mark.slow
def test_three_dimensional_legs():
    free = FreeSpace3D((0, 0, 0), (10, 10, 10), [((5, 5, 5), 1.5)],
                       [((2, 6, 0), (3, 7, 8))], 0.2)
    shapes = [CanonicalLeg("single-integrator", 3, (1.0, 0.5, 0.5), p, (0.5, 0, 0), 0.1)
              for p in (2.0, 4.0)]
    path = np.array([[1.0, 1.0, 1.0], [8.0, 2.0, 8.0], [9.0, 9.0, 9.0]])
    legs, wps = fit_legs(free, path, path[0], path[-1], 0.1, 0.3, shapes)
    check_legs(free, legs, wps, path[0], path[-1], 0.1, 0.3, 0.6, np.zeros((0, 3)))
    rng = np.random.default_rng(2)
    for leg in legs:
        assert free.contains_domain(leg.domain)
        # samples inside each domain (rejection from its box) are all free
        dom = leg.domain
        r = max(dom.semi_axes)
        pts = np.asarray(dom.center) + rng.uniform(-r, r, (4000, 3))
        pts = pts[dom.contains(pts)]
        assert np.all(free.is_free(pts))


# ------------------------------------------------------------------- a real map
ARENA = str(Path(__file__).resolve().parents[2] / "shared" / "maps" / "movingai_arena"
            / "arena.map")


def load_movingai(path: str) -> tuple[shapely.Polygon, list[shapely.Polygon], np.ndarray]:
    """Blocked cells (@, O, T, W) as unit squares, rows flipped so y points up."""
    with open(path) as fh:
        lines = fh.read().splitlines()
    h = int(lines[1].split()[1])
    w = int(lines[2].split()[1])
    grid = np.array([list(row[:w]) for row in lines[4:4 + h]])
    blocked = np.isin(grid, list("@OTW"))
    cells = [shapely.box(x, h - 1 - y, x + 1, h - y) for y, x in zip(*np.nonzero(blocked),
                                                                     strict=True)]
    union = shapely.union_all(cells)
    polys = list(union.geoms) if hasattr(union, "geoms") else [union]
    return shapely.box(0, 0, w, h), polys, blocked


def grid_path(free, blocked, start_cell, goal_cell):
    """Breadth-first search over free cell centres (8-connected, free segments),
    then greedy shortcutting: a collision-free polyline for the test."""
    h, w = blocked.shape
    def centre(c):
        return np.array([c[0] + 0.5, h - 1 - c[1] + 0.5])
    from collections import deque
    prev = {start_cell: None}
    queue = deque([start_cell])
    while queue:
        cur = queue.popleft()
        if cur == goal_cell:
            break
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                nxt = (cur[0] + dx, cur[1] + dy)
                if nxt in prev or not (0 <= nxt[0] < w and 0 <= nxt[1] < h):
                    continue
                if free.segment_free(centre(cur), centre(nxt)):
                    prev[nxt] = cur
                    queue.append(nxt)
    cells = [goal_cell]
    while prev[cells[-1]] is not None:
        cells.append(prev[cells[-1]])
    pts = [centre(c) for c in reversed(cells)]
    out, i = [pts[0]], 0
    while i < len(pts) - 1:
        j = len(pts) - 1
        while j > i + 1 and not free.segment_free(pts[i], pts[j]):
            j -= 1
        out.append(pts[j])
        i = j
    return np.array(out)


@pytest.mark.slow
@pytest.mark.skipif(not Path(ARENA).is_file(),
                    reason="../shared/maps not present beside the clone")
def test_real_map_movingai_arena():
    bounds, polys, blocked = load_movingai(ARENA)
    free = FreeSpace2D(bounds, [], polys, 0.2)
    # the scenario file's longest entry: (x, y) cells with y counted from the top
    with open(ARENA + ".scen") as fh:
        last = fh.read().splitlines()[-1].split("\t")
    start_cell, goal_cell = (int(last[4]), int(last[5])), (int(last[6]), int(last[7]))
    path = grid_path(free, blocked, start_cell, goal_cell)
    shapes = shapes_2d()
    legs, wps = fit_legs(free, path, path[0], path[-1], 0.2, 0.25, shapes)
    pts = np.concatenate([np.asarray(p.exterior.coords) for p in polys])
    check_legs(free, legs, wps, path[0], path[-1], 0.2, 0.25, 0.5, pts)
    assert len(legs) >= 2
    # the start cell is 1 wide next to the wall: a start set of radius 0.3 plus the
    # clearance 0.2 on both sides needs 1.0, which the exact check refuses
    with pytest.raises(GeometryError, match="free width ≈ 1"):
        fit_legs(free, path, path[0], path[-1], 0.3, 0.25, shapes)


def test_angle_offsets_never_lose_and_can_win():
    # a disk just off the leg's axis: turning the domain away from it helps
    free = FreeSpace2D(BOX, [((4.5, 6.6), 0.6)], [], 0.1)
    start, goal = np.array([3.0, 5.0]), np.array([6.0, 5.0])
    grp = dedupe_shapes(shapes_2d())[1]
    plain = place_leg(free, grp, 1, start, 0.1, goal, 0.3, fast=False)
    turned = place_leg(free, grp, 1, start, 0.1, goal, 0.3,
                       angle_offsets=(0.0, -0.15, 0.15), fast=False)
    assert len(plain) == 1 and plain[0].transform.angle == pytest.approx(0.0, abs=1e-12)
    best_plain = plain[0].scale_max
    best_turned = max(p.scale_max for p in turned)
    assert best_turned >= best_plain
    assert best_turned > 1.01 * best_plain
    for p in turned:
        assert free.contains_domain(p.domain(grp.leg))
        np.testing.assert_allclose(p.transform.to_world(np.array([[0.5, 0.0]]))[0], goal,
                                   rtol=0, atol=1e-12)


def test_max_leg_cost_shortens_legs():
    free = FreeSpace2D(BOX, [], [], 0.1)
    shapes = shapes_2d()

    def cost(i, y):  # grows with the canonical distance from the goal centre
        return 4.0 * np.linalg.norm(y - np.asarray(shapes[i].goal_center), axis=1)

    path = np.array([[1.0, 5.0], [9.0, 5.0]])
    free_legs, _ = fit_legs(free, path, path[0], path[1], 0.1, 0.2, shapes, cost=cost)
    assert max(leg.objective for leg in free_legs) > 4.0
    bounded, wps = fit_legs(free, path, path[0], path[1], 0.1, 0.2, shapes, cost=cost,
                            max_leg_cost=4.0)
    assert all(leg.objective <= 4.0 for leg in bounded)
    assert len(bounded) > len(free_legs)
    check_legs(free, bounded, wps, path[0], path[1], 0.1, 0.2, 0.4, np.zeros((0, 2)))
    with pytest.raises(ValueError, match="cost function"):
        fit_legs(free, path, path[0], path[1], 0.1, 0.2, shapes, max_leg_cost=1.0)
