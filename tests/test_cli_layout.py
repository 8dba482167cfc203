"""Rich tables at 80 columns: nothing wider than the terminal, ids never cut; the wide
layout on wide terminals. Width comes from COLUMNS, as a terminal sets it."""

from __future__ import annotations

import pytest
from click.testing import CliRunner
from conftest import REPO

from navtool.cli.main import cli
from navtool.io.catalog_file import Catalog


def run(columns: int, *args):
    r = CliRunner().invoke(cli, [str(a) for a in args], env={"COLUMNS": str(columns)})
    assert r.exit_code == 0, r.output
    return r.output


def widest(text: str) -> int:
    return max(len(line) for line in text.splitlines())


@pytest.fixture(scope="module")
def plans(tmp_path_factory):
    folder = tmp_path_factory.mktemp("layout")
    out = {}
    for name in ("particle_1d",):
        path = folder / f"{name}.plan.json"
        run(80, "-q", "plan", REPO / "missions" / f"{name}.toml", "-o", path)
        out[name] = path
    return out


def test_tables_list_at_80_and_160_columns():
    ids = [e.id for e in Catalog.open().entries]
    narrow = run(80, "tables", "list")
    assert widest(narrow) <= 80
    for i in ids:  # every id whole, on one line
        assert any(line.split() and line.split()[0] == i for line in narrow.splitlines()), i
    wide = run(160, "tables", "list")
    assert "model" in wide and "model" not in narrow


def test_tables_show_at_80_columns():
    entry = Catalog.open().entries[-1]
    out = run(80, "tables", "show", entry.id)
    assert widest(out) <= 80 and entry.id in out
    assert "error_estimate" in out  # keys are never cut


def test_plan_at_80_columns(plans, tmp_path):
    mission = REPO / "missions" / "car_corridor.toml"
    out = run(80, "plan", mission, "-o", tmp_path / "p.json")
    assert widest(out) <= 80
    import json

    plan = json.loads((tmp_path / "p.json").read_text())
    body = out.splitlines()
    for leg in plan["legs"]:  # the table id of every leg, whole, on its row
        row = next(line for line in body if line.split()[:1] == [str(leg["index"])])
        assert leg["table"]["id"] in row.split()
    assert "E[cost]" in out  # not eaten as rich markup
    wide = run(160, "plan", mission, "-o", tmp_path / "p.json")
    assert "from" in wide and "E[cost] = −log g" in wide


def test_certify_at_80_columns(plans, tmp_path):
    out = run(80, "certify", plans["particle_1d"], "--paths", 64, "--no-grid", "-o",
              tmp_path / "c.json")
    assert widest(out) <= 80 and "exit/to" in out and "E[cost]" in out
    wide = run(160, "certify", plans["particle_1d"], "--paths", 64, "--no-grid", "-o",
               tmp_path / "c.json")
    assert "success (from arrivals)" in wide and "time q50 / q90 [s]" in wide
    # the leg's row is whole on one line in both layouts
    for text in (out, wide):
        row = next(line for line in text.splitlines()
                   if line.replace("│", " ").split()[:1] == ["1"])
        assert row.count("[") == 1 and row.count("]") == 1
