"""plan.json: the output of ``navtool plan`` (format ``navtool.plan/2``).

Written atomically; validated on read with messages naming the file and the field.
See docs/plan-format.md for every key. The legs reference catalog tables by id and
sha256, with the similarity transform that places each table on its leg, and the law
that drives each leg: its margin δ_i, lookup scale λ_i and the spec (canonical leg,
cells) and sha256 of its law table, which certify and export-firmware take from the
table cache or solve again (navtool/io/table_cache.py). Format 2 added the law;
format-1 plans are refused with a line that says to re-plan.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from navtool.core.models import DubinsCar, SingleIntegrator
from navtool.core.superellipse import Superellipse
from navtool.core.tables import PlacedTable
from navtool.core.transforms import Similarity
from navtool.errors import FormatError, InputError
from navtool.io.atomic import atomic_write_text
from navtool.io.limits import (
    CONTROL_RATE_RANGE,
    INPUT_BOUND_RANGE,
    MAX_ABS_COORDINATE,
    MAX_LEGS,
    SIGMA_RANGE,
    SPEED_RANGE,
    check_range,
)
from navtool.io.reading import parse_json, quoted, read_capped
from navtool.io.table_file import canonical_leg_from_json

__all__ = [
    "PLAN_FORMAT",
    "write_plan",
    "read_plan",
    "vehicle_to_json",
    "vehicle_from_json",
    "transform_from_json",
    "load_placed_legs",
    "place_legs",
    "plan_sha256",
]

PLAN_FORMAT = "navtool.plan/2"


def vehicle_to_json(model: SingleIntegrator | DubinsCar, control_rate: float) -> dict:
    """The plan's ``vehicle`` object."""
    out: dict[str, Any] = {"model": model.name, "sigma": model.sigma,
                           "input_bound": _num(model.input_bound),
                           "control_rate": control_rate}
    if isinstance(model, DubinsCar):
        out["speed"] = model.speed
    else:
        out["dim"] = model.dim
    return out


def _num(x: float) -> float | None:
    return None if not math.isfinite(x) else float(x)


_HEX64 = re.compile(r"[0-9a-f]{64}")
_TABLE_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,127}")
_MAX_TEXT = 4096  # characters of a path or a name in a plan


class _Reader:
    """Typed access into parsed JSON that raises FormatError with a key path."""

    def __init__(self, path: Path):
        self.path = path

    def fail(self, field: str, message: str) -> FormatError:
        return FormatError(message, file=str(self.path), field=field)

    def get(self, obj: dict, key: str, where: str, typ=None):
        field = f"{where}.{key}" if where else key
        if not isinstance(obj, dict):
            raise self.fail(where or "(top)", "expected an object")
        if key not in obj:
            raise self.fail(field, "missing")
        value = obj[key]
        if typ is not None and not _is(value, typ):
            raise self.fail(field, f"expected {_typename(typ)}, got {_jsontype(value)}")
        return value

    def vector(self, obj: dict, key: str, where: str, length: int | None = None) -> list[float]:
        value = self.get(obj, key, where, list)
        return self.point(value, f"{where}.{key}" if where else key, length)

    def point(self, value: Any, field: str, length: int | None = None) -> list[float]:
        if not isinstance(value, list):
            raise self.fail(field, f"expected a list of numbers, got {_jsontype(value)}")
        if length is not None and len(value) != length:
            raise self.fail(field, f"expected {length} numbers, got {len(value)}")
        if not all(_is(v, float) and math.isfinite(v) and abs(v) <= MAX_ABS_COORDINATE
                   for v in value):
            raise self.fail(field, "expected a list of finite numbers of magnitude at most "
                            f"{MAX_ABS_COORDINATE:g}")
        return [float(v) for v in value]

    def number(self, obj: dict, key: str, where: str, positive: bool = False) -> float:
        value = self.get(obj, key, where, float)
        field = f"{where}.{key}" if where else key
        if not math.isfinite(value) or (positive and value <= 0) \
                or abs(value) > MAX_ABS_COORDINATE:
            raise self.fail(field, "expected a finite number" + (" > 0" if positive else "")
                            + f" of magnitude at most {MAX_ABS_COORDINATE:g}")
        return float(value)

    def ranged(self, obj: dict, key: str, where: str, bounds: tuple[float, float]) -> float:
        value = self.get(obj, key, where, float)
        try:
            return check_range(float(value), bounds, file=str(self.path), field=f"{where}.{key}")
        except InputError as exc:
            raise self.fail(f"{where}.{key}", exc.detail) from None

    def text(self, obj: dict, key: str, where: str) -> str:
        value = self.get(obj, key, where, str)
        if len(value) > _MAX_TEXT or "\0" in value:
            raise self.fail(f"{where}.{key}" if where else key,
                            f"expected a text of at most {_MAX_TEXT} characters without NUL")
        return value

    def hex64(self, obj: dict, key: str, where: str) -> str:
        value = self.get(obj, key, where, str)
        if not _HEX64.fullmatch(value):
            raise self.fail(f"{where}.{key}", "expected a sha256: 64 lowercase hex digits, "
                            f"got {quoted(value, 72)}")
        return value

    def ball(self, obj: dict, key: str, where: str, d: int) -> tuple[np.ndarray, float]:
        ball = self.get(obj, key, where, dict)
        center = self.vector(ball, "center", f"{where}.{key}", d)
        radius = self.number(ball, "radius", f"{where}.{key}", positive=True)
        return np.asarray(center), radius


def _is(value, typ) -> bool:
    if typ is float:
        return isinstance(value, int | float) and not isinstance(value, bool)
    if typ is int:
        return isinstance(value, int) and not isinstance(value, bool)
    return isinstance(value, typ)


def _typename(typ) -> str:
    return {float: "a number", int: "an integer", str: "a string", list: "a list",
            dict: "an object"}.get(typ, str(typ))


def _jsontype(value) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    return {int: "an integer", float: "a number", str: "a string", list: "a list",
            dict: "an object"}.get(type(value), type(value).__name__)


def vehicle_from_json(data: dict, reader: _Reader) -> tuple[SingleIntegrator | DubinsCar, float]:
    """Rebuild the model and control rate from the plan's ``vehicle``."""
    name = reader.get(data, "model", "vehicle", str)
    sigma = reader.ranged(data, "sigma", "vehicle", SIGMA_RANGE)
    bound = data.get("input_bound") if isinstance(data, dict) else None
    bound = float("inf") if bound is None else reader.ranged(data, "input_bound", "vehicle",
                                                             INPUT_BOUND_RANGE)
    rate = reader.ranged(data, "control_rate", "vehicle", CONTROL_RATE_RANGE)
    if name == "dubins":
        speed = reader.ranged(data, "speed", "vehicle", SPEED_RANGE)
        return DubinsCar(speed, sigma, bound), rate
    if name == "single-integrator":
        dim = reader.get(data, "dim", "vehicle", int)
        if dim not in (1, 2, 3):
            raise reader.fail("vehicle.dim", "expected 1, 2 or 3")
        return SingleIntegrator(dim, sigma, bound), rate
    raise reader.fail("vehicle.model", "expected 'single-integrator' or 'dubins', got "
                      + quoted(name, 40))


def transform_from_json(data: dict, dim: int, reader: _Reader, where: str) -> Similarity:
    """Rebuild a Similarity from its JSON form."""
    offset = reader.vector(data, "offset", where, dim)
    scale = reader.number(data, "scale", where, positive=True)
    if dim <= 2:
        angle = reader.number(data, "angle", where)
        return Similarity.from_angle(offset, scale, angle)
    rot = _rotation(reader, data, where)
    return Similarity.from_matrix(offset, scale, rot)


def _rotation(reader: _Reader, data: dict, where: str) -> np.ndarray:
    """A 3×3 rotation matrix (orthogonal, determinant +1) from a list of three rows."""
    rows = reader.get(data, "rotation", where, list)
    field = f"{where}.rotation"
    if len(rows) != 3 or not all(isinstance(r, list) and len(r) == 3 for r in rows) or \
            not all(_is(v, float) and math.isfinite(v) for r in rows for v in r):
        raise reader.fail(field, "expected a 3×3 rotation matrix (three rows of three "
                          "finite numbers)")
    rot = np.asarray(rows, dtype=float)
    if not (np.allclose(rot @ rot.T, np.eye(3), atol=1e-9) and np.linalg.det(rot) > 0):
        raise reader.fail(field, "expected a 3×3 rotation matrix (orthogonal, det +1)")
    return rot


def _domain_from_json(reader: _Reader, dom: dict, where: str, d: int) -> Superellipse:
    """The leg's domain D_i from its JSON form, every field checked."""
    shape = reader.get(dom, "shape", where, str)
    want = {1: "interval", 2: "superellipse", 3: "superellipsoid"}[d]
    if shape != want:
        raise reader.fail(f"{where}.shape", f"expected {want!r} for a {d}-D plan, got "
                          + quoted(shape, 40))
    center = reader.vector(dom, "center", where, d)
    axes = reader.vector(dom, "semi_axes", where, d)
    if min(axes) <= 0:
        raise reader.fail(f"{where}.semi_axes", "expected numbers > 0")
    p = reader.number(dom, "exponent", where, positive=True)
    if d > 1 and p < 2:
        raise reader.fail(f"{where}.exponent", f"expected a number >= 2 (C² boundary), got "
                          f"{p:g}")
    if d <= 2:
        return Superellipse.make(center, axes, p, angle=reader.number(dom, "angle", where))
    return Superellipse.make(center, axes, p, rotation=_rotation(reader, dom, where))


def _close(a, b, scale: float) -> bool:
    """Equal up to JSON round-off (10⁻⁹ relative to the plan's length scale)."""
    return bool(np.all(np.abs(np.asarray(a, float) - np.asarray(b, float))
                       <= 1e-9 * max(1.0, scale)))


def plan_sha256(path: str | Path) -> str:
    """sha256 of a plan file's bytes (recorded in certificates)."""
    import hashlib

    return hashlib.sha256(read_capped(path, "plan")).hexdigest()


def write_plan(plan: dict, path: str | Path) -> None:
    """Write a plan dict as JSON atomically."""
    atomic_write_text(path, json.dumps(plan, indent=1, allow_nan=False) + "\n")


def read_plan(path: str | Path) -> dict:
    """Read and validate plan.json; return the parsed dict.

    Every field ``certify`` and ``export-firmware`` read is checked (docs/plan-format.md,
    "Validation"): types, lengths, finiteness and magnitudes, the vehicle's physical
    ranges, sha256 strings (64 lowercase hex digits), table ids, domains; and the plan's
    consistency: legs numbered 1 … N in order, leg i's start set equal to leg i−1's goal
    set, leg 1's start set centred on the start, the start inside leg 1's domain and
    outside its goal set, each start set disjoint from its leg's goal set, the last goal
    set inside the plan's goal ball, the waypoints the legs' end points.

    Raises
    ------
    FormatError
        One line naming the file and the key path.
    """
    path = Path(path)
    reader = _Reader(path)
    data = parse_json(read_capped(path, "plan"), path, "plan file")
    if not isinstance(data, dict):
        raise reader.fail("(top)", "expected a JSON object")
    fmt = data.get("format")
    if fmt == "navtool.plan/1":
        raise reader.fail("format", "a plan of format navtool.plan/1 (before the "
                          "hold-aware law): re-plan it with this navtool")
    if fmt != PLAN_FORMAT:
        raise reader.fail("format", f"expected {PLAN_FORMAT!r}, got {quoted(fmt, 40)}")
    if "navtool_version" in data:
        reader.text(data, "navtool_version", "")
    mission = reader.get(data, "mission", "", dict)
    reader.text(mission, "file", "mission")
    reader.hex64(mission, "sha256", "mission")
    if "name" in mission:
        reader.text(mission, "name", "mission")
    vehicle = reader.get(data, "vehicle", "", dict)
    model, _ = vehicle_from_json(vehicle, reader)
    d = model.spatial_dim
    start = np.asarray(reader.vector(data, "start", "", model.state_dim))
    goal_c, goal_r = reader.ball(data, "goal", "", d)
    legs = reader.get(data, "legs", "", list)
    if not legs:
        raise reader.fail("legs", "expected at least one leg")
    if len(legs) > MAX_LEGS:
        raise reader.fail("legs", f"{len(legs):,} legs exceed the limit of {MAX_LEGS:,}")
    scale = float(max(np.max(np.abs(start[:d])), np.max(np.abs(goal_c)), 1.0))
    previous: tuple[np.ndarray, float] | None = None
    for i, leg in enumerate(legs):
        where = f"legs[{i}]"
        if not isinstance(leg, dict):
            raise reader.fail(where, f"expected an object, got {_jsontype(leg)}")
        index = reader.get(leg, "index", where, int)
        if index != i + 1:
            raise reader.fail(f"{where}.index", f"expected {i + 1} (legs in order 1 … N), "
                              f"got {quoted(index, 40)}")
        s_c, s_r = reader.ball(leg, "start", where, d)
        g_c, g_r = reader.ball(leg, "goal", where, d)
        domain = _domain_from_json(reader, reader.get(leg, "domain", where, dict),
                                   f"{where}.domain", d)
        table = reader.get(leg, "table", where, dict)
        ident = reader.get(table, "id", f"{where}.table", str)
        if not _TABLE_ID.fullmatch(ident):
            raise reader.fail(f"{where}.table.id", "expected a table id (letters, digits, "
                              f"'.', '-', '_'; at most 128), got {quoted(ident, 40)}")
        reader.hex64(table, "sha256", f"{where}.table")
        transform_from_json(reader.get(table, "transform", f"{where}.table", dict), d,
                            reader, f"{where}.table.transform")
        _law_from_json(reader.get(leg, "law", where, dict), reader, f"{where}.law")
        for key in ("kappa_leg", "kappa_table", "kappa_ratio"):
            if key in table:
                reader.number(table, key, f"{where}.table", positive=True)
        if leg.get("expected_cost") is not None:
            reader.number(leg, "expected_cost", where)
        if "domain_area" in leg:
            reader.number(leg, "domain_area", where, positive=True)
        if previous is None:
            if not bool(domain.contains(start[None, :d])[0]):
                raise reader.fail("start", f"{start.tolist()} lies outside leg 1's domain")
            if float(np.linalg.norm(start[:d] - g_c)) <= g_r:
                raise reader.fail("start", f"{start.tolist()} already lies in leg 1's goal "
                                  "set")
            if not _close(s_c, start[:d], scale):
                raise reader.fail(f"{where}.start.center", f"expected the plan's start "
                                  f"{start[:d].tolist()} (G₀ is centred on it), got "
                                  f"{s_c.tolist()}")
        elif not (_close(s_c, previous[0], scale) and _close(s_r, previous[1], scale)):
            raise reader.fail(f"{where}.start", f"expected leg {i}'s goal set (center "
                              f"{previous[0].tolist()}, radius {previous[1]:.6g}): legs "
                              "must be continuous and in order")
        if not bool(domain.contains(s_c[None])[0]):
            raise reader.fail(f"{where}.start.center", "lies outside the leg's domain")
        if not bool(domain.contains(g_c[None])[0]):
            raise reader.fail(f"{where}.goal.center", "lies outside the leg's domain")
        if float(np.linalg.norm(s_c - g_c)) < s_r + g_r - 1e-9 * scale:
            raise reader.fail(f"{where}.goal", "overlaps the leg's start set (expected "
                              "disjoint goal sets)")
        previous = (g_c, g_r)
    assert previous is not None
    if float(np.linalg.norm(previous[0] - goal_c)) + previous[1] > goal_r + 1e-9 * scale:
        raise reader.fail(f"legs[{len(legs) - 1}].goal", f"expected inside the plan's goal "
                          f"ball (center {goal_c.tolist()}, radius {goal_r:.6g})")
    waypoints = reader.get(data, "waypoints", "", list)
    if len(waypoints) != len(legs) + 1:
        raise reader.fail("waypoints", f"expected {len(legs) + 1} points (the start and "
                          f"each leg's goal), got {len(waypoints)}")
    ends = [start[:d]] + [np.asarray(leg["goal"]["center"]) for leg in legs]
    for k, (w, e) in enumerate(zip(waypoints, ends, strict=True)):
        if not _close(reader.point(w, f"waypoints[{k}]", d), e, scale):
            raise reader.fail(f"waypoints[{k}]", f"expected {e.tolist()} (the legs' end "
                              "points)")
    if "path" in data:
        route = reader.get(data, "path", "", list)
        if len(route) > 10 * MAX_LEGS:
            raise reader.fail("path", f"expected at most {10 * MAX_LEGS:,} points")
        for k, p in enumerate(route):
            reader.point(p, f"path[{k}]", d)
    law = reader.get(data, "law", "", dict)
    reader.number(law, "margin", "law")
    if law["margin"] < 0:
        raise reader.fail("law.margin", "expected a number >= 0")
    cap = law.get("input_cap")
    if cap is not None:
        reader.number(law, "input_cap", "law", positive=True)
    return data


def _law_from_json(law: dict, reader: _Reader, where: str) -> tuple[float, float, dict | None]:
    """(margin, scale λ, table spec or None) of a leg's law, validated."""
    margin = reader.number(law, "margin", where)
    scale = reader.number(law, "scale", where, positive=True)
    if margin < 0 or scale < 1.0:
        raise reader.fail(where, "expected margin >= 0 and scale >= 1")
    table = law.get("table")
    if table is None:
        if margin != 0.0 or scale != 1.0:
            raise reader.fail(f"{where}.table", "missing: a margin needs its law table")
        return margin, scale, None
    if not isinstance(table, dict):
        raise reader.fail(f"{where}.table", "expected an object or null")
    canonical_leg_from_json(
        reader.get(table, "leg", f"{where}.table", dict),
        lambda f, m: reader.fail(f"{where}.table.leg.{f}" if f else f"{where}.table.leg", m))
    cells = reader.get(table, "cells", f"{where}.table", int)
    heading = reader.get(table, "heading_cells", f"{where}.table", int)
    if not 4 <= cells <= 4096 or not 0 <= heading <= 1024:
        raise reader.fail(f"{where}.table.cells", "expected 4..4096 cells (heading 0..1024)")
    reader.hex64(table, "sha256", f"{where}.table")
    push = reader.number(table, "wall_push", f"{where}.table")
    if push < 0:
        raise reader.fail(f"{where}.table.wall_push", "expected a number >= 0")
    return margin, scale, table


def _law_table(spec: dict, reader: _Reader, where: str):
    """A leg's law table from the cache (or solved again), checked against its sha256."""
    from navtool.errors import TableError
    from navtool.io.table_cache import solved_table

    leg = canonical_leg_from_json(
        spec["leg"], lambda f, m: reader.fail(f"{where}.leg.{f}" if f else f"{where}.leg", m))
    try:
        table, _ = solved_table(leg, spec["cells"], spec["heading_cells"], spec["sha256"],
                                wall_push=float(spec["wall_push"]))
    except TableError as exc:
        raise reader.fail(where, exc.detail) from None
    return table


def load_placed_legs(plan_path: str | Path, tables_dir: str | Path | None = None):
    """Load a plan and place its tables on its legs.

    Returns
    -------
    (plan, model, control_rate, legs)
        The validated plan dict, the vehicle model, the control rate (Hz) and one
        :class:`~navtool.core.tables.PlacedTable` per leg, in mission order. Each
        placed domain and goal set is checked against the plan's own numbers.
    """
    path = Path(plan_path)
    plan = read_plan(path)
    model, rate, placed = place_legs(plan, tables_dir, source=path)
    return plan, model, rate, placed


def place_legs(plan: dict, tables_dir: str | Path | None = None,
               source: str | Path | None = None):
    """Place the tables of a validated plan dict on its legs.

    Returns ``(model, control_rate, legs)`` as :func:`load_placed_legs`; ``source``
    names the plan in messages.
    """
    from navtool.io.catalog_file import Catalog

    path = Path(source) if source is not None else Path("<plan>")
    reader = _Reader(path)
    model, rate = vehicle_from_json(plan["vehicle"], reader)
    catalog = Catalog.open(tables_dir)
    d = model.spatial_dim
    cap = plan["law"].get("input_cap")
    cap = float("inf") if cap is None else float(cap)
    placed = []
    for i, leg in enumerate(plan["legs"]):
        where = f"legs[{i}]"
        table = catalog.load(leg["table"]["id"], leg["table"]["sha256"])
        if table.leg.model != model.name or table.leg.dim != d:
            raise reader.fail(f"{where}.table.id", f"table {table.id!r} is for the "
                              f"{table.leg.dim}-D {table.leg.model} model, the plan's "
                              f"vehicle is the {d}-D {model.name}")
        transform = transform_from_json(leg["table"]["transform"], d, reader,
                                        f"{where}.table.transform")
        margin, scale, spec = _law_from_json(leg["law"], reader, f"{where}.law")
        law_table = None
        if spec is not None:
            law_table = _law_table(spec, reader, f"{where}.law.table")
        pt = PlacedTable(table, transform, model, law_table, scale, cap)
        dom = pt.domain()
        want = leg["domain"]
        mine = _domain_from_json(reader, want, f"{where}.domain", d)
        if not (np.allclose(dom.center, want["center"], rtol=1e-9, atol=1e-9)
                and np.allclose(dom.semi_axes, want["semi_axes"], rtol=1e-9, atol=1e-12)
                and math.isclose(dom.exponent, mine.exponent, rel_tol=1e-9)
                and (d == 1 or np.allclose(dom.rotation, mine.rotation, atol=1e-9))):
            raise reader.fail(f"{where}.domain", "does not match the placed table "
                              "(edited plan or another catalog?)")
        c, r = pt.goal()
        if not (np.allclose(c, leg["goal"]["center"], atol=1e-9)
                and math.isclose(r, leg["goal"]["radius"], rel_tol=1e-9)):
            raise reader.fail(f"{where}.goal", "does not match the placed table's goal set")
        placed.append(pt)
    return model, rate, placed

