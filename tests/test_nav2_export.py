"""``navtool export-nav2``: every file parsed with PyYAML and checked against the plan.

Plans are made by the real planner: one on a map the project generates (a seeded
cluttered room, Nav2 YAML + PGM), one on a workspace without a map, one car plan. The
keepout mask is checked cell by cell against the plan's domains by a rasteriser
written here from the domain's definition (not the exporter's code).
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from navtool.cli.main import cli
from navtool.io.catalog_file import Catalog
from navtool.io.map_factory import cluttered_corners, cluttered_map
from navtool.io.maps import FREE, OCCUPIED, load_nav2_map
from navtool.io.mission import load_mission
from navtool.io.plan_file import write_plan
from navtool.planning import plan_mission

REPO = Path(__file__).resolve().parents[1]

MISSION = """format = "navtool.mission/1"
name = "{name}"

[workspace]
{workspace}

[vehicle]
model = "single-integrator"
sigma = 0.1
input_bound = 1.0
control_rate = 20.0

[mission]
start = {start}
goal = {goal}
goal_radius = 0.2

[planner]
name = "rrtconnect"
iterations = 2000
seed = 1
"""


def _plan(folder: Path, name: str, workspace: str, start, goal) -> Path:
    mission = folder / f"{name}.toml"
    mission.write_text(MISSION.format(name=name, workspace=workspace, start=list(start),
                                      goal=list(goal)))
    result = plan_mission(load_mission(mission), Catalog.open())
    out = folder / f"{name}.plan.json"
    write_plan(result.plan, out)
    return out


@pytest.fixture(scope="module")
def map_plan(tmp_path_factory) -> Path:
    """A plan on a generated 5 m cluttered room at 10 cm cells."""
    folder = tmp_path_factory.mktemp("nav2map")
    cluttered_map(3, size=5.0, resolution=0.1, folder=folder, density=0.06, name="room")
    start, _ = cluttered_corners(5.0)
    return _plan(folder, "room", 'map = "room.yaml"\nclearance = 0.1', start, (4.25, 4.25))


@pytest.fixture(scope="module")
def free_plan(tmp_path_factory) -> Path:
    """A plan on a 6 m × 4 m box workspace with one disk (no map)."""
    folder = tmp_path_factory.mktemp("nav2free")
    ws = ("bounds = [[0.0, 0.0], [6.0, 4.0]]\nclearance = 0.1\n"
          "obstacles = [ { circle = { center = [3.0, 2.0], radius = 0.8 } } ]")
    return _plan(folder, "box", ws, (0.6, 0.6), (5.4, 3.4))


def export(plan: Path, out: Path, *args: str):
    return CliRunner().invoke(cli, ["export-nav2", str(plan), "-o", str(out), *args])


def load_plan(path: Path) -> dict:
    import json

    return json.loads(path.read_text())


def read_p5(path: Path) -> np.ndarray:
    """Independent P5 reader (8-bit): header tokens, then width*height bytes."""
    data = path.read_bytes()
    assert data[:2] == b"P5"
    tokens, pos = [], 2
    while len(tokens) < 3:
        while data[pos:pos + 1].isspace():
            pos += 1
        if data[pos:pos + 1] == b"#":
            pos = data.index(b"\n", pos) + 1
            continue
        end = pos
        while not data[end:end + 1].isspace():
            end += 1
        tokens.append(int(data[pos:end]))
        pos = end
    w, h, maxval = tokens
    assert maxval == 255
    body = data[pos + 1:]
    assert len(body) == w * h
    return np.frombuffer(body, dtype=np.uint8).reshape(h, w)


def rasterise(plan: dict, origin, resolution: float, rows: int, cols: int) -> np.ndarray:
    """Free cells (row 0 at the bottom): a cell is free iff its four corners satisfy
    |u/a|^p + |v/b|^p < 1 for one leg, (u, v) the corner in the domain's own axes."""
    assert origin[2] == 0.0
    free = np.zeros((rows, cols), dtype=bool)
    xs = origin[0] + resolution * np.arange(cols + 1)
    ys = origin[1] + resolution * np.arange(rows + 1)
    X, Y = np.meshgrid(xs, ys)
    for leg in plan["legs"]:
        d = leg["domain"]
        cx, cy = d["center"]
        a, b = d["semi_axes"]
        th, p = d["angle"], d["exponent"]
        u = math.cos(th) * (X - cx) + math.sin(th) * (Y - cy)
        v = -math.sin(th) * (X - cx) + math.cos(th) * (Y - cy)
        inside = np.abs(u / a) ** p + np.abs(v / b) ** p < 1.0
        free |= inside[:-1, :-1] & inside[1:, :-1] & inside[:-1, 1:] & inside[1:, 1:]
    return free


def check_poses(plan: dict, files: Path) -> None:
    wps = np.asarray(plan["waypoints"], dtype=float)
    # waypoints.yaml: the goals q_1..q_N, RViz panel format (orientation w, x, y, z)
    doc = yaml.safe_load((files / "waypoints.yaml").read_text())
    entries = doc["waypoints"]
    assert list(entries) == [f"waypoint{k}" for k in range(len(wps) - 1)]
    for k, entry in enumerate(entries.values(), start=1):
        assert entry["pose"] == [pytest.approx(wps[k, 0], abs=1e-12),
                                 pytest.approx(wps[k, 1], abs=1e-12), 0.0]
        w, x, y, z = entry["orientation"]
        assert x == 0.0 and y == 0.0 and w * w + z * z == pytest.approx(1.0, abs=1e-12)
        # the quaternion turns the x axis onto the direction of the leg that ends here
        heading = np.array([1 - 2 * (y * y + z * z), 2 * (x * y + w * z)])
        step = wps[k] - wps[k - 1]
        np.testing.assert_allclose(heading, step / np.linalg.norm(step), atol=1e-9)
    # every goal of the plan's legs is a waypoint, in order
    goals = [leg["goal"]["center"] for leg in plan["legs"]]
    np.testing.assert_allclose(goals, wps[1:], atol=1e-12)
    # path.yaml: nav_msgs/Path through q_0..q_N in frame "map"
    path = yaml.safe_load((files / "path.yaml").read_text())
    assert path["header"]["frame_id"] == "map"
    assert len(path["poses"]) == len(wps)
    for k, pose in enumerate(path["poses"]):
        assert pose["header"]["frame_id"] == "map"
        pos, q = pose["pose"]["position"], pose["pose"]["orientation"]
        assert (pos["x"], pos["y"], pos["z"]) == (pytest.approx(wps[k, 0], abs=1e-12),
                                                  pytest.approx(wps[k, 1], abs=1e-12), 0.0)
        yaw = 2.0 * math.atan2(q["z"], q["w"])
        if k >= 1:
            want = math.atan2(*(wps[k] - wps[k - 1])[::-1])
        elif len(plan["start"]) == 3:
            want = plan["start"][2]
        else:
            want = math.atan2(*(wps[1] - wps[0])[::-1])
        assert math.remainder(yaw - want, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
        assert q["x"] == 0.0 and q["y"] == 0.0


def check_mask(plan: dict, files: Path, origin, resolution, shape) -> np.ndarray:
    meta = yaml.safe_load((files / "keepout_mask.yaml").read_text())
    assert meta["image"] == "keepout_mask.pgm" and meta["mode"] == "trinary"
    assert meta["negate"] == 0
    assert meta["origin"] == pytest.approx(list(origin), abs=0)
    assert meta["resolution"] == resolution
    img = read_p5(files / "keepout_mask.pgm")
    assert img.shape == shape
    assert set(np.unique(img).tolist()) <= {0, 254}
    free = rasterise(plan, origin, resolution, *shape)
    np.testing.assert_array_equal(img[::-1] == 254, free)
    assert free.any() and not free.all()
    # read back as Nav2 does: free cells free, the rest lethal (occupied)
    grid = load_nav2_map(files / "keepout_mask.yaml")
    np.testing.assert_array_equal(grid.data, np.where(free, FREE, OCCUPIED))
    # every waypoint and the start lie in free cells
    row, col, inside = grid.cell_index(np.asarray(plan["waypoints"])[:, :2])
    assert inside.all() and not grid.data[row, col].any()
    # filter params: type 0 keepout, base 0, multiplier 1, wired to the mask
    params = yaml.safe_load((files / "keepout_params.yaml").read_text())
    info = params["keepout_costmap_filter_info_server"]["ros__parameters"]
    mask_server = params["keepout_filter_mask_server"]["ros__parameters"]
    assert (info["type"], info["base"], info["multiplier"]) == (0, 0.0, 1.0)
    assert info["mask_topic"] == mask_server["topic_name"]
    assert mask_server["yaml_filename"] == "keepout_mask.yaml"
    plugin = params["global_costmap"]["global_costmap"]["ros__parameters"]
    assert plugin["keepout_filter"]["plugin"] == "nav2_costmap_2d::KeepoutFilter"
    assert plugin["keepout_filter"]["filter_info_topic"] == info["filter_info_topic"]
    return free


def test_map_plan_exports_on_the_maps_grid(map_plan, tmp_path):
    out = tmp_path / "nav2"
    res = export(map_plan, out)
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["waypoints.yaml", "path.yaml", "keepout_mask.pgm", "keepout_mask.yaml",
         "keepout_params.yaml"])
    plan = load_plan(map_plan)
    check_poses(plan, out)
    room = load_nav2_map(map_plan.parent / "room.yaml")
    assert room.data.shape == (50, 50)
    free = check_mask(plan, out, room.origin, room.resolution, room.data.shape)
    # the corridor holds no blocked map cell (domains avoid the inflated obstacles)
    assert not np.any(free & (room.data != FREE))


def test_free_plan_mask_covers_the_workspace(free_plan, tmp_path):
    plan = load_plan(free_plan)
    out = tmp_path / "nav2"
    res = export(free_plan, out, "--json")
    assert res.exit_code == 0, res.output
    check_poses(plan, out)
    check_mask(plan, out, (0.0, 0.0, 0.0), 0.05, (80, 120))
    coarse = tmp_path / "coarse"
    assert export(free_plan, coarse, "--resolution", "0.1").exit_code == 0
    check_mask(plan, coarse, (0.0, 0.0, 0.0), 0.1, (40, 60))


def test_car_plan_starts_with_the_start_heading(tmp_path):
    mission = REPO / "missions" / "car_corridor.toml"
    result = plan_mission(load_mission(mission), Catalog.open())
    plan_path = tmp_path / "car.plan.json"
    write_plan(result.plan, plan_path)
    res = export(plan_path, tmp_path / "nav2", "--mission", str(mission))
    assert res.exit_code == 0, res.output
    check_poses(result.plan, tmp_path / "nav2")


def _digest(folder: Path) -> dict:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in folder.iterdir()}


def test_errors_are_one_line_and_write_nothing(free_plan, map_plan, tmp_path):
    plan = load_plan(free_plan)
    # the mission moved: named, with the way out
    moved = tmp_path / "moved.plan.json"
    plan["mission"]["file"] = str(tmp_path / "gone.toml")
    write_plan(plan, moved)
    res = export(moved, tmp_path / "a")
    assert res.exit_code == 1 and "mission.file" in res.output and "not found" in res.output
    assert len(res.output.strip().splitlines()) == 1 and "Traceback" not in res.output
    assert not (tmp_path / "a").exists()
    # another mission than the plan's: refused by its sha256
    other = map_plan.with_name("room.toml")
    res = export(free_plan, tmp_path / "b", "--mission", str(other))
    assert res.exit_code == 1 and "sha256" in res.output and str(other) in res.output
    assert not (tmp_path / "b").exists()
    # a resolution with a map: the map sets the grid
    res = export(map_plan, tmp_path / "c", "--resolution", "0.2")
    assert res.exit_code == 1 and "workspace.map" in res.output
    assert not (tmp_path / "c").exists()
    # a 1-D plan cannot go to Nav2
    one_d = REPO / "missions" / "particle_1d.toml"
    p1 = tmp_path / "p1.plan.json"
    write_plan(plan_mission(load_mission(one_d), Catalog.open()).plan, p1)
    res = export(p1, tmp_path / "d", "--mission", str(one_d))
    assert res.exit_code == 1 and "planar" in res.output
    # the output is a file: refused, the file unchanged
    target = tmp_path / "file"
    target.write_text("keep")
    res = export(free_plan, target)
    assert res.exit_code == 1 and "not a folder" in res.output
    assert target.read_text() == "keep"
    # bad arguments exit 2
    assert export(free_plan, tmp_path / "e", "--resolution", "0").exit_code == 2
    assert not (tmp_path / "e").exists()
    # an existing folder keeps its other files; a rerun gives the same bytes
    out = tmp_path / "f"
    out.mkdir()
    (out / "mine.txt").write_text("x")
    assert export(free_plan, out).exit_code == 0
    first = _digest(out)
    assert export(free_plan, out).exit_code == 0
    assert _digest(out) == first and (out / "mine.txt").read_text() == "x"
