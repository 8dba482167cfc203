"""OMPL adapter: free paths on real maps (checked independently), repeatability, errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import shapely
from conftest import MAPS
from scipy.spatial import cKDTree

from navtool.core.free_space import FreeSpace1D, FreeSpace2D
from navtool.errors import PlanningError
from navtool.io.maps import (
    load_map,
    load_movingai_scen,
    movingai_cell_center,
    occupancy_to_geometry,
)
from navtool.io.mission import load_mission
from navtool.io.ompl_planner import available_planners, plan_path

REPO = Path(__file__).resolve().parents[1]
needs_maps = pytest.mark.skipif(not MAPS.is_dir(),
                                reason="../shared/maps not present beside the clone")


def independent_check(grid, waypoints: np.ndarray, clearance: float) -> None:
    """Dense samples (spacing ρ/20) of every segment vs the raw grid's blocked cells.

    Every sample must lie in the map, at distance ≥ c from the map's edge and from every
    blocked cell square (exact point–square distance); a violation deeper than ρ/40
    anywhere on a segment is caught.
    """
    rho = grid.resolution
    blocked = np.argwhere(grid.blocked_mask())          # (row, col)
    corners = blocked[:, ::-1].astype(float)            # lower-left corners (col, row)
    tree = cKDTree(corners + 0.5)                       # centres in cell units
    k = min(16, len(corners))
    for a, b in zip(waypoints[:-1], waypoints[1:], strict=True):
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / (rho / 20))) + 1)
        pts = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
        cells = grid.to_cells(pts)                      # (col, row) in cell units
        assert np.all(cells >= 0) and np.all(cells[:, 0] <= grid.cols) \
            and np.all(cells[:, 1] <= grid.rows)
        edge = np.minimum.reduce([cells[:, 0], cells[:, 1], grid.cols - cells[:, 0],
                                  grid.rows - cells[:, 1]]) * rho
        assert edge.min() >= clearance * (1 - 1e-9)
        dc, idx = tree.query(cells, k=k)
        sq = corners[idx]                                # (n, k, 2)
        gap = np.maximum(np.maximum(sq - cells[:, None], cells[:, None] - (sq + 1)), 0.0)
        dsq = np.linalg.norm(gap, axis=2).min(axis=1)    # exact distance to the k squares
        # any other square has its centre ≥ dc[:, -1] away, so lies ≥ dc[:, -1] − √½ away
        assert np.all((dc[:, -1] - np.sqrt(0.5) >= dsq) | (dc[:, -1] - np.sqrt(0.5)
                                                           >= clearance / rho))
        assert dsq.min() * rho >= clearance * (1 - 1e-9)


def map_pairs(space, grid, rng, count: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Seeded start/goal pairs: free map cell centres, same component, ≥ 1/3 map apart."""
    free = np.argwhere(grid.data == 0)
    centres = grid.to_world(free[:, ::-1] + 0.5)
    ok = space.is_free(centres)
    centres = centres[ok]
    span = float(np.max(np.ptp(centres, axis=0)))
    pairs = []
    while len(pairs) < count:
        s, g = centres[rng.choice(len(centres), 2, replace=False)]
        if np.linalg.norm(s - g) < span / 3:
            continue
        if space.component_id(s) == space.component_id(g):
            pairs.append((s, g))
    return pairs


@pytest.mark.parametrize("map_name, clearance, seed", [
    pytest.param("turtlebot3_world/map.yaml", 0.1, 1, marks=needs_maps),
    pytest.param("nav2_depot/depot.yaml", 0.15, 2, marks=needs_maps),
    ("office", 0.15, 3),
    ("cluttered", 0.1, 4),
])
def test_nav2_maps(map_name, clearance, seed, generated_maps):
    grid = load_map(generated_maps.get(map_name, MAPS / map_name))
    space = FreeSpace2D(grid.extent(), [], [occupancy_to_geometry(grid)], clearance)
    rng = np.random.default_rng(seed)
    for s, g in map_pairs(space, grid, rng, 3):
        path = plan_path(space, s, g, planner="rrtconnect", iterations=5000, seed=seed,
                         goal_tolerance=0.0)
        w = path.waypoints
        np.testing.assert_array_equal(w[0], s)
        np.testing.assert_array_equal(w[-1], g)
        assert path.length >= np.linalg.norm(g - s) * (1 - 1e-12)
        assert path.length == pytest.approx(np.sum(np.linalg.norm(np.diff(w, axis=0), axis=1)))
        independent_check(grid, w, clearance)


@pytest.mark.parametrize("which", [pytest.param("arena", marks=needs_maps), "generated"])
def test_movingai_scenarios(which, generated_maps):
    if which == "arena":
        map_path = MAPS / "movingai_arena" / "arena.map"
        scen_path = map_path.with_name("arena.map.scen")
    else:
        map_path, scen_path = generated_maps["movingai"], generated_maps["movingai_scen"]
    grid = load_map(map_path)
    clearance = 0.1
    space = FreeSpace2D(grid.extent(), [], [occupancy_to_geometry(grid)], clearance)
    scen = load_movingai_scen(scen_path)
    rng = np.random.default_rng(5)
    picked = rng.choice(len(scen), min(10, len(scen)), replace=False)
    planned = 0
    for k in picked:
        s = movingai_cell_center(grid, *scen[k].start)
        g = movingai_cell_center(grid, *scen[k].goal)
        if space.component_id(s) != space.component_id(g):
            continue  # an octile diagonal squeeze closed by the clearance
        path = plan_path(space, s, g, planner="rrtconnect", iterations=5000, seed=1,
                         goal_tolerance=0.0)
        independent_check(grid, path.waypoints, clearance)
        # octile optimum ≥ Euclidean any-angle optimum ≥ straight line; ours is a free path
        assert path.length >= np.linalg.norm(g - s) * (1 - 1e-12)
        planned += 1
    assert planned >= 0.8 * len(picked)


def two_disks_space():
    return FreeSpace2D(shapely.box(0, 0, 10, 10), [((3.5, 4.0), 1.5), ((6.8, 6.2), 1.3)],
                       [], 0.1)


@pytest.mark.parametrize("planner", available_planners())
def test_every_planner_repeatable_and_free(planner):
    space = two_disks_space()
    s, g = np.array([1.0, 1.0]), np.array([9.0, 9.0])
    a = plan_path(space, s, g, planner=planner, iterations=400, seed=7, goal_tolerance=0.0)
    b = plan_path(space, s, g, planner=planner, iterations=400, seed=7, goal_tolerance=0.0)
    np.testing.assert_array_equal(a.waypoints, b.waypoints)
    assert a.iterations_used == b.iterations_used <= 400
    for p, q in zip(a.waypoints[:-1], a.waypoints[1:], strict=True):
        assert space.segment_free(p, q)
        # independent: exact distance from the segment to each disk centre
        seg = shapely.LineString([p, q])
        assert seg.distance(shapely.Point(3.5, 4.0)) >= 1.6 * (1 - 1e-12)
        assert seg.distance(shapely.Point(6.8, 6.2)) >= 1.4 * (1 - 1e-12)
    assert a.length >= np.hypot(8, 8)


def test_no_stdout(capfd):
    space = two_disks_space()
    plan_path(space, [1.0, 1.0], [9.0, 9.0], planner="rrtstar", iterations=300, seed=2,
              goal_tolerance=0.0)
    plan_path(space, [1.0, 1.0], [9.0, 9.0], planner="rrtstar", iterations=300, seed=2,
              goal_tolerance=0.0)  # a second seeding would log an error
    out, err = capfd.readouterr()
    assert out == ""
    assert err == ""


def test_errors():
    wall = FreeSpace2D(shapely.box(0, 0, 10, 10), [], [shapely.box(4.0, -1.0, 4.5, 11.0)], 0.0)
    with pytest.raises(PlanningError, match=r"no path from \(1, 1\) to \(9, 9\) within 300 "
                                            r"iterations of rrtconnect; try more"):
        plan_path(wall, [1.0, 1.0], [9.0, 9.0], planner="rrtconnect", iterations=300,
                  seed=1, goal_tolerance=0.0)
    space = two_disks_space()
    with pytest.raises(PlanningError, match="unknown planner"):
        plan_path(space, [1, 1], [9, 9], planner="astar", iterations=10, seed=1,
                  goal_tolerance=0.0)
    with pytest.raises(ValueError, match="not free"):
        plan_path(space, [3.5, 4.0], [9, 9], planner="rrtconnect", iterations=10, seed=1,
                  goal_tolerance=0.0)
    with pytest.raises(ValueError, match="coordinates"):
        plan_path(space, [1, 1, 1], [9, 9], planner="rrtconnect", iterations=10, seed=1,
                  goal_tolerance=0.0)


def test_one_d_and_subdivision():
    space = FreeSpace1D(0.0, 4.0, [], 0.0)
    p = plan_path(space, [3.0], [1.0], planner="rrtconnect", iterations=100, seed=1,
                  goal_tolerance=0.0, max_segment=0.5)
    assert p.waypoints[0, 0] == 3.0 and p.waypoints[-1, 0] == 1.0
    assert np.all(np.abs(np.diff(p.waypoints[:, 0])) <= 0.5 + 1e-12)
    assert p.length == pytest.approx(2.0)


@pytest.mark.parametrize("name", ["two_disks", "car_corridor", "particle_1d", "indoor_office"])
def test_shipped_missions_plan(name):
    m = load_mission(REPO / "missions" / f"{name}.toml")
    space = m.free_space()
    d = m.dim
    p = plan_path(space, m.start[:d], m.goal, planner=m.planner.name,
                  iterations=m.planner.iterations,
                  seed=m.planner.seed, goal_tolerance=0.0)
    for a, b in zip(p.waypoints[:-1], p.waypoints[1:], strict=True):
        assert space.segment_free(a, b)
    if m.occupancy is not None:
        independent_check(m.occupancy, p.waypoints, m.clearance)


def test_exact_validator_near_wall_and_tolerance():
    space = two_disks_space()
    # start 0.01 from the clearance band: not free at c + h, so the exact validator runs
    s = np.array([0.11, 0.11])
    p = plan_path(space, s, [9.0, 9.0], planner="rrtconnect", iterations=500, seed=3,
                  goal_tolerance=0.5)
    np.testing.assert_array_equal(p.waypoints[0], s)
    np.testing.assert_array_equal(p.waypoints[-1], [9.0, 9.0])  # exact goal despite tolerance
    for a, b in zip(p.waypoints[:-1], p.waypoints[1:], strict=True):
        seg = shapely.LineString([a, b])
        assert seg.distance(shapely.Point(3.5, 4.0)) >= 1.6 * (1 - 1e-12)
        assert seg.distance(shapely.Point(6.8, 6.2)) >= 1.4 * (1 - 1e-12)
        assert np.all(np.minimum(a, b) >= 0.1 - 1e-12) and np.all(np.maximum(a, b) <= 9.9)


def test_three_d():
    from navtool.core.free_space import FreeSpace3D

    space = FreeSpace3D((0, 0, 0), (4, 4, 4), [((2.0, 2.0, 2.0), 1.0)],
                        [((0.0, 2.5, 0.0), (1.5, 3.0, 4.0))], 0.1)
    s, g = np.array([0.5, 0.5, 0.5]), np.array([3.5, 3.5, 3.5])
    p = plan_path(space, s, g, planner="rrtconnect", iterations=2000, seed=1,
                  goal_tolerance=0.0)
    for a, b in zip(p.waypoints[:-1], p.waypoints[1:], strict=True):
        # independent: point–segment distance to the sphere centre, dense box samples
        t = np.clip(np.dot([2, 2, 2] - a, b - a) / max(np.dot(b - a, b - a), 1e-300), 0, 1)
        assert np.linalg.norm(a + t * (b - a) - 2.0) >= 1.1 * (1 - 1e-12)
        pts = a + np.linspace(0, 1, 2001)[:, None] * (b - a)
        gap = np.maximum(np.maximum([0.0, 2.5, 0.0] - pts, pts - [1.5, 3.0, 4.0]), 0)
        assert np.linalg.norm(gap, axis=1).min() >= 0.1 * (1 - 1e-9)
        assert np.all(pts >= 0.1 - 1e-12) and np.all(pts <= 3.9 + 1e-12)


def test_passage_between_c_and_c_plus_h():
    # a slit of width 0.25 in a wall, clearance 0.1: free width 0.05 < 2h = 0.1, so only
    # the exact retry can pass it
    wall = [shapely.box(4.0, 0.0, 4.5, 4.875), shapely.box(4.0, 5.125, 4.5, 10.0)]
    space = FreeSpace2D(shapely.box(0, 0, 10, 10), [], wall, 0.1)
    p = plan_path(space, [1.0, 5.0], [9.0, 5.0], planner="rrtconnect", iterations=3000,
                  seed=1, goal_tolerance=0.0)
    for a, b in zip(p.waypoints[:-1], p.waypoints[1:], strict=True):
        seg = shapely.LineString([a, b])
        assert min(seg.distance(w) for w in wall) >= 0.1 * (1 - 1e-12)
    assert p.length < 9.0


def test_dubins_route_honours_the_start_heading_and_the_turning_radius():
    import math

    from navtool.io.mission import load_mission
    from navtool.io.ompl_planner import plan_path

    mission = load_mission(REPO / "missions" / "car_corridor.toml")
    space = mission.free_space()
    r = mission.vehicle.speed / mission.vehicle.input_bound
    start, goal = mission.start, mission.goal
    path = plan_path(space, start[:2], goal, planner="rrtstar", iterations=1500, seed=2,
                     goal_tolerance=0.0, turning_radius=r, space_kind="dubins",
                     start_heading=float(start[2]))
    assert path.space_kind == "dubins" and path.headings is not None
    pts, head = path.waypoints, path.headings
    np.testing.assert_allclose(pts[0], start[:2], atol=1e-12)
    np.testing.assert_allclose(pts[-1], goal, atol=1e-9)
    assert math.isclose(head[0], start[2], abs_tol=1e-9)
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        assert space.segment_free(a, b)
    # forward motion along the headings, curvature ≤ 1/r (chords of arcs: the heading
    # turns by at most (chord/r)·(1 + a little) between samples)
    step = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    turn = np.abs(np.angle(np.exp(1j * np.diff(head))))
    assert np.all(turn <= step / r * 1.05 + 1e-9)
    along = np.cos(head[:-1]) * np.diff(pts[:, 0]) + np.sin(head[:-1]) * np.diff(pts[:, 1])
    assert np.all(along >= -1e-9)
