"""The certified clearance raster (navtool.core.clearance) against the exact free space.

Its answers must be rigorous (never "free" where the exact test says not) and close:
the fast scale bound is at most the exact one and at least
min(cap, exact) − 2√2 h / r_in (module notes of navtool.core.clearance: a rim centre lies
within 3h/√2 of a point outside the open free space, the gauge is (1/r_in)-Lipschitz,
and the bound subtracts h/(√2 r_in)).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from navtool.core.convex import ConvexBody
from navtool.core.free_space import FreeSpace2D
from navtool.core.transforms import rotation_2d

BOX = shapely.box(0.0, 0.0, 10.0, 10.0)


def random_space(seed: int) -> FreeSpace2D:
    rng = np.random.default_rng(seed)
    circles = [((float(x), float(y)), float(r)) for x, y, r in
               zip(rng.uniform(1, 9, 6), rng.uniform(1, 9, 6), rng.uniform(0.2, 0.8, 6),
                   strict=True)]
    boxes = []
    for _ in range(3):
        x, y = rng.uniform(1, 8, 2)
        w, h = rng.uniform(0.3, 1.5, 2)
        boxes.append(shapely.box(x, y, x + w, y + h).buffer(0.0))
    return FreeSpace2D(BOX, circles, boxes, 0.15)


def free_points(space, rng, n):
    pts = rng.uniform(0.2, 9.8, (4 * n, 2))
    return pts[space.is_free(pts)][:n]


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_points_and_segments_never_claim_too_much(seed):
    space = random_space(seed)
    rng = np.random.default_rng(seed + 10)
    pts = free_points(space, rng, 1)
    raster = space.clearance_raster(pts[0])
    q = rng.uniform(0.0, 10.0, (4000, 2))
    exact = space._is_free_exact(q)
    status = np.array([raster.point_status(x, y, space.clearance) for x, y in q])
    assert np.all(exact[status == 1]) and not np.any(exact[status == 0])
    # undecided: obstacle interiors and other free components (occupied, not in a band)
    assert np.mean(status >= 0) > 0.8
    a, b = rng.uniform(0.0, 10.0, (300, 2)), rng.uniform(0.0, 10.0, (300, 2))
    for p, r in zip(a, b, strict=True):
        s = raster.segment_status(p, r, space.clearance)
        if s == 1:
            ts = np.linspace(0, 1, 400)[:, None]
            assert np.all(space._is_free_exact(p + ts * (r - p)))
        elif s == 0:
            assert not space.segment_free(p, r) or not space._is_free_exact(p[None])[0]


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), angle=st.floats(-math.pi, math.pi),
       b=st.sampled_from([0.25, 0.5, 1.0]), p=st.sampled_from([2.0, 4.0, 8.0]))
def test_fast_scale_bound_is_rigorous_and_close(seed, angle, b, p):
    space = random_space(seed % 7)
    rng = np.random.default_rng(seed)
    pts = free_points(space, rng, 3)
    if len(pts) == 0:
        return
    raster = space.clearance_raster(pts[0])
    body = ConvexBody.make((1.0, b), p, rotation_2d(angle), (0.55, 0.0))
    for z in pts:
        if raster.point_status(z[0], z[1], space.clearance) != 1:
            continue
        cap = 4.0
        fast = space.fast_scale_limit(z, body, cap=cap)
        exact = space.scale_limit(z, body, cap=cap)
        assert fast <= exact * (1 + 1e-9) + 1e-12
        slack = 2 * math.sqrt(2) * raster.h / body.inradius()
        assert fast >= min(cap, exact) - slack - 1e-9
        if fast > 0:
            from navtool.core.superellipse import Superellipse

            dom = Superellipse.make(z + fast * (rotation_2d(angle) @ np.array([-0.55, 0.0])),
                                    (fast, fast * b), p, rotation=rotation_2d(angle))
            assert space.contains_domain(dom) or fast < 1e-6
