"""Maps the project makes itself: the drawn office, seeded cluttered maps, MovingAI files.

Every map here is deterministic (a fixed drawing, or a seed for a numpy Generator) and
written atomically, so tests, benchmarks and a public clone without any outside maps
exercise every reader and map pipeline on known inputs.

* :func:`office_map` — the shipped ``missions/maps/office.{pgm,yaml}`` (Nav2).
* :func:`cluttered_map` — a square room with seeded rectangles and disks (Nav2
  YAML + PGM), its two opposite corners kept free and connected.
* :func:`movingai_map` — a seeded MovingAI ``.map`` with a ``.scen`` of start/goal
  pairs and their exact octile path lengths.

Pixel values follow Nav2's map_saver: 0 occupied, 254 free, 205 unknown, with the
thresholds 0.65 / 0.196 (205 → p = 0.196… > 0.196: unknown).
"""

from __future__ import annotations

import heapq
import math
from pathlib import Path

import numpy as np
from scipy import ndimage

from navtool.io.atomic import atomic_write_bytes, atomic_write_text

__all__ = [
    "FREE_PIXEL",
    "OCCUPIED_PIXEL",
    "UNKNOWN_PIXEL",
    "CORNER_ZONE",
    "write_nav2_map",
    "office_map",
    "draw_office",
    "cluttered_map",
    "cluttered_corners",
    "movingai_map",
    "octile_distances",
]

FREE_PIXEL, OCCUPIED_PIXEL, UNKNOWN_PIXEL = 254, 0, 205
#: Side (m) of the square kept free in the lower-left and upper-right corners of a
#: cluttered map (inside the walls).
CORNER_ZONE = 1.2
_WALL = 0.15


def write_nav2_map(folder: str | Path, name: str, rows_bottom_up: np.ndarray,
                   resolution: float, origin: tuple[float, float, float] = (0.0, 0.0, 0.0),
                   comment: str = "") -> Path:
    """Write an 8-bit image (row 0 at the bottom) as ``name.pgm`` + ``name.yaml``.

    Returns
    -------
    pathlib.Path
        The YAML file.
    """
    folder = Path(folder)
    img = np.ascontiguousarray(np.asarray(rows_bottom_up, dtype=np.uint8)[::-1])
    header = (f"P5\n# {comment or 'navtool map'}\n{img.shape[1]} {img.shape[0]}\n255\n"
              ).encode("ascii")
    atomic_write_bytes(folder / f"{name}.pgm", header + img.tobytes())
    yaml_text = (f"image: {name}.pgm\nmode: trinary\nresolution: {resolution!r}\n"
                 f"origin: [{origin[0]!r}, {origin[1]!r}, {origin[2]!r}]\nnegate: 0\n"
                 "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    atomic_write_text(folder / f"{name}.yaml", yaml_text)
    return folder / f"{name}.yaml"


# ----------------------------------------------------------------------- office
def draw_office() -> np.ndarray:
    """The office drawing (5 cm cells, 240 × 160), rows bottom-up.

    Outer walls 15 cm thick around a 12 m × 8 m floor; a 1.6 m corridor along
    y = 3.2 … 4.8 m open at both ends; three rooms below and three above, separated by
    15 cm partitions; a 1.0 m door from every room onto the corridor (staggered, so paths
    must turn); a desk block in two rooms and an unknown (never scanned) patch in one.
    """
    res, w_m, h_m = 0.05, 12.0, 8.0

    def px(v: float) -> int:
        return int(round(v / res))

    img = np.full((px(h_m), px(w_m)), FREE_PIXEL, dtype=np.uint8)

    def rect(x0, y0, x1, y1, value=OCCUPIED_PIXEL):
        img[px(y0):px(y1), px(x0):px(x1)] = value

    rect(0, 0, w_m, _WALL)
    rect(0, h_m - _WALL, w_m, h_m)
    rect(0, 0, _WALL, 3.2)
    rect(0, 4.8, _WALL, h_m)
    rect(w_m - _WALL, 0, w_m, 3.2)
    rect(w_m - _WALL, 4.8, w_m, h_m)
    doors_low = [(1.5, 2.5), (6.0, 7.0), (10.0, 11.0)]
    doors_high = [(2.8, 3.8), (5.0, 6.0), (9.0, 10.0)]
    for y0, doors in ((3.2 - _WALL, doors_low), (4.8, doors_high)):
        x = 0.0
        for a, b in doors:
            rect(x, y0, a, y0 + _WALL)
            x = b
        rect(x, y0, w_m, y0 + _WALL)
    for x in (4.0, 8.0):
        rect(x, 0, x + _WALL, 3.2)
        rect(x, 4.8, x + _WALL, h_m)
    rect(1.0, 0.8, 2.6, 1.6)
    rect(9.0, 6.0, 10.6, 6.8)
    rect(5.0, 0.6, 6.5, 1.4, UNKNOWN_PIXEL)
    return img


def office_map(folder: str | Path) -> Path:
    """Write the office as ``office.pgm`` + ``office.yaml`` into ``folder``; the YAML."""
    return write_nav2_map(folder, "office", draw_office(), 0.05,
                          comment="navtool office map, drawn by scripts/draw_indoor_map.py")


# -------------------------------------------------------------------- cluttered
def cluttered_corners(size: float = 15.0) -> tuple[tuple[float, float], tuple[float, float]]:
    """Centres of the two free corner zones of a cluttered map: (start, goal)."""
    c = _WALL + CORNER_ZONE / 2.0
    return (c, c), (size - c, size - c)


def cluttered_map(seed: int, size: float = 15.0, resolution: float = 0.05, *,
                  folder: str | Path, density: float = 0.18, passage: float = 0.6,
                  name: str | None = None) -> Path:
    """A seeded square room full of rectangles and disks, as a Nav2 YAML + PGM pair.

    Parameters
    ----------
    seed
        Seed of the numpy Generator (the same seed gives the same bytes).
    size
        Side of the room in metres (walls 15 cm thick included).
    resolution
        Cell side in metres.
    folder
        Where to write ``<name>.pgm`` and ``<name>.yaml``.
    density
        Target share of the floor covered by obstacles.
    passage
        Width (m) of free passage that must remain between the two corner zones: an
        obstacle is kept only if the free cells, eroded by half this width, still
        connect the lower-left and upper-right corners (so a robot of that width can
        cross).
    name
        File stem (default ``cluttered-<seed>``).

    Returns
    -------
    pathlib.Path
        The YAML file. The origin is (0, 0, 0): the room spans [0, size]².
    """
    if not (size > 4 * CORNER_ZONE and resolution > 0 and 0 <= density < 0.6):
        raise ValueError("need size > 4·CORNER_ZONE, resolution > 0, 0 ≤ density < 0.6")
    rng = np.random.default_rng(seed)
    n = int(round(size / resolution))
    img = np.full((n, n), FREE_PIXEL, dtype=np.uint8)
    wall = max(1, int(round(_WALL / resolution)))
    img[:wall, :] = img[-wall:, :] = img[:, :wall] = img[:, -wall:] = OCCUPIED_PIXEL
    zone = int(round((_WALL + CORNER_ZONE) / resolution))
    keep_free = np.zeros((n, n), dtype=bool)
    keep_free[:zone, :zone] = keep_free[-zone:, -zone:] = True
    yy, xx = np.mgrid[0:n, 0:n]
    erode = max(1, int(math.ceil(passage / 2.0 / resolution)))
    structure = ndimage.generate_binary_structure(2, 1)
    tries = 0
    while np.mean(img[wall:-wall, wall:-wall] == OCCUPIED_PIXEL) < density and tries < 400:
        tries += 1
        if rng.random() < 0.5:
            w, h = rng.uniform(0.3, 1.6, size=2)
            x0, y0 = rng.uniform(0.0, size - w), rng.uniform(0.0, size - h)
            shape = ((xx + 0.5) * resolution >= x0) & ((xx + 0.5) * resolution < x0 + w) \
                & ((yy + 0.5) * resolution >= y0) & ((yy + 0.5) * resolution < y0 + h)
        else:
            r = rng.uniform(0.2, 0.7)
            cx, cy = rng.uniform(r, size - r, size=2)
            shape = np.hypot((xx + 0.5) * resolution - cx, (yy + 0.5) * resolution - cy) < r
        if np.any(shape & keep_free):
            continue
        trial = img.copy()
        trial[shape] = OCCUPIED_PIXEL
        free = ndimage.binary_erosion(trial != OCCUPIED_PIXEL, structure, iterations=erode)
        labels, _ = ndimage.label(free)
        a, b = labels[zone // 2, zone // 2], labels[n - zone // 2, n - zone // 2]
        if a != 0 and a == b:
            img = trial
    stem = name or f"cluttered-{seed}"
    return write_nav2_map(folder, stem, img, resolution,
                          comment=f"navtool cluttered map, seed {seed}, {size:g} m, "
                                  f"{resolution:g} m cells")


# ----------------------------------------------------------------------- MovingAI
def octile_distances(passable: np.ndarray, start: tuple[int, int]) -> np.ndarray:
    """Octile shortest-path lengths from ``start`` over passable cells (MovingAI rules).

    Moves to the 8 neighbours cost 1 (straight) or √2 (diagonal); a diagonal move needs
    both side cells passable (no corner cutting). ``passable[y, x]`` with y the line from
    the top, ``start = (x, y)``. Unreachable cells are ``inf``.
    """
    h, w = passable.shape
    dist = np.full((h, w), np.inf)
    sx, sy = start
    dist[sy, sx] = 0.0
    heap = [(0.0, sx, sy)]
    steps = [(1, 0, 1.0), (-1, 0, 1.0), (0, 1, 1.0), (0, -1, 1.0),
             (1, 1, math.sqrt(2)), (1, -1, math.sqrt(2)), (-1, 1, math.sqrt(2)),
             (-1, -1, math.sqrt(2))]
    while heap:
        d, x, y = heapq.heappop(heap)
        if d > dist[y, x]:
            continue
        for dx, dy, cost in steps:
            nx, ny = x + dx, y + dy
            if not (0 <= nx < w and 0 <= ny < h) or not passable[ny, nx]:
                continue
            if dx and dy and not (passable[y, nx] and passable[ny, x]):
                continue
            nd = d + cost
            if nd < dist[ny, nx]:
                dist[ny, nx] = nd
                heapq.heappush(heap, (nd, nx, ny))
    return dist


def movingai_map(seed: int, *, folder: str | Path, width: int = 48, height: int = 40,
                 blocks: int = 14, pairs: int = 8, name: str | None = None
                 ) -> tuple[Path, Path]:
    """A seeded MovingAI grid map and scenario file.

    Parameters
    ----------
    seed
        Seed of the numpy Generator.
    folder
        Where to write ``<name>.map`` and ``<name>.map.scen``.
    width, height
        Size in cells.
    blocks
        Number of blocked rectangles (``@``) and tree clusters (``T``) drawn.
    pairs
        Scenario lines: start/goal pairs in the largest connected region, with their
        octile optimal lengths (bucket = length // 4).
    name
        File stem (default ``generated-<seed>``).

    Returns
    -------
    (map_path, scen_path)
    """
    rng = np.random.default_rng(seed)
    grid = np.full((height, width), ".", dtype="<U1")
    grid[0, :] = grid[-1, :] = grid[:, 0] = grid[:, -1] = "@"
    for k in range(blocks):
        bw, bh = rng.integers(2, max(3, width // 5)), rng.integers(2, max(3, height // 5))
        x0, y0 = rng.integers(1, width - bw), rng.integers(1, height - bh)
        grid[y0:y0 + bh, x0:x0 + bw] = "@" if k % 2 == 0 else "T"
    passable = grid == "."
    labels, count = ndimage.label(passable, ndimage.generate_binary_structure(2, 1))
    if count == 0:
        raise ValueError("no passable cell left; use fewer blocks")
    largest = 1 + int(np.argmax(np.bincount(labels.ravel())[1:]))
    ys, xs = np.nonzero(labels == largest)
    stem = name or f"generated-{seed}"
    lines = ["version 1"]
    for _ in range(pairs):
        i, j = rng.integers(0, len(xs), size=2)
        s, g = (int(xs[i]), int(ys[i])), (int(xs[j]), int(ys[j]))
        length = float(octile_distances(passable, s)[g[1], g[0]])
        lines.append("\t".join([str(int(length // 4)), f"{stem}.map", str(width),
                                str(height), str(s[0]), str(s[1]), str(g[0]), str(g[1]),
                                f"{length:.8f}"]))
    folder = Path(folder)
    text = f"type octile\nheight {height}\nwidth {width}\nmap\n" \
        + "\n".join("".join(row) for row in grid) + "\n"
    atomic_write_text(folder / f"{stem}.map", text)
    atomic_write_text(folder / f"{stem}.map.scen", "\n".join(lines) + "\n")
    return folder / f"{stem}.map", folder / f"{stem}.map.scen"
