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

The car (``space_kind="dubins"``): OMPL's ``DubinsStateSpace`` with the turning radius
v/ω_max, *forward only* (the asymmetric space: its symmetric variant drives curves
backwards, and RRT*, RRTConnect and the other bidirectional or rewiring planners
assume symmetry, so the Dubins route is grown by RRT, whatever ``planner`` says), from
the start *with its heading*; the goal is a
``GoalStates`` of the goal position with 16 headings (the goal set holds every heading).
Motions along Dubins curves are checked at arc-length spacing h against the free space
at clearance c + h (so the curve is free at c, as for segments); the solution is
simplified, then sampled every h_s (≤ h) into a polyline of positions with their
headings (:attr:`PlannedPath.headings`), every chord of which is checked with
``space.segment_free`` like any path.
"""

from __future__ import annotations

import logging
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

log = logging.getLogger(__name__)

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
    timed_out
        The time limit stopped a run before its iteration budget (not repeatable).
    headings
        Dubins paths: the heading at every waypoint ``(K,)``; else None.
    space_kind
        ``"position"`` or ``"dubins"``.
    """

    waypoints: np.ndarray
    planner: str
    iterations_used: int
    seconds: float
    length: float
    turning_radius: float | None = None
    timed_out: bool = False
    headings: np.ndarray | None = None
    space_kind: str = "position"


def available_planners() -> list[str]:
    """Names accepted by :func:`plan_path` (all bound by OMPL 2.0.1 and tested)."""
    return list(_FACTORIES)


class _Budget:
    """Termination condition: ``limit`` evaluations (one per iteration), or a deadline.

    True after ``limit`` evaluations, or once ``seconds`` of wall clock have passed
    (then ``timed_out`` is set).
    """

    def __init__(self, limit: int, seconds: float = math.inf):
        self.limit = int(limit)
        self.count = 0
        self.deadline = time.perf_counter() + float(seconds)
        self.timed_out = False

    def __call__(self) -> bool:
        self.count += 1
        if self.count > self.limit:
            return True
        if self.count % 64 == 0 and time.perf_counter() > self.deadline:
            self.timed_out = True
            return True
        return False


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
    from navtool.core.free_space import FreeSpace2D, FreeSpace3D

    c = float(getattr(space, "clearance", 0.0) or 0.0)
    h = min(c / 2, extent / 400) if c > 0 else extent / 400
    cache = _WIDER.setdefault(space, {}) if isinstance(space, FreeSpace2D | FreeSpace3D) \
        else None
    if cache is None:
        return None, h
    wider = cache.get(h)
    if wider is None:
        if isinstance(space, FreeSpace2D):
            wider = space.with_clearance(c + h)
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
              max_segment: float | None = None, time_limit: float = math.inf,
              fallback: str | None = "rrtconnect", space_kind: str = "position",
              start_heading: float = 0.0) -> PlannedPath:
    """Plan a collision-free polyline from ``start`` to ``goal`` with OMPL.

    Parameters
    ----------
    space
        A free space (:mod:`navtool.core.free_space`): ``dim``, ``is_free``,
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
    time_limit
        Wall-clock seconds per planner run, beside the iteration budget (whichever comes
        first). A run stopped by the clock is not repeatable; ``timed_out`` on the result
        says so.
    fallback
        A planner tried (same budget, same seed) when ``planner`` finds no path, e.g.
        RRT* in a maze; RRTConnect finds a first path fast and the simplifier shortens
        it. ``None``: no fallback.
    space_kind
        ``"position"`` (R^d) or ``"dubins"`` (2-D, needs ``turning_radius``; module notes).
    start_heading
        Dubins: the heading at the start (radians).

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
    if space_kind not in ("position", "dubins"):
        raise ValueError("space_kind must be 'position' or 'dubins'")
    if space_kind == "dubins":
        if d != 2 or not (turning_radius and turning_radius > 0):
            raise ValueError("a Dubins path needs a 2-D space and a turning radius > 0")
        return _plan_dubins(space, start, goal, name, int(iterations), int(seed),
                            float(turning_radius), float(start_heading), time_limit,
                            fallback)
    t0 = time.perf_counter()
    if np.array_equal(start, goal):
        waypoints = np.vstack([start, goal])
        budget_used = 0
    else:
        try:
            waypoints, budget_used, timed = _solve(space, d, start, goal, name,
                                                   int(iterations), int(seed),
                                                   float(goal_tolerance), time_limit)
        except PlanningError:
            if fallback is None or fallback == name:
                raise
            log.info("%s found no path; trying %s", name, fallback)
            waypoints, budget_used, timed = _solve(space, d, start, goal, fallback,
                                                   int(iterations), int(seed),
                                                   float(goal_tolerance), time_limit)
            name = fallback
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
                       turning_radius=turning_radius,
                       timed_out=bool(not np.array_equal(start, goal) and timed))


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
           seed: int, goal_tolerance: float, time_limit: float = math.inf
           ) -> tuple[np.ndarray, int, bool]:
    """Plan with the fast (widened) motion check; if that fails, again with the exact one.

    The retry makes a passage narrower than 2(c + h) but wider than 2c reachable; it
    costs a second budget only when the first attempt found nothing.
    """
    waypoints, used, fast, timed = _solve_once(space, d, start, goal, name, iterations, seed,
                                               goal_tolerance, False, time_limit)
    if waypoints is None and fast:
        waypoints, used, _, timed2 = _solve_once(space, d, start, goal, name, iterations,
                                                 seed, goal_tolerance, True, time_limit)
        timed = timed or timed2
    if waypoints is None:
        raise PlanningError(f"no path from {_fmt(start)} to {_fmt(goal)} within "
                            f"{iterations} iterations of {name}"
                            + (f" (stopped by planner.time_limit = {time_limit:g} s)"
                               if timed else "")
                            + "; try more iterations or another planner")
    waypoints[0] = start
    return waypoints, used, timed


def _solve_once(space, d: int, start: np.ndarray, goal: np.ndarray, name: str,
                iterations: int, seed: int, goal_tolerance: float, exact: bool,
                time_limit: float = math.inf
                ) -> tuple[np.ndarray | None, int, bool, bool]:
    """One OMPL run: (waypoints or None, iterations used, fast check used, timed out)."""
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
    budget = _Budget(iterations, time_limit)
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
    return (waypoints, min(budget.count, iterations), check_space is not None,
            budget.timed_out)


def _plan_dubins(space, start, goal, name, iterations, seed, radius, heading, time_limit,
                 fallback) -> PlannedPath:
    """A Dubins path (module notes), sampled into positions and headings."""
    t0 = time.perf_counter()
    lo, hi = (np.asarray(v, dtype=float).ravel() for v in space.bounding_box())
    extent = float(np.max(hi - lo))
    c = float(getattr(space, "clearance", 0.0) or 0.0)
    h = min(c / 2, extent / 400, radius / 4) if c > 0 else min(extent / 400, radius / 4)
    check = space.with_clearance(c + h) if hasattr(space, "with_clearance") else space
    if not bool(np.all(check.is_free(np.vstack([start, goal])))):
        check, h = space, min(extent / 400, radius / 4)  # no widening room: plain checks
    names = ["rrt"]  # forward-only curves: an asymmetric space (module notes)
    last = None
    for attempt in names:
        out = _dubins_once(check, start, goal, attempt, iterations, seed, radius, heading,
                           time_limit, h, extent)
        if out is not None:
            states, used, timed = out
            break
        last = attempt
    else:
        raise PlanningError(f"no Dubins path (turning radius {radius:.3g}) from "
                            f"{_fmt(start)} to {_fmt(goal)} within {iterations} iterations "
                            f"of {last}; try more iterations or another planner")
    pts = states[:, :2]
    pts[0], pts[-1] = start, goal
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        if not space.segment_free(a, b):
            raise PlanningError(f"internal: chord {_fmt(a)}-{_fmt(b)} of the Dubins path "
                                "is not free")
    length = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
    return PlannedPath(waypoints=pts, planner="rrt (dubins)", iterations_used=used,
                       seconds=time.perf_counter() - t0, length=length,
                       turning_radius=radius, timed_out=timed, headings=states[:, 2].copy(),
                       space_kind="dubins")


def _dubins_once(check, start, goal, name, iterations, seed, radius, heading, time_limit,
                 h, extent):
    ou.RNG.setSeed(seed)
    lo, hi = (np.asarray(v, dtype=float).ravel() for v in check.bounding_box())
    state_space = ob.DubinsStateSpace(radius, False)
    bounds = ob.RealVectorBounds(2)
    for k in range(2):
        bounds.setLow(k, float(lo[k]))
        bounds.setHigh(k, float(hi[k]))
    state_space.setBounds(bounds)
    ss = og.SimpleSetup(state_space)
    fn = check.point_checker() if hasattr(check, "point_checker") else check.is_free_point
    ss.setStateValidityChecker(lambda st: bool(fn(st.getX(), st.getY())))
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(h / max(state_space.getMaximumExtent(), extent))
    s0 = state_space.allocState()
    s0.setXY(float(start[0]), float(start[1]))
    s0.setYaw(float(heading))
    ss.setStartState(s0)
    goals = ob.GoalStates(si)
    for k in range(16):
        g = state_space.allocState()
        g.setXY(float(goal[0]), float(goal[1]))
        g.setYaw(2.0 * math.pi * k / 16)
        goals.addState(g)
    goals.setThreshold(1e-9 * extent)
    ss.setGoal(goals)
    budget = _Budget(iterations, time_limit)
    try:
        pl = og.RRT(si) if name == "rrt" else _FACTORIES[name](si)
        if name == "rrt":
            pl.setGoalBias(0.1)
        ss.setPlanner(pl)
        ss.solve(ob.PlannerTerminationCondition(budget))
        if not ss.haveExactSolutionPath():
            return None
        path = ss.getSolutionPath()
        og.PathSimplifier(si).simplifyMax(path)
        n = max(2, int(math.ceil(path.length() / h)) + 1)
        path.interpolate(n)
        states = np.array([[st.getX(), st.getY(), st.getYaw()] for st in path.getStates()])
    finally:
        ss.setStateValidityChecker(ob.AllValidStateValidityChecker(si))
    return states, min(budget.count, iterations), budget.timed_out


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
