"""The OMPL adapter: a collision-free polyline from start to goal (the only OMPL import).

The waypoint sequence of the paper (§III: "RRTs, potential, or harmonic fields") comes
from a sampling planner on the deterministic part of the dynamics, i.e. on positions in
R^d. For the Dubins car the goal sets hold every heading (docs/design.md §2), so its path is
planned in R² as well.

How OMPL is driven (facts in docs/mission-format.md, "Planners"):

* Logging: ``ou.noOutputHandler()`` and ``LOG_WARN`` at import, before anything else —
  OMPL's default handler prints debug text on stdout.
* Reproducibility: ``ou.RNG.setSeed(seed)`` before the setup is built, and a budget of
  *iterations*: a :class:`PlannerTerminationCondition` that counts its own evaluations
  (planners evaluate it once per iteration). Same seed and budget → same path.
* Validity: states are tested with the free space's single-point test (a plain Python
  ``bool``). Motions are checked by OMPL's discrete validator at spacing h against a
  copy of the free space with clearance c + h, which proves the whole segment free at
  c (see :func:`_motion_space`); when that copy cannot be used, by an exact motion
  validator calling ``space.segment_free`` (GEOS distances; ~10x slower). A run that
  finds no path with the widened check is repeated with the exact one (so passages of
  width between 2c and 2(c + h) are not lost). Every segment of the returned polyline
  is checked again with ``space.segment_free``.
* Objects are built inside :func:`plan_path`; callbacks capture only the free space
  (never ``si``/``ss``) and the validity checker is reset after solving, which avoids
  nanobind's reference-cycle leak.
* PRM* runs a second thread that evaluates the termination condition; a Python callback
  from that thread deadlocks on the GIL. ``prmstar`` therefore grows PRM*'s roadmap in the
  calling thread for the iteration budget (``growRoadmapPtc``), then answers the query
  itself: start and goal joined by exact free segments to their k_PRM* nearest roadmap
  vertices, shortest path by Dijkstra (scipy).

Not done: planning in a Dubins state space. ``turning_radius`` is recorded on the
result, but paths are polylines in position space.
"""

from __future__ import annotations

import math
import time
import weakref
from dataclasses import dataclass

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from navtool.errors import PlanningError

ou.noOutputHandler()
ou.setLogLevel(ou.LogLevel.LOG_WARN)

__all__ = ["PlannedPath", "plan_path", "available_planners"]

#: Widened copies of free spaces (clearance c + h), kept while the space lives.
_WIDER: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

#: FMT* draws iterations // _FMT_DIVISOR samples (its sampling also uses iterations).
_FMT_DIVISOR = 4

_FACTORIES = {
    "rrtconnect": og.RRTConnect,
    "rrtstar": og.RRTstar,
    "informedrrtstar": og.InformedRRTstar,
    "bitstar": og.BITstar,
    "fmt": og.FMT,
    "aorrtc": og.AORRTC,
    "prmstar": og.PRMstar,
}
_OMPL_NAMES = {"rrtconnect": "RRTConnect", "rrtstar": "RRTstar",
               "informedrrtstar": "InformedRRTstar", "bitstar": "BITstar", "fmt": "FMT",
               "aorrtc": "AORRTC", "prmstar": "PRMstar"}


@dataclass(frozen=True, eq=False)
class PlannedPath:
    """A collision-free polyline.

    Attributes
    ----------
    waypoints
        Vertices ``(K, d)``, from the start to the goal; every segment is free.
    planner
        The planner's name (navtool spelling, e.g. ``"rrtstar"``).
    iterations_used
        Planner iterations spent (evaluations of the termination condition).
    seconds
        Wall-clock time of planning and simplification.
    length
        Euclidean length of the polyline.
    turning_radius
        The turning radius passed in (recorded only; see the module docstring).
    """

    waypoints: np.ndarray
    planner: str
    iterations_used: int
    seconds: float
    length: float
    turning_radius: float | None = None


def available_planners() -> list[str]:
    """Names accepted by :func:`plan_path` (all bound by OMPL 2.0.1 and tested)."""
    return list(_FACTORIES)


class _Budget:
    """Termination condition true after ``limit`` evaluations (one per iteration)."""

    def __init__(self, limit: int):
        self.limit = int(limit)
        self.count = 0

    def __call__(self) -> bool:
        self.count += 1
        return self.count > self.limit


class _ExactMotion(ob.MotionValidator):
    """Motion validator: the straight segment is free (``space.segment_free``)."""

    def __init__(self, si, space, dim: int):
        super().__init__(si)
        self._space = space
        self._dim = dim

    def checkMotion(self, s1, s2) -> bool:  # noqa: N802 (OMPL's name)
        d = self._dim
        return bool(self._space.segment_free([s1[k] for k in range(d)],
                                             [s2[k] for k in range(d)]))


def _point_checker(space, dim: int):
    """A ``state -> bool`` validity callback that captures only the free space."""
    fn = space.point_checker() if hasattr(space, "point_checker") else space.is_free_point
    if dim == 1:
        return lambda s: bool(fn(s[0]))
    if dim == 2:
        return lambda s: bool(fn(s[0], s[1]))
    return lambda s: bool(fn(s[0], s[1], s[2]))


def _motion_space(space, start: np.ndarray, goal: np.ndarray, extent: float):
    """A copy of the free space with clearance c + h, and the sample spacing h.

    OMPL's discrete motion check samples a segment at spacing ≤ h; every point of the
    segment is then within h/2 of a sample, and distance to obstacles and walls is
    1-Lipschitz, so samples free at clearance c + h prove the whole segment free at c
    (exact, with a loss of passages narrower than 2(c + h)). h = min(c/2, extent/400)
    (extent/400 when c = 0). Returns ``(None, h)`` (use the exact, slower segment test)
    for a 1-D space, an unknown space type, or when start or goal is not free at c + h.
    """
    from navtool.core.geometry import FreeSpace2D, FreeSpace3D

    c = float(getattr(space, "clearance", 0.0) or 0.0)
    h = min(c / 2, extent / 400) if c > 0 else extent / 400
    cache = _WIDER.setdefault(space, {}) if isinstance(space, FreeSpace2D | FreeSpace3D) \
        else None
    if cache is None:
        return None, h
    wider = cache.get(h)
    if wider is None:
        if isinstance(space, FreeSpace2D):
            wider = FreeSpace2D(space.bounds, space.circles, space.polygons, c + h)
        else:
            wider = FreeSpace3D(space.lo, space.hi, space.spheres, space.boxes, c + h)
        cache[h] = wider
    if not bool(np.all(wider.is_free(np.vstack([start, goal])))):
        return None, h
    return wider, h


def _fmt(p: np.ndarray) -> str:
    return "(" + ", ".join(f"{v:.4g}" for v in p) + ")"


def plan_path(space, start, goal, *, planner: str, iterations: int, seed: int,
              goal_tolerance: float, turning_radius: float | None = None,
              max_segment: float | None = None) -> PlannedPath:
    """Plan a collision-free polyline from ``start`` to ``goal`` with OMPL.

    Parameters
    ----------
    space
        A free space (:mod:`navtool.core.geometry`): ``dim``, ``is_free``,
        ``segment_free``, ``bounding_box`` and a single-point test.
    start, goal
        Positions ``(d,)``; both must be free.
    planner
        One of :func:`available_planners`.
    iterations
        Iteration budget (≥ 1). Anytime planners (RRT*, BIT*, ...) use all of it;
        RRTConnect stops at its first solution.
    seed
        OMPL RNG seed (> 0); planning and simplification are repeatable.
    goal_tolerance
        Distance within which a state counts as the goal (0 allowed: the goal state is
        connected exactly). The returned path always ends exactly at ``goal``.
    turning_radius
        Recorded on the result; planning stays in position space.
    max_segment
        If given, segments longer than this are cut into equal pieces.

    Returns
    -------
    PlannedPath

    Raises
    ------
    PlanningError
        No exact solution within the budget, or an unknown planner.
    ValueError
        Bad arguments (dimension mismatch, non-positive budget or seed, start or goal
        not free).
    """
    name = str(planner).lower()
    if name not in _FACTORIES:
        raise PlanningError(f"unknown planner {planner!r}; available: "
                            + ", ".join(available_planners()))
    d = int(space.dim)
    start = np.asarray(start, dtype=float).ravel()
    goal = np.asarray(goal, dtype=float).ravel()
    if start.shape != (d,) or goal.shape != (d,):
        raise ValueError(f"start and goal must have {d} coordinates")
    if iterations < 1 or seed < 1:
        raise ValueError("iterations and seed must be >= 1")
    for what, p in (("start", start), ("goal", goal)):
        if not bool(space.is_free(p[None])[0]):
            raise ValueError(f"{what} {_fmt(p)} is not free")
    t0 = time.perf_counter()
    if np.array_equal(start, goal):
        waypoints = np.vstack([start, goal])
        budget_used = 0
    else:
        waypoints, budget_used = _solve(space, d, start, goal, name, int(iterations),
                                        int(seed), float(goal_tolerance))
    if not np.array_equal(waypoints[-1], goal):
        if space.segment_free(waypoints[-1], goal):
            waypoints = np.vstack([waypoints, goal])
        else:  # pragma: no cover - the goal is within tolerance and visible in practice
            waypoints[-1] = goal
    waypoints = _dedupe(waypoints)
    for a, b in zip(waypoints[:-1], waypoints[1:], strict=True):
        if not space.segment_free(a, b):
            raise PlanningError(f"internal: segment {_fmt(a)}-{_fmt(b)} of the {name} path "
                                "is not free")
    if max_segment is not None:
        waypoints = _subdivide(waypoints, float(max_segment))
    length = float(np.sum(np.linalg.norm(np.diff(waypoints, axis=0), axis=1)))
    return PlannedPath(waypoints=waypoints, planner=name, iterations_used=budget_used,
                       seconds=time.perf_counter() - t0, length=length,
                       turning_radius=turning_radius)


def _dedupe(w: np.ndarray) -> np.ndarray:
    keep = np.ones(len(w), dtype=bool)
    keep[1:] = np.any(np.diff(w, axis=0) != 0.0, axis=1)
    keep[-1] = True
    out = w[keep]
    return out if len(out) >= 2 else np.vstack([w[0], w[-1]])


def _subdivide(w: np.ndarray, h: float) -> np.ndarray:
    if not h > 0:
        raise ValueError("max_segment must be > 0")
    out = [w[0]]
    for a, b in zip(w[:-1], w[1:], strict=True):
        n = max(1, math.ceil(float(np.linalg.norm(b - a)) / h))
        for k in range(1, n + 1):
            out.append(a + (b - a) * (k / n))
    out[-1] = w[-1]
    return np.array(out)


def _states(path, d: int) -> np.ndarray:
    return np.array([[s[k] for k in range(d)] for s in path.getStates()], dtype=float)


def _solve(space, d: int, start: np.ndarray, goal: np.ndarray, name: str, iterations: int,
           seed: int, goal_tolerance: float) -> tuple[np.ndarray, int]:
    """Plan with the fast (widened) motion check; if that fails, again with the exact one.

    The retry makes a passage narrower than 2(c + h) but wider than 2c reachable; it
    costs a second budget only when the first attempt found nothing.
    """
    waypoints, used, fast = _solve_once(space, d, start, goal, name, iterations, seed,
                                        goal_tolerance, exact=False)
    if waypoints is None and fast:
        waypoints, used, _ = _solve_once(space, d, start, goal, name, iterations, seed,
                                         goal_tolerance, exact=True)
    if waypoints is None:
        raise PlanningError(f"no path from {_fmt(start)} to {_fmt(goal)} within "
                            f"{iterations} iterations of {name}; try more iterations or "
                            "another planner")
    waypoints[0] = start
    return waypoints, used


def _solve_once(space, d: int, start: np.ndarray, goal: np.ndarray, name: str,
                iterations: int, seed: int, goal_tolerance: float, exact: bool
                ) -> tuple[np.ndarray | None, int, bool]:
    """One OMPL run; returns (waypoints or None, iterations used, fast check used)."""
    ou.RNG.setSeed(seed)
    lo, hi = (np.asarray(v, dtype=float).ravel() for v in space.bounding_box())
    extent = float(np.max(hi - lo))
    state_space = ob.RealVectorStateSpace(d)
    bounds = ob.RealVectorBounds(d)
    for k in range(d):
        bounds.setLow(k, float(lo[k]))
        bounds.setHigh(k, float(hi[k]))
    state_space.setBounds(bounds)
    ss = og.SimpleSetup(state_space)
    ss.setStateValidityChecker(_point_checker(space, d))
    si = ss.getSpaceInformation()
    check_space, step = (None, 0.0) if exact else _motion_space(space, start, goal, extent)
    if check_space is None:
        si.setMotionValidator(_ExactMotion(si, space, d))
    else:
        ss.setStateValidityChecker(_point_checker(check_space, d))
        si.setStateValidityCheckingResolution(step / extent)
    s = state_space.allocState()
    g = state_space.allocState()
    for k in range(d):
        s[k] = float(start[k])
        g[k] = float(goal[k])
    ss.setStartAndGoalStates(s, g, max(goal_tolerance, 1e-9 * extent))
    budget = _Budget(iterations)
    try:
        if name == "prmstar":
            waypoints = _prmstar(ss, si, space, d, start, goal, budget)
        else:
            pl = _FACTORIES[name](si)
            if name == "fmt":
                pl.setNumSamples(max(50, iterations // _FMT_DIVISOR))
            ss.setPlanner(pl)
            ss.solve(ob.PlannerTerminationCondition(budget))
            waypoints = None
            if ss.haveExactSolutionPath():
                path = ss.getSolutionPath()
                og.PathSimplifier(si).simplifyMax(path)
                waypoints = _states(path, d)
    finally:
        ss.setStateValidityChecker(ob.AllValidStateValidityChecker(si))
    return waypoints, min(budget.count, iterations), check_space is not None


def _prmstar(ss, si, space, d: int, start: np.ndarray, goal: np.ndarray, budget: _Budget
             ) -> np.ndarray | None:
    """PRM* roadmap grown in this thread, queried by exact visibility and Dijkstra."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    pl = og.PRMstar(si)
    ss.setPlanner(pl)
    ss.setup()
    pl.growRoadmapPtc(ob.PlannerTerminationCondition(budget))
    data = ob.PlannerData(si)
    pl.getPlannerData(data)
    n = data.numVertices()
    pts = np.array([[data.getVertex(i).getState()[k] for k in range(d)] for i in range(n)],
                   dtype=float).reshape(n, d)
    rows, cols = [], []
    for i in range(n):
        for j in data.getEdges(i):
            rows.append(i)
            cols.append(j)
    # start = n, goal = n + 1, joined to their k_PRM* nearest visible roadmap vertices
    k_near = max(1, min(n, math.ceil(math.e * (1 + 1 / d) * math.log(max(n, 2)))))
    for node, p in ((n, start), (n + 1, goal)):
        if n == 0:
            break
        order = np.argsort(np.linalg.norm(pts - p, axis=1), kind="stable")[:k_near]
        for j in order:
            if space.segment_free(p, pts[j]):
                rows.append(node)
                cols.append(int(j))
    if space.segment_free(start, goal):
        rows.append(n)
        cols.append(n + 1)
    all_pts = np.vstack([pts, start, goal]) if n else np.vstack([start, goal])
    r, c = np.array(rows, dtype=np.int64), np.array(cols, dtype=np.int64)
    w = np.linalg.norm(all_pts[r] - all_pts[c], axis=1) if len(r) else np.zeros(0)
    graph = coo_matrix((w + 1e-300, (r, c)), shape=(n + 2, n + 2)).tocsr()
    dist, pred = dijkstra(graph, directed=False, indices=n, return_predecessors=True)
    if not np.isfinite(dist[n + 1]):
        return None
    chain = [n + 1]
    while chain[-1] != n:
        chain.append(int(pred[chain[-1]]))
    waypoints = all_pts[chain[::-1]]
    path = og.PathGeometric(si)
    for p in waypoints:
        st = si.allocState()
        for k in range(d):
            st[k] = float(p[k])
        path.append(st)
    og.PathSimplifier(si).simplifyMax(path)
    return _states(path, d)
