"""Table spec files (``navtool.tablespec/1``): one user-defined canonical leg to solve.

```
format = "navtool.tablespec/1"
id = "my-leg"                  # optional
[model]
name = "single-integrator"     # or "dubins"
dim = 2                        # integrator: 1, 2 or 3
kappa = 1.0                    # car only: v/(σ² ℓ) in canonical units
[domain]
shape = "superellipse"         # 1-D: "interval" (−a, a)
semi_axes = [1.0, 1.0]
exponent = 2.0
[goal]
center = [0.5, 0.0]
radius = 0.1
[grid]
cells = 256                    # along the longest axis
heading_cells = 64             # car only (default: cells / 2)
```
"""

from __future__ import annotations

import math
from pathlib import Path

from navtool.core.catalog import TableSpec
from navtool.core.tables import CanonicalLeg
from navtool.errors import InputError
from navtool.io.limits import MAX_ABS_COORDINATE
from navtool.io.reading import parse_toml, read_capped
from navtool.io.table_file import TABLE_ID

__all__ = ["TABLESPEC_FORMAT", "load_tablespec"]

TABLESPEC_FORMAT = "navtool.tablespec/1"
_ALLOWED = {
    "": {"format", "id", "model", "domain", "goal", "grid"},
    "model": {"name", "dim", "kappa"},
    "domain": {"shape", "semi_axes", "exponent"},
    "goal": {"center", "radius"},
    "grid": {"cells", "heading_cells"},
}


def _num(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) \
        and abs(v) <= MAX_ABS_COORDINATE


def load_tablespec(path: str | Path) -> TableSpec:
    """Read and validate a table spec; every error names the file and the key."""
    path = Path(path)
    file = str(path)

    def fail(field, msg):
        return InputError(msg, file=file, field=field)

    data = parse_toml(read_capped(path, "tablespec"), path, "table spec")
    for section, keys in _ALLOWED.items():
        obj = data if not section else data.get(section, {})
        if not isinstance(obj, dict):
            raise fail(section, "expected a table")
        for key in obj:
            if key not in keys and not (not section and key in _ALLOWED):
                raise fail(f"{section}.{key}" if section else key, "unknown key")
    if data.get("format") != TABLESPEC_FORMAT:
        raise fail("format", f"expected {TABLESPEC_FORMAT!r}")
    for section in ("model", "domain", "goal", "grid"):
        if section not in data:
            raise fail(section, "missing section")
    model = data["model"]
    name = model.get("name")
    if name not in ("single-integrator", "dubins"):
        raise fail("model.name", "expected 'single-integrator' or 'dubins'")
    dim = model.get("dim", 2)
    if not isinstance(dim, int) or isinstance(dim, bool) or dim not in (1, 2, 3):
        raise fail("model.dim", "expected 1, 2 or 3")
    kappa = model.get("kappa")
    if name == "dubins":
        if dim != 2:
            raise fail("model.dim", "the car is 2-D")
        if not _num(kappa) or kappa <= 0:
            raise fail("model.kappa", "expected a number > 0 (v/(σ² ℓ))")
    elif kappa is not None:
        raise fail("model.kappa", "only for the car")
    dom = data["domain"]
    shape = dom.get("shape", "interval" if dim == 1 else "superellipse")
    if shape not in ("superellipse", "interval", "superellipsoid"):
        raise fail("domain.shape", "expected 'superellipse' (1-D: 'interval')")
    axes = dom.get("semi_axes")
    if not isinstance(axes, list) or len(axes) != dim or not all(_num(a) and a > 0 for a in axes):
        raise fail("domain.semi_axes", f"expected {dim} numbers > 0")
    if abs(max(axes) - axes[0]) > 0:
        raise fail("domain.semi_axes", "the first (leg) axis must be the longest")
    p = dom.get("exponent", 2.0)
    if not _num(p) or (dim > 1 and p < 2):
        raise fail("domain.exponent", "expected a number >= 2 (C² boundary)")
    goal = data["goal"]
    center = goal.get("center")
    if not isinstance(center, list) or len(center) != dim or not all(_num(c) for c in center):
        raise fail("goal.center", f"expected {dim} numbers")
    radius = goal.get("radius")
    if not _num(radius) or radius <= 0:
        raise fail("goal.radius", "expected a number > 0")
    grid = data["grid"]
    cells = grid.get("cells")
    if not isinstance(cells, int) or isinstance(cells, bool) or not 8 <= cells <= 4096:
        raise fail("grid.cells", "expected an integer from 8 to 4096")
    heading = grid.get("heading_cells", cells // 2 if name == "dubins" else 0)
    if name == "dubins" and (not isinstance(heading, int) or not 8 <= heading <= 1024):
        raise fail("grid.heading_cells", "expected an integer from 8 to 1024")
    # Rescale so the leg axis has semi-axis 1 (tables are canonical).
    a0 = float(axes[0])
    try:
        leg = CanonicalLeg(
            name, dim, tuple(float(a) / a0 for a in axes), float(p),
            tuple(float(c) / a0 for c in center), float(radius) / a0,
            kappa=None if kappa is None else float(kappa) / a0,
        )
    except ValueError as exc:
        raise fail("goal", str(exc)) from None
    ident = data.get("id", path.stem)
    if not isinstance(ident, str) or not TABLE_ID.fullmatch(ident):
        raise fail("id", "expected letters, digits, '.', '-' or '_' (at most 128)")
    return TableSpec(ident, leg, cells, heading if name == "dubins" else 0)
