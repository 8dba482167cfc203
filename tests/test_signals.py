"""SIGINT/SIGTERM: cleanups run, one line, exit 130/143, no temporary file left behind.

Real subprocesses and real signals: either the process signals itself at a chosen point
inside a write (a wrapper around one library call, so the signal lands while the
temporary file or folder exists), or the test sends the signal from outside once the
process has installed its handlers (read from /proc/PID/status).
"""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from navtool.cli.signals import raise_on_signals
from navtool.errors import Interrupted

REPO = Path(__file__).resolve().parents[1]

MISSION = """format = "navtool.mission/1"
name = "signals"
[workspace]
bounds = [[0.0, 0.0], [10.0, 10.0]]
clearance = 0.1
obstacles = [ { circle = { center = [5.0, 5.0], radius = 1.0 } } ]
[vehicle]
model = "single-integrator"
sigma = 0.5
input_bound = 2.0
control_rate = 50.0
[mission]
start = [2.0, 2.0]
goal = [8.0, 8.0]
goal_radius = 0.25
[planner]
name = "rrtconnect"
iterations = 500
seed = 1
"""

# The CLI, with one library call wrapped so that the process sends itself a signal there.
_WRAPPER = """
import os, signal, sys
SIG = getattr(signal, sys.argv.pop(1))
WHERE = sys.argv.pop(1)
TWICE = WHERE.endswith("-twice")
WHERE = WHERE.removesuffix("-twice")
def kill_after(fn, once=False, only=None):
    done = []
    def wrapped(*a, **k):
        out = fn(*a, **k)
        if not (once and done) and (only is None or only in str(a[-1])):
            done.append(1)
            os.kill(os.getpid(), SIG)
        return out
    return wrapped
def kill_before(fn):
    def wrapped(*a, **k):
        os.kill(os.getpid(), SIG)  # a second signal while the cleanup runs
        return fn(*a, **k)
    return wrapped
if WHERE == "write_bytes":
    import pathlib
    pathlib.Path.write_bytes = kill_after(pathlib.Path.write_bytes)
    if TWICE:
        pathlib.Path.unlink = kill_before(pathlib.Path.unlink)
elif WHERE == "fsync":
    os.fsync = kill_after(os.fsync)
elif WHERE == "replace":  # right after the first of the firmware's renames
    os.replace = kill_after(os.replace, once=True, only="navtool_controller")
from navtool.cli.main import cli
cli(prog_name="navtool")
"""


def folder_digest(folder: Path) -> dict[str, str]:
    """Every file under ``folder`` (hidden ones too) with the sha256 of its bytes."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()} | \
        {str(p.relative_to(folder)) + "/": "" for p in sorted(folder.rglob("*"))
         if p.is_dir()}


def _env():
    env = dict(os.environ)
    env["PYTHONWARNINGS"] = "error::RuntimeWarning"
    return env


def _run_wrapped(sig: str, where: str, *args, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", _WRAPPER, sig, where, *map(str, args)],
                          cwd=cwd, capture_output=True, text=True, timeout=300, env=_env())


def test_handlers_raise_interrupted_and_are_restored():
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(Interrupted) as info, raise_on_signals():
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)  # the handler interrupts the sleep
    assert info.value.signal_number == signal.SIGTERM
    assert info.value.exit_code == 143
    assert info.value.message() == "interrupted (SIGTERM)"
    assert signal.getsignal(signal.SIGTERM) is before
    assert Interrupted(signal.SIGINT).exit_code == 130
    exc = Interrupted(signal.SIGINT)
    exc.note = "checkpoint written to run.ckpt"
    assert exc.message() == "interrupted (SIGINT); checkpoint written to run.ckpt"
    assert not isinstance(exc, Exception)  # `except Exception` does not swallow it


@pytest.mark.parametrize("sig, code, where", [("SIGTERM", 143, "write_bytes"),
                                             ("SIGINT", 130, "write_bytes"),
                                             ("SIGINT", 130, "write_bytes-twice")])
def test_plan_interrupted_inside_the_write(tmp_path, sig, code, where):
    (tmp_path / "m.toml").write_text(MISSION)
    old = b"the previous plan\n"
    (tmp_path / "m.plan.json").write_bytes(old)
    before = folder_digest(tmp_path)
    res = _run_wrapped(sig, where, "plan", "m.toml", "-o", "m.plan.json", cwd=tmp_path)
    assert res.returncode == code, res.stderr
    # progress goes to stderr as "[ t s] stage" lines when it is not a terminal
    lines = [ln for ln in res.stderr.strip().splitlines() if not ln.startswith("[")]
    assert lines == [f"navtool: interrupted ({sig})"], res.stderr
    assert "Aborted" not in res.stderr + res.stdout
    assert folder_digest(tmp_path) == before  # no .tmp, the old plan intact


def _make_plan(tmp_path: Path) -> Path:
    (tmp_path / "m.toml").write_text(MISSION)
    res = subprocess.run([sys.executable, "-m", "navtool.cli.main", "-q", "plan", "m.toml",
                          "-o", "m.plan.json"], cwd=tmp_path, capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr
    return tmp_path / "m.plan.json"


@pytest.fixture(scope="module")
def planned(tmp_path_factory) -> Path:
    return _make_plan(tmp_path_factory.mktemp("planned"))


@pytest.mark.parametrize("existing", [False, True], ids=["new-folder", "old-folder"])
def test_export_firmware_sigterm_removes_the_staging_folder(tmp_path, planned, existing):
    plan = tmp_path / "p.plan.json"
    plan.write_bytes(planned.read_bytes())
    fw = tmp_path / "fw"
    if existing:
        fw.mkdir()
        for name in ("navtool_controller.h", "navtool_controller.c", "README.md"):
            (fw / name).write_text(f"old {name}\n")
        (fw / "keep.txt").write_text("mine\n")
    before = folder_digest(tmp_path)
    res = _run_wrapped("SIGTERM", "fsync", "export-firmware", plan, "-o", fw,
                       "--no-measure", cwd=tmp_path)
    assert res.returncode == 143, res.stderr
    assert res.stderr.strip().splitlines() == ["navtool: interrupted (SIGTERM)"]
    assert folder_digest(tmp_path) == before  # no .fw.* folder, old files untouched
    assert not list(tmp_path.glob(".fw.*"))


def test_export_firmware_replaces_all_files_or_none(tmp_path, planned):
    # SIGTERM right after the first rename into an existing folder: the signal is held
    # back until every file is in place, so the folder never mixes old and new files
    plan = tmp_path / "p.plan.json"
    plan.write_bytes(planned.read_bytes())
    fw = tmp_path / "fw"
    fw.mkdir()
    names = ("navtool_controller.h", "navtool_controller.c", "README.md")
    for name in names:
        (fw / name).write_text(f"old {name}\n")
    res = _run_wrapped("SIGTERM", "replace", "export-firmware", plan, "-o", fw,
                       "--no-measure", cwd=tmp_path)
    assert res.returncode == 143, res.stderr
    assert res.stderr.strip().splitlines() == ["navtool: interrupted (SIGTERM)"]
    assert all(not (fw / n).read_text().startswith("old ") for n in names)
    assert not list(tmp_path.glob(".fw.*"))


def _handlers_installed(pid: int) -> bool:
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    mask = next(int(line.split()[1], 16) for line in status.splitlines()
                if line.startswith("SigCgt:"))
    return bool(mask & (1 << (signal.SIGTERM - 1))) and bool(mask & (1 << (signal.SIGINT - 1)))


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs /proc")
@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_signal_from_outside_during_a_long_plan(tmp_path, sig, code):
    # a budget that would take minutes: the signal must end it at once, cleanly
    text = MISSION.replace('"rrtconnect"', '"rrtstar"').replace("500", "5000000")
    (tmp_path / "slow.toml").write_text(text)
    before = folder_digest(tmp_path)
    proc = subprocess.Popen([sys.executable, "-m", "navtool.cli.main", "plan", "slow.toml",
                             "-o", "slow.plan.json"], cwd=tmp_path, env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not _handlers_installed(proc.pid):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline
            time.sleep(0.05)
        time.sleep(1.0)  # into the planning
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == code, err
    assert err.strip().splitlines()[-1] == f"navtool: interrupted ({signal.Signals(sig).name})"
    assert "Traceback" not in err and "Aborted" not in err
    assert folder_digest(tmp_path) == before
