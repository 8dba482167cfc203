"""Draw docs/figures/nav2-keepout.png: a plan's Nav2 keepout mask over its map.

Plans a crossing of the TurtleBot3 world map (../shared/maps/turtlebot3_world beside
the clone; the project's own office map when that is absent), exports it with
``navtool.io.nav2_export`` and draws the mask over the map. Deterministic (the plan is
seeded). Usage: ``python scripts/draw_nav2_keepout.py [output.png]``.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np
from scipy import ndimage

from navtool.io.catalog_file import Catalog
from navtool.io.maps import load_map
from navtool.io.mission import load_mission
from navtool.io.nav2_export import nav2_files
from navtool.io.pictures import draw_keepout
from navtool.planning import plan_mission

REPO = Path(__file__).resolve().parents[1]
TB3 = REPO.parent / "shared" / "maps" / "turtlebot3_world" / "map.yaml"
OFFICE = REPO / "missions" / "maps" / "office.yaml"

MISSION = """format = "navtool.mission/1"
name = "{name}"

[workspace]
map = "{map}"
clearance = 0.1

[vehicle]
model = "single-integrator"
sigma = 0.1
input_bound = 0.5
control_rate = 20.0

[mission]
start = [{start[0]!r}, {start[1]!r}]
goal = [{goal[0]!r}, {goal[1]!r}]
goal_radius = 0.1

[planner]
name = "rrtconnect"
iterations = 2000
seed = 1
"""


def free_cell_near(grid, target, clearance: float) -> np.ndarray:
    """Centre of the cell nearest ``target`` at least ``clearance`` from blocked cells."""
    edt = ndimage.distance_transform_edt(~grid.blocked_mask(True)) * grid.resolution
    rows, cols = np.nonzero(edt >= clearance)
    centres = grid.to_world(np.column_stack([cols + 0.5, rows + 0.5]))
    return centres[int(np.argmin(np.linalg.norm(centres - np.asarray(target), axis=1)))]


def main(argv: list[str]) -> int:
    out = Path(argv[0]) if argv else REPO / "docs" / "figures" / "nav2-keepout.png"
    if TB3.is_file():
        map_path, name, targets = TB3, "TurtleBot3 world", ((-2.4, 0.0), (2.2, -0.5))
    else:
        map_path, name, targets = OFFICE, "office", ((0.8, 2.4), (11.0, 7.2))
    grid = load_map(map_path)
    start, goal = ([float(v) for v in free_cell_near(grid, t, 0.3)] for t in targets)
    with tempfile.TemporaryDirectory() as tmp:
        mission_path = Path(tmp) / "mission.toml"
        mission_path.write_text(MISSION.format(name=name, map=map_path, start=start,
                                               goal=goal))
        mission = load_mission(mission_path)
        plan = plan_mission(mission, Catalog.open()).plan
        _files, mask, lethal = nav2_files(plan, mission)
    draw_keepout(plan, mask, out, mission.occupancy,
                 title=f"{name}: Nav2 keepout mask of a {len(plan['legs'])}-leg plan "
                       "(red: lethal)")
    print(f"wrote {out} ({int((~lethal).sum())} free mask cells of {lethal.size})")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
