"""Free space and exact domain containment (navtool.core.free_space, navtool.core.convex).

Exactness is tested three ways: (1) analytic tangencies, where the nearest point of a
domain to an obstacle is known by symmetry, moved by ±δ far below any sampling error;
(2) an obstacle vertex that touches the true curve between the sample points of a
polygon through ∂D (the polygon "fits", the domain does not); (3) a slow, obvious check
written here — dense boundary samples with exact point distances — whose sampling error
bound is stated and only decisive cases are compared.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from navtool.core.convex import ConvexBody
from navtool.core.free_space import (
    BUFFER_FACTOR,
    FreeSpace1D,
    FreeSpace2D,
    FreeSpace3D,
)
from navtool.core.superellipse import Superellipse
from navtool.core.transforms import rotation_aligning_x

BOX = shapely.box(0.0, 0.0, 10.0, 10.0)


def polar_boundary(domain: Superellipse, n: int) -> np.ndarray:
    """Points of ∂D at n polar angles: r(φ) = (|cos φ/a|^p + |sin φ/b|^p)^(-1/p)."""
    phi = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    a, b = domain.semi_axes
    p = domain.exponent
    r = (np.abs(np.cos(phi) / a) ** p + np.abs(np.sin(phi) / b) ** p) ** (-1.0 / p)
    body = np.column_stack([r * np.cos(phi), r * np.sin(phi)])
    return np.asarray(domain.center) + body @ np.asarray(domain.rotation).T


def slow_contains(free: FreeSpace2D, domain: Superellipse, n: int = 6000,
                  obstacle_points: np.ndarray | None = None):
    """Obvious check: ∂D samples must be ≥ c from obstacles, no obstacle point inside D.

    dist(·, obstacles) is 1-Lipschitz and every point of ∂D lies within h (the largest
    chord between consecutive samples; a convex arc turning less than π/2 between
    samples is shorter than √2·chord) of a sample, so
    min_∂D dist ≥ min_samples dist − h. Returns True/False when decisive, else None.
    """
    pts = polar_boundary(domain, n)
    h = float(np.max(np.linalg.norm(np.roll(pts, -1, axis=0) - pts, axis=1)))
    d = free.distance_to_obstacles(pts)
    c = free.clearance
    centre_free = bool(free.distance_to_obstacles(np.array([domain.center]))[0] >= c)
    inside = False
    if obstacle_points is not None and len(obstacle_points):
        inside = bool(np.any(domain.contains(obstacle_points)))
    if d.min() < c or not centre_free or inside:
        return False
    if d.min() - h >= c:
        return True
    return None


def normal_at(domain: Superellipse, body_pt: np.ndarray) -> np.ndarray:
    """World unit outward normal of ∂D at a body-frame boundary point (∇F direction)."""
    a = np.asarray(domain.semi_axes)
    p = domain.exponent
    g = np.sign(body_pt) * np.abs(body_pt / a) ** (p - 1) / a
    n = np.asarray(domain.rotation) @ g
    return n / np.linalg.norm(n)


# ----------------------------------------------------------- analytic tangencies
@pytest.mark.parametrize("p", [2.0, 4.0, 8.0])
@pytest.mark.parametrize("angle", [0.0, 0.7, -2.1])
@pytest.mark.parametrize("delta", [1e-7, 1e-4])
def test_disk_on_axis_at_r_plus_c_plus_minus_delta(p, angle, delta):
    # a point on a symmetry axis of a convex symmetric set projects onto that axis, so
    # the nearest point of D to a disk centred on the major axis is the tip (a, 0).
    c, r = 0.2, 1.0
    dom = Superellipse.make((3.0, 5.0), (1.5, 0.6), p, angle=angle)
    u = np.array([math.cos(angle), math.sin(angle)])
    for sign, expected in ((+1, True), (-1, False)):
        centre = np.asarray(dom.center) + (1.5 + r + c + sign * delta) * u
        free = FreeSpace2D(BOX, [(tuple(centre), r)], [], c)
        assert free.contains_domain(dom) is expected
        margin = free.domain_margin(dom)
        assert (margin >= 0) is expected
        if expected:
            # the lower bound is tight: within 1e-9 of the exact distance − c = δ
            assert abs(margin - delta) < 1e-9


@pytest.mark.parametrize("p", [2.0, 8.0])
def test_wall_tangency_with_rotated_domain(p):
    # the extent of a rotated superellipse along x is its support function h(e_x):
    # the wall x = 10 with clearance c touches D exactly when cx + h(e_x) = 10 − c.
    c = 0.25
    free = FreeSpace2D(BOX, [], [], c)
    base = Superellipse.make((0.0, 5.0), (2.0, 1.0), p, angle=0.4)
    h = float(ConvexBody.of_domain(base).support(np.array([1.0, 0.0])))
    for delta, expected in ((1e-8, True), (-1e-8, False)):
        dom = Superellipse.make((10.0 - c - h - delta, 5.0), (2.0, 1.0), p, angle=0.4)
        assert free.contains_domain(dom) is expected


@pytest.mark.parametrize("p", [4.0, 8.0])
def test_vertex_between_boundary_samples_is_caught(p):
    # A triangle's vertex sits at distance c − δ from the true curve, at a boundary
    # point halfway between two of 64 sample points: the polygon through the samples
    # keeps more than c from the triangle, the true domain does not.
    c, delta = 0.1, 1e-3
    dom = Superellipse.make((5.0, 5.0), (2.0, 1.0), p, angle=0.3)
    n = 64
    t_mid = (3 + 0.5) * 2 * np.pi / n  # between samples 3 and 4 of Superellipse.boundary
    e = 2.0 / p
    body = np.array([2.0 * np.sign(np.cos(t_mid)) * abs(np.cos(t_mid)) ** e,
                     1.0 * np.sign(np.sin(t_mid)) * abs(np.sin(t_mid)) ** e])
    x_star = np.asarray(dom.center) + np.asarray(dom.rotation) @ body
    nrm = normal_at(dom, body)
    tangent = np.array([-nrm[1], nrm[0]])

    def triangle(gap):
        v = x_star + gap * nrm  # nearest point of D to v is x_star (v on its normal)
        return shapely.Polygon([v, v + 2 * nrm + 0.3 * tangent, v + 2 * nrm - 0.3 * tangent])

    sampled = shapely.Polygon(dom.boundary(n))
    for gap, expected in ((c - delta, False), (c + delta, True)):
        tri = triangle(gap)
        free = FreeSpace2D(BOX, [], [tri], c)
        if not expected:
            assert shapely.distance(sampled, tri) > c  # the sampled polygon "fits"
        assert free.contains_domain(dom) is expected
        assert slow_contains(free, dom, obstacle_points=np.asarray(tri.exterior.coords)) \
            in (expected, None)


def test_obstacle_inside_domain_is_rejected():
    dom = Superellipse.make((5.0, 5.0), (3.0, 2.0), 4.0)
    assert not FreeSpace2D(BOX, [((5.5, 5.0), 0.2)], [], 0.1).contains_domain(dom)
    assert not FreeSpace2D(BOX, [], [shapely.box(4, 4.5, 4.5, 5)], 0.1).contains_domain(dom)
    # inside a hole of a polygon obstacle is fine; crossing the hole's rim is not
    ring = shapely.box(1, 1, 9, 9).difference(shapely.box(1.5, 2.5, 8.5, 7.5))
    assert FreeSpace2D(BOX, [], [ring], 0.1).contains_domain(dom)
    big = Superellipse.make((5.0, 5.0), (3.45, 2.0), 4.0)
    assert not FreeSpace2D(BOX, [], [ring], 0.1).contains_domain(big)


# ------------------------------------------------------------- slow comparison
obstacle_sets = st.lists(
    st.tuples(st.floats(0.5, 9.5), st.floats(0.5, 9.5), st.floats(0.05, 1.2),
              st.booleans()),
    min_size=1, max_size=5)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(obs=obstacle_sets, cx=st.floats(2, 8), cy=st.floats(2, 8),
       a=st.floats(0.3, 2.5), ratio=st.floats(0.2, 1.0), p=st.floats(2.0, 10.0),
       angle=st.floats(-math.pi, math.pi), c=st.floats(0.0, 0.4))
def test_containment_agrees_with_dense_sampling(obs, cx, cy, a, ratio, p, angle, c):
    circles = [((x, y), r) for x, y, r, is_box in obs if not is_box]
    boxes = [shapely.box(x - r, y - 0.5 * r, x + r, y + 0.5 * r)
             for x, y, r, is_box in obs if is_box]
    free = FreeSpace2D(BOX, circles, boxes, c)
    dom = Superellipse.make((cx, cy), (a, a * ratio), p, angle=angle)
    pts = [np.array([ctr]) for ctr, _ in circles]
    pts += [np.asarray(b.exterior.coords) for b in boxes]
    slow = slow_contains(free, dom, obstacle_points=np.concatenate(pts))
    fast = free.contains_domain(dom)
    if slow is not None:
        assert fast is slow
    margin = free.domain_margin(dom)
    if fast:
        assert margin >= 0
        # margin is a lower bound on the distance minus c: no sample may beat it
        d = free.distance_to_obstacles(polar_boundary(dom, 2000)).min() - c
        assert margin <= d + 1e-9


# -------------------------------------------------------------- point queries
def test_is_free_matches_exact_distance_and_fast_paths():
    ring = shapely.box(6, 6, 9, 9).difference(shapely.box(7, 7, 8, 8))
    free = FreeSpace2D(
        shapely.Polygon([(0, 0), (10, 0), (10, 10), (4, 10), (4, 6), (0, 6)]),
        [((2.0, 2.0), 0.7), ((5.0, 3.0), 0.3)],
        [shapely.box(7, 1, 8, 3), ring], 0.15)
    rng = np.random.default_rng(7)
    pts = rng.uniform(-0.5, 10.5, size=(20000, 2))
    # points hugging the boundaries of the free set, at distance c ± 1e-9
    exact = free.distance_to_obstacles(pts) >= free.clearance
    vec = free.is_free(pts)
    point_fn = free.point_checker()
    single = np.array([point_fn(x, y) for x, y in pts.tolist()])
    assert np.array_equal(vec, exact)
    assert np.array_equal(single, exact)
    assert all(type(point_fn(x, y)) is bool for x, y in pts[:10].tolist())
    near = np.array([[2.0 + 0.85 + 1e-9, 2.0], [2.0 + 0.85 - 1e-9, 2.0],
                     [0.15, 3.0], [0.15 - 1e-9, 3.0], [7.5, 7.5], [7.5, 7.15 + 1e-9]])
    assert free.is_free(near).tolist() == [True, False, True, False, True, True]
    assert [point_fn(x, y) for x, y in near.tolist()] == [True, False, True, False, True,
                                                          True]


def test_point_tests_with_overlapping_obstacles_and_outside_parts():
    # overlapping boxes (their inner edges are not boundaries), a box sticking out of
    # the bounds and a bounds polygon with a hole: every fast path agrees with GEOS
    bounds = shapely.box(0, 0, 10, 10).difference(shapely.box(4, 4, 5, 5))
    polys = [shapely.box(1, 1, 3, 3), shapely.box(2, 2, 4, 3.5),
             shapely.box(8, -2, 12, 1), shapely.MultiPolygon([shapely.box(6, 6, 7, 9),
                                                              shapely.box(6.5, 5, 8, 7)])]
    free = FreeSpace2D(bounds, [((8.0, 3.0), 0.4)], polys, 0.1, raster_cells=64)
    rng = np.random.default_rng(9)
    pts = rng.uniform(-1, 11, (30000, 2))
    # GEOS reference (the disk by its exact centre distance)
    ref = (shapely.contains_xy(bounds, pts[:, 0], pts[:, 1])
           & (shapely.distance(bounds.boundary, shapely.points(pts)) >= 0.1)
           & (shapely.distance(shapely.union_all(polys), shapely.points(pts)) >= 0.1)
           & (np.linalg.norm(pts - [8.0, 3.0], axis=1) >= 0.5))
    fn = free.point_checker()
    assert np.array_equal(free.is_free(pts), ref)
    assert np.array_equal(np.array([fn(x, y) for x, y in pts.tolist()]), ref)


def test_segment_free_is_exact_near_a_disk_and_a_corner():
    c, r = 0.2, 1.0
    free = FreeSpace2D(BOX, [((5.0, 5.0), r)], [shapely.box(7, 1, 8, 3)], c)
    for delta, expected in ((1e-9, True), (-1e-9, False)):
        y = 5.0 + r + c + delta
        assert free.segment_free((1.0, y), (9.0, y)) is expected
    # passing the box corner (8, 3) diagonally at distance c ± δ
    corner = np.array([8.0, 3.0])
    u = np.array([1.0, 1.0]) / math.sqrt(2)
    t = np.array([1.0, -1.0]) / math.sqrt(2)
    for delta, expected in ((1e-9, True), (-1e-9, False)):
        mid = corner + (c + delta) * u
        assert free.segment_free(mid - 1.0 * t, mid + 1.0 * t) is expected
    assert free.segment_free((1, 1), (1, 9))
    assert not free.segment_free((1, 1), (9, 9))
    assert not free.segment_free((1, 1), (12, 1))  # leaves the bounds


def test_geometry_is_conservative_and_components():
    wall = shapely.box(4.9, 0.0, 5.1, 10.0)  # splits the box in two
    free = FreeSpace2D(BOX, [((2.0, 5.0), 1.0)], [wall], 0.2)
    geom = free.geometry
    rng = np.random.default_rng(3)
    pts = rng.uniform(0, 10, size=(5000, 2))
    in_geom = shapely.contains_xy(geom, pts[:, 0], pts[:, 1])
    assert np.all(free.is_free(pts[in_geom]))  # geometry ⊂ free space
    # and it misses at most the sliver of width c·(k − 1) along the boundaries
    sliver = (BUFFER_FACTOR - 1) * 0.2
    missing = pts[free.is_free(pts) & ~in_geom]
    assert np.all(free.distance_to_obstacles(missing) < 0.2 + sliver + 1e-12)
    left, right = free.component_id((1.0, 1.0)), free.component_id((9.0, 9.0))
    assert left is not None and right is not None and left != right
    assert free.component_id((1.0, 9.0)) == left
    assert free.component_id((5.0, 5.0)) is None
    assert free.component_id((2.0, 5.0)) is None


# ------------------------------------------------------------------------ 3-D
def test_3d_sphere_tangency_on_major_axis():
    c, r = 0.1, 1.0
    for p in (2.0, 4.0):
        direction = np.array([1.0, 2.0, 0.5])
        rot = rotation_aligning_x(direction)
        u = direction / np.linalg.norm(direction)
        dom = Superellipse.make((3.0, 3.0, 3.0), (1.5, 0.7, 0.5), p, rotation=rot)
        for delta, expected in ((1e-6, True), (-1e-6, False)):
            centre = np.asarray(dom.center) + (1.5 + r + c + delta) * u
            free = FreeSpace3D((0, 0, 0), (10, 10, 10), [(tuple(centre), r)], [], c)
            assert free.contains_domain(dom) is expected


def test_3d_box_face_and_outer_box():
    c = 0.2
    dom = Superellipse.make((3.0, 5.0, 5.0), (1.5, 0.8, 0.8), 4.0)
    for delta, expected in ((1e-7, True), (-1e-7, False)):
        x = 3.0 + 1.5 + c + delta
        free = FreeSpace3D((0, 0, 0), (10, 10, 10), [], [((x, 0, 0), (x + 1, 10, 10))], c)
        assert free.contains_domain(dom) is expected
    # a rotated domain against the outer box through h(e_z)
    rot = rotation_aligning_x(np.array([1.0, 0.3, 0.8]))
    base = Superellipse.make((0, 0, 0), (1.5, 0.8, 0.6), 4.0, rotation=rot)
    hz = float(ConvexBody.of_domain(base).support(np.array([0.0, 0.0, 1.0])))
    for delta, expected in ((1e-8, True), (-1e-8, False)):
        dom = Superellipse.make((5, 5, 10 - c - hz - delta), (1.5, 0.8, 0.6), 4.0,
                                rotation=rot)
        free = FreeSpace3D((0, 0, 0), (10, 10, 10), [], [], c)
        assert free.contains_domain(dom) is expected


def slow_contains_3d(free: FreeSpace3D, dom: Superellipse, n: int = 160):
    """Surface samples on an (n × 2n) angle grid of the superellipsoid parametrisation.

    Decisive only when every sample is ≥ c + h from obstacles, h bounding the distance
    from any surface point to a sample (twice the largest grid-cell diagonal, generous
    for a convex surface), or some sample is < c (then D is certainly not contained).
    """
    p = dom.exponent
    e = 2.0 / p
    th = np.linspace(-np.pi / 2, np.pi / 2, n)
    ph = np.linspace(-np.pi, np.pi, 2 * n, endpoint=False)
    T, P = np.meshgrid(th, ph, indexing="ij")

    def sp(x):
        return np.sign(x) * np.abs(x) ** e

    a, b, cc = dom.semi_axes
    body = np.stack([a * sp(np.cos(T)) * sp(np.cos(P)), b * sp(np.cos(T)) * sp(np.sin(P)),
                     cc * sp(np.sin(T))], axis=-1)
    world = np.asarray(dom.center) + body @ np.asarray(dom.rotation).T
    d1 = np.linalg.norm(np.diff(world, axis=0), axis=-1).max()
    d2 = np.linalg.norm(np.diff(world, axis=1), axis=-1).max()
    h = 2.0 * math.hypot(d1, d2)
    d = free.distance_to_obstacles(world.reshape(-1, 3))
    if d.min() < free.clearance:
        return False
    return True if d.min() - h >= free.clearance else None


@pytest.mark.slow
def test_3d_random_cases_agree_with_surface_sampling():
    rng = np.random.default_rng(11)
    decided = 0
    for _ in range(40):
        spheres = [(tuple(rng.uniform(1, 9, 3)), float(rng.uniform(0.3, 1.5)))
                   for _ in range(2)]
        lo = rng.uniform(1, 8, 3)
        boxes = [(tuple(lo), tuple(lo + rng.uniform(0.3, 1.5, 3)))]
        free = FreeSpace3D((0, 0, 0), (10, 10, 10), spheres, boxes, 0.15)
        rot = rotation_aligning_x(rng.normal(size=3))
        dom = Superellipse.make(tuple(rng.uniform(2, 8, 3)),
                                (float(rng.uniform(0.5, 2)), float(rng.uniform(0.3, 1)),
                                 float(rng.uniform(0.3, 1))),
                                float(rng.uniform(2, 6)), rotation=rot)
        slow = slow_contains_3d(free, dom)
        # an obstacle wholly inside D would escape the surface samples: check centres
        if slow is True and (np.any(dom.contains(np.array([s for s, _ in spheres])))
                             or np.any(dom.contains(np.array(boxes[0])))):
            slow = False
        if slow is not None:
            decided += 1
            assert free.contains_domain(dom) is slow
    assert decided >= 25


def test_3d_point_and_segment_queries():
    free = FreeSpace3D((0, 0, 0), (10, 10, 10), [((5, 5, 5), 1.0)],
                       [((2, 6, 0), (3, 7, 8))], 0.2)
    rng = np.random.default_rng(5)
    pts = rng.uniform(-0.5, 10.5, (3000, 3))
    exact = free.distance_to_obstacles(pts) >= 0.2
    assert np.array_equal(free.is_free(pts), exact)
    assert [free.is_free_point(*q) for q in pts[:300].tolist()] == exact[:300].tolist()
    # segment passing the box edge x = 3, y = 6 at distance 0.2 ± δ (z from 1 to 7)
    u = np.array([1.0, -1.0, 0.0]) / math.sqrt(2)
    for delta, expected in ((1e-9, True), (-1e-7, False)):
        q = np.array([3.0, 6.0, 0.0]) + (0.2 + delta) * u
        assert free.segment_free(q + [0, 0, 1], q + [0, 0, 7]) is expected
    assert free.segment_free((1, 1, 1), (1, 9, 1))
    assert not free.segment_free((1, 1, 1), (9, 9, 9))
    assert free.component_id((1, 1, 1)) == free.component_id((9, 9, 9)) == 0
    assert free.component_id((5, 5, 5)) is None


# ------------------------------------------------------------------------ 1-D
def test_1d_intervals_and_containment():
    free = FreeSpace1D(0.0, 10.0, [(4.0, 4.5), (7.0, 7.2)], 0.1)
    assert free.intervals == [(0.1, 3.9), (4.6, 6.9), (7.3, 9.9)]
    assert free.is_free(np.array([[0.1], [0.0999], [3.9], [4.55], [9.9]])).tolist() == \
        [True, False, True, False, True]
    assert free.component_id(2.0) == 0 and free.component_id(5.0) == 1
    assert free.segment_free(1.0, 3.0) and not free.segment_free(1.0, 5.0)
    assert free.contains_domain(Superellipse.make((2.0,), (1.9,), 2.0))
    assert not free.contains_domain(Superellipse.make((2.0,), (1.9 + 1e-12,), 2.0))
    assert free.domain_margin(Superellipse.make((5.0,), (0.3,), 2.0)) == pytest.approx(0.1)


def test_segment_box_distance_is_the_exact_minimum():
    # against dense sampling: t ↦ dist is |q − p|-Lipschitz, so the sampled minimum
    # over n + 1 points exceeds the true one by at most |q − p| / (2n)
    from navtool.core.convex import segment_box_distance as _segment_box_distance

    rng = np.random.default_rng(4)
    lo = rng.uniform(0, 5, (50, 3))
    hi = lo + rng.uniform(0.1, 3, (50, 3))
    n = 4000
    t = np.linspace(0, 1, n + 1)
    for _ in range(10):
        p, q = rng.uniform(-2, 8, 3), rng.uniform(-2, 8, 3)
        q[rng.integers(3)] = p[rng.integers(3)]  # some axis-parallel components
        exact = _segment_box_distance(p, q, lo, hi)
        x = p + t[:, None] * (q - p)
        gap = np.maximum(np.maximum(lo[None] - x[:, None], x[:, None] - hi[None]), 0.0)
        sampled = np.sqrt(np.sum(gap**2, axis=2)).min(axis=0)
        bound = np.linalg.norm(q - p) / (2 * n)
        assert np.all(exact <= sampled + 1e-12)
        assert np.all(exact >= sampled - bound - 1e-12)


def test_margin_of_round_domains_is_the_exact_distance():
    # for a disk/ball D = B(z, R), dist(D, K) = dist(z, K) − R exactly: the dual bound
    # must reach it. Tolerance: 2-D rounding (1e-12); 3-D, the tangent-plane search
    # stops at ~1e-11 rad and is first order at box edges and corners (1e-9).
    from navtool.core.convex import point_box_distance as _point_box_distance

    rng = np.random.default_rng(12)
    poly = shapely.Polygon([(4, 4), (6, 4.5), (5.5, 6), (4.2, 5.5)])
    free2 = FreeSpace2D(BOX, [((2.0, 8.0), 0.5)], [poly], 0.1)
    lo, hi = np.array([4.0, 4.0, 4.0]), np.array([6.0, 5.0, 7.0])
    free3 = FreeSpace3D((0, 0, 0), (10, 10, 10), [((2.0, 8.0, 2.0), 0.5)],
                        [(tuple(lo), tuple(hi))], 0.1)
    checked = 0
    for _ in range(60):
        z = rng.uniform(1.0, 9.0, 2)
        d = min(shapely.distance(poly, shapely.Point(z)), z.min(), (10 - z).min(),
                np.linalg.norm(z - [2.0, 8.0]) - 0.5)
        if d > 0.4 and not poly.contains(shapely.Point(z)):
            r = float(rng.uniform(0.1, d - 0.2))
            m = free2.domain_margin(Superellipse.make(tuple(z), (r, r), 2.0))
            assert abs(m - (d - r - 0.1)) < 1e-12
            checked += 1
        z = rng.uniform(1.0, 9.0, 3)
        d = min(_point_box_distance(z[None], lo[None], hi[None])[0, 0], z.min(),
                (10 - z).min(), np.linalg.norm(z - [2.0, 8.0, 2.0]) - 0.5)
        if d > 0.4:
            r = float(rng.uniform(0.1, d - 0.2))
            m = free3.domain_margin(Superellipse.make(tuple(z), (r, r, r), 2.0,
                                                      rotation=np.eye(3)))
            assert -1e-12 < (d - r - 0.1) - m < 1e-9
            checked += 1
    assert checked >= 60
