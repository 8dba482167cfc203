"""Hostile input and faults (issue 13): every case is one clean line, its exit code, and
no file changed.

Each test runs the command line as a user would (click's runner, or a subprocess where
a signal or another user is needed) and asserts: the exit code (1 for bad input, 2 for
bad arguments), exactly one line on stderr naming the file, the field and what was
expected, no traceback, and — by hashing the working folder before and after — that no
file was written, replaced or left behind. docs/hostile-input.md lists every class with
the test that covers it.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
import shutil
import stat
import subprocess
import time
import tracemalloc
import zipfile
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import MAPS, REPO, annulus_table
from test_cli_plan import mission_text

from navtool.cli.main import cli
from navtool.errors import LimitError
from navtool.io import limits
from navtool.io.maps import load_nav2_map
from navtool.io.mission import load_mission
from navtool.io.plan_file import PLAN_FORMAT
from navtool.io.table_file import canonical_meta, load_table, save_table

TABLES = REPO / "tables"


# ------------------------------------------------------------------------- helpers
def run(*args, env=None):
    return CliRunner(env=env).invoke(cli, [str(a) for a in args])


def folder_digest(folder: Path) -> dict[str, str]:
    """Every entry under ``folder`` (hidden ones too): sha256 of files, kind of others."""
    out = {}
    for p in sorted(folder.rglob("*")):
        key = str(p.relative_to(folder))
        if p.is_symlink():
            out[key] = "link:" + os.readlink(p)
        elif p.is_file():
            out[key] = hashlib.sha256(p.read_bytes()).hexdigest()
        else:
            out[key] = "dir" if p.is_dir() else "special"
    return out


def one_line(result, code: int, *needles: str) -> str:
    """Exit ``code``, one line on stderr holding every needle, no traceback, no stdout."""
    assert result.exit_code == code, (result.exit_code, result.output, result.exception)
    if code == 1:
        assert isinstance(result.exception, SystemExit), result.exception
    text = result.stderr.strip()
    assert "Traceback" not in result.output + text
    # "[ t s] stage" progress lines (stderr is not a terminal here) are not errors
    lines = [ln for ln in text.splitlines() if not re.match(r"^\[ *[0-9.]+ s\] ", ln)]
    if code == 2:  # click's usage error: "Usage: …", "Try …", "", "Error: …"
        lines = [ln for ln in lines if ln.startswith("Error:")]
    assert len(lines) == 1, text
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    assert len(lines[0]) < 600, len(lines[0])
    assert result.stdout == ""
    return lines[0]


def refused(folder: Path, args, code: int, *needles: str) -> str:
    """Run ``navtool ARGS`` in ``folder``: one line, the code, the folder unchanged."""
    before = folder_digest(folder)
    cwd = os.getcwd()
    try:
        os.chdir(folder)
        result = run(*args)
    finally:
        os.chdir(cwd)
    line = one_line(result, code, *needles)
    assert folder_digest(folder) == before, "a file was written, replaced or left behind"
    return line


@pytest.fixture(scope="module")
def planned(tmp_path_factory) -> dict:
    """A 6-leg 2-D plan of the CLI tests' mission (rrtconnect, small budget)."""
    tmp = tmp_path_factory.mktemp("planned")
    (tmp / "m.toml").write_text(mission_text())
    r = run("-q", "plan", tmp / "m.toml", "-o", tmp / "m.plan.json")
    assert r.exit_code == 0, r.output
    plan = json.loads((tmp / "m.plan.json").read_text())
    assert len(plan["legs"]) >= 3
    return plan


@pytest.fixture
def work(tmp_path, planned) -> Path:
    """A folder with the mission, its plan and a copy of the tables that plan uses."""
    (tmp_path / "m.toml").write_text(mission_text())
    (tmp_path / "p.json").write_text(json.dumps(planned, indent=1) + "\n")
    tables = tmp_path / "tables"
    tables.mkdir()
    shutil.copy(TABLES / "catalog.json", tables / "catalog.json")
    for tid in {leg["table"]["id"] for leg in planned["legs"]}:
        shutil.copy(TABLES / f"{tid}.npz", tables / f"{tid}.npz")
    return tmp_path


def write_plan(folder: Path, plan: dict, name: str = "bad.json") -> Path:
    path = folder / name
    path.write_text(json.dumps(plan, indent=1) + "\n")
    return path


def rewrite_member(src: Path, dst: Path, name: str, mutate) -> None:
    """Copy a table archive, passing member ``name``'s bytes through ``mutate``."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            zout.writestr(item, mutate(data) if item.filename == name else data)


def resign(path: Path) -> None:
    """Recompute the content hash stored inside a table file after an edit."""
    with zipfile.ZipFile(path) as z:
        members = {i.filename: z.read(i.filename) for i in z.infolist()}
    meta = json.loads(np.lib.format.read_array(io.BytesIO(members["meta.npy"])).tobytes())
    g = np.lib.format.read_array(io.BytesIO(members["g.npy"]))
    c = np.lib.format.read_array(io.BytesIO(members["control.npy"]))
    h = hashlib.sha256(b"navtool.table/2\n" + canonical_meta(meta) + b"\n")
    h.update(g.astype("<f4").tobytes())
    h.update(c.astype("<f4").tobytes())
    meta["sha256"] = h.hexdigest()
    out = io.BytesIO()
    np.lib.format.write_array(out, np.frombuffer(json.dumps(meta).encode(), np.uint8))
    members["meta.npy"] = out.getvalue()
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in members.items():
            z.writestr(name, data)


def set_meta(path: Path, edit) -> None:
    """Edit a table file's metadata in place (the arrays and stored hash untouched)."""
    tmp = path.with_suffix(".tmpzip")

    def mutate(data: bytes) -> bytes:
        meta = json.loads(np.lib.format.read_array(io.BytesIO(data)).tobytes())
        raw = edit(meta)
        raw = raw if isinstance(raw, bytes) else json.dumps(meta).encode()
        out = io.BytesIO()
        np.lib.format.write_array(out, np.frombuffer(raw, np.uint8))
        return out.getvalue()

    rewrite_member(path, tmp, "meta.npy", mutate)
    tmp.replace(path)


# ------------------------------------------------------ 1. integrity of table files
@pytest.mark.parametrize("keys", [("lower", "spacing"), ("spacing",)],
                         ids=["grid.lower+spacing", "grid.spacing"])
@pytest.mark.parametrize("resigned", [False, True], ids=["stored-hash", "re-signed"])
def test_table_metadata_edit_breaks_the_hash(work, planned, keys, resigned):
    # the case: the grid stretched by 3 % (it still covers the domain, so only
    # the hash can tell), which moved `tables eval` from g = 0.97 to 0.78
    tid = planned["legs"][0]["table"]["id"]
    path = work / "tables" / f"{tid}.npz"

    def edit(meta):
        g = meta["grid"]
        for key in keys:
            g[key] = [v * 1.03 for v in g[key]]

    set_meta(path, edit)
    if resigned:
        resign(path)
        why = ("sha256: expected",)  # the catalog's (and the plan's) hash no longer match
    else:
        why = ("meta.sha256", "does not match its stored hash")
    for args in (["certify", "p.json", "--tables", "tables", "--paths", "8", "--no-grid"],
                 ["export-firmware", "p.json", "--tables", "tables", "-o", "fw"],
                 ["tables", "eval", tid, "--tables", "tables", "--points", "pts.csv"]):
        (work / "pts.csv").write_text("x,y\n0.0,0.0\n")
        refused(work, args, 1, f"{tid}.npz", *why)


def test_table_hash_covers_metadata_and_rebuilds_identically(tmp_path):
    t = annulus_table(16)
    a = save_table(t, tmp_path / "a.npz")
    moved = type(t)(t.leg, type(t.grid)(tuple(v - 0.01 for v in t.grid.lower), t.grid.spacing,
                                        t.grid.count, t.grid.periodic), t.g, t.control, t.meta)
    assert save_table(moved, tmp_path / "b.npz") != a  # same arrays, other grid: other hash
    t.meta["seconds"] = 12.3  # a clock reading is not stored: same bytes, same hash
    assert save_table(t, tmp_path / "c.npz") == a
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "c.npz").read_bytes()
    assert "seconds" not in load_table(tmp_path / "c.npz", a).meta


def test_shipped_tables_have_no_clock_fields_and_their_catalog_hashes():
    cat = json.loads((TABLES / "catalog.json").read_text())
    for entry in cat["tables"]:
        table = load_table(TABLES / entry["file"], entry["sha256"])
        assert not set(table.meta) & {"seconds", "error_estimate_seconds", "date", "host"}


# ------------------------------------------------------------- 1. plan.json trust
def _legs_reversed(p):
    p["legs"] = p["legs"][::-1]


def _legs_renumbered(p):
    p["legs"] = p["legs"][::-1]
    for i, leg in enumerate(p["legs"]):
        leg["index"] = i + 1


def _start_into_goal(p):
    p["start"] = list(p["legs"][0]["goal"]["center"])


def _start_outside(p):
    p["start"] = [p["start"][0] + 50.0, p["start"][1]]


def _shift_g0(p):
    p["legs"][0]["start"]["center"][0] += 0.01


def _gap(p):
    p["legs"][2]["start"]["center"][0] += 0.3


def _pop(*keys):
    def f(p):
        obj = p
        for k in keys[:-1]:
            obj = obj[k]
        obj.pop(keys[-1])
    return f


def _set(value, *keys):
    def f(p):
        obj = p
        for k in keys[:-1]:
            obj = obj[k]
        obj[keys[-1]] = value
    return f


PLAN_CASES = [
    (_pop("start"), "start: missing"),
    (_set("1, 2", "start"), "start: expected a list"),
    (_set([1.0, 2.0, 3.0], "start"), "start: expected 2 numbers, got 3"),
    (_set([1.0], "start"), "start: expected 2 numbers, got 1"),
    (_set(["a", 2.0], "start"), "start: expected a list of finite numbers"),
    (_start_outside, "lies outside leg 1's domain"),
    (_start_into_goal, "already lies in leg 1's goal set"),
    (_legs_reversed, "legs[0].index: expected 1"),
    (_legs_renumbered, "lies outside leg 1's domain"),
    (_shift_g0, "legs[0].start.center: expected the plan's start"),
    (_gap, "legs[2].start: expected leg 2's goal set"),
    (_set("z" * 64, "legs", 1, "table", "sha256"),
     "legs[1].table.sha256: expected a sha256: 64 lowercase hex digits"),
    (_set("A" * 64, "legs", 1, "table", "sha256"), "64 lowercase hex digits"),
    (_set("0" * 63, "mission", "sha256"), "mission.sha256: expected a sha256"),
    (_set("../../etc/passwd", "legs", 0, "table", "id"), "legs[0].table.id: expected a table"),
    (_set([], "legs"), "legs: expected at least one leg"),
    (_set(1e-300, "vehicle", "control_rate"), "vehicle.control_rate: expected a number from"),
    (_set(1e150, "vehicle", "sigma"), "vehicle.sigma: expected a number from"),
    (_set(1e300, "vehicle", "control_rate"), "vehicle.control_rate"),
    (_set(10**400, "legs", 0, "goal", "radius"), "an integer of 401 digits"),
    (_set(1.5, "legs", 0, "domain", "exponent"), "legs[0].domain.exponent: expected a number >= 2"),
    (_set("superellipsoid", "legs", 0, "domain", "shape"), "legs[0].domain.shape"),
    (_set([[0.0, 0.0]], "waypoints"), "waypoints: expected"),
    (_set(3, "legs", 0), "legs[0]: expected an object"),
]


@pytest.mark.parametrize("mutate, needle", PLAN_CASES,
                         ids=[n.split(":")[0][:30] + f"-{i}" for i, (_, n) in
                              enumerate(PLAN_CASES)])
@pytest.mark.parametrize("command", ["certify", "export-firmware"])
def test_plan_file_is_validated(work, planned, mutate, needle, command):
    plan = json.loads(json.dumps(planned))
    mutate(plan)
    if command == "export-firmware":
        args = ["export-firmware", "bad.json", "-o", "fw", "--tables", "tables"]
    else:
        args = ["certify", "bad.json", "--paths", "8", "--no-grid", "--tables", "tables"]
    text = json.dumps(plan, indent=1)
    if "10**400" in needle or "401 digits" in needle:
        text = text.replace(str(10**400), "1" + "0" * 400)
    (work / "bad.json").write_text(text + "\n")
    refused(work, args, 1, "bad.json", needle)


@pytest.mark.parametrize("text, needle", [
    ('{"format": "navtool.plan/1", "start": [NaN, 1.0]}', "NaN is not a JSON number"),
    ('{"format": "navtool.plan/1", "start": [1e999, 1.0]}', "overflows to infinity"),
    ("[" * 100_000 + "]" * 100_000, "nested more than 64 levels"),
    ('{"format": "navtool.plan/1", "x": ' + "[" * 70 + "]" * 70 + "}", "nested more than 64"),
    ('{"format": "navtool.plan/1", "x": ' + "1" * 5000 + "}", "an integer of 5000 digits"),
    ("\xff\xfe", "not UTF-8"),
])
def test_plan_file_parser_limits(work, text, needle):
    (work / "bad.json").write_bytes(text.encode("utf-8", "surrogateescape")
                                    if not text.startswith("\xff") else b"\xff\xfe")
    refused(work, ["certify", "bad.json", "--tables", "tables"], 1, "bad.json", needle)


# ------------------------------------------------------------ 2. numbers and nesting
@pytest.mark.parametrize("changes, needles", [
    ({"vehicle__sigma": "1" + "0" * 400}, ("vehicle.sigma", "an integer of 401 digits")),
    ({"vehicle__sigma": "1" + "0" * 5000}, ("more than 4300 digits",)),
    ({"name": "[" * 100_000 + "]" * 100_000}, ("nested more than 64 levels",)),
    ({"planner__seed": str(2**64)}, ("planner.seed", "from 1 to 4294967295")),
    ({"planner__iterations": str(10**12)}, ("planner.iterations", "from 1 to")),
    ({"vehicle__sigma": "1e300"}, ("vehicle.sigma", "magnitude at most 1e+09")),
    ({"vehicle__sigma": "1e150"}, ("vehicle.sigma", "magnitude at most")),
    ({"vehicle__sigma": "1e-300"}, ("vehicle.sigma", "from 1e-09 to")),
    ({"vehicle__control_rate": "1e-300"}, ("vehicle.control_rate", "from 0.001 to 10000")),
    ({"vehicle__control_rate": "1e300"}, ("vehicle.control_rate",)),
    ({"vehicle__input_bound": "inf"}, ("vehicle.input_bound", "finite")),
    ({"workspace__bounds": "[[0.0, 0.0], [1e300, 1e300]]"},
     ("workspace.bounds[1][0]", "magnitude at most 1e+09")),
    ({"workspace__bounds": "[0.0, 1e300]", "workspace__obstacles": None,
      "mission__start": "1.0"}, ("magnitude at most",)),
    ({"workspace__bounds": "[[0.0, 0.0], [20000.0, 20000.0]]"},
     ("workspace.bounds", "20000 across at clearance 0.1", "ratio of 200,000",
      "--max-extent-ratio")),
    ({"mission__goal_radius": "1e-6"}, ("at goal_radius 1e-06", "--max-extent-ratio")),
    ({"name": '"\\u001b[31mred"', "vehicle__model": '"\\u001b]0;pwned\\u0007"'},
     ("vehicle.model", "\\x1b")),
], ids=["400-digits", "4300-digits", "deep", "seed-2**64", "iterations", "sigma-1e300",
        "sigma-1e150", "sigma-1e-300", "rate-1e-300", "rate-1e300", "bound-inf",
        "bounds-1e300", "bounds-1d-1e300", "extent-ratio", "goal-ratio", "escape-in-error"])
def test_mission_values_are_one_line(tmp_path, changes, needles):
    (tmp_path / "m.toml").write_text(mission_text(**changes))
    line = refused(tmp_path, ["plan", "m.toml", "-o", "p.json"], 1, "m.toml", *needles)
    assert "\x1b" not in line and "\x07" not in line


def test_start_far_from_huge_bounds_is_refused_not_reported_unfree(tmp_path):
    text = mission_text(workspace__bounds="[[0.0, 0.0], [1e300, 1e300]]",
                        mission__start="[1.0, 1.0]")
    (tmp_path / "m.toml").write_text(text)
    line = refused(tmp_path, ["plan", "m.toml"], 1, "workspace.bounds")
    assert "not free" not in line


@pytest.mark.parametrize("args, needle", [
    (["--dt", "1e-300"], "--dt"), (["--dt", "nan"], "--dt"), (["--dt", "inf"], "--dt"),
    (["--paths", "10000000000"], "--paths"), (["--confidence", "nan"], "--confidence"),
    (["--workers", "100000"], "--workers"), (["--seed", str(2**200)], "--seed"),
])
def test_certify_arguments_exit_2(work, args, needle):
    refused(work, ["certify", "p.json", "--tables", "tables", *args], 2, needle)


def test_certify_refuses_a_simulation_that_cannot_finish(work, planned):
    plan = json.loads(json.dumps(planned))
    plan["vehicle"]["sigma"] = 1e-9
    write_plan(work, plan)
    refused(work, ["certify", "bad.json", "--tables", "tables", "--no-grid"], 1, "bad.json",
            "steps on one leg", "more than the limit")
    plan = json.loads(json.dumps(planned))
    plan["vehicle"]["input_bound"] = 1e9
    write_plan(work, plan)
    refused(work, ["certify", "bad.json", "--tables", "tables", "--no-grid"], 1, "bad.json",
            "simulation step would be", "below the minimum")


# ------------------------------------------------------------------ 2. map readers
NAV2_YAML = ("image: room.pgm\nresolution: {res}\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
             "occupied_thresh: 0.65\nfree_thresh: 0.196\n")


def _map_mission(folder: Path, yaml_text: str | None, pgm: bytes | None,
                 map_name: str = "room.yaml") -> None:
    if yaml_text is not None:
        (folder / map_name).write_text(yaml_text)
    if pgm is not None:
        (folder / "room.pgm").write_bytes(pgm)
    (folder / "m.toml").write_text(mission_text(
        workspace__bounds=None, workspace__obstacles=None, workspace__map=f'"{map_name}"',
        mission__start="[1.0, 1.0]", mission__goal="[8.0, 8.0]"))


def _room_p2(size=20, value="254", where=None) -> bytes:
    pix = [["254"] * size for _ in range(size)]
    if where is not None:
        pix[where[0]][where[1]] = value
    return (f"P2\n{size} {size}\n255\n" + "\n".join(" ".join(r) for r in pix) + "\n").encode()


@pytest.mark.parametrize("yaml_text, pgm, needles", [
    (NAV2_YAML.format(res=0.5), _room_p2(where=(3, 4), value="1" + "0" * 20),
     ("room.pgm", "PGM pixel value", "exceeds maxval 255")),
    (NAV2_YAML.format(res=0.5), _room_p2(where=(3, 4), value="1" * 5000),
     ("room.pgm", "exceeds maxval")),
    (NAV2_YAML.format(res=0.5), b"P5\n3000 3000\n255\n",
     ("room.pgm", "9,000,000 cells", "--max-map-cells")),
    (NAV2_YAML.format(res=0.5), b"P5\n" + b"9" * 5000 + b" 3\n255\n",
     ("room.pgm", "is not a positive integer of at most 9 digits")),
    ('a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]\n'
     'b: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a]\nc: &c [*b,*b,*b,*b,*b,*b,*b,*b,*b]\n'
     'd: &d [*c,*c,*c,*c,*c,*c,*c,*c,*c]\ne: &e [*d,*d,*d,*d,*d,*d,*d,*d,*d]\n'
     'f: &f [*e,*e,*e,*e,*e,*e,*e,*e,*e]\ng: &g [*f,*f,*f,*f,*f,*f,*f,*f,*f]\n'
     'image: [*g,*g,*g,*g,*g,*g,*g,*g,*g]\n', None, ("room.yaml", "unknown key 'a'")),
    ("image: &x [" + "*x, " * 3 + "]\n", None, ("room.yaml",)),
    ("[" * 100_000 + "]" * 100_000, None, ("room.yaml", "nested more than 64")),
    ("image: !!python/object/apply:os.system ['echo pwned']\n", None,
     ("room.yaml", "malformed YAML")),
    (NAV2_YAML.format(res="1" + "0" * 5000), None, ("more than 4300 digits",)),
], ids=["pgm-1e20", "pgm-5000-digits", "pgm-cells", "pgm-header-digits", "alias-bomb-key",
        "alias-cycle", "yaml-deep", "yaml-python-tag", "yaml-4300"])
def test_map_files_are_one_line(tmp_path, yaml_text, pgm, needles):
    _map_mission(tmp_path, yaml_text, pgm)
    t0 = time.monotonic()
    refused(tmp_path, ["plan", "m.toml", "-o", "p.json"], 1, "m.toml", "workspace.map",
            *needles)
    assert time.monotonic() - t0 < 30


def test_alias_bomb_in_image_is_not_echoed(tmp_path):
    # nine levels of nine aliases: 9**9 strings if expanded, a 254 MB repr; 400 bytes here
    levels = ["&a [" + ", ".join(['"lol"'] * 9) + "]"] + [
        f"&{n} [" + ", ".join([f"*{p}"] * 9) + "]"
        for p, n in zip("abcdefgh", "bcdefghi", strict=True)]
    yaml_text = NAV2_YAML.format(res=0.5).replace("image: room.pgm",
                                                  "image: [" + ", ".join(levels) + "]")
    _map_mission(tmp_path, yaml_text, None)
    assert len((tmp_path / "room.yaml").read_bytes()) < 1000
    t0 = time.monotonic()
    line = refused(tmp_path, ["plan", "m.toml"], 1, "room.yaml", "image",
                   "expected an image file name, got a list of 9")
    assert len(line) < 400 and time.monotonic() - t0 < 10


@pytest.mark.parametrize("kind", ["folder", "device", "fifo"])
def test_map_and_mission_paths_that_are_not_files(tmp_path, kind):
    target = {"folder": tmp_path / "room.yaml", "device": Path("/dev/zero"),
              "fifo": tmp_path / "room.yaml"}[kind]
    if kind == "folder":
        target.mkdir()
    elif kind == "fifo":
        os.mkfifo(target)
    (tmp_path / "m.toml").write_text(mission_text(
        workspace__bounds=None, workspace__obstacles=None, workspace__map=f'"{target}"'))
    expect = "is a folder" if kind == "folder" else "not a regular file"
    refused(tmp_path, ["plan", "m.toml", "-o", "p.json"], 1, "workspace.map", expect)


def test_mission_from_dev_zero_and_a_fifo(tmp_path):
    refused(tmp_path, ["plan", "/dev/zero", "-o", "p.json"], 1, "/dev/zero",
            "is a device, not a regular file")
    os.mkfifo(tmp_path / "pipe.toml")
    refused(tmp_path, ["plan", "pipe.toml", "-o", "p.json"], 1, "pipe.toml",
            "FIFO", "not a regular file")
    (tmp_path / "big.toml").write_bytes(b"#" * (limits.MAX_FILE_BYTES["mission"] + 1))
    refused(tmp_path, ["plan", "big.toml", "-o", "p.json"], 1, "big.toml", "exceeds the limit")


def test_nav2_resolution_in_exponent_form_is_a_number(tmp_path):
    # PyYAML (YAML 1.1) reads 1e-1 as a string; ROS reads it as 0.1, and so do we
    (tmp_path / "room.pgm").write_bytes(_room_p2())
    for text in ("1e-1", '"0.1"', "1E-1", "+.1e0"):
        (tmp_path / "room.yaml").write_text(NAV2_YAML.format(res=text))
        assert load_nav2_map(tmp_path / "room.yaml").resolution == pytest.approx(0.1)
    (tmp_path / "room.yaml").write_text(NAV2_YAML.format(res='"a lot"'))
    _map_mission(tmp_path, None, None)
    refused(tmp_path, ["plan", "m.toml"], 1, "resolution", "expected a number, got 'a lot'")


@pytest.mark.parametrize("text, field", [
    ("type octile\nheight 99999999999\nwidth 3\nmap\n...\n", "header"),
    ("type octile\nheight 3000\nwidth 3000\nmap\n", "header"),
    ("type octile\nheight 1\nwidth 3\nmap\n.\x1b.\n", "map"),
])
def test_movingai_map_limits(tmp_path, text, field):
    (tmp_path / "a.map").write_text(text)
    (tmp_path / "m.toml").write_text(mission_text(
        workspace__bounds=None, workspace__obstacles=None, workspace__map='"a.map"'))
    line = refused(tmp_path, ["plan", "m.toml"], 1, "a.map", field)
    assert "\x1b" not in line


# ------------------------------------------------------ 2./4. table archives
def _zip(tmp_path: Path, members: dict[str, bytes], name="t.npz") -> Path:
    path = tmp_path / name
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for k, v in members.items():
            z.writestr(k, v)
    return path


def _npy(arr: np.ndarray) -> bytes:
    out = io.BytesIO()
    np.lib.format.write_array(out, arr, allow_pickle=arr.dtype.hasobject)
    return out.getvalue()


def _good_members(tmp_path: Path) -> dict[str, bytes]:
    save_table(annulus_table(8), tmp_path / "good.npz")
    with zipfile.ZipFile(tmp_path / "good.npz") as z:
        return {i.filename: z.read(i.filename) for i in z.infolist()}


def test_zip_bomb_is_refused_before_decompressing(tmp_path):
    members = _good_members(tmp_path)
    # 128 MiB of zeros behind a 9×9 grid: a 130 kB archive
    bomb = bytearray(_npy(np.zeros((9, 9), "<f4"))[:128]) + bytes(128 * 2**20)
    members["g.npy"] = bytes(bomb)
    path = _zip(tmp_path, members)
    assert path.stat().st_size < 2**20
    tracemalloc.start()
    t0 = time.monotonic()
    (tmp_path / "pts.csv").write_text("x,y\n0,0\n")
    refused(tmp_path, ["tables", "eval", "t.npz", "--points", "pts.csv"], 1, "t.npz", "g:",
            "refused before decompressing")
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert time.monotonic() - t0 < 5
    assert peak < 64 * 2**20, peak


@pytest.mark.parametrize("case, needle", [
    ("huge-shape", "nodes exceed the limit"),
    ("header-shape", "g: expected shape (9, 9)"),
    ("object", "pickled (object) data"),
    ("pickle-file", "contains pickled data"),
    ("text", "is text, not a table archive"),
    ("npy", "single .npy array"),
    ("extra-member", "expected exactly the members"),
    ("meta-400-digits", "an integer of 401 digits"),
    ("meta-4300-digits", "an integer of 5000 digits"),
    ("meta-deep", "nested more than 64 levels"),
    ("meta-nan", "NaN is not a JSON number"),
    ("meta-id", "meta.id: expected letters"),
    ("grid-off-domain", "does not cover the domain"),
    ("old-format", "navtool.table/1"),
])
def test_table_archive_limits(tmp_path, case, needle):
    members = _good_members(tmp_path)
    meta_raw = np.lib.format.read_array(io.BytesIO(members["meta.npy"])).tobytes()
    meta = json.loads(meta_raw)

    def with_meta(text: str) -> None:
        members["meta.npy"] = _npy(np.frombuffer(text.encode(), np.uint8))

    if case == "huge-shape":
        meta["grid"]["count"] = [10**6, 10**6]
        with_meta(json.dumps(meta))
    elif case == "header-shape":
        members["g.npy"] = _npy(np.zeros((3, 27), "<f4"))
    elif case == "object":
        members["g.npy"] = _npy(np.array([{"a": 1}], dtype=object))
    elif case == "extra-member":
        members["extra.npy"] = _npy(np.zeros(3))
    elif case == "meta-400-digits":
        with_meta(meta_raw.decode().replace('"residual": 0.0', '"residual": 1' + "0" * 400))
    elif case == "meta-4300-digits":
        with_meta(meta_raw.decode().replace('"residual": 0.0', '"residual": ' + "1" * 5000))
    elif case == "meta-deep":
        with_meta(meta_raw.decode()[:-1] + ', "x": ' + "[" * 100_000 + "]" * 100_000 + "}")
    elif case == "meta-nan":
        with_meta(meta_raw.decode().replace('"residual": 0.0', '"residual": NaN'))
    elif case == "meta-id":
        meta["id"] = "\x1b[2J[/]"
        with_meta(json.dumps(meta))
    elif case == "grid-off-domain":
        meta["grid"]["lower"] = [0.0, 0.0]
        with_meta(json.dumps(meta))
    elif case == "old-format":
        meta["format"] = "navtool.table/1"
        with_meta(json.dumps(meta))
    path = _zip(tmp_path, members)
    if case == "pickle-file":
        import pickle

        path.write_bytes(pickle.dumps({"g": [1, 2, 3]}))
    elif case == "text":
        path.write_text("this is not a table\n")
    elif case == "npy":
        path.write_bytes(_npy(np.zeros(3)))
    line = refused(tmp_path, ["tables", "show", "t.npz"], 1, "t.npz", needle)
    assert "\x1b" not in line


def test_table_file_that_is_a_folder(tmp_path):
    (tmp_path / "t.npz").mkdir()
    refused(tmp_path, ["tables", "show", "t.npz"], 1, "t.npz", "is a folder")


# ----------------------------------------------------- 3. markup and terminal text
def test_mission_name_with_markup_and_escapes_prints_safely(tmp_path):
    name = '"[/] [bold red]boom[/] \\u001b[2J\\u0000 \\u202e"'
    (tmp_path / "m.toml").write_text(mission_text(name=name))
    r = run("plan", tmp_path / "m.toml", "-o", tmp_path / "p.json")
    assert r.exit_code == 0, (r.output, r.exception)
    assert "[/] [bold red]boom[/]" in r.stdout  # printed as text, not read as markup
    for ch in ("\x1b", "\x00", "\u202e"):
        assert ch not in r.stdout + r.stderr
    assert "\\x1b" in r.stdout


def test_table_metadata_with_markup_and_escapes_prints_safely(tmp_path):
    t = annulus_table(8)
    t.meta["solver"] = "[/] \x1b]0;title\x07 \x00 [link=file:///etc]x[/link]"
    t.meta["note"] = "y" * 10_000
    save_table(t, tmp_path / "t.npz")
    r = run("tables", "show", tmp_path / "t.npz")
    assert r.exit_code == 0, (r.output, r.exception)
    assert "\x1b" not in r.stdout and "\x07" not in r.stdout and "\x00" not in r.stdout
    assert "[/]" in r.stdout
    assert "y" * 10_000 not in r.stdout.replace("\n", "").replace("│", "").replace(" ", "")


def test_picture_title_with_dollars(tmp_path, planned):
    from navtool.io.pictures import draw_plan

    plan = json.loads(json.dumps(planned))
    plan["mission"]["name"] = "$\\frac{ $ broken \x1b[31m"  # malformed mathtext
    draw_plan(plan, tmp_path / "p.png")
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"


# ------------------------------------------------------------------- 4. budgets
def _circles(n: int, seed: int = 3) -> str:
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0.5, 9.5, (3 * n, 2))
    keep = (np.linalg.norm(pts - [2, 2], axis=1) > 0.6) & \
        (np.linalg.norm(pts - [8, 8], axis=1) > 0.6)
    pts = pts[keep][:n]
    assert len(pts) == n
    return "[" + ",".join(f"{{ circle = {{ center = [{x:.4f}, {y:.4f}], radius = 0.01 }} }}"
                          for x, y in pts) + "]"


def test_100000_circles_refused_with_the_limit_and_the_flag(tmp_path):
    (tmp_path / "m.toml").write_text(mission_text(workspace__obstacles=_circles(100_000),
                                                  workspace__clearance="0.005"))
    t0 = time.monotonic()
    refused(tmp_path, ["plan", "m.toml"], 1, "m.toml", "workspace.obstacles",
            "100,000 obstacles exceed the limit of 20,000", "--max-obstacles N")
    assert time.monotonic() - t0 < 30


@pytest.mark.slow
def test_10000_circles_pass_the_default_budgets(tmp_path):
    (tmp_path / "m.toml").write_text(mission_text(workspace__obstacles=_circles(10_000),
                                                  workspace__clearance="0.005"))
    m = load_mission(tmp_path / "m.toml")  # every budget checked, the free space built
    assert len(m.obstacles) == 10_000
    est = limits.memory_estimate(round_obstacles=10_000)
    assert est <= limits.MAX_MEMORY_BYTES


def test_budget_flags_change_the_verdict(tmp_path):
    (tmp_path / "m.toml").write_text(mission_text(workspace__obstacles=_circles(3)))
    refused(tmp_path, ["plan", "m.toml", "--max-obstacles", "2"], 1,
            "3 obstacles exceed the limit of 2", "--max-obstacles")
    refused(tmp_path, ["plan", "m.toml", "--max-extent-ratio", "50"], 1,
            "more than the limit of 50", "--max-extent-ratio")
    refused(tmp_path, ["plan", "m.toml", "--max-memory", "1000"], 1,
            "planning would need about", "--max-memory")
    refused(tmp_path, ["plan", "m.toml", "--max-obstacles", "-1"], 2, "--max-obstacles")
    with pytest.raises(LimitError):
        load_mission(tmp_path / "m.toml", limits.Limits(max_obstacles=2))
    assert load_mission(tmp_path / "m.toml", limits.Limits(max_obstacles=3)).obstacles


def test_checkerboard_map_refused_by_the_memory_estimate(tmp_path):
    n = 2000
    board = ((np.add.outer(np.arange(n), np.arange(n)) % 2) * 254).astype(np.uint8)
    (tmp_path / "room.pgm").write_bytes(f"P5\n{n} {n}\n255\n".encode() + board.tobytes())
    _map_mission(tmp_path, NAV2_YAML.format(res=0.05), None)
    t0 = time.monotonic()
    refused(tmp_path, ["plan", "m.toml"], 1, "m.toml", "planning would need about",
            "GiB", "--max-memory")
    assert time.monotonic() - t0 < 30
    refused(tmp_path, ["plan", "m.toml", "--max-map-cells", "1000000"], 1,
            "4,000,000 cells", "--max-map-cells")


# --------------------------------------------------------------- 5. output paths
def test_output_equal_to_an_input_is_refused(work):
    refused(work, ["plan", "m.toml", "-o", "m.toml"], 1, "-o m.toml", "is the input file")
    refused(work, ["plan", "m.toml", "-o", "p.png", "--plot", "p.png"], 1, "--plot p.png",
            "is also the output p.png")
    refused(work, ["certify", "p.json", "-o", "p.json", "--tables", "tables"], 1,
            "-o p.json", "is the input file")
    os.symlink("m.toml", work / "alias.toml")
    refused(work, ["plan", "m.toml", "-o", "alias.toml"], 1, "is the input file")
    (work / "pts.csv").write_text("x,y\n0,0\n")
    refused(work, ["tables", "eval", "si2-b1-p2", "--points", "pts.csv", "-o", "pts.csv"],
            1, "is the input file")


def test_plot_type_checked_before_anything_is_written(work):
    # a bad argument (exit 2), refused while the command line is read
    refused(work, ["plan", "m.toml", "-o", "new.json", "--plot", "x.xyz"], 2,
            "--plot", "unknown picture format '.xyz'")
    refused(work, ["certify", "p.json", "--tables", "tables", "--plot", "x.xyz"], 2,
            "unknown picture format")
    refused(work, ["tables", "show", "si2-b1-p2", "--plot", "x"], 2, "'(none)'")
    # the same rule where no option parser stands in front (the output module itself)
    from navtool.errors import InputError
    from navtool.io.outputs import check_output

    with pytest.raises(InputError, match="unknown picture type '.xyz'"):
        check_output(work / "x.xyz", option="--plot", image=True)


def test_fifo_and_folder_outputs_are_refused(work):
    os.mkfifo(work / "out.json")
    refused(work, ["plan", "m.toml", "-o", "out.json"], 1, "-o out.json",
            "exists and is a FIFO")
    (work / "dir.json").mkdir()
    refused(work, ["certify", "p.json", "--tables", "tables", "-o", "dir.json"], 2,
            "is a directory")  # click refuses a folder for a file option: a bad argument
    os.symlink("out.json", work / "link.json")  # a link to the FIFO: refused too
    refused(work, ["plan", "m.toml", "-o", "link.json"], 1, "FIFO")
    (work / "fw").mkdir()
    os.mkfifo(work / "fw" / "navtool_controller.c")
    refused(work, ["export-firmware", "p.json", "--tables", "tables", "-o", "fw"], 1,
            "navtool_controller.c in the folder is a FIFO")


def test_symlink_output_is_followed_and_kept(work):
    (work / "real.json").write_text("old\n")
    os.symlink("real.json", work / "link.json")
    r = run("-q", "plan", work / "m.toml", "-o", work / "link.json")
    assert r.exit_code == 0, r.output
    assert (work / "link.json").is_symlink()
    assert json.loads((work / "real.json").read_text())["format"] == PLAN_FORMAT


def test_new_firmware_folder_has_normal_permissions(work):
    old = os.umask(0o022)
    try:
        r = run("-q", "export-firmware", work / "p.json", "--tables", work / "tables",
                "-o", work / "fw", "--no-measure")
    finally:
        os.umask(old)
    assert r.exit_code == 0, r.output
    assert r.stdout == "" and r.stderr == ""  # -q quiets export-firmware
    assert stat.S_IMODE((work / "fw").stat().st_mode) == 0o755
    for f in (work / "fw").iterdir():
        assert stat.S_IMODE(f.stat().st_mode) == 0o644
    assert not list(work.glob(".fw.*"))


def test_export_firmware_takes_tables(work, monkeypatch):
    monkeypatch.setenv("NAVTOOL_TABLES", str(work / "nowhere"))
    r = run("-q", "export-firmware", work / "p.json", "--tables", work / "tables", "-o",
            work / "fw", "--no-measure")
    assert r.exit_code == 0, r.output
    refused(work, ["export-firmware", "p.json", "-o", "fw2"], 1, "catalog not found")


@pytest.fixture
def read_only_folder(work):
    """``work/ro``, a folder no one can write into: mode 0555, and for root (who ignores
    modes) the immutable attribute, which the kernel enforces even for root."""
    ro = work / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    immutable = False
    if os.geteuid() == 0:
        res = subprocess.run(["chattr", "+i", str(ro)], capture_output=True)
        if res.returncode != 0:
            pytest.skip("running as root without chattr +i: no folder is read-only")
        immutable = True
    yield ro
    if immutable:
        subprocess.run(["chattr", "-i", str(ro)], check=True)
    ro.chmod(0o755)


@pytest.mark.parametrize("args, needle", [
    (["plan", "m.toml", "-o", "ro/p.json"], "-o ro/p.json"),
    (["plan", "m.toml", "-o", "p2.json", "--plot", "ro/p.png"], "--plot ro/p.png"),
    (["certify", "p.json", "--tables", "tables", "-o", "ro/c.json"], "-o ro/c.json"),
    (["certify", "p.json", "--tables", "tables", "--plot", "ro/c.png"], "--plot ro/c.png"),
    (["tables", "eval", "si2-b1-p2", "--points", "pts.csv", "-o", "ro/e.csv"], "-o ro/e.csv"),
    (["export-firmware", "p.json", "--tables", "tables", "-o", "ro/fw"], "-o ro/fw"),
    (["tables", "show", "si2-b1-p2", "--plot", "ro/t.png"], "--plot ro/t.png"),
], ids=["plan-o", "plan-plot", "certify-o", "certify-plot", "eval-o", "firmware", "show-plot"])
def test_read_only_output_folder(work, read_only_folder, args, needle):
    (work / "pts.csv").write_text("x,y\n0,0\n")
    refused(work, args, 1, needle, "cannot write into folder ro (permission denied)")


# ------------------------------------------------------- 6. warnings on good runs
@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_successful_runs_raise_no_runtime_warning(work):
    # RuntimeWarnings are errors here: a successful run must not produce any
    r = run("-q", "certify", work / "p.json", "--tables", work / "tables", "--paths", "32",
            "-o", work / "c.json", "--plot", work / "c.png")
    assert r.exit_code == 0, (r.output, r.exception)
    r = run("-q", "export-firmware", work / "p.json", "--tables", work / "tables", "-o",
            work / "fw", "--no-measure")
    assert r.exit_code == 0, (r.output, r.exception)
    (work / "pts.csv").write_text("x,y\n0,0\n0.55,0\n3,3\n1,0\n")
    r = run("tables", "eval", "si2-b1-p2", "--points", work / "pts.csv")
    assert r.exit_code == 0, (r.output, r.exception)
    r = run("-q", "tables", "show", "car-b1-p4-k5", "--plot", work / "t.png")
    assert r.exit_code == 0, (r.output, r.exception)


def test_maps_shipped_with_the_project_still_read():
    if not MAPS.is_dir():
        pytest.skip("shared maps not present")
    grid = load_nav2_map(MAPS / "turtlebot3_world" / "map.yaml")
    assert grid.rows == 384


@pytest.mark.parametrize("table_id", ["si1-c0p5-e0p05", "si2-b1-p2"])
def test_tables_build_reproduces_the_shipped_bytes(tmp_path, table_id):
    from navtool.core.catalog import build_table, default_catalog

    spec = next(s for s in default_catalog() if s.id == table_id)
    digest = save_table(build_table(spec), tmp_path / f"{table_id}.npz")
    entry = next(e for e in json.loads((TABLES / "catalog.json").read_text())["tables"]
                 if e["id"] == table_id)
    assert digest == entry["sha256"]
    assert (tmp_path / f"{table_id}.npz").read_bytes() == (TABLES / entry["file"]).read_bytes()


def test_picture_suffixes_are_what_matplotlib_writes(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    from navtool.io.outputs import IMAGE_SUFFIXES
    from navtool.io.pictures import draw_table

    supported = Figure().canvas.get_supported_filetypes()
    assert {s[1:] for s in IMAGE_SUFFIXES} <= set(supported)
    draw_table(annulus_table(8), tmp_path / "t.PNG")  # the type is the suffix, any case
    assert (tmp_path / "t.PNG").read_bytes()[:4] == b"\x89PNG"
