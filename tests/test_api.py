"""The Python API (navtool.api): doctests, the README's example, and the CLI as its client.

The doctests of navtool/api.py run here (from the repository root, as the examples
assume), so ``make test`` runs them.
"""

from __future__ import annotations

import doctest
import hashlib
import json
import re
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner
from conftest import REPO

import navtool
from navtool.cli.main import cli
from navtool.errors import FormatError, InputError


def test_api_doctests(monkeypatch):
    import navtool.api

    monkeypatch.chdir(REPO)
    result = doctest.testmod(navtool.api, optionflags=doctest.ELLIPSIS)
    assert result.attempted >= 25 and result.failed == 0


def test_public_names():
    assert set(navtool.__all__) >= {"Mission", "Plan", "Certificate", "load_mission", "plan",
                                    "certify", "export_firmware", "export_nav2",
                                    "__version__"}
    for name in navtool.__all__:
        obj = getattr(navtool, name)
        assert name == "__version__" or obj.__doc__ and "Examples" in (obj.__doc__ or "") \
            or name in ("Mission", "Plan", "Certificate")


def readme_example() -> str:
    text = (REPO / "README.md").read_text()
    m = re.search(r"<!-- api-example:begin -->\s*```python\n(.*?)```\s*<!-- api-example:end -->",
                  text, re.S)
    assert m, "README has no marked Python example"
    return m.group(1)


@pytest.mark.slow
def test_readme_python_example_runs(tmp_path, monkeypatch, capsys):
    shutil.copytree(REPO / "missions", tmp_path / "missions")
    monkeypatch.chdir(tmp_path)
    exec(compile(readme_example(), "README.md", "exec"), {})
    out = capsys.readouterr().out.split()
    assert out[0] in ("PASS", "FAIL", "None")
    assert (tmp_path / "two_disks.plan.json").is_file()
    assert (tmp_path / "firmware" / "navtool_controller.c").is_file()
    assert (tmp_path / "nav2" / "keepout_mask.pgm").is_file()
    assert navtool.Plan.from_file(tmp_path / "two_disks.plan.json").legs


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_cli_and_api_give_the_same_files(tmp_path, monkeypatch):
    monkeypatch.chdir(REPO)
    mission = REPO / "missions" / "particle_1d.toml"
    r = CliRunner().invoke(cli, ["-q", "plan", str(mission), "-o", str(tmp_path / "c.json")])
    assert r.exit_code == 0, r.output
    p = navtool.plan(str(mission.relative_to(REPO)))
    p.save(tmp_path / "a.json")
    # same planner, same seed: the same plan, except the mission path as given
    a, c = json.loads((tmp_path / "a.json").read_text()), json.loads(
        (tmp_path / "c.json").read_text())
    a["mission"]["file"] = c["mission"]["file"]
    assert a == c
    # certificates: the API on the saved plan and the CLI on the same file, byte for byte
    r = CliRunner().invoke(cli, ["-q", "certify", str(tmp_path / "c.json"), "--paths", "256",
                                 "--no-grid", "-o", str(tmp_path / "cli.cert.json")])
    assert r.exit_code == 0, r.output
    cert = navtool.certify(navtool.Plan.from_file(tmp_path / "c.json"), paths=256, grid=False)
    cert.save(tmp_path / "api.cert.json")
    assert _digest(tmp_path / "api.cert.json") == _digest(tmp_path / "cli.cert.json")
    assert navtool.Certificate.from_file(tmp_path / "api.cert.json").data == cert.data


def test_objects_round_trip(tmp_path, monkeypatch):
    monkeypatch.chdir(REPO)
    m = navtool.load_mission("missions/particle_1d.toml")
    m.save(tmp_path / "m.toml")
    assert (tmp_path / "m.toml").read_bytes() == (REPO / "missions" / "particle_1d.toml"
                                                   ).read_bytes()
    assert json.loads(m.to_json())["format"] == "navtool.mission/1"
    p = navtool.plan(m)
    p.save(tmp_path / "p.json")
    again = navtool.Plan.from_file(tmp_path / "p.json")
    assert again.data == p.data and again.sha256 == p.sha256 == _digest(tmp_path / "p.json")
    assert again.to_json() == p.to_json()


def test_errors_are_navtool_errors(tmp_path):
    with pytest.raises(InputError, match=r"<memory>\.toml: vehicle\.sigma"):
        navtool.Mission.from_toml('format = "navtool.mission/1"\n[workspace]\nbounds = [0, 1]'
                                  '\n[vehicle]\nmodel = "single-integrator"\nsigma = -1\n'
                                  'control_rate = 1\n[mission]\nstart = [0.1]\ngoal = [0.9]'
                                  '\ngoal_radius = 0.05\n', base=tmp_path)
    (tmp_path / "bad.json").write_text("{}")
    with pytest.raises(FormatError, match="format"):
        navtool.Plan.from_file(tmp_path / "bad.json")
    with pytest.raises(FormatError):
        navtool.Certificate.from_file(tmp_path / "bad.json")
    with pytest.raises(InputError):
        navtool.load_mission(tmp_path / "none.toml")
