"""Route tools on the clearance raster: connectivity answers, certified grid paths,
centring, shortcuts, and the one-scan rung search of fit_legs (navtool.core.clearance,
navtool.core.path_centering, navtool.core.domains.lowest_rung).

Every answer is checked against the exact free space: "surely connected" must come with a
free path, "cannot connect" must hold for a wall that closes the passage, and the
centred route must stay free while moving toward the corridor's middle.
"""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from navtool.core.domains import ShapeGroup, lowest_rung, place_leg
from navtool.core.free_space import FreeSpace2D
from navtool.core.path_centering import center_route, resample_polyline, shortcut_polyline
from navtool.core.tables import CanonicalLeg

BOX = shapely.box(0.0, 0.0, 10.0, 10.0)


def wall_space(gap: float, clearance: float = 0.2) -> FreeSpace2D:
    """A wall at x ∈ [4.9, 5.1] across the box with an opening of width ``gap`` at y = 5."""
    lower = shapely.box(4.9, 0.0, 5.1, 5.0 - gap / 2)
    upper = shapely.box(4.9, 5.0 + gap / 2, 5.1, 10.0)
    return FreeSpace2D(BOX, [], [lower, upper], clearance)


def all_free(space, pts) -> bool:
    return all(space.segment_free(a, b) for a, b in zip(pts[:-1], pts[1:], strict=True))


def test_open_gap_is_surely_connected_and_the_grid_path_is_free():
    space = wall_space(gap=1.2)  # free width 1.2 − 2c = 0.8 ≫ h
    p, q = np.array([1.0, 1.0]), np.array([9.0, 9.0])
    raster = space.clearance_raster(p)
    c = space.clearance
    assert raster.may_connect(p, q, c) and raster.surely_connected(p, q, c)
    path = raster.certified_path(p, q, c)
    assert path is not None and np.allclose(path[0], p) and np.allclose(path[-1], q)
    assert all_free(space, path)
    short = shortcut_polyline(path, space)
    assert len(short) < len(path) / 10 and all_free(space, short)
    assert np.allclose(short[0], p) and np.allclose(short[-1], q)


def test_closed_gap_cannot_connect():
    # opening 0.3 < 2c = 0.4: no point of the opening is at distance ≥ c from both sides,
    # and the gap minus the clearance band is empty by more than √2 h (h ≤ c/3)
    space = wall_space(gap=0.3)
    p, q = np.array([1.0, 1.0]), np.array([9.0, 9.0])
    raster = space.clearance_raster(p)
    c = space.clearance
    assert not raster.may_connect(p, q, c)
    assert not raster.surely_connected(p, q, c)
    assert raster.certified_path(p, q, c) is None
    # the same side is connected
    assert raster.may_connect(p, np.array([1.0, 9.0]), c)


def test_may_connect_is_never_false_when_a_free_path_exists():
    # a free straight segment through the opening proves connectivity: may_connect
    # must say True for every clearance at which that segment is free
    space = wall_space(gap=1.0, clearance=0.1)
    p, q = np.array([1.0, 5.0]), np.array([9.0, 5.0])
    raster = space.clearance_raster(p)
    for c in (0.1, 0.2, 0.3, 0.45):  # the segment y = 5 is 0.5 from both sides
        assert raster.may_connect(p, q, c)


def test_resample_keeps_vertices_and_spacing():
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.5]])
    out = resample_polyline(pts, 0.3)
    steps = np.linalg.norm(np.diff(out, axis=0), axis=1)
    assert steps.max() <= 0.3 + 1e-12
    for v in pts:
        assert np.min(np.linalg.norm(out - v, axis=1)) < 1e-12


def test_centring_moves_a_wall_hugging_route_to_the_middle_and_stays_free():
    corridor = shapely.box(0.0, 0.0, 10.0, 1.2)
    space = FreeSpace2D(corridor, [], [], 0.2)
    route = np.array([[0.5, 0.25], [9.5, 0.25]])  # 0.05 inside the free band
    out = center_route(route, space)
    assert np.allclose(out[0], route[0]) and np.allclose(out[-1], route[-1])
    assert all_free(space, out)
    h = space.clearance_raster(route[0]).h
    mid = out[len(out) // 4: 3 * len(out) // 4]
    # the medial axis is y = 0.6; the raster distance is exact to a cell (h)
    assert np.all(np.abs(mid[:, 1] - 0.6) <= 2 * h)


def test_centring_never_leaves_free_space_in_clutter():
    rng = np.random.default_rng(7)
    circles = [((float(x), float(y)), float(r)) for x, y, r in
               zip(rng.uniform(2, 8, 8), rng.uniform(2, 8, 8), rng.uniform(0.3, 0.7, 8),
                   strict=True)]
    space = FreeSpace2D(BOX, circles, [], 0.15)
    p, q = np.array([0.5, 0.5]), np.array([9.5, 9.5])
    raster = space.clearance_raster(p)
    path = raster.certified_path(p, q, space.clearance)
    assert path is not None
    route = shortcut_polyline(path, space)
    out = center_route(route, space)
    assert all_free(space, out)
    dist = space.clearance_raster(p).distance

    def smallest_distance(poly):
        pts = resample_polyline(poly, raster.h)
        i, j = raster.cell_of(pts)
        return float(dist[j, i].min())

    # moves are only taken where they land certified or climb the distance field, so
    # the route's worst clearance does not drop by more than the raster's resolution
    assert smallest_distance(out) >= smallest_distance(route) - 2 * raster.h


def _groups():
    legs = [CanonicalLeg("single-integrator", 2, (1.0, b), p, (0.55, 0.0), 0.15)
            for b in (0.5, 1.0) for p in (2.0, 4.0)]
    return [ShapeGroup(leg, (k,)) for k, leg in enumerate(legs)]


@pytest.mark.parametrize("fast", [True, False])
def test_lowest_rung_agrees_with_placing_rung_by_rung(fast):
    rng = np.random.default_rng(3)
    circles = [((float(x), float(y)), float(r)) for x, y, r in
               zip(rng.uniform(1, 9, 10), rng.uniform(1, 9, 10), rng.uniform(0.2, 0.6, 10),
                   strict=True)]
    space = FreeSpace2D(BOX, circles, [], 0.1)
    rungs = [(0.4, 0.2), (0.4, 0.1), (0.2, 0.0), (0.1, 0.0), (0.0, 0.0)]
    pts = rng.uniform(0.5, 9.5, (400, 2))
    pts = pts[space.is_free(pts)]
    checked = 0
    agreed_nonzero = 0
    for a, b in zip(pts[0::2][:40], pts[1::2][:40], strict=False):
        r0 = 0.1
        if np.linalg.norm(b - a) < 0.5 or not space.is_free(a[None])[0]:
            continue
        for grp in _groups():
            k = lowest_rung(space, grp, a, r0, b, 0.5, rungs, (0.0,), fast=fast)
            one_by_one = None
            for idx, (m, f) in enumerate(rungs):
                if place_leg(space, grp, 0, a, r0, b, 0.5, (0.0,), feasibility_only=True,
                             start_margin=m, fast=fast, goal_radius_floor=f):
                    one_by_one = idx
                    break
            assert k == one_by_one
            checked += 1
            agreed_nonzero += k is not None and k > 0
    assert checked >= 100 and agreed_nonzero >= 1


def test_discrete_curvature_of_a_sampled_circle_is_exact():
    # chords of a circle of radius R at angle Δ: turning angle Δ over chord 2R sin(Δ/2)
    from navtool.core.path_centering import polyline_curvature

    r, delta = 0.7, 0.2
    phi = np.arange(0.0, 1.5, delta)
    pts = r * np.column_stack([np.cos(phi), np.sin(phi)])
    want = delta / (2.0 * r * np.sin(delta / 2.0))
    assert np.allclose(polyline_curvature(pts), want, rtol=1e-12)


def test_limit_curvature_rounds_a_corner_within_the_bound_and_stays_free():
    from navtool.core.path_centering import (
        limit_curvature,
        polyline_curvature,
        polyline_headings,
    )

    space = FreeSpace2D(BOX, [], [], 0.1)
    corner = resample_polyline(np.array([[1.0, 1.0], [5.0, 1.0], [5.0, 5.0]]), 0.05)
    kmax = 1.0 / 0.4
    out, ok = limit_curvature(corner, kmax, space, start_heading=0.0)
    assert ok and all_free(space, out)
    assert np.allclose(out[0], corner[0]) and np.allclose(out[-1], corner[-1])
    lead = out[0] - np.linalg.norm(out[1] - out[0]) * np.array([1.0, 0.0])
    assert polyline_curvature(np.vstack([lead, out])).max() <= kmax * (1 + 1e-9)
    head = polyline_headings(out, 0.0)
    assert head[0] == 0.0 and abs(head[-1] - np.pi / 2) < 0.05
    # a bound not met within the iteration budget is reported: a 0.5 m wide U-turn
    # asked for a 5 m turning radius, 50 half steps
    u_turn = resample_polyline(np.array([[1.0, 1.0], [9.0, 1.0], [9.0, 1.5],
                                         [1.0, 1.5]]), 0.05)
    _, ok = limit_curvature(u_turn, 1.0 / 5.0, space, start_heading=0.0, iterations=50)
    assert not ok
