"""`navtool certify` as a user runs it: exit codes, the certificate file, errors."""

import json

import pytest
from click.testing import CliRunner
from conftest import REPO

from navtool.cli.main import cli


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture(scope="module")
def plan_1d(tmp_path_factory):
    out = tmp_path_factory.mktemp("plan") / "particle.plan.json"
    r = run("-q", "plan", REPO / "missions" / "particle_1d.toml", "-o", out)
    assert r.exit_code == 0, r.output
    return out


def test_certificate_file_and_pass(plan_1d, tmp_path):
    cert = tmp_path / "c.json"
    r = run("certify", plan_1d, "--paths", 256, "--seed", 3, "--no-grid", "-o", cert,
            "--require", 0.01)
    assert r.exit_code == 0, r.output
    assert "PASS" in r.output
    doc = json.loads(cert.read_text())
    assert doc["format"] == "navtool.certificate/1" and doc["seed"] == 3
    leg = doc["legs"][0]
    assert set(leg["success"]) >= {"estimate", "lower", "upper", "successes", "trials"}
    s = leg["success"]
    assert s["lower"] <= s["estimate"] <= s["upper"] and s["successes"] <= s["trials"]
    assert 0.0 <= doc["mission"]["lower_bound"] <= doc["mission"]["success_end_to_end"]["upper"]
    assert len(doc["plan"]["sha256"]) == 64


def test_fail_has_its_own_exit_code(plan_1d, tmp_path):
    # the 1-D mission succeeds with probability well below 0.999999: the exact upper
    # bounds of a few hundred paths fall below it, so the rule must decide FAIL
    r = run("certify", plan_1d, "--paths", 256, "--no-grid", "-o", tmp_path / "c.json",
            "--require", 0.999999)
    assert r.exit_code == 3, r.output
    assert "FAIL" in r.output


def test_same_seed_same_certificate_on_one_and_two_workers(plan_1d, tmp_path):
    docs = []
    for w in (1, 2):
        out = tmp_path / f"c{w}.json"
        r = run("certify", plan_1d, "--paths", 256, "--no-grid", "--workers", w, "-o", out)
        assert r.exit_code == 0, r.output
        docs.append(json.loads(out.read_text()))
    assert docs[0]["legs"] == docs[1]["legs"] and docs[0]["mission"] == docs[1]["mission"]


def test_json_output_and_grid_number(plan_1d, tmp_path):
    r = run("certify", plan_1d, "--paths", 256, "--grid-cells", 64, "--json",
            "-o", tmp_path / "c.json")
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    grid = doc["legs"][0]["grid_closed_loop"]
    assert grid is not None and 0.0 <= grid["success_worst_candidate"] <= 1.0


@pytest.mark.parametrize("content, needle", [
    ("{not json", "not valid JSON (line 1"),
    ('{"format": "navtool.plan/9"}', "format: expected 'navtool.plan/1'"),
])
def test_bad_plan_files(tmp_path, content, needle):
    bad = tmp_path / "bad.plan.json"
    bad.write_text(content)
    out = tmp_path / "c.json"
    r = run("certify", bad, "-o", out)
    assert r.exit_code == 1
    assert "bad.plan.json" in r.output and needle in r.output
    assert "Traceback" not in r.output and not out.exists()


def test_missing_plan_and_bad_arguments(tmp_path):
    r = run("certify", tmp_path / "nope.json")
    assert r.exit_code == 1 and "plan file not found" in r.output
    assert run("certify", tmp_path / "nope.json", "--confidence", 1.5).exit_code == 2
    assert run("certify", tmp_path / "nope.json", "--paths", 0).exit_code == 2
