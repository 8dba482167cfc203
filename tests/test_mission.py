"""Mission files: the shipped missions load; every kind of bad input is reported."""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import MAPS

from navtool.core.free_space import FreeSpace1D, FreeSpace2D, FreeSpace3D
from navtool.core.models import DubinsCar, SingleIntegrator
from navtool.errors import FormatError, InputError
from navtool.io.mission import Circle, load_mission

REPO = Path(__file__).resolve().parents[1]
MISSIONS = REPO / "missions"

BASE = """format = "navtool.mission/1"
name = "test"
[workspace]
bounds = [[0.0, 0.0], [10.0, 10.0]]
clearance = 0.05
obstacles = [ { circle = { center = [3.0, 4.0], radius = 1.0 } },
              { box = { min = [6.0, 1.0], max = [7.0, 5.0] } },
              { polygon = [[1.0, 7.0], [2.0, 7.0], [1.5, 8.0]] } ]
[vehicle]
model = "single-integrator"
sigma = 0.5
input_bound = 2.0
control_rate = 50.0
[mission]
start = [1.0, 1.0]
goal = [9.0, 9.0]
goal_radius = 0.2
[planner]
name = "rrtstar"
iterations = 200
seed = 1
"""


def write(tmp_path: Path, text: str, name: str = "m.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_base_mission(tmp_path):
    p = write(tmp_path, BASE)
    m = load_mission(p)
    assert m.sha256 == hashlib.sha256(p.read_bytes()).hexdigest()
    assert m.dim == 2 and m.name == "test"
    assert isinstance(m.vehicle, SingleIntegrator)
    assert (m.vehicle.dim, m.vehicle.sigma, m.vehicle.input_bound) == (2, 0.5, 2.0)
    assert m.obstacles[0] == Circle((3.0, 4.0), 1.0)
    assert [o.kind for o in m.obstacles] == ["circle", "box", "polygon"]
    np.testing.assert_array_equal(m.bounds, [[0, 0], [10, 10]])
    assert m.start_radius == m.goal_radius == 0.2
    assert (m.planner.name, m.planner.iterations, m.planner.seed) == ("rrtstar", 200, 1)
    space = m.free_space()
    assert isinstance(space, FreeSpace2D) and space is m.free_space()
    # the inflated obstacles are not free, points just outside them are
    assert not space.is_free(np.array([[3.0, 5.0 + 0.04]]))[0]
    assert space.is_free(np.array([[3.0, 5.0 + 0.06]]))[0]
    assert not space.is_free(np.array([[6.5, 3.0]]))[0]


@pytest.mark.parametrize("name", ["two_disks", "car_corridor", "particle_1d", "indoor_office"])
def test_shipped_missions_load(name):
    m = load_mission(MISSIONS / f"{name}.toml")
    space = m.free_space()
    assert space.component_id(m.start[:m.dim]) == space.component_id(m.goal)
    if name == "car_corridor":
        assert isinstance(m.vehicle, DubinsCar)
        assert (m.vehicle.speed, m.vehicle.sigma) == (0.02, 0.25)
        assert m.start.shape == (3,) and m.goal.shape == (2,)
    if name == "particle_1d":
        assert isinstance(space, FreeSpace1D)
        assert m.vehicle.sigma ** 2 == pytest.approx(10.0, rel=1e-15)
        assert math.isinf(m.vehicle.input_bound)
        np.testing.assert_array_equal(m.bounds, [[0.0], [4.0]])
        assert (m.goal[0] - m.goal_radius, m.goal[0] + m.goal_radius) == \
            pytest.approx((0.9, 1.1))
    if name == "indoor_office":
        assert m.map_path == MISSIONS / "maps" / "office.yaml"
        assert m.occupancy.data.shape == (160, 240)


def test_three_d_and_one_d(tmp_path):
    text = BASE.replace("bounds = [[0.0, 0.0], [10.0, 10.0]]",
                        "bounds = [[0.0, 0.0, 0.0], [4.0, 4.0, 4.0]]")
    text = text.replace("""obstacles = [ { circle = { center = [3.0, 4.0], radius = 1.0 } },
              { box = { min = [6.0, 1.0], max = [7.0, 5.0] } },
              { polygon = [[1.0, 7.0], [2.0, 7.0], [1.5, 8.0]] } ]""",
                        "obstacles = [ { sphere = { center = [2.0, 2.0, 2.0], radius = 0.5 } },"
                        " { box = { min = [0.5, 2.5, 0.0], max = [1.0, 3.0, 4.0] } } ]")
    text = text.replace("start = [1.0, 1.0]", "start = [0.5, 0.5, 0.5]")
    text = text.replace("goal = [9.0, 9.0]", "goal = [3.5, 3.5, 3.5]")
    m = load_mission(write(tmp_path, text))
    assert m.dim == 3 and isinstance(m.free_space(), FreeSpace3D)
    one = BASE.replace("bounds = [[0.0, 0.0], [10.0, 10.0]]", "bounds = [[0.0], [10.0]]")
    one = one.split("obstacles")[0] + "obstacles = [ { interval = [4.0, 5.0] } ]\n" + \
        "[vehicle]" + one.split("[vehicle]")[1]
    one = one.replace("start = [1.0, 1.0]", "start = [1.0]").replace(
        "goal = [9.0, 9.0]", "goal = [3.0]")
    m1 = load_mission(write(tmp_path, one))
    assert m1.dim == 1 and m1.obstacles[0].kind == "interval"
    blocked = one.replace("goal = [3.0]", "goal = [9.0]")
    with pytest.raises(InputError, match="unreachable"):
        load_mission(write(tmp_path, blocked))


def test_polygon_bounds_and_car(tmp_path):
    m = load_mission(MISSIONS / "car_corridor.toml")
    assert m.boundary.area == pytest.approx(2.0 * 0.3 + 0.3 * 0.9 + 1.8 * 0.3)
    assert m.vehicle.input_bound == 0.5


BAD = [
    # (replace old, by new, expected field, words in the message)
    ('format = "navtool.mission/1"', 'format = "navtool.mission/9"', "format", "unsupported"),
    ('format = "navtool.mission/1"\n', "", "format", "missing"),
    ("sigma = 0.5", 'sigma = "0.5"', "vehicle.sigma", "expected a number"),
    ("sigma = 0.5", "sigma = true", "vehicle.sigma", "boolean"),
    ("sigma = 0.5", "sigma = nan", "vehicle.sigma", "finite"),
    ("sigma = 0.5", "sigma = -0.5", "vehicle.sigma", "> 0"),
    ("sigma = 0.5", "sigma = 0", "vehicle.sigma", "> 0"),
    ("input_bound = 2.0", "input_bound = inf", "vehicle.input_bound", "finite"),
    ("control_rate = 50.0", "control_rate = 0.0", "vehicle.control_rate", "> 0"),
    ("control_rate = 50.0\n", "", "vehicle.control_rate", "missing"),
    ("control_rate = 50.0", "control_rate = 50.0\nwheels = 4", "vehicle.wheels", "unknown key"),
    ("[planner]", "[extras]\nx = 1\n[planner]", "extras", "unknown key"),
    ('model = "single-integrator"', 'model = "hovercraft"', "vehicle.model", "unknown model"),
    ("start = [1.0, 1.0]", "start = [1.0, 1.0, 0.0]", "mission.start", "2 numbers"),
    ("goal_radius = 0.2", "goal_radius = -0.2", "mission.goal_radius", "> 0"),
    ("goal_radius = 0.2", "goal_radius = 0.2\nstart_radius = 0.0", "mission.start_radius",
     "> 0"),
    ("start = [1.0, 1.0]", "start = [11.0, 1.0]", "mission.start", "outside"),
    ("goal = [9.0, 9.0]", "goal = [3.0, 4.5]", "mission.goal", "not free"),
    ("goal = [9.0, 9.0]", "goal = [3.0, 5.04]", "mission.goal", "clearance"),
    ("goal = [9.0, 9.0]", "goal = [9.99, 9.0]", "mission.goal", "outer wall"),
    ("goal = [9.0, 9.0]", "goal = [1.1, 1.0]", "mission.start", "goal set"),
    ("radius = 1.0", "radius = 0.0", "workspace.obstacles[0].circle.radius", "> 0"),
    ("radius = 1.0", "radius = 1.0, colour = 1", "workspace.obstacles[0].circle.colour",
     "unknown key"),
    ("{ circle = {", "{ sphere = {", "workspace.obstacles[0].sphere", "unknown obstacle"),
    ("min = [6.0, 1.0]", "min = [7.5, 1.0]", "workspace.obstacles[1].box", "min < max"),
    ("[[1.0, 7.0], [2.0, 7.0], [1.5, 8.0]]", "[[1.0, 7.0], [2.0, 7.0]]",
     "workspace.obstacles[2].polygon", "at least 3"),
    ("[[1.0, 7.0], [2.0, 7.0], [1.5, 8.0]]", "[[1, 7], [2, 8], [2, 7], [1, 8]]",
     "workspace.obstacles[2].polygon", "simple polygon"),
    ("bounds = [[0.0, 0.0], [10.0, 10.0]]", "bounds = [[0.0, 0.0], [10.0, -1.0]]",
     "workspace.bounds", "lo < hi"),
    ("bounds = [[0.0, 0.0], [10.0, 10.0]]\n", "", "workspace.bounds", "missing"),
    ("clearance = 0.05", "clearance = -1", "workspace.clearance", ">= 0"),
    ('name = "rrtstar"', 'name = "astar"', "planner.name", "unknown planner"),
    ("iterations = 200", "iterations = 0", "planner.iterations", "from 1 to"),
    ("iterations = 200", "iterations = 2.5", "planner.iterations", "integer"),
    ("seed = 1", "seed = 0", "planner.seed", "from 1 to 4294967295"),
    ("clearance = 0.05", 'clearance = 0.05\nmap_cell_size = 2.0', "workspace.map_cell_size",
     "only allowed"),
    ('model = "single-integrator"', 'model = "dubins"\nspeed = 0.02', "mission.start",
     "heading"),
    ('model = "single-integrator"', 'model = "dubins"', "vehicle.speed", "missing"),
    ("sigma = 0.5", "sigma = 0.5\nspeed = 1.0", "vehicle.speed", "only the dubins"),
]


@pytest.mark.parametrize("old, new, field, words", BAD)
def test_bad_missions(tmp_path, old, new, field, words):
    assert old in BASE
    p = write(tmp_path, BASE.replace(old, new, 1))
    with pytest.raises(InputError) as exc:
        load_mission(p)
    err = exc.value
    assert err.field == field
    assert err.file == str(p)
    msg = str(err)
    assert "\n" not in msg and str(p) in msg and field in msg
    assert words in msg


def test_malformed_toml_names_line(tmp_path):
    p = write(tmp_path, BASE.replace("sigma = 0.5", "sigma = = 0.5"))
    with pytest.raises(FormatError, match=r"malformed TOML.*line 11"):
        load_mission(p)
    with pytest.raises(InputError, match="mission file not found"):
        load_mission(tmp_path / "missing.toml")


def test_unreachable(tmp_path):
    wall = BASE.replace("{ circle = { center = [3.0, 4.0], radius = 1.0 } },",
                        "{ box = { min = [4.0, -1.0], max = [4.5, 11.0] } },")
    with pytest.raises(InputError, match="unreachable") as exc:
        load_mission(write(tmp_path, wall))
    assert exc.value.field == "mission.goal"


def test_car_dimension_rules(tmp_path):
    car = BASE.replace('model = "single-integrator"', 'model = "dubins"\nspeed = 0.02')
    car = car.replace("start = [1.0, 1.0]", "start = [1.0, 1.0, 0.5]")
    m = load_mission(write(tmp_path, car))
    assert isinstance(m.vehicle, DubinsCar) and m.start[2] == 0.5
    with pytest.raises(InputError, match="every heading") as exc:
        load_mission(write(tmp_path, car.replace("goal = [9.0, 9.0]", "goal = [9.0, 9.0, 0.0]")))
    assert exc.value.field == "mission.goal"


OFFICE_MAP = """format = "navtool.mission/1"
[workspace]
map = "{map}"
clearance = 0.1
[vehicle]
model = "single-integrator"
sigma = 0.1
control_rate = 10.0
[mission]
start = {start}
goal = {goal}
goal_radius = 0.2
"""


@pytest.mark.skipif(not MAPS.is_dir(), reason="../shared/maps not present beside the clone")
def test_map_missions(tmp_path):
    depot = MAPS / "nav2_depot" / "depot.yaml"
    m = load_mission(write(tmp_path, OFFICE_MAP.format(map=depot, start="[2.0, 2.0]",
                                                       goal="[28.0, 13.0]")))
    assert m.bounds == pytest.approx(np.array([[0.0, 0.0], [30.2, 15.35]]))
    assert m.map_geometry.area == pytest.approx(np.sum(m.occupancy.data != 0) * 0.05 ** 2)
    # map origin override moves everything
    text = OFFICE_MAP.format(map=depot, start="[12.0, 12.0]", goal="[38.0, 23.0]")
    text = text.replace("clearance = 0.1", "clearance = 0.1\nmap_origin = [10.0, 10.0]")
    assert load_mission(write(tmp_path, text)).bounds[0] == pytest.approx([10.0, 10.0])
    # a start on a blocked map cell (the depot's outer wall row)
    with pytest.raises(InputError, match="not free"):
        load_mission(write(tmp_path, OFFICE_MAP.format(map=depot, start="[0.02, 0.02]",
                                                       goal="[28.0, 13.0]")))


def test_bad_map_reference(tmp_path):
    text = OFFICE_MAP.format(map="nothere.yaml", start="[1.0, 1.0]", goal="[2.0, 2.0]")
    with pytest.raises(InputError) as exc:
        load_mission(write(tmp_path, text))
    assert exc.value.field == "workspace.map" and "nothere.yaml" in str(exc.value)
    (tmp_path / "broken.yaml").write_text("image: broken.pgm\nresolution: 0.1\n"
                                          "origin: [0, 0, 0]\noccupied_thresh: 0.65\n"
                                          "free_thresh: 0.25\n")
    (tmp_path / "broken.pgm").write_bytes(b"P5\n4 4\n255\n" + bytes(10))
    text = OFFICE_MAP.format(map="broken.yaml", start="[1.0, 1.0]", goal="[2.0, 2.0]")
    with pytest.raises(InputError) as exc:
        load_mission(write(tmp_path, text))
    assert exc.value.field == "workspace.map"
    assert "broken.pgm" in str(exc.value) and "truncated" in str(exc.value)
