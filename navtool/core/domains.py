"""Waypoints along a path and the maximal domain of every leg (docs/design.md §3, eq. 13).

Placement
---------
A canonical leg (:class:`navtool.core.tables.CanonicalLeg`) has the domain
D₀ = {Σ|y_k/a_k|^p < 1} (a₁ = 1) and the goal ball B(g₀, ε), g₀ on the +x axis. Leg i
goes from waypoint q_{i−1} (start set G_{i−1} = B(q_{i−1}, r_{i−1})) to q_i. The shape is
placed by the similarity world = offset + ℓ R y (:class:`~navtool.core.transforms.Similarity`)
with R turning canonical +x onto q_i − q_{i−1} (optionally by a few extra angles, in
3-D a roll about the leg axis) and offset = q_i − ℓ R g₀, so the canonical goal centre
lands exactly on q_i and G_i = B(q_i, ℓε). Then D(ℓ) = q_i + ℓ R (D₀ − g₀): because D₀
is convex with g₀ inside, D(ℓ) grows monotonically with ℓ, and the constraints of
paper eq. (13) are an interval of scales:

* D ⊂ free space (exact, :meth:`~navtool.core.free_space.FreeSpace.scale_limit`):
  ℓ ≤ ℓ_free, computed directly as min over obstacle pieces of max_u N_K(u)/s(u)
  (a rigorous lower bound of the true limit; no bisection needed);
* closure(G_{i−1}) ⊂ D: ℓ ≥ ℓ_min, the largest gauge of the vertices of a polygon
  (polytope) that contains the ball — a regular 96-gon of circumradius
  r/cos(π/96) (5.4e−4 r beyond the ball) in 2-D, a hull of 800 sphere points scaled
  by its inradius in 3-D, the two end points in 1-D. F is convex, so those vertices
  inside D put the whole ball inside. Each gauge is found along its ray (closed form
  for p = 2, Newton's method otherwise; certified by a check just inside, bisection
  as fallback), rounded up, then multiplied by (1 + 1e−9) for the strict inclusion of
  the closure;
* closure(G_{i−1}) ∩ closure(G_i) = ∅: ℓ < (|q_i − q_{i−1}| − r_{i−1})/ε;
* ℓε ≤ r_N on the final leg (whose waypoint is the mission goal itself) and
  ℓε ≤ r_max on intermediate legs; the default r_max = 2·r_N
  (:data:`DEFAULT_MAX_GOAL_FACTOR`): intermediate goal sets are hand-over regions and
  may be looser than the final one, while staying small enough to fit the next leg;
* G_i ⊂ D holds for every valid canonical leg (checked once per shape).

The placement is feasible iff ℓ_min ≤ ℓ_max = min(ℓ_free, caps)·(1 − 1e−8); the chosen
scale is that ℓ_max, and it satisfies every constraint (the free-space bound comes with
proving directions, the goal-set bounds are closed form or rounded outward); the placed
domain is checked once more with :meth:`~navtool.core.free_space.FreeSpace.contains_domain`.

"Maximal" domain
----------------
For each shape (tables sharing one geometry, such as the car's κ family, are placed
once) and each trial angle the largest feasible ℓ is taken — the largest domain of that
shape. Among the feasible shapes the objective decides:

* with a ``cost(shape_index, canonical_points)`` callable, the expected optimal cost
  −log g at the leg's start waypoint q_{i−1} (what the robot pays), lowest first; every
  table of a geometry group is evaluated at the same placement;
* otherwise the largest area (length, volume) ℓ^d |D₀|.

Waypoints
---------
Greedy along the planner's polyline, by arc length: from q_{i−1}, first try the goal
itself as the final leg; otherwise the next waypoint is the farthest path point for
which some shape admits a feasible placement — candidates on a grid of
``scan_points`` arc lengths (only those within reach, ℓ_cap·radius(S), and seen from
q_{i−1} by a free segment, since a convex D holding both goal sets contains the segment),
tried far to near, then refined by ``refine_steps`` bisection steps toward the next
(infeasible) candidate. If nothing fits, shorter legs are tried on a geometric ladder
down to ``min_leg_length`` (default 1.05·r_{i−1}); if still nothing fits a
:class:`navtool.errors.GeometryError` names the place, the local free width and what
the smallest shape needs. An intermediate waypoint must also stay farther than
2 r_i + r_N from the goal, so the final leg cannot be left without room. Optionally
(``max_leg_cost``) a placement is acceptable only when its expected cost at the start
waypoint is bounded, which trades more legs for cheaper ones.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from navtool.core.convex import ConvexBody, gauge_bounds
from navtool.core.free_space import FreeSpace
from navtool.core.superellipse import Superellipse
from navtool.core.tables import CanonicalLeg
from navtool.core.transforms import Similarity, rotation_2d, rotation_aligning_x
from navtool.errors import GeometryError

__all__ = [
    "DEFAULT_MAX_GOAL_FACTOR",
    "DEFAULT_GOAL_FLOOR_FACTOR",
    "FittedLeg",
    "Placement",
    "ShapeGroup",
    "dedupe_shapes",
    "ball_vertices",
    "place_leg",
    "refine_placement",
    "fit_legs",
]

#: Default r_max = DEFAULT_MAX_GOAL_FACTOR · r_N for intermediate goal sets.
DEFAULT_MAX_GOAL_FACTOR = 2.0
#: Default floor DEFAULT_GOAL_FLOOR_FACTOR · r_N of intermediate goal radii (relaxed by
#: halves where a passage leaves no room).
DEFAULT_GOAL_FLOOR_FACTOR = 0.25
_STRICT = 1.0 + 1e-9
#: The chosen scale is ℓ_max·(1 − 1e−8): a relative margin under the exact limit so the
#: independent containment check (about the domain's centre) proves it too.
_SHRINK = 1.0 - 1e-8

#: ``cost(shape_index, canonical_points) -> (N,)``; a cost with a true ``uses_scale``
#: attribute is called as ``cost(shape_index, canonical_points, scale)`` (the
#: placement's ℓ: a time cost's μ = 2qℓ²/σ² depends on it).
CostFn = Callable[..., np.ndarray]


@dataclass(frozen=True)
class FittedLeg:
    """One leg of the mission: start set, goal set, the placed shape and its domain.

    Attributes
    ----------
    index
        Leg number i (1-based: leg i reaches waypoint q_i).
    start_center, start_radius
        G_{i−1} = B(q_{i−1}, r_{i−1}).
    goal_center, goal_radius
        G_i = B(q_i, ℓε).
    shape_index
        Index into the caller's list of canonical shapes (tables).
    transform
        world = offset + ℓ R canonical.
    domain
        D_i in world coordinates.
    objective
        The objective value: the expected cost −log g at q_{i−1} (``objective_kind``
        ``"cost"``, lower is better) or the area/length/volume (``"area"``).
    objective_kind
        ``"cost"`` or ``"area"``.
    """

    index: int
    start_center: tuple[float, ...]
    start_radius: float
    goal_center: tuple[float, ...]
    goal_radius: float
    shape_index: int
    transform: Similarity
    domain: Superellipse
    objective: float
    objective_kind: str

    @property
    def scale(self) -> float:
        """ℓ, the placement's scale."""
        return self.transform.scale


@dataclass(frozen=True)
class ShapeGroup:
    """Canonical shapes sharing one geometry (domain, exponent, goal ball)."""

    leg: CanonicalLeg
    indices: tuple[int, ...]

    @property
    def body_semi_axes(self) -> tuple[float, ...]:
        """Semi-axes of D₀."""
        return self.leg.semi_axes


@dataclass(frozen=True)
class Placement:
    """A feasible placement of one shape group on one leg.

    Attributes
    ----------
    group
        Index into the deduplicated groups.
    transform
        The similarity at the chosen (largest) scale.
    scale_min, scale_max
        The feasible interval [ℓ_min, ℓ_max]; ``transform.scale == scale_max``.
    """

    group: int
    transform: Similarity
    scale_min: float
    scale_max: float

    def domain(self, leg: CanonicalLeg) -> Superellipse:
        """D(ℓ) in world coordinates."""
        t = self.transform
        return Superellipse.make(t.offset, tuple(t.scale * a for a in leg.semi_axes),
                                 leg.exponent, rotation=t.matrix)


def _geometry_key(leg: CanonicalLeg) -> tuple:
    return (leg.dim, tuple(round(a, 12) for a in leg.semi_axes), round(leg.exponent, 12),
            tuple(round(v, 12) for v in leg.goal_center), round(leg.goal_radius, 12))


def dedupe_shapes(shapes: Sequence[CanonicalLeg]) -> list[ShapeGroup]:
    """Group shapes by geometry (semi-axes, exponent, goal centre and radius).

    Also checks that each goal ball lies inside its domain (G ⊂ D, required of a
    canonical leg) and raises ``ValueError`` otherwise.
    """
    if not shapes:
        raise ValueError("no canonical shapes given")
    groups: dict[tuple, list[int]] = {}
    for i, leg in enumerate(shapes):
        groups.setdefault(_geometry_key(leg), []).append(i)
    out = []
    for idx in groups.values():
        leg = shapes[idx[0]]
        verts = np.asarray(leg.goal_center) + leg.goal_radius * ball_vertices(leg.dim)
        if not np.all(leg.domain().level(verts) < 1.0):
            raise ValueError(f"shape {idx[0]}: the goal ball is not inside the domain")
        out.append(ShapeGroup(leg, tuple(idx)))
    return out


@lru_cache(maxsize=4)
def ball_vertices(dim: int) -> np.ndarray:
    """Vertices of a polytope that contains the closed unit ball, ``(M, dim)``.

    1-D: ±1 (exact). 2-D: the regular 96-gon of circumradius 1/cos(π/96). 3-D: the
    convex hull of 800 Fibonacci points on the sphere, scaled by 1/inradius.
    """
    if dim == 1:
        return np.array([[-1.0], [1.0]])
    if dim == 2:
        m = 96
        t = (np.arange(m) + 0.5) * (2 * np.pi / m)
        return np.column_stack([np.cos(t), np.sin(t)]) / math.cos(math.pi / m)
    from scipy.spatial import ConvexHull

    m = 800
    k = np.arange(m) + 0.5
    z = 1.0 - 2.0 * k / m
    r = np.sqrt(1.0 - z * z)
    phi = np.pi * (3.0 - math.sqrt(5.0)) * k
    pts = np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)
    hull = ConvexHull(pts)
    inradius = float(np.min(-hull.equations[:, -1]))
    return pts / (inradius * (1.0 - 1e-12))


def _gauge(body: ConvexBody, w: np.ndarray) -> np.ndarray:
    """Upper bounds on the gauge γ(w) (:func:`navtool.core.convex.gauge_bounds`)."""
    return gauge_bounds(body, w)[1]


def _rotation(direction: np.ndarray, offset: float) -> np.ndarray:
    d = direction.size
    if d == 1:
        return np.array([[1.0 if direction[0] >= 0 else -1.0]])
    if d == 2:
        return rotation_2d(math.atan2(direction[1], direction[0]) + offset)
    r = rotation_aligning_x(direction)
    c, s = math.cos(offset), math.sin(offset)
    roll = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    return r @ roll


def _leg_frame(group: ShapeGroup, start, start_radius: float, goal, goal_radius_cap: float):
    """(q_{i−1}, q_i, q_i − q_{i−1}, its length, ε, cap) of a leg for one shape.

    cap = min((|q_i − q_{i−1}| − r_{i−1})/ε, r_cap/ε)/(1 + 1e−9): the largest scale at
    which the goal set ℓε stays clear of G_{i−1} and within its radius cap.
    """
    q0 = np.asarray(start, dtype=float).ravel()
    q1 = np.asarray(goal, dtype=float).ravel()
    d = q1 - q0
    dist = float(np.linalg.norm(d))
    eps = group.leg.goal_radius
    cap = min((dist - start_radius) / eps / _STRICT, goal_radius_cap / eps)
    return q0, q1, d, dist, eps, cap


def place_leg(free: FreeSpace, group: ShapeGroup, group_index: int, start, start_radius: float,
              goal, goal_radius_cap: float,
              angle_offsets: Sequence[float] = (0.0,),
              feasibility_only: bool = False, start_margin: float = 0.0,
              fast: bool = True, goal_radius_floor: float = 0.0) -> list[Placement]:
    """All feasible placements (one per trial angle) of a shape on a leg, at ℓ_max.

    Parameters
    ----------
    free
        The free space.
    group
        The shape (its geometry).
    group_index
        Recorded in the result.
    start, start_radius
        G_{i−1}.
    goal
        q_i (the canonical goal centre maps onto it).
    goal_radius_cap
        r_N (final leg) or r_max (intermediate).
    angle_offsets
        Extra rotations: about the normal in 2-D, a roll about the leg axis in 3-D.
    feasibility_only
        Stop at the first feasible angle and return it at ℓ_min (whether the leg is
        possible at all; the scale search then stops as soon as ℓ_min is proved).
    start_margin
        m ≥ 0: require B(q_{i−1}, r_{i−1} + m) ⊂ D, so every start on ∂G_{i−1} is at
        least m from the domain's wall (disjointness still uses r_{i−1}).
    goal_radius_floor
        Least goal radius ℓε of the placement (intermediate legs: no tiny hand-over
        sets), i.e. ℓ ≥ floor/ε.
    fast
        Use the free space's fast, rigorous (conservative) scale bound where it has one
        (:meth:`~navtool.core.free_space.FreeSpace.fast_scale_limit`); False: the exact
        dual bound, as tight as it gets (:func:`refine_placement` enlarges a chosen fast
        placement to it).

    Returns
    -------
    list of Placement
        Empty when no angle is feasible.
    """
    leg = group.leg
    q0, q1, d, dist, eps, cap = _leg_frame(group, start, start_radius, goal, goal_radius_cap)
    if not cap > 0 or dist == 0:
        return []
    g0 = np.asarray(leg.goal_center, dtype=float)
    verts = q0 + (start_radius + start_margin) * ball_vertices(leg.dim) - q1
    offsets = (0.0,) if leg.dim == 1 else tuple(angle_offsets)
    out = []
    for off in offsets:
        rot = _rotation(d, off)
        body = ConvexBody.make(leg.semi_axes, leg.exponent, rot, g0)
        lmin = max(float(_gauge(body, verts).max()) * _STRICT, goal_radius_floor / eps)
        if not lmin < cap:
            continue
        quick = free.fast_scale_limit(q1, body, cap=cap, floor=lmin) if fast else None
        if feasibility_only:
            if quick is not None:
                ok = quick * _SHRINK >= lmin
            else:
                ok = free.scale_limit(q1, body, cap=lmin, floor=lmin * _SHRINK) >= \
                    lmin * _SHRINK
            if ok:
                offset = q1 - lmin * (rot @ g0)
                return [Placement(group_index, Similarity.from_matrix(offset, lmin, rot),
                                  lmin, lmin)]
            continue
        if quick is not None:
            # rigorous by construction (navtool/core/clearance.py): no further check
            lmax = quick * _SHRINK
            if not lmax >= lmin:
                continue
            offset = q1 - lmax * (rot @ g0)
            out.append(Placement(group_index, Similarity.from_matrix(offset, lmax, rot),
                                 lmin, lmax))
            continue
        lmax = free.scale_limit(q1, body, cap=cap, floor=lmin) * _SHRINK
        if not lmax >= lmin:
            continue
        offset = q1 - lmax * (rot @ g0)
        pl = Placement(group_index, Similarity.from_matrix(offset, lmax, rot), lmin, lmax)
        # independent check of the placed domain, through its centre (defence in depth)
        if not free.contains_domain(pl.domain(leg)):
            continue
        out.append(pl)
    return out


def lowest_rung(free: FreeSpace, group: ShapeGroup, start, start_radius: float, goal,
                goal_radius_cap: float, rungs: Sequence[tuple[float, float]],
                angle_offsets: Sequence[float] = (0.0,), fast: bool = True,
                below: int | None = None) -> int | None:
    """The first rung (start margin, goal floor) at which the shape fits the leg at all.

    The rungs of :func:`fit_legs` are relaxed one after the other (each asks no more
    than the one before), so one scale bound per trial angle answers all of them:
    rung k is feasible iff ℓ_min,k < cap and the (fast or exact) bound on ℓ_free is at
    least ℓ_min,k, where ℓ_min,k = max(ℓ_min of B(q_{i−1}, r_{i−1} + m_k), f_k/ε) as in
    :func:`place_leg`. Only rungs before ``below`` are considered. Returns the index,
    or None.
    """
    leg = group.leg
    q0, q1, d, dist, eps, cap = _leg_frame(group, start, start_radius, goal, goal_radius_cap)
    n = len(rungs) if below is None else min(below, len(rungs))
    if not cap > 0 or dist == 0 or n <= 0:
        return None
    g0 = np.asarray(leg.goal_center, dtype=float)
    margins = sorted({float(m) for m, _ in rungs[:n]})
    unit = ball_vertices(leg.dim)
    verts = np.concatenate([q0 + (start_radius + m) * unit - q1 for m in margins])
    offsets = (0.0,) if leg.dim == 1 else tuple(angle_offsets)
    best = None
    for off in offsets:
        rot = _rotation(d, off)
        body = ConvexBody.make(leg.semi_axes, leg.exponent, rot, g0)
        gam = _gauge(body, verts).reshape(len(margins), -1).max(axis=1) * _STRICT
        by_margin = dict(zip(margins, gam.tolist(), strict=True))
        top = n if best is None else best
        need = [(k, max(by_margin[float(rungs[k][0])], rungs[k][1] / eps))
                for k in range(top)]
        need = [(k, lm) for k, lm in need if lm < cap]
        if not need:
            continue
        lo = min(lm for _, lm in need)
        if fast:
            quick = free.fast_scale_limit(q1, body, cap=cap, floor=lo)
        else:
            quick = None
        if quick is not None:
            ell = quick * _SHRINK
        else:
            hi = max(lm for _, lm in need)
            ell = free.scale_limit(q1, body, cap=hi, floor=lo * _SHRINK)
            need = [(k, lm * _SHRINK) for k, lm in need]
        for k, lm in need:
            if ell >= lm:
                best = k
                break
        if best == 0:
            return 0
    return best


def refine_placement(free: FreeSpace, group: ShapeGroup, pl: Placement, goal,
                     cap: float) -> Placement:
    """A chosen placement enlarged to the exact dual bound (never smaller), then checked.

    The fast bound is conservative by a few raster cells; the exact
    :meth:`~navtool.core.free_space.FreeSpace.scale_limit` (with the fast scale as its
    floor) gives the domain back what the raster withheld. The result is verified with
    :meth:`~navtool.core.free_space.FreeSpace.contains_domain`; if that fails the fast
    placement (rigorous on its own) is kept.
    """
    leg = group.leg
    q1 = np.asarray(goal, dtype=float).ravel()
    rot = pl.transform.matrix
    g0 = np.asarray(leg.goal_center, dtype=float)
    body = ConvexBody.make(leg.semi_axes, leg.exponent, rot, g0)
    exact = free.scale_limit(q1, body, cap=cap) * _SHRINK
    if not exact > pl.scale_max:
        return pl
    offset = q1 - exact * (rot @ g0)
    bigger = Placement(pl.group, Similarity.from_matrix(offset, exact, rot), pl.scale_min,
                       exact)
    return bigger if free.contains_domain(bigger.domain(leg)) else pl


def _score(placement: Placement, group: ShapeGroup, start: np.ndarray,
           cost: CostFn | None, heading: float | None = None) -> tuple[float, int, str]:
    """(value to minimise, chosen shape index, kind).

    With a ``heading`` (the car's, at the start waypoint) the cost is evaluated at the
    canonical state (y, θ − angle) instead of a position.
    """
    if cost is None:
        area = group.leg.domain().area() * placement.transform.scale ** group.leg.dim
        return -area, group.indices[0], "area"
    y = placement.transform.to_canonical(start[None])
    if heading is not None:
        y = np.column_stack([y, [(heading - placement.transform.angle) % (2 * math.pi)]])
    best = (math.inf, group.indices[0], "cost")
    scaled = bool(getattr(cost, "uses_scale", False))
    for i in group.indices:
        v = float(np.asarray(cost(i, y, placement.transform.scale) if scaled
                             else cost(i, y)).ravel()[0])
        if v < best[0]:
            best = (v, i, "cost")
    return best


class _Path:
    """A polyline with arc-length parametrisation (and headings at its vertices)."""

    def __init__(self, pts: np.ndarray, headings: np.ndarray | None = None):
        self.pts = pts
        self.headings = headings
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        self.s = np.concatenate([[0.0], np.cumsum(seg)])
        self.length = float(self.s[-1])

    def heading_at(self, s: float) -> float | None:
        """The heading of the vertex nearest arc length s (None without headings)."""
        if self.headings is None:
            return None
        k = int(np.argmin(np.abs(self.s - s)))
        return float(self.headings[k])

    def at(self, s: float) -> np.ndarray:
        s = min(max(s, 0.0), self.length)
        k = int(np.searchsorted(self.s, s, side="right") - 1)
        k = min(max(k, 0), len(self.pts) - 2)
        span = self.s[k + 1] - self.s[k]
        t = 0.0 if span == 0 else (s - self.s[k]) / span
        return self.pts[k] + t * (self.pts[k + 1] - self.pts[k])


def fit_legs(free: FreeSpace, path, start, goal, start_radius: float, goal_radius: float,
             shapes: Sequence[CanonicalLeg], cost: CostFn | None = None, *,
             max_goal_radius: float | None = None,
             angle_offsets: Sequence[float] = (0.0,),
             min_leg_length: float | None = None, max_leg_cost: float | None = None,
             start_margin: float = 0.0, min_goal_radius: float | None = None,
             scan_points: int = 24,
             refine_steps: int = 8, max_legs: int = 1000,
             progress: Callable[[str], None] | None = None, fast: bool = True,
             headings: np.ndarray | None = None
             ) -> tuple[list[FittedLeg], np.ndarray]:
    """Cut a collision-free path into legs and fit the maximal domain of each.

    Parameters
    ----------
    free
        The free space (1-, 2- or 3-D).
    path
        Polyline from the planner, ``(K, d)``; the start and goal are prepended or
        appended when the path does not begin or end there.
    start, goal
        Mission start q₀ and goal q_N.
    start_radius, goal_radius
        r₀ (the start set G₀) and r_N (the required goal set).
    shapes
        Candidate canonical legs (one per table; duplicates by geometry are placed once).
    cost
        Optional ``cost(shape_index, canonical_points (N, d)) -> (N,)``, the expected
        cost −log g; when given it is the objective (lowest at the start waypoint),
        otherwise the area (largest).
    max_goal_radius
        r_max for intermediate goal sets; default ``DEFAULT_MAX_GOAL_FACTOR · r_N``.
    angle_offsets
        Extra rotations tried for every placement (radians).
    min_leg_length
        Shortest leg tried before giving up; default 1.05 · r_{i−1}.
    max_leg_cost
        With ``cost``: a leg (placement) is acceptable only if its expected cost at the
        start waypoint is ≤ this bound, so legs are shortened until the robot's cost
        −log g per leg (g: the success probability of the uncontrolled process) stays
        bounded. ``None``: no bound (the farthest feasible waypoint).
    start_margin
        m ≥ 0: every start on ∂G_{i−1} must be at least m inside D_i (B(q_{i−1},
        r_{i−1} + m) ⊂ D_i). Where no placement meets (m, max_leg_cost, floor), the
        goal floor and cost cap are relaxed first, the margin last: (m, c + 1, f/2),
        (m, c + 2, f/4), (m, none, 0), (m/2, none, 0), (m/4, none, 0), (0, none, 0)
        for that leg (the first rung that fits; :func:`lowest_rung`).
    min_goal_radius
        f, the least radius of an intermediate goal set (default
        ``DEFAULT_GOAL_FLOOR_FACTOR · r_N``; at most half its cap).
    scan_points, refine_steps
        Candidate arc lengths per leg and bisection steps refining the chosen one.
    max_legs
        Safety bound on the number of legs.
    progress
        Called with a short message after every fitted leg.
    fast
        Search with the free space's fast certified scale bound (then refine the chosen
        placements exactly); False: the exact dual bound throughout (slower; the
        benchmarks compare the two).
    headings
        The car's heading at every vertex of ``path`` (a Dubins route): the cost is then
        evaluated at the heading the car arrives with, not facing along the leg.

    Returns
    -------
    legs : list of FittedLeg
    waypoints : numpy.ndarray
        ``(N + 1, d)``: q₀ = start, ..., q_N = goal.

    Raises
    ------
    GeometryError
        When no shape fits somewhere along the path, even for the shortest legs.
    """
    dim = free.dim
    if max_leg_cost is not None and cost is None:
        raise ValueError("max_leg_cost needs a cost function")
    q_start = np.asarray(start, dtype=float).reshape(dim)
    q_goal = np.asarray(goal, dtype=float).reshape(dim)
    pts = np.asarray(path, dtype=float).reshape(-1, dim)
    if len(pts) == 0 or np.linalg.norm(pts[0] - q_start) > 1e-9:
        pts = np.vstack([q_start, pts])
    if np.linalg.norm(pts[-1] - q_goal) > 1e-9:
        pts = np.vstack([pts, q_goal])
    pts[0], pts[-1] = q_start, q_goal
    keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 0])
    heads = None
    if headings is not None and len(headings) == len(np.asarray(path).reshape(-1, dim)) \
            and len(pts) == len(headings) and keep.sum() >= 2:
        heads = np.asarray(headings, dtype=float)[keep]
    poly = _Path(pts[keep] if keep.sum() >= 2 else np.vstack([q_start, q_goal]), heads)
    here = [0.0]  # arc length of the current leg's start waypoint
    for name, q in (("start", q_start), ("goal", q_goal)):
        if not bool(free.is_free(q[None])[0]):
            raise GeometryError(f"the {name} {tuple(np.round(q, 4))} is not in free space")
    if start_radius <= 0 or goal_radius <= 0:
        raise ValueError("start_radius and goal_radius must be > 0")
    if np.linalg.norm(q_goal - q_start) <= start_radius:
        raise GeometryError(
            f"the goal {tuple(np.round(q_goal, 4))} lies in the start set (radius "
            f"{start_radius:.3g}): the goal sets of a leg must be disjoint")
    groups = dedupe_shapes(shapes)
    if any(g.leg.dim != dim for g in groups):
        raise ValueError(f"every shape must be {dim}-D")
    r_max = DEFAULT_MAX_GOAL_FACTOR * goal_radius if max_goal_radius is None \
        else float(max_goal_radius)

    margin = [0.0, max_leg_cost, 0.0]  # start margin, cost cap, goal floor (set below)
    precise = [False]  # True: exact scale bounds (the fast raster found nothing)

    def goal_cap(q1, rcap):
        # intermediate (rcap None): r_i ≤ r_max, and 2 r_i + r_N < |q_N − q_i| leaves
        # the final leg room; None when there is none
        if rcap is not None:
            return rcap
        room = 0.5 * (float(np.linalg.norm(q_goal - q1)) - goal_radius) / _STRICT
        rcap = min(r_max, room)
        return rcap if rcap > 0 else None

    def best_placement(q0, r0, q1, rcap, final, any_only=False):
        rcap = goal_cap(q1, rcap)
        if rcap is None:
            return None
        best = None
        floor = 0.0 if final else min(margin[2], 0.5 * rcap)
        for gi, grp in enumerate(groups):
            for pl in place_leg(free, grp, gi, q0, r0, q1, rcap, angle_offsets,
                                feasibility_only=any_only and margin[1] is None,
                                start_margin=margin[0], fast=not precise[0],
                                goal_radius_floor=floor):
                if any_only and margin[1] is None:
                    return ((0.0, grp.indices[0], "any"), pl)
                score = _score(pl, grp, q0, cost, poly.heading_at(here[0]))
                if margin[1] is not None and not score[0] <= margin[1]:
                    continue
                if any_only:  # the first acceptable placement proves feasibility
                    return (score, pl)
                if best is None or score[0] < best[0][0]:
                    best = (score, pl, rcap)
        return best

    def level_at(q0, r0, q1, rcap, final, below=None):
        # the lowest rung of ``margins`` at which some shape fits (None: none before
        # ``below``); the same goal caps as best_placement
        rcap = goal_cap(q1, rcap)
        if rcap is None:
            return None
        rungs = [(m, 0.0 if final else min(f, 0.5 * rcap)) for m, _c, f in margins]
        best = below
        for grp in groups:
            k = lowest_rung(free, grp, q0, r0, q1, rcap, rungs, angle_offsets,
                            fast=not precise[0], below=best)
            if k is not None:
                best = k
                if k == 0:
                    break
        return None if best == below else best

    # D(ℓ) ⊂ B(q_i, ℓ·radius(S)) must hold q_{i−1}: |q_i − q_{i−1}| < ℓ_cap·radius(S)
    reach = max(r_max / g.leg.goal_radius * ConvexBody.make(
        g.leg.semi_axes, g.leg.exponent, np.eye(dim), g.leg.goal_center).radius()
        for g in groups)

    legs: list[FittedLeg] = []
    waypoints = [q_start]
    q0, r0, s0 = q_start, float(start_radius), 0.0
    # Where a passage leaves no room, the goal floor and the cost cap are relaxed first,
    # the start margin (what keeps the law's start inside its own domain) last:
    # (m, c, f), (m, c + 1, f/2), (m, c + 2, f/4), (m, none, 0), then (m/2, none, 0),
    # (m/4, none, 0), (0, none, 0).
    c = max_leg_cost
    f = DEFAULT_GOAL_FLOOR_FACTOR * goal_radius if min_goal_radius is None \
        else float(min_goal_radius)
    margins = [(start_margin, None if c is None else c + k, f / 2**k) for k in range(3)]
    margins += [(start_margin / 2**k, None, 0.0) for k in range(3)]
    margins.append((0.0, None, 0.0))
    margins = list(dict.fromkeys(margins))  # without a margin or a floor: fewer rungs
    while True:
        if len(legs) >= max_legs:
            raise GeometryError(f"more than {max_legs} legs needed; the path is too long "
                                "for the shapes")
        found = None
        for exact_pass in ((False, True) if fast else (True,)):
            precise[0] = exact_pass
            if max_leg_cost is None:  # one scan answers every rung (lowest_rung)
                found = _search_rungs(free, poly, q0, r0, s0, q_goal, goal_radius, reach,
                                      level_at, best_placement, margins, margin,
                                      scan_points, refine_steps, min_leg_length)
                if found is not None:
                    break
                continue
            for limits in margins:
                margin[:] = limits
                if free.segment_free(q0, q_goal):
                    b = best_placement(q0, r0, q_goal, goal_radius, True)
                    if b is not None:
                        found = (poly.length, q_goal, b, True)
                if found is None:
                    found = _next_waypoint(free, poly, q0, r0, s0, reach, best_placement,
                                           scan_points, refine_steps, min_leg_length)
                if found is not None:
                    break
            if found is not None:
                break
        precise[0] = False
        if found is None:
            _raise_no_fit(free, groups, q0, r0)
        s1, q1, (score, pl, rcap), final = found
        grp = groups[pl.group]
        refined = refine_placement(free, grp, pl, q1, _scale_cap(pl, grp, q0, r0, rcap))
        if refined is not pl:
            pl = refined
            score = _score(pl, grp, q0, cost, poly.heading_at(here[0]))
        legs.append(FittedLeg(
            index=len(legs) + 1,
            start_center=tuple(float(v) for v in q0),
            start_radius=float(r0),
            goal_center=tuple(float(v) for v in q1),
            goal_radius=float(pl.transform.scale * grp.leg.goal_radius),
            shape_index=int(score[1]),
            transform=pl.transform,
            domain=pl.domain(grp.leg),
            objective=float(-score[0] if score[2] == "area" else score[0]),
            objective_kind=score[2],
        ))
        waypoints.append(np.asarray(q1, dtype=float))
        if progress is not None:
            progress(f"fitted leg {len(legs)} ({min(s1, poly.length):.3g} of "
                     f"{poly.length:.3g} along the path)")
        if final:
            break
        q0, r0, s0 = np.asarray(q1, dtype=float), legs[-1].goal_radius, s1
        here[0] = s1
    return legs, np.array(waypoints)


def _candidates(poly, s0, r0, scan_points, min_leg_length) -> np.ndarray:
    """Arc lengths to try for the next waypoint, far to near (module notes)."""
    remaining = poly.length - s0
    min_len = 1.05 * r0 if min_leg_length is None else float(min_leg_length)
    grid = s0 + remaining * np.arange(1, scan_points + 1) / (scan_points + 1)
    ladder = []
    step = remaining / (scan_points + 1)
    while step > min_len:
        step *= 0.5
        ladder.append(s0 + max(step, min_len))
    return np.unique(np.concatenate([grid, ladder]))[::-1]


def _search_rungs(free, poly, q0, r0, s0, q_goal, goal_radius, reach, level_at,
                  best_placement, margins, margin, scan_points, refine_steps,
                  min_leg_length):
    """The next leg at the first rung that admits one: the goal, else the farthest waypoint.

    The same choice as trying the rungs one by one (the goal first at each rung, then
    the farthest feasible waypoint), in one scan of the candidates: each candidate's
    lowest feasible rung comes from one scale bound per shape and angle
    (:func:`lowest_rung`), and only rungs better than the best found so far are asked.
    """
    goal_level = level_at(q0, r0, q_goal, goal_radius, True) \
        if free.segment_free(q0, q_goal) else None
    hit = None
    if goal_level != 0 and poly.length - s0 > 0:

        def level(s, below):
            q = poly.at(s)
            dq = float(np.linalg.norm(q - q0))
            if dq <= r0 or dq >= reach or not free.segment_free(q0, q):
                return None
            return level_at(q0, r0, q, None, False, below)

        best_k, best_s, bracket, farther = None, None, None, poly.length
        for s in _candidates(poly, s0, r0, scan_points, min_leg_length):
            k = level(float(s), goal_level if best_k is None else best_k)
            if k is not None:
                best_k, best_s, bracket = k, float(s), farther
                if k == 0:
                    break
            farther = float(s)
        if best_k is not None:
            lo, hi = best_s, bracket
            for _ in range(refine_steps):
                mid = 0.5 * (lo + hi)
                if level(mid, best_k + 1) is not None:
                    lo = mid
                else:
                    hi = mid
            hit = (lo, best_k)
    if hit is not None:
        margin[:] = margins[hit[1]]
        q = poly.at(hit[0])
        full = best_placement(q0, r0, q, None, False)
        if full is not None:
            return hit[0], q, full, False
    if goal_level is not None:
        margin[:] = margins[goal_level]
        b = best_placement(q0, r0, q_goal, goal_radius, True)
        if b is not None:
            return poly.length, q_goal, b, True
    return None


def _next_waypoint(free, poly, q0, r0, s0, reach, best_placement, scan_points,
                   refine_steps, min_leg_length):
    """The farthest feasible intermediate waypoint along the path (see module doc)."""
    if poly.length - s0 <= 0:
        return None
    cands = _candidates(poly, s0, r0, scan_points, min_leg_length)

    def feasible(s):
        q = poly.at(s)
        if np.linalg.norm(q - q0) <= r0 or np.linalg.norm(q - q0) >= reach:
            return None
        if not free.segment_free(q0, q):
            return None
        return best_placement(q0, r0, q, None, False, any_only=True)

    hit = None
    upper = poly.length
    for s in cands:
        b = feasible(float(s))
        if b is not None:
            hit = (float(s), b)
            break
        upper = float(s)
    if hit is None:
        return None
    lo, hi = hit[0], upper
    for _ in range(refine_steps):
        mid = 0.5 * (lo + hi)
        b = feasible(mid)
        if b is not None:
            lo = mid
        else:
            hi = mid
    q = poly.at(lo)
    full = best_placement(q0, r0, q, None, False)
    if full is None:  # pragma: no cover - feasibility at ℓ_min implies a full placement
        return None
    return lo, q, full, False


def _scale_cap(pl: Placement, group: ShapeGroup, q0, r0: float, rcap: float) -> float:
    """The goal-set caps of a leg on ℓ: disjoint goal sets and ℓε ≤ ``rcap``."""
    eps = group.leg.goal_radius
    q1 = pl.transform.to_world(np.asarray(group.leg.goal_center)[None])[0]
    dist = float(np.linalg.norm(q1 - np.asarray(q0, dtype=float)))
    return min((dist - r0) / eps / _STRICT, rcap / eps)


def _raise_no_fit(free, groups, q0, r0):
    width = 2.0 * float(free.distance_to_obstacles(np.asarray(q0)[None])[0])
    need = 2.0 * r0 + 2.0 * free.clearance
    narrow = min(min(g.leg.semi_axes) for g in groups)
    where = ", ".join(f"{v:.3g}" for v in np.ravel(q0))
    raise GeometryError(
        f"no domain fits the passage near ({where}): free width ≈ {width:.3g}, smallest "
        f"shape needs more than {need:.3g} (its domain must hold the start set of radius "
        f"{r0:.3g} with clearance {free.clearance:.3g} on both sides; narrowest shape "
        f"has semi-axes ratio {narrow:.3g})")
