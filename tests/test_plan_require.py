"""`navtool plan MISSION --require P`: PASS, the infeasibility line, every exit code.

Missions are 1-D (the paper's §V.A particle, σ² = 10, unbounded input, 100 Hz), where a
round certifies in about a second; the verdicts follow from the law's measured losses
(docs/law.md: with the default law the particle loses ~1e-4 of its paths).
"""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner
from conftest import REPO

from navtool.cli.main import cli

PARTICLE = (REPO / "missions" / "particle_1d.toml").read_text()


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def narrow_mission(folder, hi: float = 2.0):
    """The particle in (0, hi) instead of (0, 4), starting 0.3 from the far wall."""
    text = (PARTICLE.replace("bounds = [0.0, 4.0]", f"bounds = [0.0, {hi}]")
            .replace("start = [3.0]", f"start = [{hi - 0.3}]"))
    path = folder / f"narrow{hi:g}.toml"
    path.write_text(text)
    return path


def test_pass_writes_plan_and_certificate(tmp_path):
    out = tmp_path / "p.plan.json"
    r = run("plan", REPO / "missions" / "particle_1d.toml", "--require", 0.99,
            "--paths", 2048, "-o", out)
    assert r.exit_code == 0, r.output
    assert "PASS" in r.output and "round 1/4" in r.output
    cert = json.loads((tmp_path / "p.certificate.json").read_text())
    assert cert["mission"]["decision"] == "PASS"
    assert cert["mission"]["lower_bound"] >= 0.99
    sel = cert["selection"]
    assert sel["max_rounds"] == 4 and sel["overall_confidence"] == 0.95
    assert cert["confidence"] == pytest.approx(1 - 0.05 / 4)
    assert sel["rounds"][-1]["decision"] == "PASS"
    plan = json.loads(out.read_text())
    assert cert["plan"]["sha256"] and plan["legs"][0]["law"]["margin"] > 0
    # the certificate is of that plan: certify --resume accepts it
    r = run("certify", out, "--resume", tmp_path / "p.certificate.json", "-o",
            tmp_path / "again.json", "--no-grid")
    assert r.exit_code == 0, r.output


def test_infeasibility_line_names_the_narrow_leg(tmp_path):
    mission = narrow_mission(tmp_path)
    out = tmp_path / "n.plan.json"
    r = run("plan", mission, "--require", 0.99, "--paths", 2048, "-o", out)
    assert r.exit_code == 3, r.output
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("navtool:")]
    assert len(lines) == 1, r.stderr
    line = lines[0]
    plan = json.loads(out.read_text())
    leg = plan["legs"][0]
    need, have = plan["law"]["margin"], leg["law"]["margin"]
    # the line is right: the leg's domain, where it is, and margins that do not fit
    centre = leg["domain"]["center"][0]
    width = 2 * leg["domain"]["semi_axes"][0]
    assert width <= 2.0 and "requirement 0.99 not reached" in line
    assert f"limiting leg 1 at ({centre:.3g})" in line and f"domain {width:.3g} m wide" in line
    assert f"the law needs a margin of {need * 1000:.3g} mm" in line
    assert f"the leg admits {have * 1000:.3g} mm" in line and have < need
    assert (tmp_path / "n.certificate.json").is_file()
    cert = json.loads((tmp_path / "n.certificate.json").read_text())
    assert cert["mission"]["decision"] == "FAIL"
    assert f"{cert['selection']['rounds'][0]['lower_bound']:.4f}" in line
    # and the width is what limits it: the same particle in (0, 4) passes
    # (test_pass_writes_plan_and_certificate)


def test_undecided_exit_code_and_json(tmp_path):
    # 256 paths cannot show 0.999 even when none is lost
    r = run("plan", REPO / "missions" / "particle_1d.toml", "--require", 0.999, "--paths",
            256, "-o", tmp_path / "u.plan.json", "--json")
    assert r.exit_code == 4, r.output
    doc = json.loads(r.stdout)
    assert set(doc) == {"plan", "certificate"}
    assert doc["certificate"]["mission"]["decision"] == "UNDECIDED"
    assert "give more --paths" in r.stderr


def test_bad_requirement_is_a_usage_error(tmp_path):
    r = run("plan", REPO / "missions" / "particle_1d.toml", "--require", 1.5)
    assert r.exit_code == 2
    r = run("plan", REPO / "missions" / "particle_1d.toml", "--require", 0.9,
            "--rounds", 0)
    assert r.exit_code == 2


def test_predictor_agrees_with_certify_leg_by_leg():
    # the 1-D two-leg mission of tests/test_certification.py: leg 2's arrivals are all
    # at 0.3, the route point the predictor starts from, so both estimate one number;
    # measured: |predicted − certified| ≤ 0.03 here, within the predictor's 99.9 %
    # Clopper–Pearson interval (256 paths) at both seeds
    from test_certification import BOUND, RATE, SIGMA, X0
    from test_simulate import interval_table, placed_1d

    from navtool.core.certification import certify
    from navtool.core.stats import clopper_pearson
    from navtool.planning.predict import predict_legs

    table = interval_table(100)
    legs = [placed_1d(table, SIGMA, BOUND), placed_1d(table, SIGMA, BOUND, offset=0.8)]
    route = [[X0], [0.3], [0.8 + 0.4]]
    cert = certify(legs, [X0], control_rate=RATE, paths=4096, seed=3, composable=False)
    for seed in (1, 2):
        pred = predict_legs(legs, [X0], route, RATE, seed=seed)
        for p, leg in zip(pred, cert.legs, strict=True):
            lo, up = clopper_pearson(p.successes, p.trials, 0.999)
            assert lo <= leg.from_arrivals.estimate <= up
