"""Draw the shipped indoor office map: missions/maps/office.{pgm,yaml} (Nav2 format).

Deterministic: the same bytes on every run (no randomness, no dates). The plan, in
metres, with 5 cm cells (240 x 160 pixels, origin at the lower-left corner):

* outer walls 15 cm thick around a 12 m x 8 m floor;
* a 1.6 m wide corridor along y = 3.2 .. 4.8 m, open at both ends of the building;
* three rooms below it and three above, separated by 15 cm partitions;
* every room has a 1.0 m door onto the corridor (staggered, so paths must turn);
* a desk block (occupied) in two rooms and an unknown (never scanned) patch in one,
  to exercise ``unknown_is_occupied``.

Pixel values follow map_saver: 0 occupied, 254 free, 205 unknown (with Nav2's
thresholds 0.65 / 0.25 and negate 0, 205 → p = 0.196 < 0.25 would read as free, so the
YAML uses free_thresh 0.196 exactly as the TurtleBot3 map does: 205 is unknown).

Usage: ``python scripts/draw_indoor_map.py [output_dir]`` (default missions/maps).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from navtool.io.atomic import atomic_write_bytes, atomic_write_text

RES = 0.05
W_M, H_M = 12.0, 8.0
WALL = 0.15
FREE, OCC, UNKNOWN = 254, 0, 205

YAML = """image: office.pgm
mode: trinary
resolution: 0.05
origin: [0.0, 0.0, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
"""


def _px(v: float) -> int:
    return int(round(v / RES))


def draw() -> np.ndarray:
    """Rows bottom-up (row 0 at y = 0); flipped to image order when written."""
    h, w = _px(H_M), _px(W_M)
    img = np.full((h, w), FREE, dtype=np.uint8)

    def rect(x0, y0, x1, y1, value=OCC):
        img[_px(y0):_px(y1), _px(x0):_px(x1)] = value

    # outer walls, corridor ends left open (the corridor runs through the building)
    rect(0, 0, W_M, WALL)
    rect(0, H_M - WALL, W_M, H_M)
    rect(0, 0, WALL, 3.2)
    rect(0, 4.8, WALL, H_M)
    rect(W_M - WALL, 0, W_M, 3.2)
    rect(W_M - WALL, 4.8, W_M, H_M)
    # corridor walls with doors (x ranges of the door openings)
    doors_low = [(1.5, 2.5), (6.0, 7.0), (10.0, 11.0)]
    doors_high = [(2.8, 3.8), (5.0, 6.0), (9.0, 10.0)]
    for y0, doors in ((3.2 - WALL, doors_low), (4.8, doors_high)):
        x = 0.0
        for a, b in doors:
            rect(x, y0, a, y0 + WALL)
            x = b
        rect(x, y0, W_M, y0 + WALL)
    # partitions between rooms
    for x in (4.0, 8.0):
        rect(x, 0, x + WALL, 3.2)
        rect(x, 4.8, x + WALL, H_M)
    # desks and an unknown patch
    rect(1.0, 0.8, 2.6, 1.6)
    rect(9.0, 6.0, 10.6, 6.8)
    rect(5.0, 0.6, 6.5, 1.4, UNKNOWN)
    return img


def main(argv: list[str]) -> int:
    out = Path(argv[0]) if argv else Path(__file__).resolve().parents[1] / "missions" / "maps"
    out.mkdir(parents=True, exist_ok=True)
    img = draw()[::-1]
    header = f"P5\n# navtool office map, drawn by scripts/draw_indoor_map.py\n" \
             f"{img.shape[1]} {img.shape[0]}\n255\n".encode("ascii")
    atomic_write_bytes(out / "office.pgm", header + img.tobytes())
    atomic_write_text(out / "office.yaml", YAML)
    print(f"wrote {out / 'office.pgm'} ({img.shape[1]}x{img.shape[0]}) and office.yaml")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
