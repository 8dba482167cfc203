"""Table files: ``.npz`` archives with versioned JSON metadata, loaded without pickle.

Layout (format ``navtool.table/1``, see docs/table-format.md):

* ``meta``    — a uint8 array holding UTF-8 JSON: format, id, model, dimensionless
  parameters (κ for the car), canonical domain and goal, grid, scheme, solver,
  residual, estimated error, and ``sha256`` of the arrays;
* ``g``       — float32 success function on the grid nodes;
* ``control`` — float32 control field Gᵀ∇log g, shape ``(m, *grid)``.

Loading checks the format string and version, every metadata key and type, array
shapes and dtypes, the range 0 ≤ g ≤ 1, finiteness, and the stored sha256 — so a
corrupted, truncated or mismatched file is rejected with a message naming the file and
the field.
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from pathlib import Path

import numpy as np

from navtool.core.grid import UniformGrid
from navtool.core.tables import CanonicalLeg, Table
from navtool.errors import TableError
from navtool.io.atomic import atomic_write_bytes

__all__ = ["TABLE_FORMAT", "save_table", "load_table", "table_bytes", "arrays_sha256"]

TABLE_FORMAT = "navtool.table/1"
_REQUIRED_META = {
    "format": str,
    "id": str,
    "leg": dict,
    "grid": dict,
    "scheme": str,
    "solver": str,
    "residual": (int, float),
    "error_estimate": (int, float),
    "sha256": str,
}


def arrays_sha256(g: np.ndarray, control: np.ndarray) -> str:
    """sha256 of the stored arrays (float32 little-endian, g then control)."""
    h = hashlib.sha256()
    for arr in (g, control):
        h.update(np.ascontiguousarray(arr, dtype="<f4").tobytes())
    return h.hexdigest()


def _grid_json(grid: UniformGrid) -> dict:
    return {
        "lower": list(map(float, grid.lower)),
        "spacing": list(map(float, grid.spacing)),
        "count": list(map(int, grid.count)),
        "periodic": list(map(bool, grid.periodic)),
    }


def _clean(value):
    """Make metadata JSON-safe (numpy scalars to Python)."""
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def table_bytes(table: Table) -> bytes:
    """Serialise a table to ``.npz`` bytes (deterministic: same table, same bytes)."""
    g32 = np.ascontiguousarray(table.g, dtype="<f4")
    c32 = np.ascontiguousarray(table.control, dtype="<f4")
    meta = dict(_clean(table.meta))
    meta.setdefault("scheme", "unknown")
    meta.setdefault("solver", "unknown")
    meta.setdefault("residual", float("nan"))
    meta.setdefault("error_estimate", float("nan"))
    meta = _clean(meta)
    meta.update(
        {
            "format": TABLE_FORMAT,
            "id": table.id,
            "leg": table.leg.to_json(),
            "grid": _grid_json(table.grid),
            "sha256": arrays_sha256(g32, c32),
        }
    )
    meta_bytes = json.dumps(meta, sort_keys=True, allow_nan=False).encode("utf-8")
    buf = io.BytesIO()
    # A zip with fixed timestamps so the bytes are reproducible.
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, arr in (
            ("meta", np.frombuffer(meta_bytes, dtype=np.uint8)),
            ("g", g32),
            ("control", c32),
        ):
            member = io.BytesIO()
            np.lib.format.write_array(member, arr, allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            zf.writestr(info, member.getvalue())
    return buf.getvalue()


def save_table(table: Table, path: str | Path) -> str:
    """Write ``table`` to ``path`` atomically; return the sha256 of the arrays."""
    data = table_bytes(table)
    atomic_write_bytes(path, data)
    return arrays_sha256(table.g, table.control)


def _fail(path, field, message) -> TableError:
    return TableError(message, file=str(path), field=field)


def load_table(path: str | Path, expected_sha256: str | None = None) -> Table:
    """Read and validate a table file.

    Parameters
    ----------
    path
        The ``.npz`` file.
    expected_sha256
        If given (e.g. from a plan), the arrays' hash must equal it.

    Raises
    ------
    TableError
        Missing, truncated, corrupted, of another format/version, or mismatched.
    """
    path = Path(path)
    if not path.is_file():
        raise _fail(path, None, "table file not found")
    try:
        with np.load(path, allow_pickle=False) as npz:
            names = set(npz.files)
            missing = {"meta", "g", "control"} - names
            if missing:
                raise _fail(path, ",".join(sorted(missing)), "missing array(s) in table file")
            meta_raw = npz["meta"]
            g = npz["g"]
            control = npz["control"]
    except TableError:
        raise
    except (OSError, ValueError, zipfile.BadZipFile, EOFError, KeyError) as exc:
        raise _fail(path, None, f"not a readable table archive ({exc})") from None
    if meta_raw.dtype != np.uint8 or meta_raw.ndim != 1:
        raise _fail(path, "meta", "expected a uint8 array of UTF-8 JSON")
    try:
        meta = json.loads(meta_raw.tobytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise _fail(path, "meta", f"metadata is not valid JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise _fail(path, "meta", "metadata must be a JSON object")
    fmt = meta.get("format")
    if fmt != TABLE_FORMAT:
        raise _fail(path, "meta.format", f"expected {TABLE_FORMAT!r}, got {fmt!r}")
    for key, typ in _REQUIRED_META.items():
        if key not in meta:
            raise _fail(path, f"meta.{key}", "missing")
        if key in ("residual", "error_estimate") and meta[key] is None:
            continue
        if not isinstance(meta[key], typ) or isinstance(meta[key], bool):
            raise _fail(path, f"meta.{key}", f"expected {typ}, got {type(meta[key]).__name__}")
    try:
        leg = CanonicalLeg.from_json(meta["leg"])
    except (KeyError, TypeError, ValueError) as exc:
        raise _fail(path, "meta.leg", f"invalid canonical leg ({exc})") from None
    try:
        gj = meta["grid"]
        grid = UniformGrid(
            tuple(float(v) for v in gj["lower"]),
            tuple(float(v) for v in gj["spacing"]),
            tuple(int(v) for v in gj["count"]),
            tuple(bool(v) for v in gj["periodic"]),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise _fail(path, "meta.grid", f"invalid grid ({exc})") from None
    for name, arr in (("g", g), ("control", control)):
        if arr.dtype != np.dtype("<f4"):
            raise _fail(path, name, f"expected float32, got {arr.dtype}")
        if not np.all(np.isfinite(arr)):
            raise _fail(path, name, "contains non-finite values")
    if g.shape != grid.shape:
        raise _fail(path, "g", f"expected shape {grid.shape}, got {g.shape}")
    if control.shape != (leg.control_dim, *grid.shape):
        raise _fail(path, "control", f"expected shape {(leg.control_dim, *grid.shape)}, "
                    f"got {control.shape}")
    if g.min() < 0 or g.max() > 1:
        raise _fail(path, "g", "values outside [0, 1]")
    digest = arrays_sha256(g, control)
    if digest != meta["sha256"]:
        raise _fail(path, "meta.sha256", "arrays do not match their stored hash (corrupted)")
    if expected_sha256 is not None and digest != expected_sha256:
        raise _fail(path, "sha256", f"expected {expected_sha256[:12]}…, file has {digest[:12]}…")
    return Table(leg, grid, g.astype(np.float64), control.astype(np.float64), meta)
