r"""Free space and exact containment of convex domains (docs/design.md §3, paper eq. 13).

The free space P = S \ (O ⊕ B_c) is the set of points of the workspace S at distance
≥ c (the clearance) from every obstacle and from the complement of S. Three concrete
spaces share one interface: :class:`FreeSpace1D` (intervals), :class:`FreeSpace2D`
(a polygonal boundary with disk and polygon obstacles) and :class:`FreeSpace3D` (a box
with sphere and box obstacles).

The containment machinery (support functions, dual bounds and their maximisers) lives in
:mod:`navtool.core.convex`; :meth:`FreeSpace.scale_limit` applies it piece by piece.
"""

from __future__ import annotations

import math
from functools import cached_property

import numpy as np
import shapely

from navtool.core.convex import (
    ROUNDING_GUARD as _ROUNDING_GUARD,
)
from navtool.core.convex import (
    ConvexBody,
    Pieces,
    maximize_directions,
    point_box_distance,
    point_segment_distance,
    segment_box_distance,
)
from navtool.core.superellipse import Superellipse

__all__ = [
    "ConvexBody",
    "FreeSpace1D",
    "FreeSpace2D",
    "FreeSpace3D",
    "FreeSpace",
    "BUFFER_QUAD_SEGS",
]

#: Segments per quarter circle of every shapely buffer made here.
BUFFER_QUAD_SEGS = 16
#: Enlargement of buffer distances so that the chordal polygon contains the true arc:
#: a chord of an arc of radius ρ/cos(π/(4·quad_segs)) stays at distance ≥ ρ.
BUFFER_FACTOR = 1.0 / math.cos(math.pi / (4 * BUFFER_QUAD_SEGS))


class FreeSpace:
    """Common interface and the exact-containment machinery of the free spaces.

    Subclasses provide ``dim``, ``clearance``, ``is_free``, ``segment_free``,
    ``bounding_box``, ``component_id``, ``distance_to_obstacles`` and the convex pieces.
    """

    dim: int
    clearance: float
    _pieces: Pieces

    # -- hooks ---------------------------------------------------------------
    def _outer_limit(self, z: np.ndarray, body: ConvexBody) -> float:
        """Closed-form scale limit from the outer bounds (∞ when they are pieces)."""
        return math.inf

    def _outer_margin(self, z: np.ndarray, body: ConvexBody) -> float:
        return math.inf

    # -- exact containment ---------------------------------------------------
    def scale_limit(self, z, body: ConvexBody, cap: float = math.inf,
                    floor: float = 0.0) -> float:
        """Largest ℓ ≤ ``cap`` with z + ℓ S inside the free space (a rigorous lower bound).

        Implements ℓ_max = min_K max_u N_K(u)/s(u) (module docstring); 0 when z is not
        free. Pieces with (dist(z, K) − c)/radius(S) ≥ the current bound cannot bind
        and are skipped.

        Parameters
        ----------
        z
            The fixed point of the scaling (the goal centre of a leg, or a domain's
            centre), ``(d,)``.
        body
            S, convex with 0 in its interior.
        cap
            Stop at this scale (no larger answer is needed).
        floor
            Give up (return the bound found so far, below ``floor``) as soon as the bound
            drops below it (no smaller answer is needed).

        Returns
        -------
        float
            ℓ such that dist(z + ℓS, obstacles) ≥ clearance, within the bounds.
        """
        z = np.asarray(z, dtype=float).ravel()
        if not bool(self.is_free(z[None])[0]):
            return 0.0
        c = self.clearance
        ell = min(float(cap), self._outer_limit(z, body))
        if ell <= 0:
            return 0.0
        rad = body.radius()
        dist = self._pieces.distances(z)
        for kind in ("ball", "seg", "box"):
            dk = dist[kind]
            if dk.size == 0:
                continue
            order = np.argsort(dk, kind="stable")
            start = 0
            while start < order.size:
                if (dk[order[start]] - c) / rad >= ell:
                    break
                idx = order[start:start + 256]
                idx = idx[(dk[idx] - c) / rad < ell]
                def make_ratio(rows, idx=idx, kind=kind):
                    nfun = self._pieces.n_value(kind, idx[rows], z)
                    return lambda u: (nfun(u) - c) / body.support(u)

                extra = self._pieces.extra_directions(kind, idx, z)
                vals = maximize_directions(make_ratio, idx.size, self.dim, extra, target=ell)
                ell = min(ell, float(vals.min()))
                if ell <= 0:
                    return 0.0
                if ell < floor:
                    return ell * _ROUNDING_GUARD
                start += 256
        return max(ell * _ROUNDING_GUARD, 0.0)

    def fast_scale_limit(self, z, body: ConvexBody, cap: float = math.inf,
                         floor: float = 0.0) -> float | None:
        """A fast rigorous lower bound on :meth:`scale_limit`, or None where there is none.

        Planar spaces answer from their certified clearance raster
        (:class:`navtool.core.clearance.ClearanceRaster`); the others return None.
        """
        return None

    def contains_domain(self, domain: Superellipse) -> bool:
        """Whether the open domain D lies in the free space (exact; see module docstring).

        D ⊂ free ⇔ its centre is free and the largest scale of D − centre about the
        centre is ≥ 1, i.e. every obstacle piece is at distance ≥ clearance from D.
        """
        if domain.dim != self.dim:
            raise ValueError(f"a {domain.dim}-D domain in a {self.dim}-D free space")
        body = ConvexBody.of_domain(domain)
        return self.scale_limit(domain.center, body, cap=1.0 + 1e-9) >= 1.0

    def domain_margin(self, domain: Superellipse) -> float:
        """A lower bound on dist(D, obstacles ∪ ∁bounds) − clearance.

        max_u [N_K(u) − h_{D−c}(u)] for each piece K (weak duality); negative when the
        centre is not free or no proving direction is found.
        """
        z = np.asarray(domain.center, dtype=float)
        if not bool(self.is_free(z[None])[0]):
            return -math.inf
        body = ConvexBody.of_domain(domain)
        c = self.clearance
        best = self._outer_margin(z, body)
        rad = body.radius()
        dist = self._pieces.distances(z)
        for kind in ("ball", "seg", "box"):
            dk = dist[kind]
            if dk.size == 0:
                continue
            idx = np.flatnonzero(dk - c - rad < best) if math.isfinite(best) else \
                np.arange(dk.size)
            if idx.size == 0:
                continue
            def make_gap(rows, idx=idx, kind=kind):
                nfun = self._pieces.n_value(kind, idx[rows], z)
                return lambda u: nfun(u) - c - body.support(u)

            extra = self._pieces.extra_directions(kind, idx, z)
            vals = maximize_directions(make_gap, idx.size, self.dim, extra)
            best = min(best, float(vals.min()))
        return best

    # -- shared conveniences ---------------------------------------------------
    def is_free_point(self, *coords: float) -> bool:
        """Single-point :meth:`is_free` returning a Python ``bool`` (for OMPL)."""
        return bool(self.is_free(np.asarray(coords, dtype=float)[None])[0])


# ------------------------------------------------------------------------- 1-D
class FreeSpace1D(FreeSpace):
    """Free space on a line: [lo, hi] minus obstacle intervals, with clearance.

    Free points are at distance ≥ c from every obstacle interval and from lo and hi.
    The free set is a union of closed intervals (its components, sorted).

    Parameters
    ----------
    lo, hi
        The workspace [lo, hi].
    obstacles
        Closed obstacle intervals (a, b), a ≤ b.
    clearance
        c ≥ 0.
    """

    dim = 1

    def __init__(self, lo: float, hi: float, obstacles: list[tuple[float, float]],
                 clearance: float):
        if not hi > lo:
            raise ValueError("need hi > lo")
        if clearance < 0:
            raise ValueError("clearance must be >= 0")
        self.lo, self.hi = float(lo), float(hi)
        self.obstacles = [(float(min(a, b)), float(max(a, b))) for a, b in obstacles]
        self.clearance = float(clearance)
        c = self.clearance
        free = [(self.lo + c, self.hi - c)] if self.hi - self.lo >= 2 * c else []
        for a, b in sorted(self.obstacles):
            blocked = (a - c, b + c)  # open: distance exactly c is free
            nxt = []
            for u, v in free:
                if blocked[1] <= u or blocked[0] >= v:
                    nxt.append((u, v))
                    continue
                if blocked[0] >= u:
                    nxt.append((u, blocked[0]))
                if blocked[1] <= v:
                    nxt.append((blocked[1], v))
            free = nxt
        self.intervals: list[tuple[float, float]] = sorted(free)
        self._lo_arr = np.array([u for u, _ in self.intervals])
        self._hi_arr = np.array([v for _, v in self.intervals])
        self._pieces = Pieces(1)

    @property
    def geometry(self) -> list[tuple[float, float]]:
        """The free intervals (closed), sorted."""
        return list(self.intervals)

    def is_free(self, points: np.ndarray) -> np.ndarray:
        """Whether each point ``(N, 1)`` is at distance ≥ c from obstacles and bounds."""
        x = np.asarray(points, dtype=float).reshape(-1, 1)
        return np.any((x >= self._lo_arr) & (x <= self._hi_arr), axis=1)

    def segment_free(self, p, q) -> bool:
        """Whether the whole segment [p, q] is free (both ends in one free interval)."""
        a, b = float(np.ravel(p)[0]), float(np.ravel(q)[0])
        ia, ib = self.component_id(a), self.component_id(b)
        return ia is not None and ia == ib

    def bounding_box(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) of the workspace."""
        return np.array([self.lo]), np.array([self.hi])

    def component_id(self, point) -> int | None:
        """Index of the free interval holding the point, or None."""
        x = float(np.ravel(point)[0])
        hit = np.flatnonzero((x >= self._lo_arr) & (x <= self._hi_arr))
        return int(hit[0]) if hit.size else None

    def distance_to_obstacles(self, points: np.ndarray) -> np.ndarray:
        """Distance to the nearest obstacle or bound (0 inside obstacles or outside)."""
        x = np.asarray(points, dtype=float).reshape(-1)
        d = np.minimum(x - self.lo, self.hi - x)
        for a, b in self.obstacles:
            d = np.minimum(d, np.maximum(np.maximum(a - x, x - b), 0.0))
        return np.maximum(d, 0.0)

    def scale_limit(self, z, body: ConvexBody, cap: float = math.inf,
                    floor: float = 0.0) -> float:
        """Largest ℓ ≤ cap with z + ℓ S inside the free interval of z (exact).

        S = [−s(−1), s(+1)], so ℓ ≤ (hi_j − z)/s(+1) and ℓ ≤ (z − lo_j)/s(−1).
        """
        z0 = float(np.ravel(z)[0])
        j = self.component_id(z0)
        if j is None:
            return 0.0
        lo, hi = self.intervals[j]
        sp = float(body.support(np.array([1.0])))
        sm = float(body.support(np.array([-1.0])))
        return max(min(float(cap), (hi - z0) / sp, (z0 - lo) / sm), 0.0)

    def domain_margin(self, domain: Superellipse) -> float:
        """Exact dist(D, obstacles ∪ ∁bounds) − c for an interval D (−∞ if not free)."""
        m, a = domain.center[0], domain.semi_axes[0]
        j = self.component_id(m)
        if j is None:
            return -math.inf
        lo, hi = self.intervals[j]
        return min(m - a - lo, hi - m - a)


# ------------------------------------------------------------------------- 2-D
def _polygon_parts(geom) -> list[shapely.Polygon]:
    if geom is None or geom.is_empty:
        return []
    if isinstance(geom, shapely.Polygon):
        return [geom]
    if hasattr(geom, "geoms"):
        out = []
        for g in geom.geoms:
            out.extend(_polygon_parts(g))
        return out
    return []


def _ring_segments(polys: list[shapely.Polygon]) -> tuple[np.ndarray, np.ndarray]:
    a_list, b_list = [], []
    for poly in polys:
        for ring in [poly.exterior, *poly.interiors]:
            xy = np.asarray(ring.coords, dtype=float)[:, :2]
            a, b = xy[:-1], xy[1:]
            keep = np.any(a != b, axis=1)
            a_list.append(a[keep])
            b_list.append(b[keep])
    if not a_list:
        return np.zeros((0, 2)), np.zeros((0, 2))
    return np.concatenate(a_list), np.concatenate(b_list)


_FREE, _BLOCKED, _MIXED = 1, 0, 2
#: Points tested exactly before the raster of certain cells is built (it costs about as
#: much as ~10⁴ exact point tests).
_RASTER_AFTER = 2000


class FreeSpace2D(FreeSpace):
    """Planar free space: a bounds polygon minus disks and polygons, with clearance.

    A point is free iff it lies in ``bounds`` at distance ≥ c from the bounds'
    boundary, at distance ≥ r + c from every disk centre and at distance ≥ c from
    (and outside) every polygon. All tests are exact (shapely/GEOS distances and
    plain arithmetic); single points go through a lazily built raster of cells that
    are certainly free or certainly blocked (distance at the cell centre vs c ± half the
    cell diagonal, distance being 1-Lipschitz), falling back to the exact test. The
    raster is built once the space has answered a few thousand points exactly, or at
    once by :meth:`point_checker` / :meth:`is_free_point`.

    Parameters
    ----------
    bounds
        The workspace polygon (holes allowed: they are obstacles).
    circles
        Disk obstacles ((x, y), r).
    polygons
        Polygon obstacles.
    clearance
        c ≥ 0.
    """

    dim = 2

    def __init__(self, bounds: shapely.Polygon,
                 circles: list[tuple[tuple[float, float], float]],
                 polygons: list[shapely.Polygon | shapely.MultiPolygon], clearance: float,
                 raster_cells: int = 256):
        if clearance < 0:
            raise ValueError("clearance must be >= 0")
        if bounds.is_empty or not bounds.is_valid or bounds.area <= 0:
            raise ValueError("bounds must be a valid polygon with positive area")
        self.bounds = bounds
        self.circles = [((float(c[0]), float(c[1])), float(r)) for c, r in circles]
        if any(r < 0 for _, r in self.circles):
            raise ValueError("circle radii must be >= 0")
        self.polygons = list(polygons)
        self.clearance = float(clearance)
        self._raster_cells = int(raster_cells)
        self._obstacle_polys = [p for g in self.polygons for p in _polygon_parts(g)]
        self._ball_c = np.array([c for c, _ in self.circles], dtype=float).reshape(-1, 2)
        self._ball_r = np.array([r for _, r in self.circles], dtype=float)
        union = shapely.union_all(self._obstacle_polys) if self._obstacle_polys else None
        self._obstacle_union = union
        shapely.prepare(bounds)
        if union is not None:
            shapely.prepare(union)
        # edges of the obstacles' union (no edges hidden inside overlaps) and of the
        # bounds, with their kind (0 bounds, 1 obstacle) for the point test's sides
        oa, ob = _ring_segments(_polygon_parts(union))
        ba, bb = _ring_segments([bounds])
        sa, sb = np.concatenate([oa, ba]), np.concatenate([ob, bb])
        self._seg_kind = np.concatenate([np.ones(len(oa), int), np.zeros(len(ba), int)])
        self._pieces = Pieces(2, balls=(self._ball_c, self._ball_r), segments=(sa, sb))
        lines = [shapely.LineString([a, b]) for a, b in zip(sa, sb, strict=True)]
        self._seg_lines = np.array(lines, dtype=object)
        self._seg_tree = shapely.STRtree(self._seg_lines)
        self._raster = None
        self._calls = 0
        self._clearance = None

    # -- the certified clearance raster -------------------------------------------
    def clearance_raster(self, seed_point=None):
        """The certified clearance raster (:mod:`navtool.core.clearance`).

        Built on first use; ``seed_point`` picks the free component (default the box's
        centre).
        """
        if self._clearance is None:
            from navtool.core.clearance import ClearanceRaster

            lo, hi = self.bounding_box()
            seed = (0.5 * (lo + hi)) if seed_point is None else np.asarray(seed_point, float)
            self._clearance = ClearanceRaster(
                lo, hi, (self._pieces.seg_a, self._pieces.seg_b),
                (self._ball_c, self._ball_r), seed,
                clearance=self.clearance)
        return self._clearance

    def fast_scale_limit(self, z, body: ConvexBody, cap: float = math.inf,
                         floor: float = 0.0) -> float | None:
        """Rigorous lower bound on :meth:`scale_limit` from the clearance raster (fast)."""
        raster = self.clearance_raster(z)
        return raster.scale_bound(z, body, self.clearance, cap=cap, floor=floor)

    def with_clearance(self, clearance: float) -> FreeSpace2D:
        """The same workspace at another clearance, sharing the geometry and the raster.

        Cheap (no geometry is rebuilt): used to route with extra room and to check
        motions at a widened clearance.
        """
        import copy

        if clearance < 0:
            raise ValueError("clearance must be >= 0")
        other = copy.copy(self)
        other.clearance = float(clearance)
        other._raster = None
        other._calls = 0
        other.__dict__.pop("geometry", None)
        other.__dict__.pop("_components", None)
        if self._clearance is None:
            self.clearance_raster()
        other._clearance = self._clearance
        return other

    # -- exact distance -------------------------------------------------------
    def _segment_distance(self, pts: np.ndarray) -> np.ndarray:
        sa, sb = self._pieces.seg_a, self._pieces.seg_b
        n = pts.shape[0]
        if len(sa) == 0:
            return np.full(n, np.inf)
        if len(sa) > 256:
            _, dist = self._seg_tree.query_nearest(shapely.points(pts), return_distance=True,
                                                   all_matches=False)
            return np.asarray(dist, dtype=float)
        out = np.empty(n)
        step = max(1, 2**20 // len(sa))
        for s in range(0, n, step):
            out[s:s + step] = point_segment_distance(pts[s:s + step], sa, sb).min(axis=1)
        return out

    def _inside(self, pts: np.ndarray) -> np.ndarray:
        inside = shapely.contains_xy(self.bounds, pts[:, 0], pts[:, 1])
        if self._obstacle_union is not None:
            inside &= ~shapely.intersects_xy(self._obstacle_union, pts[:, 0], pts[:, 1])
        return inside

    def distance_to_obstacles(self, points: np.ndarray) -> np.ndarray:
        """Distance to the nearest obstacle or bounds edge (0 inside obstacles/outside).

        A point is free iff this is ≥ clearance.
        """
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        n = pts.shape[0]
        d = self._segment_distance(pts)
        if len(self._ball_r):
            for s in range(0, n, 4096):
                blk = pts[s:s + 4096]
                dd = np.linalg.norm(blk[:, None, :] - self._ball_c[None], axis=2) - self._ball_r
                d[s:s + 4096] = np.minimum(d[s:s + 4096], np.maximum(dd.min(axis=1), 0.0))
        return np.where(self._inside(pts), d, 0.0)

    def _is_free_exact(self, pts: np.ndarray) -> np.ndarray:
        return self.distance_to_obstacles(pts) >= self.clearance

    # -- raster acceleration ----------------------------------------------------
    def _build_raster(self):
        """Classify cells as certainly free, certainly blocked or mixed.

        Mixed cells keep the pieces within c + half a diagonal of their centre and the
        centre's side of the polygon boundaries.
        """
        lo, hi = self.bounding_box()
        n = self._raster_cells
        size = float(max(hi - lo)) / n
        nx = max(int(math.ceil((hi[0] - lo[0]) / size)), 1)
        ny = max(int(math.ceil((hi[1] - lo[1]) / size)), 1)
        xs = lo[0] + (np.arange(nx) + 0.5) * size
        ys = lo[1] + (np.arange(ny) + 0.5) * size
        gx, gy = np.meshgrid(xs, ys)
        centres = np.column_stack([gx.ravel(), gy.ravel()])
        c = self.clearance
        dseg = self._segment_distance(centres)
        dball = np.full(len(centres), np.inf)
        if len(self._ball_r):
            for s in range(0, len(centres), 4096):
                blk = centres[s:s + 4096]
                dd = np.linalg.norm(blk[:, None, :] - self._ball_c[None], axis=2) - self._ball_r
                dball[s:s + 4096] = dd.min(axis=1)
        inside = self._inside(centres)
        half_diag = size * math.sqrt(0.5) * (1 + 1e-9) + 1e-12 * size
        reach = c + half_diag
        # no boundary edge within half a diagonal: the whole cell is on the centre's side
        state = np.full(len(centres), _MIXED, dtype=np.uint8)
        clear = (dseg >= reach) & (dball >= reach)
        state[clear & inside] = _FREE
        state[(dseg > half_diag) & ~inside] = _BLOCKED
        state[inside & ((dseg < c - half_diag) | (dball < c - half_diag))] = _BLOCKED
        grid = state.reshape(ny, nx)
        mixed = np.flatnonzero(state == _MIXED)
        local: dict[int, tuple] = {}
        if mixed.size:
            sa, sb = self._pieces.seg_a, self._pieces.seg_b
            seg_of = [[] for _ in range(mixed.size)]
            if len(sa):
                pairs = self._seg_tree.query(shapely.points(centres[mixed]),
                                             predicate="dwithin", distance=reach)
                kind = self._seg_kind
                for i, j in zip(pairs[0].tolist(), pairs[1].tolist(), strict=True):
                    seg_of[i].append((*sa[j].tolist(), *sb[j].tolist(), int(kind[j])))
            near_ball = (np.zeros((mixed.size, 0), dtype=bool) if not len(self._ball_r) else
                         np.linalg.norm(centres[mixed][:, None] - self._ball_c[None], axis=2)
                         - self._ball_r < reach)
            ball_rows = [(*self._ball_c[j].tolist(), float(self._ball_r[j] + c))
                         for j in range(len(self._ball_r))]
            in_b = shapely.contains_xy(self.bounds, centres[mixed, 0], centres[mixed, 1])
            in_u = (np.zeros(mixed.size, dtype=bool) if self._obstacle_union is None else
                    shapely.intersects_xy(self._obstacle_union, centres[mixed, 0],
                                          centres[mixed, 1]))
            # a centre (almost) on an edge has no reliable side: exact test in that cell
            shaky = dseg[mixed] <= 1e-9 * size
            for k, cell in enumerate(mixed.tolist()):
                balls = [ball_rows[j] for j in np.flatnonzero(near_ball[k])]
                local[cell] = (float(centres[cell, 0]), float(centres[cell, 1]),
                               bool(in_b[k]), bool(in_u[k]), tuple(seg_of[k]), tuple(balls),
                               bool(shaky[k]))
        self._raster = (float(lo[0]), float(lo[1]), 1.0 / size, nx, ny,
                        [bytes(row) for row in grid], grid, local)
        self._point_fn = self._make_point_fn()

    def is_free(self, points: np.ndarray) -> np.ndarray:
        """Whether each point ``(N, 2)`` is free (exact)."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        if self._raster is None:
            self._calls += pts.shape[0]
            if self._calls <= _RASTER_AFTER:
                return self._is_free_exact(pts)
            self._build_raster()
        if pts.shape[0] == 1:
            return np.array([self._point_fn(float(pts[0, 0]), float(pts[0, 1]))])
        x0, y0, inv, nx, ny, _, grid, _ = self._raster
        ix = np.floor((pts[:, 0] - x0) * inv).astype(np.int64)
        iy = np.floor((pts[:, 1] - y0) * inv).astype(np.int64)
        ok = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
        state = np.full(pts.shape[0], _BLOCKED, dtype=np.uint8)
        state[ok] = grid[iy[ok], ix[ok]]
        out = state == _FREE
        mixed = np.flatnonzero(state == _MIXED)
        if mixed.size:
            out[mixed] = self._is_free_exact(pts[mixed])
        return out

    def is_free_point(self, x: float, y: float) -> bool:
        """Single-point :meth:`is_free` in plain Python, returning a ``bool`` (for OMPL).

        Certain cells answer at once. In a mixed cell only the pieces within c + half a
        diagonal of its centre can be within c of the point; the point's sides of the
        bounds and of the obstacles' union are the centre's, each flipped once per edge
        of that kind properly crossing the segment from the centre to the point (all
        such edges are among those pieces; the two edges at a vertex on that segment
        flip once for a crossing and zero or two times for a touch).
        """
        if self._raster is None:
            self._build_raster()
        return self._point_fn(float(x), float(y))

    def point_checker(self):
        """The fastest single-point test: a plain function ``(x, y) -> bool``.

        Same answer as :meth:`is_free_point`, without the method call overhead; hand it
        to OMPL's validity checker. With the clearance raster built, its certain cells
        answer and the rest go to the exact test (no point raster is built).
        """
        if self._clearance is not None:
            fast, c = self._clearance, self.clearance

            def checker(x: float, y: float) -> bool:
                status = fast.point_status(x, y, c)
                if status >= 0:
                    return bool(status)
                return bool(self._is_free_exact(np.array([[x, y]]))[0])

            return checker
        if self._raster is None:
            self._build_raster()
        return self._point_fn

    def _make_point_fn(self):
        x0, y0, inv, nx, ny, rows, _, local = self._raster
        c2 = self.clearance * self.clearance
        free_, blocked_ = _FREE, _BLOCKED

        def exact(x: float, y: float) -> bool:
            return bool(self._is_free_exact(np.array([[x, y]]))[0])

        fast = self._clearance
        cfast = self.clearance

        def point_free(x: float, y: float) -> bool:
            if fast is not None:
                status = fast.point_status(x, y, cfast)
                if status >= 0:
                    return bool(status)
            ix = int((x - x0) * inv // 1)
            iy = int((y - y0) * inv // 1)
            if ix < 0 or iy < 0 or ix >= nx or iy >= ny:
                return False
            s = rows[iy][ix]
            if s == free_:
                return True
            if s == blocked_:
                return False
            cx, cy, in_b, in_u, segs, balls, shaky = local[iy * nx + ix]
            if shaky:
                return exact(x, y)
            for ox, oy, rr in balls:
                if (x - ox) ** 2 + (y - oy) ** 2 < rr * rr:
                    return False
            for ax, ay, bx, by, kind in segs:
                ex, ey = bx - ax, by - ay
                t = ((x - ax) * ex + (y - ay) * ey) / (ex * ex + ey * ey)
                t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
                dx, dy = x - ax - t * ex, y - ay - t * ey
                dd = dx * dx + dy * dy
                if dd < c2 or dd == 0.0:
                    return False
                # edge [a, b] properly crossing [centre, point] flips the side
                d1 = ex * (cy - ay) - ey * (cx - ax)
                d2 = ex * (y - ay) - ey * (x - ax)
                if (d1 > 0) != (d2 > 0) and d1 != 0.0:
                    d3 = (x - cx) * (ay - cy) - (y - cy) * (ax - cx)
                    d4 = (x - cx) * (by - cy) - (y - cy) * (bx - cx)
                    if (d3 > 0) != (d4 > 0):
                        if kind:
                            in_u = not in_u
                        else:
                            in_b = not in_b
            return in_b and not in_u

        return point_free

    def segment_free(self, p, q) -> bool:
        """Whether every point of the segment [p, q] is free (exact).

        Certified cells of the clearance raster (once built) answer at once; otherwise
        the start is free, the segment stays ≥ c from every polygon/bounds edge (GEOS
        distance) and ≥ r + c from every disk centre (closed-form point–segment distance).
        """
        p = np.asarray(p, dtype=float).ravel()
        q = np.asarray(q, dtype=float).ravel()
        c = self.clearance
        if self._clearance is not None:
            status = self._clearance.segment_status(p, q, c)
            if status >= 0:
                return bool(status)
        if not bool(self._is_free_exact(p[None])[0]):
            return False
        if len(self._ball_r):
            d = point_segment_distance(self._ball_c, p[None], q[None])[:, 0]
            if np.any(d < self._ball_r + c):
                return False
        if np.array_equal(p, q):
            return True
        line = shapely.LineString([p, q])
        if len(self._seg_lines):
            hits = self._seg_tree.query(line, predicate="dwithin", distance=c) if c > 0 \
                else self._seg_tree.query(line, predicate="intersects")
            if hits.size:
                d = shapely.distance(line, self._seg_lines[hits])
                if c > 0 and np.any(d < c):
                    return False
                if c == 0 and np.any(d <= 0):
                    return False
        return True

    def bounding_box(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) corners of the bounds polygon."""
        b = self.bounds.bounds
        return np.array(b[:2], dtype=float), np.array(b[2:], dtype=float)

    # -- drawing geometry and components ------------------------------------------
    @cached_property
    def geometry(self):
        """The free region as shapely geometry, conservative (contained in the true one).

        bounds eroded by c·k minus the polygons dilated by c·k and the disks of radius
        (r + c)·k, with k = 1/cos(π/(4·quad_segs)) so that the chordal buffers contain
        the true round offsets.
        """
        k = BUFFER_FACTOR
        c = self.clearance
        region = self.bounds.buffer(-c * k, quad_segs=BUFFER_QUAD_SEGS) if c > 0 \
            else self.bounds
        blocks = [p.buffer(c * k, quad_segs=BUFFER_QUAD_SEGS) if c > 0 else p
                  for p in self._obstacle_polys]
        blocks += [shapely.Point(o).buffer((r + c) * k, quad_segs=BUFFER_QUAD_SEGS)
                   for o, r in self.circles if r + c > 0]
        if blocks:
            region = region.difference(shapely.union_all(blocks))
        return shapely.make_valid(region) if not region.is_valid else region

    @cached_property
    def _components(self) -> list[shapely.Polygon]:
        parts = _polygon_parts(self.geometry)
        parts = [p for p in parts if p.area > 0]
        parts.sort(key=lambda p: (round(p.bounds[0], 12), round(p.bounds[1], 12), -p.area))
        return parts

    def component_id(self, point) -> int | None:
        """Index of the connected free component holding the point (None if not free).

        Components are those of the conservative :attr:`geometry`, sorted by their lower
        left corner. A free point in the thin sliver between it and the true free space
        (width ≤ c·(k − 1)) gets the nearest component.
        """
        pt = np.asarray(point, dtype=float).ravel()
        if not bool(self._is_free_exact(pt[None])[0]):
            return None
        comps = self._components
        if not comps:
            return None
        g = shapely.Point(pt)
        d = shapely.distance(np.array(comps, dtype=object), g)
        return int(np.argmin(d))


# ------------------------------------------------------------------------- 3-D
class FreeSpace3D(FreeSpace):
    """Free space in a box minus spheres and boxes, with clearance.

    Free: inside [lo + c, hi − c] per axis, at distance ≥ r + c from sphere centres
    and ≥ c from every box (exact Euclidean point–box distance).

    Parameters
    ----------
    lo, hi
        Corners of the workspace box.
    spheres
        Sphere obstacles (centre, r).
    boxes
        Box obstacles (min corner, max corner).
    clearance
        c ≥ 0.
    voxels
        Resolution (voxels along the longest side) of the component labelling.
    """

    dim = 3

    def __init__(self, lo, hi, spheres, boxes, clearance: float, voxels: int = 48):
        self.lo = np.asarray(lo, dtype=float).reshape(3)
        self.hi = np.asarray(hi, dtype=float).reshape(3)
        if np.any(self.hi <= self.lo):
            raise ValueError("need hi > lo on every axis")
        if clearance < 0:
            raise ValueError("clearance must be >= 0")
        self.clearance = float(clearance)
        self.spheres = [(tuple(float(v) for v in c), float(r)) for c, r in spheres]
        self.boxes = [(tuple(float(v) for v in a), tuple(float(v) for v in b))
                      for a, b in boxes]
        self._sph_c = np.array([c for c, _ in self.spheres], dtype=float).reshape(-1, 3)
        self._sph_r = np.array([r for _, r in self.spheres], dtype=float)
        bl = np.array([np.minimum(a, b) for a, b in self.boxes], dtype=float).reshape(-1, 3)
        bh = np.array([np.maximum(a, b) for a, b in self.boxes], dtype=float).reshape(-1, 3)
        self._box_lo, self._box_hi = bl, bh
        self._pieces = Pieces(3, balls=(self._sph_c, self._sph_r), boxes=(bl, bh))
        self._voxels = int(voxels)

    def distance_to_obstacles(self, points: np.ndarray) -> np.ndarray:
        """Distance to the nearest obstacle or box face (0 inside obstacles/outside)."""
        x = np.atleast_2d(np.asarray(points, dtype=float))
        d = np.minimum((x - self.lo).min(axis=1), (self.hi - x).min(axis=1))
        d = np.maximum(d, 0.0)
        if len(self._sph_r):
            dd = np.linalg.norm(x[:, None] - self._sph_c[None], axis=2) - self._sph_r
            d = np.minimum(d, np.maximum(dd.min(axis=1), 0.0))
        if len(self._box_lo):
            d = np.minimum(d, point_box_distance(x, self._box_lo, self._box_hi).min(axis=1))
        return d

    def is_free(self, points: np.ndarray) -> np.ndarray:
        """Whether each point ``(N, 3)`` is free (exact arithmetic)."""
        return self.distance_to_obstacles(points) >= self.clearance

    def is_free_point(self, x: float, y: float, z: float) -> bool:
        """Single-point :meth:`is_free` in plain Python (for OMPL)."""
        c = self.clearance
        lo, hi = self.lo, self.hi
        if not (lo[0] + c <= x <= hi[0] - c and lo[1] + c <= y <= hi[1] - c
                and lo[2] + c <= z <= hi[2] - c):
            return False
        for (ox, oy, oz), r in self.spheres:
            rr = r + c
            if (x - ox) ** 2 + (y - oy) ** 2 + (z - oz) ** 2 < rr * rr:
                return False
        for (ax, ay, az), (bx, by, bz) in zip(self._box_lo.tolist(), self._box_hi.tolist(),
                                              strict=True):
            dx = max(ax - x, x - bx, 0.0)
            dy = max(ay - y, y - by, 0.0)
            dz = max(az - z, z - bz, 0.0)
            if dx * dx + dy * dy + dz * dz < c * c or (c == 0 and dx == dy == dz == 0):
                return False
        return True

    def segment_free(self, p, q) -> bool:
        """Whether every point of [p, q] is free (exact, closed form).

        Bounds: both ends inside the eroded box (convex). Spheres: point–segment distance
        of the centre. Boxes: :func:`segment_box_distance`, the exact minimum of the
        piecewise-quadratic squared distance along the segment.
        """
        p = np.asarray(p, dtype=float).ravel()
        q = np.asarray(q, dtype=float).ravel()
        c = self.clearance
        for x in (p, q):
            if np.any(x < self.lo + c) or np.any(x > self.hi - c):
                return False
        if len(self._sph_r):
            d = point_segment_distance(self._sph_c, p[None], q[None])[:, 0]
            if np.any(d < self._sph_r + c):
                return False
        if not len(self._box_lo):
            return True
        dist = segment_box_distance(p, q, self._box_lo, self._box_hi)
        return bool(np.all(dist >= c)) if c > 0 else bool(np.all(dist > 0))

    def bounding_box(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) corners of the workspace box."""
        return self.lo.copy(), self.hi.copy()

    def _outer_limit(self, z: np.ndarray, body: ConvexBody) -> float:
        c = self.clearance
        eye = np.eye(3)
        sp = body.support(eye)
        sm = body.support(-eye)
        lim = np.concatenate([(self.hi - c - z) / sp, (z - self.lo - c) / sm])
        return float(lim.min())

    def _outer_margin(self, z: np.ndarray, body: ConvexBody) -> float:
        c = self.clearance
        eye = np.eye(3)
        m = np.concatenate([(self.hi - c - z) - body.support(eye),
                            (z - self.lo - c) - body.support(-eye)])
        return float(m.min())

    @cached_property
    def _labels(self):
        from scipy import ndimage

        size = float((self.hi - self.lo).max()) / self._voxels
        n = np.maximum(np.ceil((self.hi - self.lo) / size).astype(int), 1)
        axes = [self.lo[k] + (np.arange(n[k]) + 0.5) * size for k in range(3)]
        g = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        d = self.distance_to_obstacles(g)
        half_diag = size * math.sqrt(3.0) / 2.0 * (1 + 1e-9)
        free = (d >= self.clearance + half_diag).reshape(tuple(n))
        labels, count = ndimage.label(free)
        return labels, size, n, count

    def component_id(self, point) -> int | None:
        """Connected component of a free point, from voxels that are certainly free.

        Voxels whose centre is at distance ≥ c + half a diagonal are wholly free and
        are labelled by 6-connectivity; a point takes the label of its voxel, or of a
        neighbouring certainly free voxel it sees by a free segment. None if not free
        (or, rarely, in a pocket narrower than a voxel).
        """
        x = np.asarray(point, dtype=float).ravel()
        if not bool(self.is_free(x[None])[0]):
            return None
        labels, size, n, _ = self._labels
        i = np.floor((x - self.lo) / size).astype(int)
        best = None
        for di in np.ndindex(5, 5, 5):
            j = i + np.array(di) - 2
            if np.any(j < 0) or np.any(j >= n):
                continue
            lab = int(labels[tuple(j)])
            if lab == 0:
                continue
            centre = self.lo + (j + 0.5) * size
            dist = float(np.linalg.norm(centre - x))
            if best is not None and dist >= best[0]:
                continue
            if dist == 0 or self.segment_free(x, centre):
                best = (dist, lab - 1)
        return None if best is None else best[1]

    @property
    def geometry(self):
        """No drawing geometry in 3-D (None)."""
        return None
