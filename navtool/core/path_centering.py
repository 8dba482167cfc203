r"""Pushing a planar route away from the walls, toward the middle of the free space.

OMPL's shortest paths run along the clearance contour: every waypoint there sits at
distance c from a wall, where the only domains that fit are thin and the goal sets tiny.
Domains are widest along the medial axis of the free space, so the route is moved there
before it is cut into legs (docs/domains.md, "Routing").

The route is resampled at spacing s and each interior point x_i is moved, K times, by

.. math::

    x_i \leftarrow x_i + \eta_k\, \Pi_i \nabla D(x_i) + \lambda\,(x_{i-1} - 2x_i + x_{i+1}),

the normal part (Π_i = I − t_i t_iᵀ, t_i the unit tangent) of the gradient of the
clearance raster's distance field D (every obstacle is within D + √2 h of a cell, so
ascending D walks away from the nearest wall; at the medial axis the gradient turns and
the point settles within a step of it), plus a little Laplacian smoothing λ that keeps
the curve short. The step η_k = s/2 decreases linearly to 0, so the points come to rest.

Safety does not depend on any of this: a move is taken where it lands in a certified
cell or climbs D, and every segment of the result is checked with the exact segment
test; segments that fail have both their end points put back where the resampled
original had them (which lies on the original free segments), repeatedly, so the result
is always free — at worst it is the resampled original route.

A car's route (Dubins) must keep its turns within the turning radius ρ: after centring,
:func:`limit_curvature` flattens the vertices whose discrete curvature exceeds 1/ρ
(half Laplacian steps, the turn away from the start heading included) and the route's
headings become the centred polyline's tangents (:func:`polyline_headings`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["center_route", "limit_curvature", "polyline_curvature", "polyline_headings",
           "resample_polyline", "shortcut_polyline"]


def resample_polyline(points: np.ndarray, spacing: float) -> np.ndarray:
    """Points along a polyline at arc-length spacing ≤ ``spacing``, keeping its vertices.

    Every point lies on a segment of the input, so sub-segments of free segments are free.
    """
    pts = np.asarray(points, dtype=float)
    out = [pts[0]]
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        n = max(1, int(np.ceil(float(np.linalg.norm(b - a)) / spacing)))
        t = np.arange(1, n + 1)[:, None] / n
        out.extend(a + t * (b - a))
    return np.array(out)


def _bilinear(field: np.ndarray, x0: float, y0: float, h: float, pts: np.ndarray):
    """Bilinear interpolation of a cell-centred field at points ``(N, 2)``."""
    ny, nx = field.shape
    fx = (pts[:, 0] - x0) / h - 0.5
    fy = (pts[:, 1] - y0) / h - 0.5
    i = np.clip(np.floor(fx).astype(np.int64), 0, nx - 2)
    j = np.clip(np.floor(fy).astype(np.int64), 0, ny - 2)
    tx = np.clip(fx - i, 0.0, 1.0)
    ty = np.clip(fy - j, 0.0, 1.0)
    return ((1 - tx) * (1 - ty) * field[j, i] + tx * (1 - ty) * field[j, i + 1]
            + (1 - tx) * ty * field[j + 1, i] + tx * ty * field[j + 1, i + 1])


def center_route(points: np.ndarray, free, *, spacing: float | None = None,
                 iterations: int = 120, smoothing: float = 0.2) -> np.ndarray:
    """The route pushed toward the medial axis of the free space (module notes).

    Parameters
    ----------
    points
        A free polyline ``(K, 2)`` (start and goal first and last; they do not move).
    free
        The planar free space (:class:`navtool.core.free_space.FreeSpace2D`), whose
        clearance raster gives the distance field.
    spacing
        s, the resampling spacing (default 2 h, at least 1/400 of the route's length).
    iterations, smoothing
        K and λ.

    Returns
    -------
    numpy.ndarray
        The moved polyline, every segment free at the free space's clearance.
    """
    pts = np.asarray(points, dtype=float)
    if len(pts) < 2:
        return pts
    raster = free.clearance_raster(pts[0])
    h = raster.h
    length = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
    s = spacing if spacing is not None else max(2.0 * h, length / 400.0)
    orig = resample_polyline(pts, s)
    if len(orig) < 3:
        return orig
    dist = raster.distance
    gy, gx = np.gradient(dist, h)
    x0c, y0c = raster.x0, raster.y0
    c = free.clearance
    cur = orig.copy()
    for k in range(iterations):
        eta = 0.5 * s * (1.0 - k / iterations)
        mid = cur[1:-1]
        tan = cur[2:] - cur[:-2]
        tan /= np.maximum(np.linalg.norm(tan, axis=1, keepdims=True), 1e-300)
        grad = np.column_stack([_bilinear(gx, x0c, y0c, h, mid),
                                _bilinear(gy, x0c, y0c, h, mid)])
        normal = grad - np.sum(grad * tan, axis=1, keepdims=True) * tan
        norm = np.linalg.norm(normal, axis=1, keepdims=True)
        push = np.where(norm > 1.0, normal / np.maximum(norm, 1e-300), normal)
        lap = cur[:-2] - 2.0 * mid + cur[2:]
        moved = mid + eta * push + smoothing * lap
        # certified cells are free; elsewhere only moves away from the nearest wall
        ok = raster.points_certified(moved, c) | (
            _bilinear(dist, x0c, y0c, h, moved) >= _bilinear(dist, x0c, y0c, h, mid))
        mid[ok] = moved[ok]
    return _repair(cur, orig, free)


def _repair(cur: np.ndarray, orig: np.ndarray, free) -> np.ndarray:
    """Put back the end points of every segment that is not free (module notes)."""
    cur = cur.copy()
    for _ in range(len(cur) + 1):
        bad = [i for i in range(len(cur) - 1)
               if not (np.array_equal(cur[i], orig[i]) and np.array_equal(cur[i + 1],
                                                                         orig[i + 1]))
               and not free.segment_free(cur[i], cur[i + 1])]
        if not bad:
            return cur
        for i in bad:
            cur[i] = orig[i]
            cur[i + 1] = orig[i + 1]
    return orig  # pragma: no cover - every revert brings the route closer to orig


def shortcut_polyline(points: np.ndarray, free) -> np.ndarray:
    """A free polyline with fewer vertices: from each kept vertex, the farthest visible one.

    Greedy: from vertex a the step to b = a + 1, a + 2, a + 4, ... doubles while the
    segment [x_a, x_b] is free, then bisects between the last free and the first
    blocked b. Every kept segment is checked with the exact segment test, so the result
    is free whenever the input's segments are (the step back to a + 1 always is).
    """
    pts = np.asarray(points, dtype=float)
    out = [pts[0]]
    a, n = 0, len(pts)
    while a < n - 1:
        good, step = a + 1, 1
        bad = None
        while good + step < n:
            if free.segment_free(pts[a], pts[good + step]):
                good += step
                step *= 2
            else:
                bad = good + step
                break
        if bad is None and good < n - 1:
            bad = n
            if free.segment_free(pts[a], pts[n - 1]):
                good, bad = n - 1, None
        while bad is not None and bad - good > 1:
            mid = (good + bad) // 2
            if free.segment_free(pts[a], pts[mid]):
                good = mid
            else:
                bad = mid
        out.append(pts[good])
        a = good
    return np.array(out)


def polyline_curvature(points: np.ndarray) -> np.ndarray:
    """Discrete curvature at the interior vertices: turning angle / mean adjacent length.

    κ_i = |∠(x_{i+1} − x_i, x_i − x_{i−1})| / (½(|x_{i+1} − x_i| + |x_i − x_{i−1}|)), the
    curvature of the circle arc that turns by the same angle over the same length.
    """
    d = np.diff(np.asarray(points, dtype=float), axis=0)
    ang = np.arctan2(d[:, 1], d[:, 0])
    length = np.linalg.norm(d, axis=1)
    turn = np.abs((np.diff(ang) + np.pi) % (2.0 * np.pi) - np.pi)
    return turn / np.maximum(0.5 * (length[:-1] + length[1:]), 1e-300)


def polyline_headings(points: np.ndarray, start_heading: float) -> np.ndarray:
    """Headings along a polyline: the start heading, then the central-difference tangent.

    θ_0 is given; θ_i = atan2 of x_{i+1} − x_{i−1} inside; θ_K the last segment's.
    """
    pts = np.asarray(points, dtype=float)
    out = np.empty(len(pts))
    out[0] = start_heading
    if len(pts) > 2:
        t = pts[2:] - pts[:-2]
        out[1:-1] = np.arctan2(t[:, 1], t[:, 0])
    if len(pts) > 1:
        t = pts[-1] - pts[-2]
        out[-1] = np.arctan2(t[1], t[0])
    return out


def limit_curvature(points: np.ndarray, max_curvature: float, free, *,
                    start_heading: float | None = None, iterations: int = 500
                    ) -> tuple[np.ndarray, bool]:
    """Smooth a free polyline until its discrete curvature is ≤ ``max_curvature``.

    Where κ_i > κ_max, the vertex and its neighbours take half a Laplacian step
    x ← x + ½(x_{i−1} − 2x + x_{i+1}) (which flattens the turn, spreading it over more
    length), repeated at most ``iterations`` times. The end points stay; with
    ``start_heading`` a fixed virtual vertex one segment behind the start counts the turn
    away from that heading too. The result's segments are checked with the exact
    segment test and put back where they fail (:func:`_repair`), so it is always free.

    Returns
    -------
    (numpy.ndarray, bool)
        The polyline and whether every vertex now meets the bound.
    """
    pts = np.asarray(points, dtype=float)
    if len(pts) < 3 or not max_curvature > 0:
        return pts, True
    lead = 0
    cur = pts.copy()
    if start_heading is not None:
        step = float(np.linalg.norm(pts[1] - pts[0]))
        virtual = pts[0] - step * np.array([np.cos(start_heading), np.sin(start_heading)])
        cur = np.vstack([virtual, cur])
        lead = 1
    fixed_lo, fixed_hi = lead + 1, len(cur) - 2
    ok = False
    for _ in range(iterations):
        bad = np.nonzero(polyline_curvature(cur) > max_curvature)[0] + 1
        if not len(bad):
            ok = True
            break
        idx = np.unique(np.clip(np.concatenate([bad - 1, bad, bad + 1]), fixed_lo, fixed_hi))
        if not len(idx):
            break
        cur[idx] = cur[idx] + 0.5 * (cur[idx - 1] - 2.0 * cur[idx] + cur[idx + 1])
    out = _repair(cur[lead:], pts, free)
    if not np.array_equal(out, cur[lead:]):  # segments put back: the bound may not hold
        ok = False
    probe = out if start_heading is None else np.vstack([cur[0], out])
    ok = ok and bool(np.all(polyline_curvature(probe) <= max_curvature * (1 + 1e-9)))
    return out, ok
