"""Draw the shipped indoor office map: missions/maps/office.{pgm,yaml} (Nav2 format).

The drawing is :func:`navtool.io.map_factory.draw_office` (deterministic: the same bytes
on every run). Pixel values follow map_saver: 0 occupied, 254 free, 205 unknown; the
YAML uses free_thresh 0.196 exactly as the TurtleBot3 map does, so 205 is unknown.

Usage: ``python scripts/draw_indoor_map.py [output_dir]`` (default missions/maps).
"""

from __future__ import annotations

import sys
from pathlib import Path

from navtool.io.map_factory import office_map


def main(argv: list[str]) -> int:
    out = Path(argv[0]) if argv else Path(__file__).resolve().parents[1] / "missions" / "maps"
    out.mkdir(parents=True, exist_ok=True)
    path = office_map(out)
    print(f"wrote {path.with_suffix('.pgm')} and {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
