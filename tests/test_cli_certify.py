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


@pytest.fixture(scope="module")
def plan_1d_paper_law(tmp_path_factory):
    """particle_1d with the paper's law (no margin, no cap): success ≈ 0.94 at 100 Hz."""
    folder = tmp_path_factory.mktemp("paper")
    mission = folder / "particle_paper.toml"
    mission.write_text((REPO / "missions" / "particle_1d.toml").read_text()
                       + '\n[law]\nmargin = 0\ninput_cap = "none"\n')
    out = folder / "particle_paper.plan.json"
    r = run("-q", "plan", mission, "-o", out)
    assert r.exit_code == 0, r.output
    return out


def test_certificate_file_and_pass(plan_1d, tmp_path):
    cert = tmp_path / "c.json"
    r = run("certify", plan_1d, "--paths", 256, "--seed", 3, "--no-grid", "-o", cert,
            "--require", 0.01)
    assert r.exit_code == 0, r.output
    assert "PASS" in r.output
    doc = json.loads(cert.read_text())
    assert doc["format"] == "navtool.certificate/2" and doc["seed"] == 3
    assert doc["status"] == "complete"
    leg = doc["legs"][0]
    s = leg["success_from_arrivals"]
    assert set(s) >= {"estimate", "lower", "upper", "successes", "trials"}
    assert s["lower"] <= s["estimate"] <= s["upper"] and s["successes"] <= s["trials"]
    m = doc["mission"]
    assert 0.0 <= m["lower_bound"] <= m["success"]["estimate"] <= m["upper_bound"]
    assert m["decision"] == "PASS" and m["lower_bound"] >= 0.01
    assert "from this start" in m["statement"]
    assert leg["failures"]["exits"] + leg["failures"]["timeouts"] == s["trials"] - s["successes"]
    assert len(doc["plan"]["sha256"]) == 64


def test_fail_and_undecided_have_their_own_exit_codes(plan_1d_paper_law, tmp_path):
    # with the paper's law the 1-D mission succeeds with probability ≈ 0.94 (docs/law.md):
    # the upper bound of a few hundred paths falls below 0.999999: the rule decides FAIL
    r = run("certify", plan_1d_paper_law, "--paths", 512, "--no-grid", "-o",
            tmp_path / "c.json", "--require", 0.999999)
    assert r.exit_code == 3, r.output
    assert "FAIL" in r.output
    # one block cannot tell 0.94 from a requirement next to it
    r = run("certify", plan_1d_paper_law, "--paths", 256, "--no-grid", "-o",
            tmp_path / "u.json", "--require", 0.93)
    assert r.exit_code == 4, r.output
    assert json.loads((tmp_path / "u.json").read_text())["mission"]["decision"] == "UNDECIDED"


def test_same_seed_same_bytes_on_one_and_two_workers(plan_1d, tmp_path):
    data = []
    for w in (1, 2):
        out = tmp_path / f"w{w}" / "c.json"
        r = run("certify", plan_1d, "--paths", 700, "--workers", w, "-o", out,
                "--require", 0.5)
        assert r.exit_code == 0, r.output
        data.append(out.read_bytes())
    assert data[0] == data[1]
    out = tmp_path / "t.json"
    assert run("certify", plan_1d, "--paths", 256, "--timings", "-o", out).exit_code == 0
    assert json.loads(out.read_text())["timings"]["total_seconds"] > 0


def test_json_output_and_grid_number(plan_1d, tmp_path):
    r = run("certify", plan_1d, "--paths", 256, "--grid-cells", 64, "--json",
            "-o", tmp_path / "c.json")
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    grid = doc["legs"][0]["grid_closed_loop"]
    assert grid is not None and 0.0 <= grid["success_at_start"] <= 1.0


@pytest.mark.parametrize("content, needle", [
    ("{not json", "not valid JSON (line 1"),
    ('{"format": "navtool.plan/9"}', "format: expected 'navtool.plan/2'"),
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


def test_resume_extends_to_one_longer_run(plan_1d, tmp_path):
    short, whole = tmp_path / "s" / "c.json", tmp_path / "w" / "c.json"
    assert run("certify", plan_1d, "--paths", 512, "-o", short).exit_code == 0
    r = run("certify", plan_1d, "--resume", short, "--paths", 1536)
    assert r.exit_code == 0, r.output
    assert run("certify", plan_1d, "--paths", 1536, "-o", whole).exit_code == 0
    assert short.read_bytes() == whole.read_bytes()  # extended in place
    # a resumed run keeps its options; another plan's certificate is refused
    r = run("certify", plan_1d, "--resume", short, "--seed", 7)
    assert r.exit_code == 2 and "--seed" in r.output
    other = tmp_path / "other.plan.json"
    other.write_text(plan_1d.read_text().replace('"seed": 1', '"seed": 2'))
    before = short.read_bytes()
    r = run("certify", other, "--resume", short, "-o", tmp_path / "x.json")
    assert r.exit_code == 1 and "plan.sha256" in r.output and "another plan" in r.output
    assert short.read_bytes() == before and not (tmp_path / "x.json").exists()


def test_sigterm_keeps_a_checkpoint_and_resume_finishes_it(plan_1d, tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    exe = [sys.executable, "-m", "navtool.cli.main"]
    out = tmp_path / "run" / "c.json"
    out.parent.mkdir()
    proc = subprocess.Popen([*exe, "-q", "certify", str(plan_1d), "--paths", "400000",
                             "--no-grid", "-o", str(out)], stderr=subprocess.PIPE,
                            text=True, cwd=tmp_path)
    # wait until the handlers are installed (a loaded machine imports slowly), then
    # let it sample for a while
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            status = open(f"/proc/{proc.pid}/status").read()
        except OSError:
            break
        caught = int(next(ln.split()[1] for ln in status.splitlines()
                          if ln.startswith("SigCgt:")), 16)
        if caught & (1 << (signal.SIGTERM - 1)):
            break
        time.sleep(0.05)
    time.sleep(3.0)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("navtool: interrupted (SIGTERM)")
    cp = out.with_name("c.checkpoint.json")
    assert "--resume" in lines[0] and str(cp) in lines[0]
    assert not out.exists() and cp.is_file()
    assert not [p for p in out.parent.iterdir() if p.name.endswith(".tmp")]
    doc = json.loads(cp.read_text())
    assert doc["status"] == "interrupted" and doc["output"] == str(out)
    kept = doc["paths"]
    # finish it with a smaller budget, and compare with an uninterrupted run
    budget = kept + 512
    r = subprocess.run([*exe, "-q", "certify", str(plan_1d), "--resume", str(cp),
                        "--paths", str(budget), "--no-grid"], capture_output=True, text=True,
                       cwd=tmp_path, env={**os.environ})
    assert r.returncode == 0, r.stderr
    assert out.is_file() and not cp.exists()
    ref = tmp_path / "ref" / "c.json"
    ref.parent.mkdir()
    r = subprocess.run([*exe, "-q", "certify", str(plan_1d), "--paths", str(budget),
                        "--no-grid", "-o", str(ref)], capture_output=True, text=True,
                       cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    a, b = json.loads(out.read_text()), json.loads(ref.read_text())
    a["plan"].pop("file"), b["plan"].pop("file")
    assert a == b
