r"""Occupancy-grid maps: Nav2/ROS map_server YAML + image and MovingAI ``.map``/``.scen``.

Images other than PGM (PNG, BMP, …) are read by :mod:`navtool.io.map_image`.

Readers are pure (they read, validate and return arrays; nothing is written, nothing is
unpickled) and every bad input raises :class:`navtool.errors.InputError` (or its
subclass :class:`~navtool.errors.FormatError`) naming the file and the field.

Conventions
-----------
An :class:`OccupancyGrid` stores cell values like ``nav_msgs/OccupancyGrid``:
``0`` free, ``100`` occupied, ``-1`` unknown, 1..99 intermediate (Nav2 ``scale``/``raw``
modes only). Row 0 is the *bottom* row (smallest y): image rows are flipped on reading,
as Nav2 does (``data[width·(height − y − 1) + x]``). Cell (r, c) covers, in cell units,
the square [c, c + 1] × [r, r + 1], and in world coordinates

.. math:: p_\text{world} = o + \rho\, R(\psi) \begin{bmatrix} c \\ r \end{bmatrix},

with ρ the resolution, o = (origin x, origin y) the pose of the lower-left corner of the
lower-left cell and ψ the origin yaw (any yaw is supported; Nav2 itself ignores it in
most places, and both shipped Nav2 maps have ψ = 0).

Nav2 thresholds follow ``nav2_map_server/src/map_io.cpp`` exactly: for a pixel value v
with maximum value M, shade s = v / M, occupancy p = 1 − s (p = s when ``negate``);

* ``trinary`` (default): occupied when p > occupied_thresh, free when p < free_thresh,
  unknown otherwise;
* ``scale``: as trinary, but values in between map to round(100 (p − f)/(o − f));
* ``raw``: the value round(255 s) itself when 0 ≤ · ≤ 100, unknown otherwise.

(The older ROS1 map_server header documents ≥ / ≤; Nav2's code uses strict
comparisons. The two differ only for a pixel whose p equals a threshold exactly, which
no 8-bit value does for the thresholds of the shipped maps.)

MovingAI maps have passable ``.``, ``G``, ``S`` and blocked ``@``, ``O``, ``T``, ``W``;
any other character is an error. The map's first text line is its top row; the
``.scen`` coordinates (x = column, y = line from the top) convert to world points with
:func:`movingai_cell_center`.

Conversion to geometry (:func:`occupancy_to_geometry`) merges the blocked cells exactly:
runs of blocked cells per row, runs with identical extent in consecutive rows merged
into rectangles, the rectangles united by ``shapely.union_all`` in integer cell
coordinates (exact arithmetic), and only then mapped to the world by the affine map
above. The area of the result is exactly (number of blocked cells) × ρ².
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely
import shapely.affinity

from navtool.errors import FormatError, InputError
from navtool.io.limits import MAX_ABS_COORDINATE, MAX_MAP_CELLS, Limits
from navtool.io.reading import check_regular_file, parse_yaml, quoted, read_capped

__all__ = [
    "FREE",
    "OCCUPIED",
    "UNKNOWN",
    "OccupancyGrid",
    "MovingAIScenario",
    "read_pgm",
    "load_nav2_map",
    "load_movingai_map",
    "load_movingai_scen",
    "load_map",
    "movingai_cell_center",
    "blocked_runs",
    "blocked_rectangles",
    "occupancy_to_geometry",
]

FREE = 0
OCCUPIED = 100
UNKNOWN = -1

_NAV2_KEYS = {"image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh",
              "mode"}
_NAV2_REQUIRED = ("image", "resolution", "origin", "occupied_thresh", "free_thresh")
_MOVINGAI_PASSABLE = frozenset(".GS")
_MOVINGAI_BLOCKED = frozenset("@OTW")


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """An occupancy grid placed in the world.

    Parameters
    ----------
    data
        Cell values, shape ``(rows, cols)``, int8: 0 free, 100 occupied, −1 unknown,
        1..99 intermediate. Row 0 is the bottom row (smallest y).
    resolution
        Side ρ > 0 of a cell in world units (metres).
    origin
        (x, y, yaw) of the lower-left corner of cell (0, 0).
    source
        The file the grid was read from (``None`` if built in memory).
    """

    data: np.ndarray
    resolution: float
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    source: Path | None = None

    @property
    def rows(self) -> int:
        """Number of rows (cells along y)."""
        return int(self.data.shape[0])

    @property
    def cols(self) -> int:
        """Number of columns (cells along x)."""
        return int(self.data.shape[1])

    def blocked_mask(self, unknown_is_occupied: bool = True) -> np.ndarray:
        """Boolean mask of cells that count as obstacles.

        Occupied cells (value 100) always; unknown (−1) and intermediate (1..99) cells
        too when ``unknown_is_occupied`` (the default: not known to be free is blocked).
        """
        if unknown_is_occupied:
            return self.data != FREE
        return self.data == OCCUPIED

    def affine(self) -> list[float]:
        """Shapely affine parameters [a, b, d, e, xoff, yoff] from cell units to world.

        x = a c + b r + xoff, y = d c + e r + yoff, i.e. p = o + ρ R(ψ) (c, r).
        """
        rho = float(self.resolution)
        ox, oy, yaw = (float(v) for v in self.origin)
        ca, sa = math.cos(yaw), math.sin(yaw)
        if yaw == 0.0:
            ca, sa = 1.0, 0.0
        return [rho * ca, -rho * sa, rho * sa, rho * ca, ox, oy]

    def to_world(self, cells: np.ndarray) -> np.ndarray:
        """Map points in cell units ``(N, 2)`` as (column, row) to world ``(N, 2)``."""
        a, b, d, e, xo, yo = self.affine()
        c = np.atleast_2d(np.asarray(cells, dtype=float))
        return np.column_stack([a * c[:, 0] + b * c[:, 1] + xo, d * c[:, 0] + e * c[:, 1] + yo])

    def to_cells(self, points: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`to_world`: world ``(N, 2)`` → (column, row) in cell units."""
        rho = float(self.resolution)
        ox, oy, yaw = (float(v) for v in self.origin)
        p = np.atleast_2d(np.asarray(points, dtype=float)) - np.array([ox, oy])
        ca, sa = (1.0, 0.0) if yaw == 0.0 else (math.cos(yaw), math.sin(yaw))
        return np.column_stack([(ca * p[:, 0] + sa * p[:, 1]) / rho,
                                (-sa * p[:, 0] + ca * p[:, 1]) / rho])

    def cell_index(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(row, col, inside) of the cell holding each world point ``(N, 2)``."""
        c = self.to_cells(points)
        col = np.floor(c[:, 0]).astype(np.int64)
        row = np.floor(c[:, 1]).astype(np.int64)
        inside = (col >= 0) & (col < self.cols) & (row >= 0) & (row < self.rows)
        return row, col, inside

    def extent(self) -> shapely.Polygon:
        """The map's outline in world coordinates (a rectangle, rotated by the yaw)."""
        box = shapely.box(0.0, 0.0, float(self.cols), float(self.rows))
        return shapely.affinity.affine_transform(box, self.affine())


@dataclass(frozen=True)
class MovingAIScenario:
    """One line of a MovingAI ``.scen`` file (version 1).

    ``start`` and ``goal`` are (x, y) cells: x the column, y the line from the top.
    """

    bucket: int
    map_name: str
    width: int
    height: int
    start: tuple[int, int]
    goal: tuple[int, int]
    optimal_length: float


# ----------------------------------------------------------------------------- PGM
_PGM_TOKEN = re.compile(rb"\s*(?:#[^\n]*\n\s*)*(\S+)")
_HEADER_DIGITS = 9  # width, height and maxval of a PGM or MovingAI header: < 10**9


def _image_cap(max_cells: int) -> int:
    """Bytes a PGM of ``max_cells`` pixels may take: P2 ≤ 16 bytes per value, + header."""
    return 16 * int(max_cells) + 2**16


def read_pgm(path: str | Path, max_cells: int = MAX_MAP_CELLS) -> tuple[np.ndarray, int]:
    """Read a binary (P5) or plain (P2) PGM image.

    Parameters
    ----------
    path
        The image file.
    max_cells
        Largest width × height accepted (checked on the header, before the pixels are
        decoded); the file itself is read with a cap of 16 bytes per allowed pixel.

    Returns
    -------
    image : numpy.ndarray
        Pixel values, shape ``(height, width)``, row 0 the top row (file order), dtype
        uint16 (values ≤ maxval).
    maxval : int
        The header's maximum value (1..65535).

    Raises
    ------
    InputError
        Missing file, bad magic or header, or pixel data of the wrong size.
    LimitError
        More pixels than ``max_cells``, or a file larger than its cap.
    """
    path = Path(path)
    raw = read_capped(path, "PGM image", _image_cap(max_cells))
    magic = raw[:2]
    if magic not in (b"P5", b"P2"):
        raise FormatError(f"not a PGM image: magic {magic!r}, expected b'P5' or b'P2'",
                          file=str(path), field="header")
    pos = 2
    header = []
    for name in ("width", "height", "maxval"):
        m = _PGM_TOKEN.match(raw, pos)
        if m is None:
            raise FormatError(f"truncated PGM header: missing {name}", file=str(path),
                              field="header")
        token = m.group(1)
        if not token.isdigit() or len(token) > _HEADER_DIGITS:
            raise FormatError(f"bad PGM header: {name} {quoted(token, 20)} is not a positive "
                              f"integer of at most {_HEADER_DIGITS} digits", file=str(path),
                              field="header")
        header.append(int(token))
        pos = m.end()
    width, height, maxval = header
    if width < 1 or height < 1:
        raise FormatError(f"bad PGM header: size {width}x{height}", file=str(path),
                          field="header")
    if not 1 <= maxval <= 65535:
        raise FormatError(f"bad PGM header: maxval {maxval} not in 1..65535",
                          file=str(path), field="header")
    Limits(max_map_cells=max_cells).check_map_cells(height, width, file=str(path),
                                                     field="header")
    n = width * height
    if magic == b"P5":
        if pos >= len(raw) or raw[pos:pos + 1] not in (b" ", b"\t", b"\n", b"\r"):
            raise FormatError("bad PGM header: no whitespace before the pixel data",
                              file=str(path), field="header")
        pos += 1
        itemsize = 1 if maxval < 256 else 2
        need = n * itemsize
        body = raw[pos:]
        if len(body) < need:
            raise FormatError(f"truncated PGM: {len(body)} bytes of pixel data, expected "
                              f"{need} for {width}x{height}", file=str(path), field="data")
        if len(body) > need:
            raise FormatError(f"PGM has {len(body) - need} bytes after the {width}x{height}"
                              " pixels", file=str(path), field="data")
        dtype = np.uint8 if itemsize == 1 else np.dtype(">u2")
        img = np.frombuffer(body, dtype=dtype).astype(np.uint16)
    else:
        text = re.sub(rb"#[^\n]*", b" ", raw[pos:])
        tokens = text.split()
        if len(tokens) != n:
            raise FormatError(f"plain PGM has {len(tokens)} values, expected {n} for "
                              f"{width}x{height}", file=str(path), field="data")
        bad = next((t for t in tokens if not t.isdigit() or len(t) > 5), None)
        if bad is not None:
            if bad[:1] == b"-" and bad[1:].isdigit():
                raise FormatError("plain PGM holds a negative value", file=str(path),
                                  field="data")
            if not bad.isdigit():
                raise FormatError(f"plain PGM holds a non-integer value {quoted(bad, 20)}",
                                  file=str(path), field="data")
            raise FormatError(f"PGM pixel value {quoted(bad.decode(), 20)} exceeds maxval "
                              f"{maxval}", file=str(path), field="data")
        img = np.array([int(t) for t in tokens], dtype=np.int64)
        img = img.astype(np.uint16) if img.max() <= 65535 else img
    if int(img.max()) > maxval:
        raise FormatError(f"PGM pixel value {int(img.max())} exceeds maxval {maxval}",
                          file=str(path), field="data")
    return img.reshape(height, width), maxval


# ---------------------------------------------------------------------------- Nav2
# What ROS reads as a double (yaml-cpp: a decimal number with an optional exponent).
# PyYAML follows YAML 1.1, where a float needs a dot: it returns ``1e-1`` as a string.
_ROS_FLOAT = re.compile(r"[-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?")


def _yaml_float(value, path: Path, field: str) -> float:
    """A finite number from a YAML scalar, numeric strings read as ROS reads them."""
    if isinstance(value, str) and len(value) <= 40 and _ROS_FLOAT.fullmatch(value.strip()):
        value = float(value.strip())
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"expected a number, got {quoted(value)}", file=str(path),
                         field=field)
    if isinstance(value, int) and abs(value) > MAX_ABS_COORDINATE:
        raise InputError(f"expected a number of magnitude at most {MAX_ABS_COORDINATE:g}",
                         file=str(path), field=field)
    value = float(value)
    if not math.isfinite(value) or abs(value) > MAX_ABS_COORDINATE:
        raise InputError(f"expected a finite number of magnitude at most "
                         f"{MAX_ABS_COORDINATE:g}, got {value}", file=str(path), field=field)
    return value


def _yaml_number(doc: dict, key: str, path: Path) -> float:
    return _yaml_float(doc[key], path, key)


def _classify_nav2(img: np.ndarray, maxval: int, mode: str, negate: bool,
                   occupied_thresh: float, free_thresh: float) -> np.ndarray:
    shade = img.astype(float) / float(maxval)
    if mode == "raw":
        value = np.rint(shade * 255.0)
        ok = (value >= 0) & (value <= 100)
        return np.where(ok, value, UNKNOWN).astype(np.int8)
    occ = shade if negate else 1.0 - shade
    out = np.full(img.shape, UNKNOWN, dtype=np.int8)
    if mode == "scale":
        mid = np.rint((occ - free_thresh) / (occupied_thresh - free_thresh) * 100.0)
        out = np.clip(mid, 0, 100).astype(np.int8)
    out[occ < free_thresh] = FREE
    out[occupied_thresh < occ] = OCCUPIED
    return out


def load_nav2_map(path: str | Path, *, origin: tuple[float, ...] | None = None,
                  max_cells: int = MAX_MAP_CELLS) -> OccupancyGrid:
    """Read a Nav2 / ROS map_server map (YAML metadata + PGM, PNG, BMP, … image).

    Parameters
    ----------
    path
        The ``.yaml`` file; ``image`` is resolved relative to it.
    origin
        Override of the YAML ``origin``: (x, y) or (x, y, yaw).
    max_cells
        Largest number of cells (see :func:`read_pgm`).

    Returns
    -------
    OccupancyGrid
        Classified cells (module docstring), rows flipped so row 0 is the bottom.

    Raises
    ------
    InputError
        Missing or unreadable files, missing, unknown or ill-typed keys, thresholds out of
        order, unknown ``mode``, malformed image.
    """
    path = Path(path)
    doc = parse_yaml(read_capped(path, "map YAML"), path, "map YAML")
    if not isinstance(doc, dict):
        raise FormatError("map YAML must be a mapping of keys (image, resolution, origin, "
                          "...)", file=str(path))
    unknown = sorted(set(map(str, doc)) - _NAV2_KEYS)
    if unknown:
        raise InputError(f"unknown key {quoted(unknown[0])}; expected some of "
                         f"{', '.join(sorted(_NAV2_KEYS))}", file=str(path),
                         field=quoted(unknown[0], 40).strip("'"))
    for key in _NAV2_REQUIRED:
        if key not in doc:
            raise InputError("missing required key", file=str(path), field=key)
    image = doc["image"]
    if not isinstance(image, str) or not image:
        raise InputError(f"expected an image file name, got {quoted(image)}",
                         file=str(path), field="image")
    if len(image) > 4096 or "\0" in image:
        raise InputError(f"expected an image file name, got {quoted(image)}",
                         file=str(path), field="image")
    resolution = _yaml_number(doc, "resolution", path)
    if resolution <= 0:
        raise InputError(f"expected a resolution > 0, got {resolution}", file=str(path),
                         field="resolution")
    org = doc["origin"]
    if not isinstance(org, list) or len(org) != 3:
        raise InputError(f"expected [x, y, yaw], got {quoted(org)}", file=str(path),
                         field="origin")
    org_vals = [_yaml_float(v, path, f"origin[{k}]") for k, v in enumerate(org)]
    occ_t = _yaml_number(doc, "occupied_thresh", path)
    free_t = _yaml_number(doc, "free_thresh", path)
    if not 0.0 <= free_t < occ_t <= 1.0:
        raise InputError(f"expected 0 <= free_thresh < occupied_thresh <= 1, got "
                         f"{free_t} and {occ_t}", file=str(path), field="free_thresh")
    negate = doc.get("negate", 0)
    if isinstance(negate, bool):
        negate = int(negate)
    if isinstance(negate, str) and negate.strip() in ("0", "1"):
        negate = int(negate.strip())
    if not isinstance(negate, int) or negate not in (0, 1):
        raise InputError(f"expected 0 or 1, got {quoted(negate)}", file=str(path),
                         field="negate")
    mode = doc.get("mode", "trinary")
    if not isinstance(mode, str) or mode not in ("trinary", "scale", "raw"):
        raise InputError(f"expected 'trinary', 'scale' or 'raw', got {quoted(mode)}",
                         file=str(path), field="mode")
    if origin is not None:
        if len(origin) == 2:
            org_vals[:2] = [float(origin[0]), float(origin[1])]
        else:
            org_vals = [float(v) for v in origin]
    image_path = Path(image) if Path(image).is_absolute() else path.parent / image
    if not (image_path.exists() or image_path.is_symlink()):
        raise InputError(f"image file {image_path} does not exist", file=str(path),
                         field="image")
    check_regular_file(image_path, "map image")
    if image_path.suffix.lower() in (".pgm", ".pnm"):
        img, maxval = read_pgm(image_path, max_cells=max_cells)
        cells = _classify_nav2(img, maxval, mode, bool(negate), occ_t, free_t)
    else:  # PNG, BMP, … through Pillow, alpha as Nav2 (navtool.io.map_image)
        from navtool.io.map_image import classify_map_image

        try:
            cells = classify_map_image(image_path, mode, bool(negate), occ_t, free_t,
                                       max_cells=max_cells)
        except InputError as exc:
            raise type(exc)(f"{image_path.name}: {exc.detail}", file=str(path),
                            field="image") from exc
    return OccupancyGrid(data=np.ascontiguousarray(cells[::-1]), resolution=resolution,
                         origin=(org_vals[0], org_vals[1], org_vals[2]), source=path)


# ------------------------------------------------------------------------- MovingAI
def load_movingai_map(path: str | Path, *, cell_size: float = 1.0,
                      origin: tuple[float, ...] = (0.0, 0.0),
                      max_cells: int = MAX_MAP_CELLS) -> OccupancyGrid:
    """Read a MovingAI grid map (``type``, ``height``, ``width``, ``map`` header).

    Parameters
    ----------
    path
        The ``.map`` file.
    cell_size
        World side of one cell (default 1).
    origin
        World (x, y) or (x, y, yaw) of the lower-left corner of the bottom-left cell.
    max_cells
        Largest height × width accepted (checked on the header); the file is read with
        a cap of 3 bytes per allowed cell.

    Returns
    -------
    OccupancyGrid
        Passable cells free (0), blocked cells occupied (100); the map's last text line
        is row 0.

    Raises
    ------
    InputError
        Missing file, bad header, wrong row count or length, unknown characters.
    """
    path = Path(path)
    raw = read_capped(path, "MovingAI map", 3 * int(max_cells) + 2**16)
    try:
        lines = raw.decode("ascii").splitlines()
    except UnicodeDecodeError as exc:
        raise FormatError("MovingAI map is not ASCII text", file=str(path)) from exc
    head: dict[str, str] = {}
    k = 0
    while k < len(lines) and lines[k].strip() != "map":
        parts = lines[k].split()
        if len(parts) != 2 or parts[0] not in ("type", "height", "width"):
            raise FormatError(f"bad header line {k + 1}: {quoted(lines[k], 40)}; expected "
                              "'type T', 'height H', 'width W', then 'map'",
                              file=str(path), field="header")
        head[parts[0]] = parts[1]
        k += 1
    for key in ("type", "height", "width"):
        if key not in head:
            raise FormatError(f"header has no {key!r} line before 'map'", file=str(path),
                              field=key)
    if not all(head[k].isdigit() and len(head[k]) <= _HEADER_DIGITS
               for k in ("height", "width")):
        raise FormatError(f"height and width must be positive integers of at most "
                          f"{_HEADER_DIGITS} digits", file=str(path), field="header")
    height, width = int(head["height"]), int(head["width"])
    if height < 1 or width < 1:
        raise FormatError(f"bad size {width}x{height}", file=str(path), field="header")
    Limits(max_map_cells=max_cells).check_map_cells(height, width, file=str(path),
                                                     field="header")
    rows = [ln.rstrip("\r") for ln in lines[k + 1:]]
    while rows and rows[-1] == "":
        rows.pop()
    if len(rows) != height:
        raise FormatError(f"map has {len(rows)} rows, header says height {height}",
                          file=str(path), field="map")
    grid = np.empty((height, width), dtype=np.int8)
    for r, line in enumerate(rows):
        if len(line) != width:
            raise FormatError(f"map row {r} has {len(line)} cells, header says width "
                              f"{width}", file=str(path), field="map")
        bad = set(line) - _MOVINGAI_PASSABLE - _MOVINGAI_BLOCKED
        if bad:
            raise FormatError(f"map row {r} holds unknown terrain {quoted(sorted(bad)[0])} "
                              "(passable . G S, blocked @ O T W)", file=str(path),
                              field="map")
        grid[r] = [FREE if ch in _MOVINGAI_PASSABLE else OCCUPIED for ch in line]
    if not (cell_size > 0 and math.isfinite(cell_size) and cell_size <= MAX_ABS_COORDINATE):
        raise InputError(f"cell size must be > 0, got {cell_size}", file=str(path))
    org = (float(origin[0]), float(origin[1]), float(origin[2]) if len(origin) > 2 else 0.0)
    return OccupancyGrid(data=np.ascontiguousarray(grid[::-1]), resolution=float(cell_size),
                         origin=org, source=path)


def load_movingai_scen(path: str | Path) -> list[MovingAIScenario]:
    """Read a MovingAI scenario file (``version 1``, tab-separated lines).

    Each line: bucket, map, map width, map height, start x, start y, goal x, goal y,
    optimal length (octile distance).
    """
    path = Path(path)
    raw = read_capped(path, "scenario")
    try:
        lines = raw.decode("utf-8").splitlines()
    except UnicodeDecodeError as exc:
        raise FormatError("scenario file is not UTF-8 text", file=str(path)) from exc
    if not lines or lines[0].split() not in (["version", "1"], ["version", "1.0"]):
        raise FormatError("expected first line 'version 1'", file=str(path), field="version")
    out = []
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        parts = line.split("\t") if "\t" in line else line.split()
        if len(parts) != 9:
            raise FormatError(f"line {n} has {len(parts)} fields, expected 9",
                              file=str(path), field=f"line {n}")
        ints = [parts[k].strip() for k in (0, 2, 3, 4, 5, 6, 7)]
        if not all(t.isdigit() and len(t) <= _HEADER_DIGITS for t in ints):
            raise FormatError(f"line {n}: expected non-negative integers of at most "
                              f"{_HEADER_DIGITS} digits in fields 1, 3–8",
                              file=str(path), field=f"line {n}")
        bucket, width, height, sx, sy, gx, gy = (int(t) for t in ints)
        if not (sx < width and gx < width and sy < height and gy < height):
            raise FormatError(f"line {n}: start ({sx}, {sy}) or goal ({gx}, {gy}) outside "
                              f"the {width}x{height} map", file=str(path), field=f"line {n}")
        try:
            length = float(parts[8])
        except ValueError:
            length = math.nan
        if not (math.isfinite(length) and length >= 0):
            raise FormatError(f"line {n}: expected an optimal length >= 0, got "
                              f"{quoted(parts[8], 20)}", file=str(path), field=f"line {n}")
        out.append(MovingAIScenario(bucket=bucket, map_name=parts[1], width=width,
                                    height=height, start=(sx, sy), goal=(gx, gy),
                                    optimal_length=length))
    return out


def movingai_cell_center(grid: OccupancyGrid, x: int, y: int) -> np.ndarray:
    """World coordinates of the centre of MovingAI cell (x, y) (y counted from the top)."""
    row = grid.rows - 1 - int(y)
    return grid.to_world(np.array([[int(x) + 0.5, row + 0.5]]))[0]


def load_map(path: str | Path, *, origin: tuple[float, ...] | None = None,
             cell_size: float | None = None, max_cells: int = MAX_MAP_CELLS
             ) -> OccupancyGrid:
    """Read a map by its suffix: ``.yaml``/``.yml`` (Nav2) or ``.map`` (MovingAI).

    ``cell_size`` applies to MovingAI maps only (Nav2 maps carry their resolution);
    ``max_cells`` bounds rows × columns (``navtool plan --max-map-cells``).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in (".yaml", ".yml"):
        if cell_size is not None:
            raise InputError("a Nav2 map carries its own resolution; cell size applies "
                             "to MovingAI maps only", file=str(path))
        return load_nav2_map(path, origin=origin, max_cells=max_cells)
    if suffix == ".map":
        return load_movingai_map(path, cell_size=1.0 if cell_size is None else cell_size,
                                 origin=(0.0, 0.0) if origin is None else origin,
                                 max_cells=max_cells)
    raise InputError(f"unknown map type {quoted(suffix or '(no suffix)', 20)}; expected "
                     ".yaml (Nav2) or .map (MovingAI)", file=str(path))


# ------------------------------------------------------------------- to geometry
def blocked_runs(mask: np.ndarray) -> int:
    """Number of maximal runs of True cells along the rows of a mask (vectorised)."""
    mask = np.asarray(mask, dtype=bool)
    if mask.size == 0:
        return 0
    starts = mask[:, 0].sum() + np.count_nonzero(mask[:, 1:] & ~mask[:, :-1])
    return int(starts)


def blocked_rectangles(mask: np.ndarray) -> np.ndarray:
    """Cover a boolean cell mask exactly by disjoint axis-aligned rectangles.

    Runs of True cells per row; a run with the same columns as an open rectangle in the
    row below extends it. Returns ``(K, 4)`` int rows (col0, row0, col1, row1), half-open
    cell ranges, whose union is exactly the mask.
    """
    mask = np.asarray(mask, dtype=bool)
    rows, cols = mask.shape
    padded = np.zeros((rows, cols + 2), dtype=np.int8)
    padded[:, 1:-1] = mask
    diff = np.diff(padded, axis=1)
    out: list[tuple[int, int, int, int]] = []
    open_rects: dict[tuple[int, int], int] = {}
    for r in range(rows):
        starts = np.flatnonzero(diff[r] == 1)
        ends = np.flatnonzero(diff[r] == -1)
        runs = set(zip(starts.tolist(), ends.tolist(), strict=True))
        nxt: dict[tuple[int, int], int] = {}
        for run, r0 in open_rects.items():
            if run in runs:
                nxt[run] = r0
            else:
                out.append((run[0], r0, run[1], r))
        for run in runs:
            if run not in nxt:
                nxt[run] = r
        open_rects = nxt
    for run, r0 in open_rects.items():
        out.append((run[0], r0, run[1], rows))
    out.sort(key=lambda t: (t[1], t[0]))
    return np.array(out, dtype=np.int64).reshape(-1, 4)


def occupancy_to_geometry(grid: OccupancyGrid, *, unknown_is_occupied: bool = True
                          ) -> shapely.MultiPolygon:
    """Blocked cells of a grid as exact world geometry.

    Parameters
    ----------
    grid
        The map.
    unknown_is_occupied
        Count unknown (and intermediate) cells as obstacles (default).

    Returns
    -------
    shapely.MultiPolygon
        The union of the blocked cells (empty if none), in world coordinates; its area
        is (blocked cell count) × resolution² up to rounding.
    """
    rects = blocked_rectangles(grid.blocked_mask(unknown_is_occupied))
    if len(rects) == 0:
        return shapely.MultiPolygon()
    boxes = shapely.box(rects[:, 0], rects[:, 1], rects[:, 2], rects[:, 3])
    union = shapely.union_all(boxes)
    union = shapely.affinity.affine_transform(union, grid.affine())
    if isinstance(union, shapely.Polygon):
        return shapely.MultiPolygon([union])
    if isinstance(union, shapely.MultiPolygon):
        return union
    parts = [g for g in shapely.get_parts(union) if isinstance(g, shapely.Polygon)]
    return shapely.MultiPolygon(parts)
