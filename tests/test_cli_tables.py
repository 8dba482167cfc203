import json

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import annulus_table

from navtool.cli.main import cli
from navtool.io.table_file import save_table


@pytest.fixture
def table_file(tmp_path):
    p = tmp_path / "annulus.npz"
    save_table(annulus_table(32), p)
    return p


def run(*args):
    return CliRunner().invoke(cli, list(map(str, args)))


def test_help_and_version():
    r = run("--help")
    assert r.exit_code == 0 and "certify" in r.output and "export-firmware" in r.output
    r = run("--version")
    assert r.exit_code == 0 and "navtool, version" in r.output


def test_eval_writes_g_and_gradient(tmp_path, table_file):
    pts = tmp_path / "p.csv"
    pts.write_text("x,y\n0.5,0\n0,0.25\n")
    out = tmp_path / "out.csv"
    r = run("tables", "eval", table_file, "--points", pts, "-o", out)
    assert r.exit_code == 0, r.output
    lines = out.read_text().splitlines()
    assert lines[0] == "x,y,g,dlogg_dx,dlogg_dy"
    row = [float(v) for v in lines[1].split(",")]
    h = 2 / 32  # bilinear interpolation error bound for ln r / ln 10 at r = 0.5
    assert abs(row[2] - np.log(2) / np.log(10)) <= (1 / 0.25) * h**2 / 4 / np.log(10)
    r = run("tables", "eval", table_file, "--points", pts, "--json")
    data = json.loads(r.output)
    assert data[1]["x"] == 0.0 and data[1]["dlogg_dy"] < 0


@pytest.mark.parametrize(
    "content, message",
    [
        ("x,z\n1,2\n", "expected the header x,y"),
        ("x,y\n1\n", "line 2: expected 2 values"),
        ("x,y\n1,abc\n", "line 2: expected numbers"),
        ("x,y\n1,nan\n", "line 2: expected finite numbers"),
        ("", "empty"),
    ],
)
def test_eval_bad_points_file(tmp_path, table_file, content, message):
    pts = tmp_path / "bad.csv"
    pts.write_text(content)
    r = run("tables", "eval", table_file, "--points", pts)
    assert r.exit_code == 1
    assert message in r.output and "bad.csv" in r.output
    assert "Traceback" not in r.output


def test_show_json_and_plot(tmp_path, table_file):
    r = run("tables", "show", table_file, "--json")
    assert r.exit_code == 0
    assert json.loads(r.output)["format"] == "navtool.table/2"
    png = tmp_path / "t.png"
    r = run("tables", "show", table_file, "--plot", png)
    assert r.exit_code == 0 and png.stat().st_size > 1000


def test_bad_arguments_exit_2(tmp_path, table_file):
    r = run("tables", "eval", table_file)
    assert r.exit_code == 2
    r = run("tables", "build", "-o", tmp_path / "x.npz")
    assert r.exit_code == 2
