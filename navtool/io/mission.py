r"""Mission files (format ``navtool.mission/1``, TOML): workspace, vehicle, start and goal.

The format is documented key by key in ``docs/mission-format.md``. :func:`load_mission`
reads a file with :mod:`tomllib`, validates every key (unknown keys anywhere are an
error, booleans are not numbers, NaN and infinities are rejected, lengths must match
the workspace dimension) and returns a frozen :class:`Mission`. Every bad input raises
:class:`navtool.errors.InputError` (or :class:`~navtool.errors.FormatError` for a file
that is not a mission at all) whose one-line message names the file, the dotted key
path and what was expected. Nothing is written; nothing is unpickled.

Semantic checks done on load, against the free space P = S \ (O ⊕ B_c) (paper §II,
:mod:`navtool.core.free_space`): start and goal inside the bounds, not inside an
inflated obstacle, not already within the goal set, and in the same connected
component of P (else "unreachable").
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import shapely

from navtool.core.models import DubinsCar, SingleIntegrator
from navtool.errors import FormatError, InputError, LimitError
from navtool.io.geojson_map import GeoJSONMap
from navtool.io.limits import (
    CONTROL_RATE_RANGE,
    INPUT_BOUND_RANGE,
    MAX_ABS_COORDINATE,
    MAX_FILE_BYTES,
    MAX_PLANNER_ITERATIONS,
    MAX_SEED,
    SIGMA_RANGE,
    SPEED_RANGE,
    Limits,
    check_range,
    memory_estimate,
)
from navtool.io.maps import OccupancyGrid, blocked_runs, load_map, occupancy_to_geometry
from navtool.io.reading import check_regular_file, parse_toml, quoted, read_capped

__all__ = [
    "MISSION_FORMAT",
    "PLANNER_NAMES",
    "Circle",
    "Box",
    "PolygonObstacle",
    "Interval",
    "Sphere",
    "PlannerSpec",
    "Mission",
    "load_mission",
]

MISSION_FORMAT = "navtool.mission/1"

#: Planner names accepted in ``[planner] name`` (see navtool.io.ompl_planner).
PLANNER_NAMES = ("rrtconnect", "rrtstar", "informedrrtstar", "prmstar", "bitstar", "fmt",
                 "aorrtc")


@dataclass(frozen=True)
class Circle:
    """Disk obstacle (2-D)."""

    center: tuple[float, float]
    radius: float
    kind = "circle"


@dataclass(frozen=True)
class Sphere:
    """Ball obstacle (3-D)."""

    center: tuple[float, float, float]
    radius: float
    kind = "sphere"


@dataclass(frozen=True)
class Box:
    """Axis-aligned box obstacle [min, max] (2-D or 3-D)."""

    min: tuple[float, ...]
    max: tuple[float, ...]
    kind = "box"


@dataclass(frozen=True)
class PolygonObstacle:
    """Simple polygon obstacle (2-D), vertices in order."""

    vertices: tuple[tuple[float, float], ...]
    kind = "polygon"


@dataclass(frozen=True)
class Interval:
    """Obstacle interval [a, b] on the line (1-D)."""

    lo: float
    hi: float
    kind = "interval"


Obstacle = Circle | Sphere | Box | PolygonObstacle | Interval


@dataclass(frozen=True)
class PlannerSpec:
    """Planner choice: OMPL name, iteration budget and seed (> 0), and leg rules.

    ``max_leg_cost`` bounds the expected cost −log g at each leg's start (legs are
    shortened until it holds; ``None``, the default: legs as long as a domain fits);
    ``start_margin`` is the least distance from the start set to the domain's wall
    (``None``: derived from the vehicle, see navtool.planning); ``time_limit`` caps each
    OMPL run's wall clock (seconds) beside the iteration budget; ``space`` is the
    planning space, ``"dubins"`` (the car's default when its turn rate is bounded) or
    ``"position"``; ``center`` pushes a planar position route toward the middle of the
    free space before legs are cut (navtool.core.path_centering; default on).
    """

    name: str = "rrtstar"
    iterations: int = 20000
    seed: int = 1
    max_leg_cost: float | None = None
    start_margin: float | None = None
    time_limit: float = 10.0
    space: str | None = None
    center: bool = True


@dataclass(frozen=True)
class LawChoice:
    """The ``[law]`` table: the hold-aware law's margin and input cap (navtool.core.control).

    ``None`` means "auto" (the documented default rule); ``margin = 0`` with
    ``input_cap = inf`` is the paper's law. ``time_cost`` is q ≥ 0, the cost per second
    of the time-aware law (navtool.core.time_cost), given as ``time_cost`` or derived from
    ``nominal_speed`` v (q = v²/(2σ²), recorded in ``nominal_speed``); 0 is the paper's
    cost.
    """

    margin: float | None = None
    input_cap: float | None = None
    time_cost: float = 0.0
    nominal_speed: float | None = None


@dataclass(frozen=True, eq=False)
class Mission:
    """A validated mission.

    Attributes
    ----------
    source
        The mission file.
    sha256
        Hex SHA-256 of the file's bytes.
    name
        Free text ("" when absent).
    dim
        Spatial dimension of the workspace (1, 2 or 3; the car is 2).
    bounds
        Bounding box of the workspace, shape ``(2, dim)``: rows lo and hi.
    boundary
        The workspace outline as a polygon (2-D): the box, the ``bounds`` polygon or the
        map's extent. ``None`` in 1-D and 3-D.
    clearance
        Inflation c ≥ 0 of every obstacle and of the outer walls.
    obstacles
        Parsed primitives, in file order.
    map_path
        Resolved map file, or ``None``.
    occupancy
        The map read from ``map_path`` (``None`` without a map).
    unknown_is_occupied
        Whether unknown map cells count as obstacles.
    vehicle
        The vehicle model.
    control_rate
        Controller rate in Hz (zero-order hold).
    start, goal
        Start (car: x, y, heading) and goal centre (car: x, y).
    goal_radius, start_radius
        Radii of the final goal set and of G_0.
    planner
        The OMPL planner choice.
    law
        The ``[law]`` choices (auto by default).
    vector_map
        The GeoJSON map (``workspace.geojson``, :mod:`navtool.io.geojson_map`) or
        ``None``; its file is also ``map_path``.
    """

    source: Path
    sha256: str
    name: str
    dim: int
    bounds: np.ndarray
    boundary: shapely.Polygon | None
    clearance: float
    obstacles: tuple[Obstacle, ...]
    map_path: Path | None
    occupancy: OccupancyGrid | None
    unknown_is_occupied: bool
    vehicle: SingleIntegrator | DubinsCar
    control_rate: float
    start: np.ndarray
    goal: np.ndarray
    goal_radius: float
    start_radius: float
    planner: PlannerSpec = field(default_factory=PlannerSpec)
    law: LawChoice = field(default_factory=LawChoice)
    vector_map: GeoJSONMap | None = None

    @cached_property
    def map_geometry(self) -> shapely.MultiPolygon | None:
        """Blocked map cells (or GeoJSON obstacles) as world geometry, else ``None``."""
        if self.vector_map is not None:
            return self.vector_map.obstacle_geometry(self.boundary)
        if self.occupancy is None:
            return None
        return occupancy_to_geometry(self.occupancy,
                                     unknown_is_occupied=self.unknown_is_occupied)

    @cached_property
    def _free_space(self):
        from navtool.core.free_space import FreeSpace1D, FreeSpace2D, FreeSpace3D

        c = self.clearance
        if self.dim == 1:
            return FreeSpace1D(float(self.bounds[0, 0]), float(self.bounds[1, 0]),
                               [(o.lo, o.hi) for o in self.obstacles], c)
        if self.dim == 3:
            spheres = [(o.center, o.radius) for o in self.obstacles if o.kind == "sphere"]
            boxes = [(o.min, o.max) for o in self.obstacles if o.kind == "box"]
            return FreeSpace3D(tuple(self.bounds[0]), tuple(self.bounds[1]), spheres, boxes, c)
        circles = [(o.center, o.radius) for o in self.obstacles if o.kind == "circle"]
        polygons: list[shapely.Polygon | shapely.MultiPolygon] = []
        for o in self.obstacles:
            if o.kind == "box":
                polygons.append(shapely.box(o.min[0], o.min[1], o.max[0], o.max[1]))
            elif o.kind == "polygon":
                polygons.append(shapely.Polygon(o.vertices))
        if self.map_geometry is not None and not self.map_geometry.is_empty:
            polygons.append(self.map_geometry)
        return FreeSpace2D(self.boundary, circles, polygons, c)

    def free_space(self):
        r"""The free space P = S \ (O ⊕ B_c) (built once, then cached).

        Returns
        -------
        FreeSpace1D | FreeSpace2D | FreeSpace3D
            From :mod:`navtool.core.free_space`; map cells enter as polygons.
        """
        return self._free_space


# ------------------------------------------------------------------- validation
class _Checker:
    """Typed access into the parsed TOML that raises InputError with a key path."""

    def __init__(self, path: Path):
        self.path = path

    def fail(self, key: str | None, message: str) -> InputError:
        return InputError(message, file=str(self.path), field=key)

    def table(self, doc: dict, key: str, allowed: set[str], required: set[str],
              prefix: str = "") -> dict:
        value = doc.get(key) if key else doc
        where = f"{prefix}{key}" if key else None
        if not isinstance(value, dict):
            raise self.fail(where, f"expected a table, got {_describe(value)}")
        full = f"{where}." if where else ""
        for k in value:
            if k not in allowed:
                raise self.fail(f"{full}{k}", "unknown key; expected one of "
                                + ", ".join(sorted(allowed)))
        for k in sorted(required):
            if k not in value:
                raise self.fail(f"{full}{k}", "missing required key")
        return value

    def number(self, value: Any, key: str) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(key, f"expected a number, got {_describe(value)}")
        if isinstance(value, int) and abs(value) > MAX_ABS_COORDINATE:
            raise self.fail(key, f"expected a number of magnitude at most "
                            f"{MAX_ABS_COORDINATE:g}, got {quoted(value, 40)}")
        x = float(value)
        if not math.isfinite(x):
            raise self.fail(key, f"expected a finite number, got {x}")
        if abs(x) > MAX_ABS_COORDINATE:
            raise self.fail(key, f"expected a number of magnitude at most "
                            f"{MAX_ABS_COORDINATE:g}, got {x:g}")
        return x

    def ranged(self, value: Any, key: str, bounds: tuple[float, float]) -> float:
        return check_range(self.number(value, key), bounds, file=str(self.path), field=key)

    def positive(self, value: Any, key: str) -> float:
        x = self.number(value, key)
        if not x > 0:
            raise self.fail(key, f"expected a number > 0, got {x:g}")
        return x

    def nonnegative(self, value: Any, key: str) -> float:
        x = self.number(value, key)
        if x < 0:
            raise self.fail(key, f"expected a number >= 0, got {x:g}")
        return x

    def integer(self, value: Any, key: str, minimum: int, maximum: int | None = None) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, f"expected an integer, got {_describe(value)}")
        if value < minimum or (maximum is not None and value > maximum):
            expect = f">= {minimum}" if maximum is None else f"from {minimum} to {maximum}"
            raise self.fail(key, f"expected an integer {expect}, got {quoted(value, 40)}")
        return int(value)

    def string(self, value: Any, key: str) -> str:
        if not isinstance(value, str):
            raise self.fail(key, f"expected a string, got {_describe(value)}")
        return value

    def boolean(self, value: Any, key: str) -> bool:
        if not isinstance(value, bool):
            raise self.fail(key, f"expected true or false, got {_describe(value)}")
        return value

    def vector(self, value: Any, key: str, length: int | tuple[int, ...], what: str = ""
               ) -> np.ndarray:
        lengths = (length,) if isinstance(length, int) else length
        expect = " or ".join(str(n) for n in lengths)
        if not isinstance(value, list):
            raise self.fail(key, f"expected a list of {expect} numbers{what}, got "
                            f"{_describe(value)}")
        if len(value) not in lengths:
            raise self.fail(key, f"expected {expect} numbers{what}, got {len(value)}")
        return np.array([self.number(v, f"{key}[{k}]") for k, v in enumerate(value)])

    def points(self, value: Any, key: str, dim: int, minimum: int) -> np.ndarray:
        if not isinstance(value, list) or len(value) < minimum:
            raise self.fail(key, f"expected a list of at least {minimum} [x, y] points, "
                            f"got {_describe(value)}")
        return np.array([self.vector(v, f"{key}[{k}]", dim) for k, v in enumerate(value)])


def _describe(value: Any) -> str:
    if isinstance(value, bool):
        return f"boolean {str(value).lower()}"
    if isinstance(value, str):
        return f"string {quoted(value, 30)}"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if value is None:
        return "nothing"
    return quoted(value, 40)


def _parse_bounds(ck: _Checker, value: Any, key: str
                  ) -> tuple[int, np.ndarray, shapely.Polygon | None]:
    """Box [lo, hi] (1-D: [[lo], [hi]] or [lo, hi]) or polygon [[x, y], ...]."""
    if not isinstance(value, list) or len(value) < 2:
        raise ck.fail(key, "expected a box [lo, hi] or a polygon [[x, y], ...], got "
                      + _describe(value))
    if len(value) == 2 and all(isinstance(v, int | float) and not isinstance(v, bool)
                               for v in value):
        lo, hi = (np.array([ck.number(v, f"{key}[{k}]")]) for k, v in enumerate(value))
    elif len(value) == 2:
        lo = ck.vector(value[0], f"{key}[0]", (1, 2, 3))
        hi = ck.vector(value[1], f"{key}[1]", len(lo))
    else:
        pts = ck.points(value, key, 2, 3)
        poly = shapely.Polygon(pts)
        if not poly.is_valid or poly.area <= 0:
            raise ck.fail(key, "the bounds polygon is not a simple polygon with positive "
                          "area (" + shapely.is_valid_reason(poly) + ")")
        b = poly.bounds
        return 2, np.array([b[:2], b[2:]], dtype=float), poly
    if np.any(hi <= lo):
        raise ck.fail(key, f"expected lo < hi on every axis, got lo {lo.tolist()} hi "
                      f"{hi.tolist()}")
    box = np.vstack([lo, hi])
    poly = shapely.box(lo[0], lo[1], hi[0], hi[1]) if len(lo) == 2 else None
    return len(lo), box, poly


def _parse_obstacle(ck: _Checker, item: Any, key: str, dim: int) -> Obstacle:
    kinds = {1: ("interval",), 2: ("circle", "box", "polygon"), 3: ("sphere", "box")}[dim]
    if not isinstance(item, dict) or len(item) != 1:
        raise ck.fail(key, f"expected a table with exactly one of {', '.join(kinds)}, "
                      f"got {_describe(item)}")
    (kind, body), = item.items()
    k = f"{key}.{kind}"
    if kind not in kinds:
        raise ck.fail(k, f"unknown obstacle for a {dim}-D workspace; expected "
                      + " or ".join(kinds))
    if kind in ("circle", "sphere"):
        t = ck.table(item, kind, {"center", "radius"}, {"center", "radius"}, f"{key}.")
        center = ck.vector(t["center"], f"{k}.center", dim)
        radius = ck.positive(t["radius"], f"{k}.radius")
        cls = Circle if kind == "circle" else Sphere
        return cls(tuple(center.tolist()), radius)
    if kind == "box":
        t = ck.table(item, kind, {"min", "max"}, {"min", "max"}, f"{key}.")
        lo = ck.vector(t["min"], f"{k}.min", dim)
        hi = ck.vector(t["max"], f"{k}.max", dim)
        if np.any(hi <= lo):
            raise ck.fail(k, f"expected min < max on every axis, got {lo.tolist()} and "
                          f"{hi.tolist()}")
        return Box(tuple(lo.tolist()), tuple(hi.tolist()))
    if kind == "interval":
        v = ck.vector(body, k, 2)
        if not v[1] > v[0]:
            raise ck.fail(k, f"expected [a, b] with a < b, got {v.tolist()}")
        return Interval(float(v[0]), float(v[1]))
    pts = ck.points(body, k, 2, 3)
    poly = shapely.Polygon(pts)
    if not poly.is_valid or poly.area <= 0:
        raise ck.fail(k, "not a simple polygon with positive area ("
                      + shapely.is_valid_reason(poly) + ")")
    return PolygonObstacle(tuple(tuple(p) for p in pts.tolist()))


_TOP = {"format", "name", "workspace", "vehicle", "mission", "planner", "law"}
_WORKSPACE = {"bounds", "clearance", "obstacles", "map", "unknown_is_occupied",
              "map_origin", "map_cell_size", "geojson", "geojson_origin", "geojson_role"}
_VEHICLE = {"model", "sigma", "speed", "input_bound", "control_rate"}
_MISSION = {"start", "goal", "goal_radius", "start_radius"}
_PLANNER = {"name", "iterations", "seed", "max_leg_cost", "start_margin", "time_limit",
            "space", "center"}
_LAW = {"margin", "input_cap", "time_cost", "nominal_speed"}


def load_mission(path: str | Path, limits: Limits | None = None, *,
                 text: str | bytes | None = None) -> Mission:
    """Read and validate a mission file.

    Parameters
    ----------
    path
        A ``navtool.mission/1`` TOML file.
    limits
        Planning budgets (:class:`navtool.io.limits.Limits`; default: the documented
        defaults): obstacle count, map cells, extent over clearance and the memory
        estimate are checked before any geometry is built.
    text
        The file's content, when the mission is held in memory (``path`` then only
        names it in messages and anchors relative map paths); at most the mission
        file's byte limit.

    Returns
    -------
    Mission
        The validated mission; its free space is built (and cached) during validation.

    Raises
    ------
    FormatError
        Not a TOML file, or a missing or unsupported ``format``.
    InputError
        Any bad key or value, an unreadable map, or a start/goal that is not free or not
        reachable; the message names the file and the dotted key.
    LimitError
        A budget or format limit of :mod:`navtool.io.limits` is exceeded.
    """
    path = Path(path)
    limits = limits or Limits()
    if text is None:
        raw = read_capped(path, "mission")
    else:
        raw = text.encode("utf-8") if isinstance(text, str) else bytes(text)
        if len(raw) > MAX_FILE_BYTES["mission"]:
            raise LimitError(f"mission text of {len(raw):,} bytes exceeds the limit of "
                             f"{MAX_FILE_BYTES['mission']:,} bytes", file=str(path))
    doc = parse_toml(raw, path, "mission file")
    ck = _Checker(path)
    fmt = doc.get("format")
    if fmt is None:
        raise FormatError(f'missing key; expected format = "{MISSION_FORMAT}"',
                          file=str(path), field="format")
    if fmt != MISSION_FORMAT:
        raise FormatError(f"unsupported format {quoted(fmt)}; expected {MISSION_FORMAT!r}",
                          file=str(path), field="format")
    ck.table(doc, "", _TOP, {"format", "workspace", "vehicle", "mission"})
    name = ck.string(doc.get("name", ""), "name")

    # -- workspace ----------------------------------------------------------------
    ws = ck.table(doc, "workspace", _WORKSPACE, set())
    map_path = None
    occupancy = None
    if "map" in ws:
        rel = ck.string(ws["map"], "workspace.map")
        map_path = (path.parent / rel) if not Path(rel).is_absolute() else Path(rel)
        origin = None
        if "map_origin" in ws:
            origin = tuple(ck.vector(ws["map_origin"], "workspace.map_origin", (2, 3)).tolist())
        cell = None
        if "map_cell_size" in ws:
            cell = ck.positive(ws["map_cell_size"], "workspace.map_cell_size")
        if not (map_path.exists() or map_path.is_symlink()):
            raise ck.fail("workspace.map", f"map file {map_path} does not exist")
        try:
            check_regular_file(map_path, "map")
        except InputError as exc:
            raise ck.fail("workspace.map", f"map {exc}") from None
        try:
            occupancy = load_map(map_path, origin=origin, cell_size=cell,
                                 max_cells=limits.max_map_cells)
        except InputError as exc:  # the same kind (a LimitError stays one)
            raise type(exc)(f"bad map: {exc}", file=str(path), field="workspace.map") \
                from exc
    else:
        for k in ("map_origin", "map_cell_size", "unknown_is_occupied"):
            if k in ws:
                raise ck.fail(f"workspace.{k}", "only allowed together with workspace.map")
    vector_map = None
    if "geojson" in ws:  # polygons in lon/lat or metres (navtool.io.geojson_map)
        from navtool.io.geojson_map import geojson_from_mission

        if "map" in ws:
            raise ck.fail("workspace.geojson", "give workspace.map or workspace.geojson, "
                          "not both")
        vector_map = geojson_from_mission(ck, ws, path)
        map_path = vector_map.source
    else:
        for k in ("geojson_origin", "geojson_role"):
            if k in ws:
                raise ck.fail(f"workspace.{k}", "only allowed together with "
                              "workspace.geojson")
    unknown_occ = ck.boolean(ws.get("unknown_is_occupied", True),
                             "workspace.unknown_is_occupied")
    if "bounds" in ws:
        dim, bounds, boundary = _parse_bounds(ck, ws["bounds"], "workspace.bounds")
        if (occupancy is not None or vector_map is not None) and dim != 2:
            raise ck.fail("workspace.bounds", "a map needs a 2-D workspace")
    elif occupancy is not None or vector_map is not None:
        dim = 2
        boundary = occupancy.extent() if occupancy is not None else vector_map.extent()
        b = boundary.bounds
        bounds = np.array([b[:2], b[2:]], dtype=float)
    else:
        raise ck.fail("workspace.bounds", "missing required key (or give workspace.map or "
                      "workspace.geojson)")
    clearance = ck.nonnegative(ws.get("clearance", 0.0), "workspace.clearance")
    obs_raw = ws.get("obstacles", [])
    if not isinstance(obs_raw, list):
        raise ck.fail("workspace.obstacles", f"expected a list of obstacle tables, got "
                      f"{_describe(obs_raw)}")
    limits.check_obstacles(len(obs_raw), file=str(path), field="workspace.obstacles")
    obstacles = tuple(_parse_obstacle(ck, o, f"workspace.obstacles[{k}]", dim)
                      for k, o in enumerate(obs_raw))

    # -- vehicle --------------------------------------------------------------------
    veh = ck.table(doc, "vehicle", _VEHICLE, {"model", "sigma", "control_rate"})
    model = ck.string(veh["model"], "vehicle.model")
    sigma = ck.positive(veh["sigma"], "vehicle.sigma")
    ck.ranged(sigma, "vehicle.sigma", SIGMA_RANGE)
    bound = ck.positive(veh["input_bound"], "vehicle.input_bound") if "input_bound" in veh \
        else math.inf
    if "input_bound" in veh:
        ck.ranged(bound, "vehicle.input_bound", INPUT_BOUND_RANGE)
    rate = ck.positive(veh["control_rate"], "vehicle.control_rate")
    ck.ranged(rate, "vehicle.control_rate", CONTROL_RATE_RANGE)
    if model == "single-integrator":
        if "speed" in veh:
            raise ck.fail("vehicle.speed", "only the dubins model has a speed")
        vehicle: SingleIntegrator | DubinsCar = SingleIntegrator(dim, sigma, bound)
        start_len: tuple[int, ...] = (dim,)
        start_what = f" (a {dim}-D position)"
    elif model == "dubins":
        if dim != 2:
            raise ck.fail("vehicle.model", f"the dubins car needs a 2-D workspace, this one "
                          f"is {dim}-D")
        if "speed" not in veh:
            raise ck.fail("vehicle.speed", "missing required key for the dubins model")
        speed = ck.ranged(ck.positive(veh["speed"], "vehicle.speed"), "vehicle.speed",
                          SPEED_RANGE)
        vehicle = DubinsCar(speed, sigma, bound)
        start_len = (3,)
        start_what = " (x, y, heading in radians)"
    else:
        raise ck.fail("vehicle.model", f"unknown model {quoted(model)}; expected "
                      "'single-integrator' or 'dubins'")

    # -- mission ----------------------------------------------------------------------
    ms = ck.table(doc, "mission", _MISSION, {"start", "goal", "goal_radius"})
    start = ck.vector(ms["start"], "mission.start", start_len, start_what)
    goal = ck.vector(ms["goal"], "mission.goal", dim, f" (a {dim}-D position"
                     + ("; the goal set holds every heading)" if model == "dubins" else ")"))
    goal_radius = ck.positive(ms["goal_radius"], "mission.goal_radius")
    start_radius = ck.positive(ms.get("start_radius", goal_radius), "mission.start_radius")
    limits.check_extent(float(np.max(bounds[1] - bounds[0])),
                        {"clearance": clearance, "goal_radius": goal_radius,
                         "start_radius": start_radius}, file=str(path),
                        field="workspace.bounds" if "bounds" in ws else "workspace.map")

    # -- planner ----------------------------------------------------------------------
    spec = PlannerSpec()
    if "planner" in doc:
        pl = ck.table(doc, "planner", _PLANNER, set())
        pname = ck.string(pl.get("name", spec.name), "planner.name").lower()
        if pname not in PLANNER_NAMES:
            raise ck.fail("planner.name", f"unknown planner {quoted(pname)}; expected one of "
                          + ", ".join(PLANNER_NAMES))
        spec = PlannerSpec(pname, ck.integer(pl.get("iterations", spec.iterations),
                                             "planner.iterations", 1,
                                             MAX_PLANNER_ITERATIONS),
                           ck.integer(pl.get("seed", spec.seed), "planner.seed", 1,
                                      MAX_SEED),
                           ck.positive(pl["max_leg_cost"], "planner.max_leg_cost")
                           if "max_leg_cost" in pl else spec.max_leg_cost,
                           ck.nonnegative(pl["start_margin"], "planner.start_margin")
                           if "start_margin" in pl else None,
                           ck.positive(pl["time_limit"], "planner.time_limit")
                           if "time_limit" in pl else spec.time_limit,
                           _planner_space(ck, pl.get("space"), model),
                           ck.boolean(pl.get("center", spec.center), "planner.center"))

    # -- law --------------------------------------------------------------------------
    law = LawChoice()
    if "law" in doc:
        lw = ck.table(doc, "law", _LAW, set())

        def auto_or(key: str, none_ok: bool):
            value = lw.get(key, "auto")
            if value == "auto":
                return None
            if none_ok and value == "none":
                return math.inf
            if isinstance(value, str):
                raise ck.fail(f"law.{key}", "expected 'auto'" + (", 'none'" if none_ok
                              else "") + f" or a number, got {quoted(value, 40)}")
            return ck.nonnegative(value, f"law.{key}") if key == "margin" \
                else ck.positive(value, f"law.{key}")

        law = LawChoice(auto_or("margin", False), auto_or("input_cap", True),
                        *_time_cost(ck, lw, vehicle))

    mission = Mission(
        source=path, sha256=hashlib.sha256(raw).hexdigest(), name=name, dim=dim,
        bounds=bounds, boundary=boundary, clearance=clearance, obstacles=obstacles,
        map_path=map_path, occupancy=occupancy, unknown_is_occupied=unknown_occ,
        vehicle=vehicle, control_rate=rate, start=start, goal=goal,
        goal_radius=goal_radius, start_radius=start_radius, planner=spec, law=law,
        vector_map=vector_map)
    _check_memory(mission, limits)
    _check_reachable(ck, mission)
    return mission


def _time_cost(ck, lw: dict, vehicle) -> tuple[float, float | None]:
    """(q, nominal speed or None) from ``[law]``: ``time_cost`` or ``nominal_speed``.

    q = v²/(2σ²) (navtool.core.time_cost); the speed must not exceed the vehicle's input
    bound (the law would sit on its bound). The car takes ``time_cost`` only: its speed
    is fixed, so a nominal speed means nothing for it (its q enters the chain as the
    killing rate q/σ², navtool.core.pde_car.car_mu).
    """
    from navtool.core.time_cost import nominal_speed, time_cost_from_speed

    if "time_cost" in lw and "nominal_speed" in lw:
        raise ck.fail("law.nominal_speed", "give time_cost or nominal_speed, not both "
                      "(q = v^2 / (2 sigma^2))")
    if "time_cost" not in lw and "nominal_speed" not in lw:
        return 0.0, None
    key = "law.time_cost" if "time_cost" in lw else "law.nominal_speed"
    if key == "law.nominal_speed" and isinstance(vehicle, DubinsCar):
        raise ck.fail(key, "the car's speed is fixed (vehicle.speed); expected "
                      "law.time_cost (cost per second) instead")
    value = ck.nonnegative(lw[key.split(".")[1]], key)
    if isinstance(vehicle, DubinsCar):
        return value, None
    if key == "law.time_cost":
        q, speed = value, None
    else:
        q, speed = time_cost_from_speed(value, vehicle.sigma), value
    v = nominal_speed(q, vehicle.sigma)
    if v > vehicle.input_bound:
        what = f"{v:.4g} m/s" if speed is None else "it"
        raise ck.fail(key, f"the law would cruise at {what} (sigma sqrt(2 q)), above "
                      f"vehicle.input_bound = {vehicle.input_bound:g}; expected a "
                      f"nominal speed <= the input bound")
    return q, speed


def _check_memory(m: Mission, limits: Limits) -> None:
    """The memory estimate of :mod:`navtool.io.limits`, before any geometry is built."""
    edges_per = {"box": 4 if m.dim == 2 else 12, "interval": 0}
    round_obstacles = sum(o.kind in ("circle", "sphere") for o in m.obstacles)
    edges = sum(len(o.vertices) if o.kind == "polygon" else edges_per.get(o.kind, 0)
                for o in m.obstacles)
    cells = 0
    if m.occupancy is not None:
        cells = m.occupancy.rows * m.occupancy.cols
        edges += 4 * blocked_runs(m.occupancy.blocked_mask(m.unknown_is_occupied))
    if m.vector_map is not None:  # GeoJSON polygons: their vertices
        for geom in (m.vector_map.obstacles, m.vector_map.free):
            if geom is not None:
                edges += int(shapely.get_num_coordinates(geom))
    limits.check_memory(memory_estimate(round_obstacles=round_obstacles, edges=edges,
                                        map_cells=cells), file=str(m.source))


def _planner_space(ck: _Checker, value, model: str) -> str | None:
    """``planner.space``: "dubins" (the car only) or "position"; None: the default."""
    if value is None:
        return None
    if value not in ("dubins", "position"):
        raise ck.fail("planner.space", f"expected 'dubins' or 'position', got "
                      f"{str(value)[:40]!r}")
    if value == "dubins" and model != "dubins":
        raise ck.fail("planner.space", "'dubins' needs the dubins vehicle model")
    return value


def _check_reachable(ck: _Checker, m: Mission) -> None:
    """Start and goal inside the bounds, free, apart, and in one free component."""
    d = m.dim
    s, g = m.start[:d], m.goal[:d]
    for key, p in (("mission.start", s), ("mission.goal", g)):
        inside = bool(np.all(p >= m.bounds[0]) and np.all(p <= m.bounds[1]))
        if inside and m.boundary is not None:
            inside = bool(shapely.contains_xy(m.boundary, p[0], p[1])) \
                or bool(m.boundary.boundary.distance(shapely.Point(p)) == 0.0)
        if not inside:
            raise ck.fail(key, f"{p.tolist()} lies outside the workspace bounds")
    try:
        space = m.free_space()
    except ValueError as exc:
        raise ck.fail("workspace", f"cannot build the free space: {exc}") from exc
    for key, p in (("mission.start", s), ("mission.goal", g)):
        if not bool(space.is_free(p[None])[0]):
            raise ck.fail(key, f"{p.tolist()} is not free: inside an obstacle, a blocked "
                          f"map cell or within the clearance {m.clearance:g} of one "
                          "(or of the outer wall)")
    if float(np.linalg.norm(s - g)) <= m.goal_radius:
        raise ck.fail("mission.start", f"{s.tolist()} already lies in the goal set (within "
                      f"goal_radius {m.goal_radius:g} of the goal)")
    cs, cg = space.component_id(s), space.component_id(g)
    if cs is None or cg is None or cs != cg:
        raise ck.fail("mission.goal", f"unreachable: the goal {g.tolist()} is in another "
                      f"connected component of the free space than the start {s.tolist()}")
