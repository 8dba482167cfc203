"""End to end: mission → ``plan_mission`` → plan, checked by the independent checker.

Shipped missions, real maps (Nav2 turtlebot3_world and depot, MovingAI arena with its
.scen pairs), byte-for-byte reproducibility, random workspaces (hypothesis), and the
checker itself: mutated plans must fail it, so a pass means something.
Map and car plans are heavy (tens of seconds to minutes each on a loaded 2-core
machine: domain fitting against thousands of map edges); all but one MovingAI pair
are ``slow``.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import MAPS
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from plan_checks import assert_plan_ok, check_plan, leg_margins
from scipy import ndimage

from navtool.cli.main import cli
from navtool.io.catalog_file import Catalog
from navtool.io.maps import load_map, load_movingai_scen, movingai_cell_center
from navtool.io.mission import Circle, load_mission
from navtool.io.plan_file import write_plan
from navtool.planning import plan_mission

REPO = Path(__file__).resolve().parents[1]
TB3 = MAPS / "turtlebot3_world" / "map.yaml"
DEPOT = MAPS / "nav2_depot" / "depot.yaml"
ARENA = MAPS / "movingai_arena" / "arena.map"
needs_maps = pytest.mark.skipif(not MAPS.is_dir(),
                                reason="../shared/maps not present beside the clone")


@pytest.fixture(scope="module")
def catalog():
    return Catalog.open()


def write_mission(path: Path, *, workspace: str, start, goal, goal_radius: float,
                  sigma: float = 0.5, planner: str = "rrtconnect", iterations: int = 2000,
                  seed: int = 1, name: str = "test") -> Path:
    """A single-integrator mission file; ``workspace`` is the body of [workspace]."""
    def vec(v):
        return "[" + ", ".join(repr(float(x)) for x in v) + "]"

    path.write_text(f'''format = "navtool.mission/1"
name = "{name}"

[workspace]
{workspace}

[vehicle]
model = "single-integrator"
sigma = {sigma!r}
input_bound = 2.0
control_rate = 20.0

[mission]
start = {vec(start)}
goal = {vec(goal)}
goal_radius = {goal_radius!r}

[planner]
name = "{planner}"
iterations = {iterations}
seed = {seed}
''')
    return path


def plan_and_check(path: Path, catalog) -> dict:
    mission = load_mission(path)
    result = plan_mission(mission, catalog)
    rep = assert_plan_ok(result.plan, mission)
    assert rep.min_margin >= -rep.spacing / 2
    assert result.ompl_seconds >= 0 and result.fitting_seconds >= 0
    return result.plan


# ------------------------------------------------------------- shipped missions
def _shipped():
    out = []
    for path in sorted((REPO / "missions").glob("*.toml")):
        doc = tomllib.loads(path.read_text())
        heavy = "map" in doc["workspace"] or doc["vehicle"]["model"] == "dubins"
        out.append(pytest.param(path, id=path.stem,
                                marks=[pytest.mark.slow] if heavy else []))
    return out


@pytest.mark.parametrize("path", _shipped())
def test_shipped_mission_plans_and_passes_the_check(path, catalog):
    mission = load_mission(path)
    # the shipped catalog holds tables for every shipped mission's model
    assert catalog.shapes(mission.vehicle.name, mission.vehicle.spatial_dim)
    plan = plan_and_check(path, catalog)
    assert plan["mission"]["sha256"] == mission.sha256
    assert plan["planner"]["seed"] == mission.planner.seed


# ------------------------------------------------------------------ real maps
def free_cell_near(grid, target, min_clearance: float) -> np.ndarray:
    """Centre of the free cell nearest ``target`` whose distance to every blocked cell
    centre is ≥ ``min_clearance`` (Euclidean distance transform of the free mask)."""
    free = ~grid.blocked_mask(True)
    edt = ndimage.distance_transform_edt(free) * grid.resolution
    rows, cols = np.nonzero(edt >= min_clearance)
    assert len(rows), "no cell that free"
    centres = grid.to_world(np.column_stack([cols + 0.5, rows + 0.5]))
    return centres[int(np.argmin(np.linalg.norm(centres - np.asarray(target), axis=1)))]


# (map, targets, clearance, goal radius, min clearance of the chosen cells); targets
# picked by looking at the maps: across turtlebot3's hexagon between its pillars, and
# across open stretches of the depot.
NAV2_CASES = [
    pytest.param(TB3, ((-2.4, 0.0), (2.2, -0.5)), 0.1, 0.1, 0.3, id="tb3-west-east",
                 marks=pytest.mark.slow),
    pytest.param(TB3, ((-0.9, -2.2), (-0.8, 2.2)), 0.1, 0.1, 0.3, id="tb3-south-north",
                 marks=pytest.mark.heavy),
    pytest.param(DEPOT, ((3.0, 3.0), (10.0, 8.0)), 0.1, 0.15, 0.5, id="depot-sw",
                 marks=pytest.mark.slow),
    pytest.param(DEPOT, ((18.0, 12.0), (25.0, 5.0)), 0.1, 0.15, 0.5, id="depot-east",
                 marks=pytest.mark.heavy),
]


@needs_maps
@pytest.mark.parametrize("yaml, targets, clearance, goal_radius, cell_clearance", NAV2_CASES)
def test_nav2_map_plans(tmp_path, catalog, yaml, targets, clearance, goal_radius,
                        cell_clearance):
    grid = load_map(yaml)
    start, goal = (free_cell_near(grid, t, cell_clearance) for t in targets)
    path = write_mission(tmp_path / "nav2.toml", workspace=f'map = "{yaml}"\n'
                         f"clearance = {clearance!r}", start=start, goal=goal,
                         goal_radius=goal_radius, sigma=0.1)
    plan = plan_and_check(path, catalog)
    assert len(plan["legs"]) >= 1


# five of the 160 .scen pairs, evenly spread over the buckets (path lengths 4 … 62)
ARENA_SCEN = [pytest.param(k, id=f"scen{k}",
                           marks=[] if k in (16, 80) else [pytest.mark.heavy])
              for k in (16, 48, 80, 112, 144)]


@needs_maps
@pytest.mark.parametrize("k", ARENA_SCEN)
def test_movingai_arena_scen_pairs(tmp_path, catalog, k):
    grid = load_map(ARENA)
    scen = load_movingai_scen(ARENA.with_name("arena.map.scen"))[k]
    start = movingai_cell_center(grid, *scen.start)
    goal = movingai_cell_center(grid, *scen.goal)
    # cell centres are 0.5 from any blocked neighbour: clearance 0.1 and sets of radius
    # 0.2 leave room for a domain around them
    path = write_mission(tmp_path / "arena.toml", workspace=f'map = "{ARENA}"\n'
                         "clearance = 0.1", start=start, goal=goal, goal_radius=0.2)
    plan = plan_and_check(path, catalog)
    pts = np.asarray(plan["path"])
    length = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
    assert math.isclose(plan["planner"]["path_length"], length, rel_tol=1e-9)
    assert length >= float(np.linalg.norm(goal - start)) * (1 - 1e-12)


# ------------------------------------------------- maps the project generates
def test_generated_cluttered_map_plans(tmp_path, catalog):
    from navtool.io.map_factory import cluttered_corners, cluttered_map

    yaml = cluttered_map(11, size=5.0, resolution=0.1, folder=tmp_path, density=0.08)
    start, _ = cluttered_corners(5.0)
    path = write_mission(tmp_path / "room.toml", workspace=f'map = "{yaml}"\n'
                         "clearance = 0.1", start=start, goal=(4.25, 4.25),
                         goal_radius=0.2, sigma=0.1)
    plan = plan_and_check(path, catalog)
    assert len(plan["legs"]) >= 2


def test_generated_movingai_pair_plans(tmp_path, catalog):
    from navtool.io.map_factory import movingai_map

    map_path, scen_path = movingai_map(3, folder=tmp_path, width=16, height=12, blocks=3,
                                       pairs=4)
    grid = load_map(map_path)
    scen = max(load_movingai_scen(scen_path), key=lambda s: s.optimal_length)
    start = movingai_cell_center(grid, *scen.start)
    goal = movingai_cell_center(grid, *scen.goal)
    path = write_mission(tmp_path / "ai.toml", workspace=f'map = "{map_path}"\n'
                         "clearance = 0.1", start=start, goal=goal, goal_radius=0.2)
    plan = plan_and_check(path, catalog)
    assert plan["planner"]["path_length"] >= scen.optimal_length / np.sqrt(2) * (1 - 1e-9)


# ------------------------------------------------------------- reproducibility
SMALL_WORKSPACE = ("bounds = [[0.0, 0.0], [10.0, 10.0]]\nclearance = 0.1\n"
                   "obstacles = [ { circle = { center = [4.0, 4.5], radius = 1.2 } },\n"
                   "              { box = { min = [6.0, 6.5], max = [8.5, 7.2] } } ]")


def test_same_mission_twice_gives_identical_bytes(tmp_path):
    path = write_mission(tmp_path / "twice.toml", workspace=SMALL_WORKSPACE,
                         start=(1.0, 1.0), goal=(9.0, 9.0), goal_radius=0.25,
                         planner="rrtstar", iterations=400)
    outs = [tmp_path / "a.json", tmp_path / "b.json", tmp_path / "c.json"]
    for out in outs[:2]:  # twice in this process: OMPL reseeded, caches warm
        r = CliRunner().invoke(cli, ["-q", "plan", str(path), "-o", str(out)])
        assert r.exit_code == 0, r.output
    # and once in a fresh interpreter
    proc = subprocess.run([sys.executable, "-m", "navtool.cli.main", "-q", "plan", str(path),
                           "-o", str(outs[2])], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    data = [o.read_bytes() for o in outs]
    assert data[0] == data[1] == data[2]
    assert b'"navtool.plan/2"' in data[0]


# --------------------------------------------------------- random workspaces
@st.composite
def workspaces(draw):
    """Disks and boxes inside [1.8, 8.2]², start in [0.7, 1.5]², goal in [8.5, 9.3]².

    By construction start and goal are free (≥ 0.3 from every obstacle, ≥ 0.7 from the
    walls, clearance 0.1) and joined by the ring 0 < x, y < 1.8 or > 8.2 that no obstacle
    enters, ≥ 1.6 wide after inflation: every example has a path and room for domains
    along it, so a PlanningError or GeometryError here is a bug, never legitimate.
    """
    r3 = st.floats(0.0, 1.0).map(lambda v: round(v, 3))
    disks = draw(st.lists(st.tuples(r3, r3, r3), min_size=1, max_size=3))
    boxes = draw(st.lists(st.tuples(r3, r3, r3, r3), max_size=2))
    items = []
    for u, v, w in disks:
        items.append(f"{{ circle = {{ center = [{3 + 4 * u!r}, {3 + 4 * v!r}], "
                     f"radius = {round(0.3 + 0.9 * w, 3)!r} }} }}")
    for u, v, w, h in boxes:
        x0, y0 = round(3 + 3 * u, 3), round(3 + 3 * v, 3)
        items.append(f"{{ box = {{ min = [{x0!r}, {y0!r}], max = "
                     f"[{round(x0 + 0.3 + 1.7 * w, 3)!r}, {round(y0 + 0.3 + 1.7 * h, 3)!r}] }} }}")
    start = draw(st.tuples(r3, r3).map(lambda t: (0.7 + 0.8 * t[0], 0.7 + 0.8 * t[1])))
    goal = draw(st.tuples(r3, r3).map(lambda t: (8.5 + 0.8 * t[0], 8.5 + 0.8 * t[1])))
    ws = ("bounds = [[0.0, 0.0], [10.0, 10.0]]\nclearance = 0.1\nobstacles = [\n  "
          + ",\n  ".join(items) + " ]")
    return ws, start, goal


@settings(max_examples=6, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(workspaces())
def test_random_workspaces_plan_and_pass_the_check(ws):
    workspace, start, goal = ws
    with tempfile.TemporaryDirectory() as tmp:
        path = write_mission(Path(tmp) / "random.toml", workspace=workspace, start=start,
                             goal=goal, goal_radius=0.2, iterations=1000)
        mission = load_mission(path)
        result = plan_mission(mission, Catalog.open())
        assert_plan_ok(result.plan, mission)


# ----------------------------------------------------- the checker can fail
@pytest.fixture(scope="module")
def small_plan(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("small")
    path = write_mission(tmp / "small.toml", workspace=SMALL_WORKSPACE, start=(1.0, 1.0),
                         goal=(9.0, 9.0), goal_radius=0.25, planner="rrtstar",
                         iterations=400)
    mission = load_mission(path)
    plan = plan_mission(mission, Catalog.open()).plan
    write_plan(plan, tmp / "small.plan.json")
    return plan, mission


def _problems(plan, mission):
    return "\n".join(check_plan(plan, mission).problems)


def test_checker_passes_the_real_plan(small_plan):
    plan, mission = small_plan
    rep = check_plan(plan, mission)
    assert rep.problems == []
    assert rep.samples > 1000 and 0 < rep.spacing <= mission.clearance / 4


def test_checker_catches_a_domain_too_large(small_plan):
    plan, mission = small_plan
    rep = check_plan(plan, mission)
    margins = leg_margins(plan, mission, rep.spacing)
    i = int(np.argmin(margins))
    # the maximal domain of the tightest leg touches the inflated obstacles (up to s/2)
    assert margins[i] < rep.spacing
    bad = copy.deepcopy(plan)
    dom = bad["legs"][i]["domain"]
    # ×1.05 about the centre moves every boundary point out by ≥ 0.05 · min semi-axis
    assert 0.05 * min(dom["semi_axes"]) > margins[i] + rep.spacing
    dom["semi_axes"] = [1.05 * a for a in dom["semi_axes"]]
    text = _problems(bad, mission)
    assert f"legs[{i}].domain boundary" in text and "from an obstacle or wall" in text
    assert f"legs[{i}].domain: does not match the placed table" in text


def test_checker_catches_an_obstacle_inside_a_domain(small_plan):
    plan, mission = small_plan
    centre = tuple(plan["legs"][0]["domain"]["center"])
    pebble = dataclasses.replace(mission, obstacles=mission.obstacles
                                 + (Circle(centre, 1e-3),))
    text = _problems(plan, pebble)
    assert "legs[0].domain holds a circle centre" in text


@pytest.mark.parametrize("mutation, needle", [
    ("goal_radius", "legs[0].goal set is not inside the domain"),
    ("last_goal", "beyond goal_radius"),
    ("end_waypoint", "is not the goal"),
    ("sha", "legs[0].table.sha256 differs"),
    ("scale", "legs[0].domain: does not match the placed table"),
    ("touching_sets", "start and goal sets meet"),
    ("chain", "legs[1].start is not legs[0].goal"),
])
def test_checker_catches_mutations(small_plan, mutation, needle):
    plan, mission = small_plan
    bad = copy.deepcopy(plan)
    legs = bad["legs"]
    assert len(legs) >= 2
    if mutation == "goal_radius":
        legs[0]["goal"]["radius"] = 10 * max(legs[0]["domain"]["semi_axes"])
    elif mutation == "last_goal":
        legs[-1]["goal"]["radius"] = 1.5 * mission.goal_radius
    elif mutation == "end_waypoint":
        bad["waypoints"][-1] = [9.0, 8.9]
    elif mutation == "sha":
        legs[0]["table"]["sha256"] = "0" * 64
    elif mutation == "scale":
        legs[0]["table"]["transform"]["scale"] *= 1 + 1e-6
    elif mutation == "touching_sets":
        g = legs[0]["goal"]
        d = np.linalg.norm(np.subtract(g["center"], legs[0]["start"]["center"]))
        g["radius"] = float(d - legs[0]["start"]["radius"])
    elif mutation == "chain":
        legs[1]["start"]["radius"] *= 0.5
    text = _problems(bad, mission)
    assert needle in text, text


def test_checker_one_dimensional(catalog, tmp_path):
    path = REPO / "missions" / "particle_1d.toml"
    mission = load_mission(path)
    plan = plan_mission(mission, catalog).plan
    assert check_plan(plan, mission).problems == []
    bad = copy.deepcopy(plan)
    bad["legs"][0]["domain"]["center"] = [bad["legs"][0]["domain"]["center"][0] + 0.5]
    text = _problems(bad, mission)
    assert "legs[0].domain" in text and "leaves [0.0, 4.0]" in text
