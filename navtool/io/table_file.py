r"""Table files: ``.npz`` archives with versioned JSON metadata, loaded without pickle.

Layout (format ``navtool.table/2``, see docs/table-format.md):

* ``meta``    — a uint8 array holding UTF-8 JSON: format, id, model, dimensionless
  parameters (κ for the car), canonical domain and goal, grid, scheme, solver,
  residual, estimated error, and ``sha256``: the table's content hash;
* ``g``       — float32 success function on the grid nodes;
* ``control`` — float32 control field Gᵀ∇log g, shape ``(m, *grid)``.

**One hash for everything that affects results** (:func:`table_sha256`): sha256 of
``b"navtool.table/2\n"``, the canonical JSON of the metadata without its ``sha256``
key (sorted keys, no spaces, ASCII, no NaN), ``b"\n"``, then g and control as float32
little-endian in C order. The same digest is stored in the file, in catalog.json and in
every plan that uses the table, so changing ``grid.lower``, ``grid.spacing``, the leg,
or any array value changes it. Files are byte-reproducible: no wall-clock facts
(:data:`WALL_CLOCK_KEYS` are dropped when writing), fixed zip timestamps, sorted JSON.

Loading never calls ``np.load``: the archive is read with a byte cap, must hold exactly
the three members, each member's declared size and ``.npy`` header (dtype, shape, order)
is checked against the metadata *before* it is decompressed (a zip bomb is refused from
its directory), then every metadata key and type, finiteness, 0 ≤ g ≤ 1 and the hash.
A pickle, a bare ``.npy`` or a text file is named as such.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import re
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from navtool.core.grid import UniformGrid
from navtool.core.tables import CanonicalLeg, Table
from navtool.errors import InputError, TableError
from navtool.io.atomic import atomic_write_bytes
from navtool.io.limits import MAX_ABS_COORDINATE, MAX_TABLE_META_BYTES, MAX_TABLE_NODES
from navtool.io.reading import parse_json, quoted, read_capped

__all__ = ["TABLE_FORMAT", "WALL_CLOCK_KEYS", "save_table", "load_table", "table_bytes",
           "table_sha256", "canonical_meta", "canonical_leg_from_json", "TABLE_ID"]

TABLE_FORMAT = "navtool.table/2"
#: Solver facts measured by the clock: printed by ``tables build``, never stored.
WALL_CLOCK_KEYS = frozenset({"seconds", "error_estimate_seconds"})
#: Table ids (catalog ids, plan references): letters, digits, '.', '-', '_'.
TABLE_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,127}")

_MEMBERS = ("meta.npy", "g.npy", "control.npy")
_NPY_HEADER_MAX = 10_000  # bytes of an .npy header we accept (numpy's own default cap)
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


def _clean(value):
    """Make metadata JSON-safe (numpy scalars to Python, non-finite floats to None)."""
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _grid_json(grid: UniformGrid) -> dict:
    return {
        "lower": list(map(float, grid.lower)),
        "spacing": list(map(float, grid.spacing)),
        "count": list(map(int, grid.count)),
        "periodic": list(map(bool, grid.periodic)),
    }


def canonical_meta(meta: dict) -> bytes:
    """The metadata as hashed: canonical JSON without the ``sha256`` key."""
    body = {k: v for k, v in meta.items() if k != "sha256"}
    return json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=True,
                      allow_nan=False).encode("ascii")


def _content_sha256(meta: dict, g32: np.ndarray, c32: np.ndarray) -> str:
    h = hashlib.sha256()
    h.update(TABLE_FORMAT.encode("ascii") + b"\n")
    h.update(canonical_meta(meta))
    h.update(b"\n")
    for arr in (g32, c32):
        h.update(np.ascontiguousarray(arr, dtype="<f4").tobytes())
    return h.hexdigest()


def _file_meta(table: Table) -> dict:
    """The metadata as written: cleaned, defaults filled, wall-clock facts dropped."""
    meta = {k: v for k, v in _clean(dict(table.meta)).items() if k not in WALL_CLOCK_KEYS}
    meta.setdefault("scheme", "unknown")
    meta.setdefault("solver", "unknown")
    meta.setdefault("residual", None)
    meta.setdefault("error_estimate", None)
    meta.update({"format": TABLE_FORMAT, "id": table.id, "leg": table.leg.to_json(),
                 "grid": _grid_json(table.grid)})
    meta.pop("sha256", None)
    return _clean(meta)


def table_sha256(table: Table) -> str:
    """The content hash a file written from ``table`` records (module docstring)."""
    g32 = np.ascontiguousarray(table.g, dtype="<f4")
    c32 = np.ascontiguousarray(table.control, dtype="<f4")
    return _content_sha256(_file_meta(table), g32, c32)


def table_bytes(table: Table) -> bytes:
    """Serialise a table to ``.npz`` bytes (deterministic: same table, same bytes)."""
    g32 = np.ascontiguousarray(table.g, dtype="<f4")
    c32 = np.ascontiguousarray(table.control, dtype="<f4")
    meta = _file_meta(table)
    meta["sha256"] = _content_sha256(meta, g32, c32)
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
    """Write ``table`` to ``path`` atomically; return its content hash (sha256)."""
    data = table_bytes(table)
    atomic_write_bytes(path, data)
    return table_sha256(table)


def _fail(path, field, message) -> TableError:
    return TableError(message, file=str(path), field=field)


def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) \
        and math.isfinite(value) and abs(value) <= MAX_ABS_COORDINATE


def canonical_leg_from_json(data: Any, fail) -> CanonicalLeg:
    """A :class:`CanonicalLeg` from JSON with every field's type and range checked.

    ``fail(field, message)`` builds the error to raise (field relative to the leg).
    """
    if not isinstance(data, dict):
        raise fail("", "expected an object")
    model = data.get("model")
    if model not in ("single-integrator", "dubins"):
        raise fail("model", f"expected 'single-integrator' or 'dubins', got {quoted(model)}")
    dim = data.get("dim")
    if isinstance(dim, bool) or dim not in (1, 2, 3):
        raise fail("dim", f"expected 1, 2 or 3, got {quoted(dim)}")
    for key in ("semi_axes", "goal_center"):
        v = data.get(key)
        if not isinstance(v, list) or len(v) != dim or not all(_number(x) for x in v):
            raise fail(key, f"expected {dim} finite numbers")
    if not all(a > 0 for a in data["semi_axes"]):
        raise fail("semi_axes", "expected numbers > 0")
    p = data.get("exponent")
    if not _number(p) or (dim > 1 and p < 2) or p <= 0:
        raise fail("exponent", "expected a number >= 2 (C² boundary)")
    r = data.get("goal_radius")
    if not _number(r) or r <= 0:
        raise fail("goal_radius", "expected a number > 0")
    kappa = data.get("kappa")
    if kappa is not None and (not _number(kappa) or kappa <= 0):
        raise fail("kappa", "expected a number > 0")
    unknown = sorted(set(data) - {"model", "dim", "semi_axes", "exponent", "goal_center",
                                  "goal_radius", "kappa"})
    if unknown:
        raise fail(quoted(unknown[0], 40), "unknown key")
    try:
        return CanonicalLeg.from_json(data)
    except (KeyError, TypeError, ValueError) as exc:
        raise fail("", f"invalid canonical leg ({exc})") from None


def _grid_from_json(gj: Any, leg: CanonicalLeg, path) -> UniformGrid:
    """The grid, checked: one entry per state axis, covering the canonical domain."""
    n = leg.state_dim
    if not isinstance(gj, dict):
        raise _fail(path, "meta.grid", "expected an object")
    for key in ("lower", "spacing", "count", "periodic"):
        v = gj.get(key)
        if not isinstance(v, list) or len(v) != n:
            raise _fail(path, f"meta.grid.{key}", f"expected a list of {n} (one per axis)")
    if not all(_number(v) for v in gj["lower"]):
        raise _fail(path, "meta.grid.lower", "expected finite numbers")
    if not all(_number(v) and v > 0 for v in gj["spacing"]):
        raise _fail(path, "meta.grid.spacing", "expected finite numbers > 0")
    count = gj["count"]
    if not all(isinstance(c, int) and not isinstance(c, bool) and 2 <= c <= MAX_TABLE_NODES
               for c in count):
        raise _fail(path, "meta.grid.count", "expected integers >= 2")
    nodes = math.prod(count)
    if nodes > MAX_TABLE_NODES:
        raise _fail(path, "meta.grid.count", f"{nodes:,} nodes exceed the limit of "
                    f"{MAX_TABLE_NODES:,}")
    if not all(isinstance(b, bool) for b in gj["periodic"]):
        raise _fail(path, "meta.grid.periodic", "expected true or false per axis")
    periodic = list(gj["periodic"])
    want_periodic = [False] * leg.dim + ([True] if leg.model == "dubins" else [])
    if periodic != want_periodic:
        raise _fail(path, "meta.grid.periodic", f"expected {want_periodic} for the "
                    f"{leg.model} model")
    grid = UniformGrid(tuple(float(v) for v in gj["lower"]),
                       tuple(float(v) for v in gj["spacing"]), tuple(count), tuple(periodic))
    tol = 1e-9
    for k in range(leg.dim):
        lo, hi = grid.lower[k], grid.lower[k] + grid.spacing[k] * (grid.count[k] - 1)
        a = leg.semi_axes[k]
        if lo > -a + tol or hi < a - tol:
            raise _fail(path, "meta.grid", f"axis {k} spans [{lo:.6g}, {hi:.6g}], which does "
                        f"not cover the domain's [{-a:.6g}, {a:.6g}]")
    if leg.model == "dubins":
        period = grid.spacing[2] * grid.count[2]
        if abs(period - 2 * math.pi) > 1e-9 or abs(grid.lower[2]) > 1e-12:
            raise _fail(path, "meta.grid", "the heading axis must start at 0 and span 2π")
    return grid


def _open_archive(raw: bytes, path: Path) -> zipfile.ZipFile:
    """The zip of a table, or a message that says what the file is instead."""
    if raw[:1] == b"\x80" or raw[:1] in (b"(", b"]", b"}") and b"." in raw[-2:]:
        raise _fail(path, None, "contains pickled data; tables are never unpickled (expected "
                    "a navtool table archive)")
    if raw.startswith(b"\x93NUMPY"):
        raise _fail(path, None, "is a single .npy array, not a table archive (.npz)")
    if not raw.startswith(b"PK\x03\x04"):
        kind = "text" if raw[:512].isascii() else "binary data"
        raise _fail(path, None, f"is {kind}, not a table archive (expected a zip of .npy "
                    "arrays written by navtool)")
    try:
        zf = zipfile.ZipFile(io.BytesIO(raw))
    except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, OSError, EOFError) as exc:
        raise _fail(path, None, f"not a readable table archive ({quoted(str(exc), 80)})") \
            from None
    names = [i.filename for i in zf.infolist()]
    if sorted(names) != sorted(_MEMBERS):
        missing = sorted(set(_MEMBERS) - set(names))
        if missing:
            raise _fail(path, ",".join(m.removesuffix(".npy") for m in missing),
                        "missing array(s) in table file")
        raise _fail(path, None, f"expected exactly the members {', '.join(_MEMBERS)}, got "
                    f"{quoted(names, 80)}")
    for info in zf.infolist():
        if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
            raise _fail(path, info.filename.removesuffix(".npy"),
                        "expected a stored or deflated member")
        if info.flag_bits & 0x1:
            raise _fail(path, info.filename.removesuffix(".npy"), "encrypted member")
    return zf


def _npy_header(fh, path: Path, field: str):
    """(shape, fortran order, dtype) of an ``.npy`` stream, or a TableError.

    numpy's header parser evaluates a Python literal; on a corrupted header it can raise
    almost anything (ValueError, SyntaxError, tokenize.TokenError, TypeError, …), so
    here, and only here, every ``Exception`` means "not a readable header".
    """
    try:
        version = np.lib.format.read_magic(fh)
        if version == (1, 0):
            return np.lib.format.read_array_header_1_0(fh, max_header_size=_NPY_HEADER_MAX)
        if version in ((2, 0), (3, 0)):
            return np.lib.format.read_array_header_2_0(fh, max_header_size=_NPY_HEADER_MAX)
    except Exception as exc:  # noqa: BLE001 — see the docstring
        raise _fail(path, field, f"not a readable .npy header ({quoted(str(exc), 60)})") \
            from None
    raise _fail(path, field, f"unknown .npy version {version}")


def _read_member(zf: zipfile.ZipFile, name: str, path: Path, dtype: str,
                 shape: tuple[int, ...] | None, max_data: int) -> np.ndarray:
    """One ``.npy`` member, its header checked before the data is decompressed."""
    field = name.removesuffix(".npy")
    info = zf.getinfo(name)
    if info.file_size > max_data + _NPY_HEADER_MAX + 16:
        raise _fail(path, field, f"declares {info.file_size:,} uncompressed bytes, more "
                    f"than its shape allows ({max_data:,} + header): refused before "
                    "decompressing")
    try:
        with zf.open(info) as fh:
            got_shape, fortran, got_dtype = _npy_header(fh, path, field)
            if got_dtype.hasobject:
                raise _fail(path, field, "contains pickled (object) data; tables are never "
                            "unpickled")
            if got_dtype != np.dtype(dtype):
                raise _fail(path, field, f"expected dtype {np.dtype(dtype).str}, got "
                            f"{got_dtype.str}")
            if fortran:
                raise _fail(path, field, "expected C order")
            if shape is not None and tuple(got_shape) != tuple(shape):
                raise _fail(path, field, f"expected shape {tuple(shape)}, got "
                            f"{quoted(tuple(got_shape), 60)}")
            if len(got_shape) != 1 and shape is None:
                raise _fail(path, field, "expected a 1-D array")
            nbytes = math.prod(got_shape) * got_dtype.itemsize
            if nbytes > max_data:
                raise _fail(path, field, f"{nbytes:,} bytes exceed the limit of {max_data:,}")
            data = fh.read(nbytes)
            if len(data) != nbytes or fh.read(1):
                raise _fail(path, field, "member size does not match its header")
    except TableError:
        raise
    except (OSError, ValueError, zipfile.BadZipFile, EOFError, KeyError, zlib.error,
            NotImplementedError, RuntimeError) as exc:
        raise _fail(path, field, f"not a readable array ({quoted(str(exc), 80)})") from None
    return np.frombuffer(data, dtype=got_dtype).reshape(got_shape)


def load_table(path: str | Path, expected_sha256: str | None = None) -> Table:
    """Read and validate a table file.

    Parameters
    ----------
    path
        The ``.npz`` file.
    expected_sha256
        If given (from the catalog or a plan), the table's content hash must equal it.

    Raises
    ------
    TableError
        Missing, truncated, corrupted, of another format/version, mismatched, too large.
    """
    path = Path(path)
    try:
        raw = read_capped(path, "table")
    except InputError as exc:
        raise TableError(exc.detail, file=str(path)) from None
    with _open_archive(raw, path) as zf:
        meta_raw = _read_member(zf, "meta.npy", path, "|u1", None, MAX_TABLE_META_BYTES)
        try:
            meta = parse_json(meta_raw.tobytes(), path, "table metadata")
        except InputError as exc:
            raise _fail(path, "meta", f"metadata: {exc.detail}") from None
        if not isinstance(meta, dict):
            raise _fail(path, "meta", "metadata must be a JSON object")
        fmt = meta.get("format")
        if fmt == "navtool.table/1":
            raise _fail(path, "meta.format", "format navtool.table/1 (a hash of the arrays "
                        "only) is no longer read; rebuild the table (navtool tables build) "
                        f"or rewrite it with scripts/rehash_tables.py; expected {TABLE_FORMAT!r}")
        if fmt != TABLE_FORMAT:
            raise _fail(path, "meta.format", f"expected {TABLE_FORMAT!r}, got {quoted(fmt, 40)}")
        for key, typ in _REQUIRED_META.items():
            if key not in meta:
                raise _fail(path, f"meta.{key}", "missing")
            if key in ("residual", "error_estimate") and meta[key] is None:
                continue
            if not isinstance(meta[key], typ) or isinstance(meta[key], bool):
                raise _fail(path, f"meta.{key}", f"expected {typ}, got "
                            f"{type(meta[key]).__name__}")
        if not TABLE_ID.fullmatch(meta["id"]):
            raise _fail(path, "meta.id", "expected letters, digits, '.', '-', '_' (at most "
                        f"128), got {quoted(meta['id'], 40)}")
        leg = canonical_leg_from_json(
            meta["leg"], lambda f, m: _fail(path, f"meta.leg.{f}" if f else "meta.leg", m))
        grid = _grid_from_json(meta["grid"], leg, path)
        n_nodes = math.prod(grid.shape)
        g = _read_member(zf, "g.npy", path, "<f4", grid.shape, 4 * n_nodes)
        control = _read_member(zf, "control.npy", path, "<f4",
                               (leg.control_dim, *grid.shape), 4 * leg.control_dim * n_nodes)
    for name, arr in (("g", g), ("control", control)):
        if not np.all(np.isfinite(arr)):
            raise _fail(path, name, "contains non-finite values")
    if g.min() < 0 or g.max() > 1:
        raise _fail(path, "g", "values outside [0, 1]")
    digest = _content_sha256(meta, g, control)
    if digest != meta["sha256"]:
        raise _fail(path, "meta.sha256", "the content does not match its stored hash "
                    "(corrupted or edited)")
    if expected_sha256 is not None and digest != expected_sha256:
        raise _fail(path, "sha256", f"expected {quoted(expected_sha256[:12], 20)}…, file has "
                    f"{digest[:12]}…")
    return Table(leg, grid, g.astype(np.float64), control.astype(np.float64), meta)
