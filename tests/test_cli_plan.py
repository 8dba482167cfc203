"""``navtool plan`` from the outside: every error path, exit codes, --json, --plot, the table.

Every failure must be one line naming the file, the key path and what was expected,
exit with code 1, print no traceback and leave no output file behind; bad arguments
exit with code 2 (click's usage errors).
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from navtool.cli.main import cli
from navtool.io.mission import load_mission

REPO = Path(__file__).resolve().parents[1]
TABLES = REPO / "tables"

# A small 2-D mission every error case starts from (one disk, rrtconnect, small budget).
BASE = {
    "format": '"navtool.mission/1"',
    "name": '"cli test"',
    "workspace": {
        "bounds": "[[0.0, 0.0], [10.0, 10.0]]",
        "clearance": "0.1",
        "obstacles": "[ { circle = { center = [5.0, 5.0], radius = 1.0 } } ]",
    },
    "vehicle": {
        "model": '"single-integrator"',
        "sigma": "0.5",
        "input_bound": "2.0",
        "control_rate": "50.0",
    },
    "mission": {"start": "[2.0, 2.0]", "goal": "[8.0, 8.0]", "goal_radius": "0.25"},
    "planner": {"name": '"rrtconnect"', "iterations": "500", "seed": "1"},
}


def mission_text(**changes) -> str:
    """TOML of BASE with changes: ``section__key=value`` (value None drops the key)."""
    doc = {k: (dict(v) if isinstance(v, dict) else v) for k, v in BASE.items()}
    for key, value in changes.items():
        section, _, name = key.partition("__")
        target = doc if not name else doc.setdefault(section, {})
        name = name or section
        if value is None:
            target.pop(name, None)
        else:
            target[name] = value
    lines = [f"{k} = {v}" for k, v in doc.items() if not isinstance(v, dict)]
    for section, body in doc.items():
        if isinstance(body, dict):
            lines.append(f"\n[{section}]")
            lines.extend(f"{k} = {v}" for k, v in body.items())
    return "\n".join(lines) + "\n"


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def assert_clean_failure(result, out: Path, *needles: str) -> str:
    """Exit 1, one line on stderr naming what is wrong, no traceback, no output file."""
    assert result.exit_code == 1, (result.exit_code, result.output, result.exception)
    # "[ t s] stage" progress lines (stderr is not a terminal here) are not errors
    text = "\n".join(ln for ln in result.stderr.strip().splitlines()
                     if not re.match(r"^\[ *[0-9.]+ s\] ", ln))
    assert "Traceback" not in result.output and "Traceback" not in text
    assert text.startswith("Error: "), text
    assert len(text.splitlines()) == 1, text
    for needle in needles:
        assert needle in text, (needle, text)
    assert not out.exists(), f"{out} was written despite the failure"
    assert result.stdout == ""
    return text


def plan_case(tmp_path, text: str, *needles: str, name: str = "m.toml",
              names_file: bool = True) -> str:
    path = tmp_path / name
    path.write_text(text)
    out = tmp_path / "plan.json"
    result = run("plan", path, "-o", out)
    return assert_clean_failure(result, out, *((name,) if names_file else ()), *needles)


# ----------------------------------------------------------------- input errors
def test_malformed_toml_names_the_line(tmp_path):
    text = mission_text().replace('sigma = 0.5', 'sigma = 0.5 0.7')
    line = text.splitlines().index("sigma = 0.5 0.7") + 1
    plan_case(tmp_path, text, "malformed TOML", f"line {line}")


@pytest.mark.parametrize(
    "changes, needles",
    [
        ({"vehicle__colour": '"red"'}, ("vehicle.colour", "unknown key")),
        ({"planner__budget": "3"}, ("planner.budget", "unknown key")),
        ({"extra": "1"}, ("extra", "unknown key")),
        ({"vehicle__sigma": None}, ("vehicle.sigma", "missing required key")),
        ({"mission__goal": None}, ("mission.goal", "missing required key")),
        ({"format": None}, ("format", "missing key")),
        ({"vehicle__sigma": '"0.5"'}, ("vehicle.sigma", "expected a number", "string")),
        ({"mission__goal_radius": "true"},
         ("mission.goal_radius", "expected a number", "boolean")),
        ({"planner__iterations": "2.5"}, ("planner.iterations", "expected an integer")),
        ({"mission__start": "[2.0, 2.0, 1.0]"}, ("mission.start", "expected 2 numbers")),
        ({"mission__goal": "[8.0]"}, ("mission.goal", "expected 2 numbers")),
        ({"workspace__obstacles": "[ { circle = { center = [5.0, 5.0], radius = -1.0 } } ]"},
         ("workspace.obstacles[0].circle.radius", "expected a number > 0")),
        ({"vehicle__sigma": "-0.5"}, ("vehicle.sigma", "expected a number > 0")),
        ({"mission__goal_radius": "0.0"}, ("mission.goal_radius", "expected a number > 0")),
        ({"workspace__clearance": "-0.1"}, ("workspace.clearance", "expected a number >= 0")),
        ({"vehicle__sigma": "nan"}, ("vehicle.sigma", "finite")),
        ({"mission__start": "[-1.0, 2.0]"}, ("mission.start", "outside the workspace bounds")),
        ({"mission__goal": "[8.0, 10.5]"}, ("mission.goal", "outside the workspace bounds")),
        # 1.05 from the disk's centre: outside the disk, inside its 0.1 inflation
        ({"mission__goal": "[6.05, 5.0]"}, ("mission.goal", "is not free", "clearance 0.1")),
        ({"mission__start": "[0.05, 2.0]"}, ("mission.start", "is not free")),
        ({"mission__start": "[8.1, 8.0]"}, ("mission.start", "already lies in the goal set")),
        ({"vehicle__model": '"hovercraft"'}, ("vehicle.model", "unknown model")),
        ({"planner__name": '"astar"'}, ("planner.name", "unknown planner")),
    ],
    ids=lambda v: "-".join(v) if isinstance(v, tuple) else None,
)
def test_bad_mission_values(tmp_path, changes, needles):
    plan_case(tmp_path, mission_text(**changes), *needles)


def test_unreachable_goal(tmp_path):
    # a wall from the bottom to the top edge splits the room in two
    wall = "[ { box = { min = [4.0, 0.0], max = [4.5, 10.0] } } ]"
    text = mission_text(workspace__obstacles=wall)
    plan_case(tmp_path, text, "mission.goal", "unreachable", "another connected component")


def test_missing_map_file(tmp_path):
    text = mission_text(workspace__bounds=None, workspace__obstacles=None,
                        workspace__map='"no_such_map.yaml"')
    plan_case(tmp_path, text, "workspace.map", "no_such_map.yaml", "does not exist")


def test_truncated_pgm_map(tmp_path):
    # a valid 20×20 P5 header with only 150 of its 400 pixel bytes
    (tmp_path / "room.pgm").write_bytes(b"P5\n20 20\n255\n" + bytes([254]) * 150)
    (tmp_path / "room.yaml").write_text(
        "image: room.pgm\nresolution: 0.5\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    text = mission_text(workspace__bounds=None, workspace__obstacles=None,
                        workspace__map='"room.yaml"')
    plan_case(tmp_path, text, "workspace.map", "bad map", "room.pgm", "truncated PGM",
              "150 bytes", "400")


def test_malformed_map_yaml(tmp_path):
    (tmp_path / "room.yaml").write_text("image: room.pgm\nresolution: -1\n")
    text = mission_text(workspace__bounds=None, workspace__obstacles=None,
                        workspace__map='"room.yaml"')
    plan_case(tmp_path, text, "workspace.map", "bad map", "room.yaml")


# ----------------------------------------------------------- planning failures
MAZE = ("[ { box = { min = [3.0, 0.0], max = [3.5, 8.0] } },"
        "  { box = { min = [6.5, 2.0], max = [7.0, 10.0] } } ]")
NARROW = mission_text(
    workspace__clearance="0.15",
    workspace__obstacles="[ { box = { min = [4.0, 0.0], max = [6.0, 4.8] } },"
                         "  { box = { min = [4.0, 5.2], max = [6.0, 10.0] } } ]",
    mission__start="[4.5, 5.0]", mission__goal="[9.0, 5.0]", mission__goal_radius="0.15")
NO_PATH = mission_text(workspace__obstacles=MAZE, mission__start="[1.0, 1.0]",
                       mission__goal="[9.0, 9.0]", planner__iterations="1")


@pytest.fixture(scope="module")
def planning_failures(tmp_path_factory):
    """Run each planning failure once: {case: (result, output path)}."""
    tmp = tmp_path_factory.mktemp("fail")
    out = {}
    for case, text in (("no-path", NO_PATH), ("narrow", NARROW)):
        path = tmp / f"{case}_mission.toml"
        path.write_text(text)
        plan = tmp / f"{case}.plan.json"
        out[case] = (run("plan", path, "-o", plan), plan)
    return out


def test_no_path_within_the_budget(planning_failures):
    # An S-shaped maze: any path from (1, 1) to (9, 9) needs at least three segments
    # (over the first wall's top, under the second wall's bottom: a two-segment
    # polyline would have to rise above y = 8.1 and fall below y = 1.9 on one straight
    # piece). One RRT-Connect iteration joins the two trees through one new vertex —
    # two segments — so no seed can solve it: the failure is deterministic.
    result, out = planning_failures["no-path"]
    assert_clean_failure(result, out, "no path from (1, 1) to (9, 9)", "within 1 iterations",
                         "rrtconnect", "try more iterations")


def test_maze_is_solvable_with_a_real_budget(tmp_path):
    """The control for the case above: OMPL solves the maze, with ≥ 3 segments."""
    from navtool.io.ompl_planner import plan_path

    path = tmp_path / "maze.toml"
    path.write_text(NO_PATH)
    mission = load_mission(path)
    p = plan_path(mission.free_space(), mission.start, mission.goal, planner="rrtconnect",
                  iterations=2000, seed=1, goal_tolerance=0.0)
    assert len(p.waypoints) >= 4


def test_passage_too_narrow_for_any_domain(planning_failures):
    # A slot of width 0.4 through a wall; clearance 0.15 leaves 0.1 of free width in it,
    # less than the diameter 0.3 of the start set: no domain can hold G₀ there. (Slots
    # the planner can pass at all are crossed by ever smaller legs, so a start set in
    # the slot is the way to make "nothing fits" happen.)
    result, out = planning_failures["narrow"]
    assert_clean_failure(result, out, "no domain fits the passage near (4.5, 5)",
                         "free width", "start set of radius 0.15")


@pytest.mark.parametrize("case", ["no-path", "narrow"])
def test_planning_failures_name_the_mission_file(planning_failures, case):
    """Like every other failure, a planning failure says which mission it is about."""
    result, out = planning_failures[case]
    assert_clean_failure(result, out, f"{case}_mission.toml")


def test_catalog_without_tables_for_the_model(tmp_path):
    """A catalog holding only 1-D tables cannot plan a 2-D mission: a clean error."""
    tables = tmp_path / "tables"
    tables.mkdir()
    cat = json.loads((TABLES / "catalog.json").read_text())
    cat["tables"] = [t for t in cat["tables"] if t["leg"]["dim"] == 1]
    for t in cat["tables"]:
        shutil.copy(TABLES / t["file"], tables / t["file"])
    (tables / "catalog.json").write_text(json.dumps(cat))
    path = tmp_path / "m.toml"
    path.write_text(mission_text())
    out = tmp_path / "plan.json"
    r = run("plan", path, "-o", out, "--tables", tables)
    assert_clean_failure(r, out, "single-integrator")


def test_missing_catalog(tmp_path):
    path = tmp_path / "m.toml"
    path.write_text(mission_text())
    out = tmp_path / "plan.json"
    r = run("plan", path, "-o", out, "--tables", tmp_path / "nowhere")
    assert_clean_failure(r, out, "catalog.json", "catalog not found")


def test_missing_mission_file(tmp_path):
    out = tmp_path / "plan.json"
    r = run("plan", tmp_path / "absent.toml", "-o", out)
    assert_clean_failure(r, out, "absent.toml", "mission file not found")


# ----------------------------------------------------------------- bad arguments
@pytest.mark.parametrize("args", [("plan",), ("plan", "m.toml", "--frobnicate"),
                                  ("plan", "m.toml", "-o"), ("plan", "a.toml", "b.toml")])
def test_bad_arguments_exit_2(tmp_path, args):
    (tmp_path / "m.toml").write_text(mission_text())
    with CliRunner().isolated_filesystem(temp_dir=tmp_path):
        shutil.copy(tmp_path / "m.toml", "m.toml")
        r = CliRunner().invoke(cli, list(args))
        assert r.exit_code == 2, r.output
        assert "Traceback" not in r.output and r.stderr.startswith(("Usage:", "Error:"))
        assert not list(Path(".").glob("*.json"))


# ------------------------------------------------------------------ good runs
@pytest.fixture(scope="module")
def good_run(tmp_path_factory):
    """One successful plan with --json and --plot (shared by the checks below)."""
    tmp = tmp_path_factory.mktemp("good")
    path = tmp / "good.toml"
    path.write_text(mission_text())
    out, png = tmp / "good.plan.json", tmp / "good.png"
    json_run = run("plan", path, "-o", out, "--json", "--plot", png)
    table_run = run("plan", path, "-o", tmp / "again.plan.json")
    return json_run, table_run, out, png, tmp


def test_json_output_is_the_plan_and_only_json(good_run):
    r, _, out, _, _ = good_run
    assert r.exit_code == 0, r.output
    data = json.loads(r.stdout)  # the whole of stdout is one JSON document
    assert data["format"] == "navtool.plan/2"
    assert data == json.loads(out.read_text())
    assert len(data["legs"]) >= 1


def test_plot_writes_a_png(good_run):
    _, _, _, png, _ = good_run
    head = png.read_bytes()[:8]
    assert head == b"\x89PNG\r\n\x1a\n"
    assert png.stat().st_size > 1000


def test_rich_table_lists_every_leg(good_run):
    _, r, _, _, tmp = good_run
    assert r.exit_code == 0, r.output
    plan = json.loads((tmp / "again.plan.json").read_text())
    n = len(plan["legs"])
    assert f"{n} legs" in r.stdout
    # wide (boxed) or narrow layout: a row per leg, its table id whole on it
    rows = {}
    for line in r.stdout.splitlines():
        cells = line.replace("│", " ").split()
        if cells and cells[0].isdigit():
            rows[int(cells[0])] = cells
    for leg in plan["legs"]:
        assert leg["table"]["id"] in rows[leg["index"]]
    assert "wrote" in r.stdout and "again.plan.json" in r.stdout


def test_default_output_name(tmp_path):
    (tmp_path / "m.toml").write_text(mission_text(mission__goal="[4.0, 2.0]"))
    with CliRunner().isolated_filesystem(temp_dir=tmp_path):
        shutil.copy(tmp_path / "m.toml", "m.toml")
        r = CliRunner().invoke(cli, ["-q", "plan", "m.toml"])
        assert r.exit_code == 0, r.output
        assert r.stdout == ""
        assert json.loads(Path("m.plan.json").read_text())["format"] == "navtool.plan/2"
