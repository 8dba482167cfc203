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
from pathlib import Path
from typing import Any

import numpy as np

from navtool.core.models import DubinsCar, SingleIntegrator
from navtool.core.tables import PlacedTable
from navtool.core.transforms import Similarity
from navtool.errors import FormatError
from navtool.io.atomic import atomic_write_text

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
            raise self.fail(field, f"expected {_typename(typ)}, got {type(value).__name__}")
        return value

    def vector(self, obj: dict, key: str, where: str, length: int | None = None) -> list[float]:
        value = self.get(obj, key, where, list)
        field = f"{where}.{key}" if where else key
        if not all(_is(v, float) and math.isfinite(v) for v in value):
            raise self.fail(field, "expected a list of finite numbers")
        if length is not None and len(value) != length:
            raise self.fail(field, f"expected {length} numbers, got {len(value)}")
        return [float(v) for v in value]

    def number(self, obj: dict, key: str, where: str, positive: bool = False) -> float:
        value = self.get(obj, key, where, float)
        field = f"{where}.{key}" if where else key
        if not math.isfinite(value) or (positive and value <= 0):
            raise self.fail(field, "expected a finite number" + (" > 0" if positive else ""))
        return float(value)


def _is(value, typ) -> bool:
    if typ is float:
        return isinstance(value, int | float) and not isinstance(value, bool)
    if typ is int:
        return isinstance(value, int) and not isinstance(value, bool)
    return isinstance(value, typ)


def _typename(typ) -> str:
    return {float: "a number", int: "an integer", str: "a string", list: "a list",
            dict: "an object"}.get(typ, str(typ))


def vehicle_from_json(data: dict, reader: _Reader) -> tuple[SingleIntegrator | DubinsCar, float]:
    """Rebuild the model and control rate from the plan's ``vehicle``."""
    name = reader.get(data, "model", "vehicle", str)
    sigma = reader.number(data, "sigma", "vehicle", positive=True)
    bound = data.get("input_bound")
    bound = float("inf") if bound is None else reader.number(data, "input_bound", "vehicle",
                                                             positive=True)
    rate = reader.number(data, "control_rate", "vehicle", positive=True)
    if name == "dubins":
        speed = reader.number(data, "speed", "vehicle", positive=True)
        return DubinsCar(speed, sigma, bound), rate
    if name == "single-integrator":
        dim = reader.get(data, "dim", "vehicle", int)
        if dim not in (1, 2, 3):
            raise reader.fail("vehicle.dim", "expected 1, 2 or 3")
        return SingleIntegrator(dim, sigma, bound), rate
    raise reader.fail("vehicle.model", "expected 'single-integrator' or 'dubins'")


def transform_from_json(data: dict, dim: int, reader: _Reader, where: str) -> Similarity:
    """Rebuild a Similarity from its JSON form."""
    offset = reader.vector(data, "offset", where, dim)
    scale = reader.number(data, "scale", where, positive=True)
    if dim <= 2:
        angle = reader.number(data, "angle", where)
        return Similarity.from_angle(offset, scale, angle)
    rot = np.asarray(reader.get(data, "rotation", where, list), dtype=float)
    if rot.shape != (3, 3) or not np.allclose(rot @ rot.T, np.eye(3), atol=1e-9):
        raise reader.fail(f"{where}.rotation", "expected a 3×3 rotation matrix")
    return Similarity.from_matrix(offset, scale, rot)


def plan_sha256(path: str | Path) -> str:
    """sha256 of a plan file's bytes (recorded in certificates)."""
    import hashlib

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def write_plan(plan: dict, path: str | Path) -> None:
    """Write a plan dict as JSON atomically."""
    atomic_write_text(path, json.dumps(plan, indent=1, allow_nan=False) + "\n")


def read_plan(path: str | Path) -> dict:
    """Read and validate plan.json; return the parsed dict."""
    path = Path(path)
    reader = _Reader(path)
    if not path.is_file():
        raise FormatError("plan file not found", file=str(path))
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise FormatError("not UTF-8 text", file=str(path)) from None
    except json.JSONDecodeError as exc:
        raise FormatError(f"not valid JSON (line {exc.lineno}: {exc.msg})",
                          file=str(path)) from None
    if not isinstance(data, dict):
        raise reader.fail("(top)", "expected a JSON object")
    fmt = data.get("format")
    if fmt == "navtool.plan/1":
        raise reader.fail("format", "a plan of format navtool.plan/1 (before the "
                          "hold-aware law): re-plan it with this navtool")
    if fmt != PLAN_FORMAT:
        raise reader.fail("format", f"expected {PLAN_FORMAT!r}, got {str(fmt)[:40]!r}")
    vehicle = reader.get(data, "vehicle", "", dict)
    model, _ = vehicle_from_json(vehicle, reader)
    legs = reader.get(data, "legs", "", list)
    if not legs:
        raise reader.fail("legs", "expected at least one leg")
    d = model.spatial_dim
    reader.get(data, "mission", "", dict)
    reader.get(data, "waypoints", "", list)
    for i, leg in enumerate(legs):
        where = f"legs[{i}]"
        for key in ("start", "goal"):
            ball = reader.get(leg, key, where, dict)
            reader.vector(ball, "center", f"{where}.{key}", d)
            reader.number(ball, "radius", f"{where}.{key}", positive=True)
        dom = reader.get(leg, "domain", where, dict)
        reader.vector(dom, "center", f"{where}.domain", d)
        axes = reader.vector(dom, "semi_axes", f"{where}.domain", d)
        if min(axes) <= 0:
            raise reader.fail(f"{where}.domain.semi_axes", "expected numbers > 0")
        reader.number(dom, "exponent", f"{where}.domain", positive=True)
        table = reader.get(leg, "table", where, dict)
        reader.get(table, "id", f"{where}.table", str)
        sha = reader.get(table, "sha256", f"{where}.table", str)
        if len(sha) != 64:
            raise reader.fail(f"{where}.table.sha256", "expected 64 hex digits")
        transform_from_json(reader.get(table, "transform", f"{where}.table", dict), d,
                            reader, f"{where}.table.transform")
        _law_from_json(reader.get(leg, "law", where, dict), reader, f"{where}.law")
    law = reader.get(data, "law", "", dict)
    reader.number(law, "margin", "law")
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
    reader.get(table, "leg", f"{where}.table", dict)
    cells = reader.get(table, "cells", f"{where}.table", int)
    heading = reader.get(table, "heading_cells", f"{where}.table", int)
    if not 4 <= cells <= 4096 or not 0 <= heading <= 1024:
        raise reader.fail(f"{where}.table.cells", "expected 4..4096 cells (heading 0..1024)")
    sha = reader.get(table, "sha256", f"{where}.table", str)
    if len(sha) != 64 or any(ch not in "0123456789abcdef" for ch in sha):
        raise reader.fail(f"{where}.table.sha256", "expected 64 lowercase hex digits")
    return margin, scale, table


def _law_table(spec: dict, reader: _Reader, where: str):
    """A leg's law table from the cache (or solved again), checked against its sha256."""
    from navtool.core.tables import CanonicalLeg
    from navtool.errors import TableError
    from navtool.io.table_cache import solved_table

    try:
        leg = CanonicalLeg.from_json(spec["leg"])
    except (KeyError, TypeError, ValueError) as exc:
        raise reader.fail(f"{where}.leg", f"not a canonical leg ({str(exc)[:80]})") from None
    try:
        table, _ = solved_table(leg, spec["cells"], spec["heading_cells"], spec["sha256"])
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
        transform = transform_from_json(leg["table"]["transform"], d, reader,
                                        f"{where}.table.transform")
        margin, scale, spec = _law_from_json(leg["law"], reader, f"{where}.law")
        law_table = None
        if spec is not None:
            law_table = _law_table(spec, reader, f"{where}.law.table")
        pt = PlacedTable(table, transform, model, law_table, scale, cap)
        dom = pt.domain()
        want = leg["domain"]
        if not (np.allclose(dom.center, want["center"], rtol=1e-9, atol=1e-9)
                and np.allclose(dom.semi_axes, want["semi_axes"], rtol=1e-9, atol=1e-12)):
            raise reader.fail(f"{where}.domain", "does not match the placed table "
                              "(edited plan or another catalog?)")
        c, r = pt.goal()
        if not (np.allclose(c, leg["goal"]["center"], atol=1e-9)
                and math.isclose(r, leg["goal"]["radius"], rel_tol=1e-9)):
            raise reader.fail(f"{where}.goal", "does not match the placed table's goal set")
        placed.append(pt)
    return model, rate, placed

