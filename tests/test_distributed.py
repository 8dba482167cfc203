"""The execution engines: the same certificate bytes everywhere, a killed worker included.

A two-leg 1-D mission (planned here) is certified on the in-process threads (1 and 2),
on a real Dask LocalCluster of 2 worker processes, and on a `dask scheduler` with two
`dask worker` processes started by these tests on free loopback ports; the certificates
must be the same bytes. Killing a worker process in the middle of a run must not change
a byte either, and `tables build` must write the same catalog on either engine.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import navtool
import navtool.exec
from navtool.cli.main import cli
from navtool.core.certification import certify
from navtool.core.sampling import run_task, split_task
from navtool.exec import ThreadEngine, open_engine
from navtool.io.plan_file import load_placed_legs

MISSION = """\
format = "navtool.mission/1"
name = "particle, two legs"

[workspace]
bounds = [0.0, 12.0]
clearance = 0.0

[vehicle]
model = "single-integrator"
sigma = 3.1622776601683795
control_rate = 100.0

[mission]
start = [11.0]
goal = [1.0]
goal_radius = 0.1

[planner]
name = "rrtconnect"
iterations = 1000
seed = 1
"""

PATHS = 2048  # 8 end-to-end blocks: one round of a 2-worker Dask engine


def run(*args, env=None):
    return CliRunner(env=env).invoke(cli, [str(a) for a in args])


@pytest.fixture(scope="module")
def plan2(tmp_path_factory):
    d = tmp_path_factory.mktemp("mission")
    (d / "two_legs.toml").write_text(MISSION)
    out = d / "two_legs.plan.json"
    r = run("-q", "plan", d / "two_legs.toml", "-o", out)
    assert r.exit_code == 0, r.output
    assert len(json.loads(out.read_text())["legs"]) == 2
    return out


@pytest.fixture(scope="module")
def loaded(plan2):
    plan, _, rate, legs = load_placed_legs(plan2)
    return plan, rate, legs


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(proc: subprocess.Popen) -> None:
    """Stop a process these tests started (and its session: a worker's nanny and child)."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)


@pytest.fixture(scope="module")
def remote(tmp_path_factory):
    """`dask scheduler` and two `dask worker` processes on loopback; yields the address."""
    from distributed import Client

    logs = tmp_path_factory.mktemp("dask")
    dask = Path(sys.executable).with_name("dask")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--dashboard-address", "127.0.0.1:0"], env=env,
                              stdout=subprocess.DEVNULL, stderr=open(logs / "s.log", "w"),
                              start_new_session=True)]
    try:
        for i in range(2):
            procs.append(subprocess.Popen(
                [dask, "worker", address, "--nthreads", "1", "--host", "127.0.0.1",
                 "--no-dashboard", "--name", f"w{i}", "--local-directory", logs / f"w{i}"],
                env=env, stdout=subprocess.DEVNULL, stderr=open(logs / f"w{i}.log", "w"),
                start_new_session=True))
        with Client(address, timeout=60, set_as_default=False) as client:
            client.wait_for_workers(2, timeout=120)
        yield address
    finally:
        for proc in reversed(procs):
            _stop(proc)


@pytest.fixture(scope="module")
def local_engine():
    """`--engine auto` on a two-core machine: a LocalCluster of two worker processes."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(navtool.exec, "available_cores", lambda: 2)
        engine = open_engine("auto")
    try:
        yield engine
    finally:
        engine.close()


def _reference(loaded, **options) -> str:
    plan, rate, legs = loaded
    cert = certify(legs, plan["start"], control_rate=rate, workers=1, **options)
    return json.dumps(cert.to_json())


def test_split_task_pieces_give_the_task(loaded):
    from navtool.core.sampling import MISSION_STREAM, BlockSpec, SimSettings, SimTask

    plan, rate, legs = loaded
    settings = SimSettings(5, rate, 1.0 / rate / 4, (50.0, 50.0))
    task = SimTask(tuple(BlockSpec(MISSION_STREAM, b, tuple(plan["start"]))
                         for b in range(5)), 16, 0, 1, settings)
    pieces = split_task(task, 2 * 16 * 2)  # two blocks of 16 paths on 2 legs per piece
    assert [len(p.blocks) for p in pieces] == [2, 2, 1]
    assert split_task(task, None) == [task] and split_task(task, 10**9) == [task]
    whole = run_task(legs, task, 1)
    cut = [s for p in pieces for s in run_task(legs, p, 2)]
    assert [json.dumps(s.to_json()) for s in whole] == [json.dumps(s.to_json()) for s in cut]


def test_auto_engine_is_threads_on_one_core_or_one_worker(monkeypatch):
    assert isinstance(open_engine("auto", workers=1), ThreadEngine)
    monkeypatch.setattr(navtool.exec, "available_cores", lambda: 1)
    engine = open_engine("auto")
    assert isinstance(engine, ThreadEngine) and engine.certify_options(3)["chunk"] is None


def test_cli_threads_1_2_and_local_cluster_give_the_same_bytes(plan2, tmp_path):
    data = []
    for extra in (("--engine", "threads", "--workers", 1), ("--engine", "threads",
                                                             "--workers", 2),
                  ("--engine", "dask", "--workers", 2)):
        out = tmp_path / f"{extra[1]}{extra[3]}" / "c.json"
        r = run("-q", "certify", plan2, "--paths", PATHS, "--seed", 7, "--no-grid",
                "-o", out, *extra)
        assert r.exit_code == 0, r.output
        data.append(out.read_bytes())
    assert data[0] == data[1] == data[2]
    doc = json.loads(data[0])
    assert doc["mission"]["paths"] == PATHS and len(doc["legs"]) == 2
    assert doc["legs"][1]["composable"]["candidates"][0]["trials"] > 0


def test_local_cluster_workers_one_numba_thread_and_reused_runner(loaded, plan2,
                                                                  local_engine):
    from navtool.io.dask_engine import DaskEngine

    plan, rate, legs = loaded
    assert isinstance(local_engine, DaskEngine) and local_engine.slots == 2
    opts = local_engine.certify_options(len(legs))
    assert opts["window"] == 8 and opts["chunk"] == 256 * 2 // 4
    # a decided run stops at its first deciding block, however much was in flight;
    # two certify calls on one engine (as `plan --require` makes them) both match
    certs = []
    for options in ({"paths": 4096, "seed": 3, "require": 0.5},
                    {"paths": 1024, "seed": 4, "require": 0.99}):
        ref = _reference(loaded, **options)
        runner = local_engine.runner(legs, plan2.read_bytes())
        certs.append(certify(legs, plan["start"], control_rate=rate, runner=runner,
                             **opts, **options))
        assert json.dumps(certs[-1].to_json()) == ref
    assert certs[0].decision == "PASS" and certs[0].paths == 256  # 8 blocks were in flight
    info = list(local_engine.worker_info.values())
    assert len(info) == 2 and all(w["numba_threads"] == 1 for w in info)
    assert len({w["pid"] for w in info} | {os.getpid()}) == 3  # two other processes


def test_progress_follows_finished_pieces(loaded, plan2, local_engine):
    plan, rate, legs = loaded
    calls = []
    certify(legs, plan["start"], control_rate=rate, paths=PATHS, seed=2,
            runner=local_engine.runner(legs, plan2.read_bytes()),
            progress=lambda done, total: calls.append((done, total)),
            **local_engine.certify_options(len(legs)))
    done = [c[0] for c in calls]
    assert done == sorted(done) and calls[-1][0] == calls[-1][1]
    # one round, but an update per finished piece (8 end-to-end blocks + candidates)
    assert len(set(done)) >= 8


def test_remote_scheduler_same_bytes_and_env_variable(plan2, remote, tmp_path):
    outs = []
    for i, (args, env) in enumerate([(("--engine", "threads", "--workers", 1), None),
                                     (("--scheduler", remote), None),
                                     ((), {"NAVTOOL_SCHEDULER": remote,
                                           "NAVTOOL_ENGINE": "auto"})]):
        out = tmp_path / f"r{i}" / "c.json"
        r = run("-q", "certify", plan2, "--paths", PATHS, "--seed", 8, "--require", 0.9,
                "--no-grid", "-o", out, *args, env=env)
        assert r.exit_code in (0, 3, 4), r.output
        outs.append(out.read_bytes())
    assert outs[0] == outs[1] == outs[2]


def test_killing_a_worker_mid_run_changes_nothing(loaded, plan2, remote):
    from navtool.io.dask_engine import DaskEngine

    plan, rate, legs = loaded
    options = {"paths": 4096, "seed": 11}  # two rounds of 8 blocks on two workers
    ref = _reference(loaded, **options)
    engine = DaskEngine.connect(remote)
    killed = []

    def progress(done, total):
        if done == 0 or killed:
            return
        busy = [w for w, keys in engine.client.processing().items()
                if keys and w in engine.worker_info]
        victim = engine.worker_info[(busy or list(engine.worker_info))[0]]["pid"]
        os.kill(victim, signal.SIGKILL)
        killed.append(victim)

    try:
        before = set(engine.client.nthreads())
        cert = certify(legs, plan["start"], control_rate=rate,
                       runner=engine.runner(legs, plan2.read_bytes()), progress=progress,
                       **engine.certify_options(len(legs)), **options)
        engine.client.wait_for_workers(2, timeout=120)  # the nanny restarts the worker
        after = set(engine.client.nthreads())
    finally:
        engine.close()
    assert killed
    with pytest.raises(ProcessLookupError):
        os.kill(killed[0], 0)
    assert before != after  # the killed worker is gone; a new one took its place
    assert json.dumps(cert.to_json()) == ref


def test_tables_build_on_dask_writes_the_same_catalog(remote, tmp_path):
    from navtool.io.catalog_file import Catalog

    dirs = [tmp_path / "threads", tmp_path / "dask"]
    for d, args in zip(dirs, (("--engine", "threads"), ("--scheduler", remote)), strict=True):
        r = run("-q", "tables", "build", "--only", "si1-c0-*", "--tables", d, *args)
        assert r.exit_code == 0, r.output
    assert (dirs[0] / "catalog.json").read_bytes() == (dirs[1] / "catalog.json").read_bytes()
    a, b = Catalog.open(dirs[0]), Catalog.open(dirs[1])
    assert [e.id for e in a.entries] == ["si1-c0-e0p025", "si1-c0-e0p05"]
    for e in a.entries:
        ta, tb = a.load(e.id, e.sha256), b.load(e.id, e.sha256)
        assert np.array_equal(ta.g, tb.g) and np.array_equal(ta.control, tb.control)
        assert ({k: v for k, v in ta.meta.items() if "seconds" not in k}
                == {k: v for k, v in tb.meta.items() if "seconds" not in k})


def test_engine_errors_are_one_line(plan2, tmp_path, monkeypatch):
    import navtool.io.dask_engine as de

    monkeypatch.setattr(de, "CONNECT_TIMEOUT", 1.0)
    out = tmp_path / "c.json"
    port = _free_port()
    r = run("certify", plan2, "--paths", 256, "--scheduler", f"127.0.0.1:{port}", "-o", out)
    assert r.exit_code == 1, r.output
    assert f"cannot reach the Dask scheduler at tcp://127.0.0.1:{port}" in r.output
    assert "Traceback" not in r.output and not out.exists()
    for args in (("--scheduler", "not an address"), ("--scheduler", "host:99999"),
                 ("--engine", "threads", "--scheduler", "127.0.0.1:8786"),
                 ("--scheduler", "127.0.0.1:8786", "--workers", 2),
                 ("--engine", "cluster")):
        r = run("certify", plan2, "-o", out, *args)
        assert r.exit_code == 2, (args, r.output)
    # --engine threads on the command line wins over $NAVTOOL_SCHEDULER
    r = run("-q", "certify", plan2, "--paths", 256, "--no-grid", "-o", out, "--engine",
            "threads", env={"NAVTOOL_SCHEDULER": f"127.0.0.1:{port}"})
    assert r.exit_code == 0, r.output


def test_sigterm_on_the_dask_engine_keeps_a_checkpoint(plan2, tmp_path):
    out = tmp_path / "c.json"
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    # the workers' scratch folders go under TMPDIR: a plan file there means they run
    env = dict(os.environ, NAVTOOL_ENGINE="dask", TMPDIR=str(scratch))
    proc = subprocess.Popen([sys.executable, "-m", "navtool.cli.main", "-q", "certify",
                             str(plan2), "--paths", "400000", "--no-grid", "--workers", "2",
                             "-o", str(out)], stderr=subprocess.PIPE, text=True,
                            cwd=tmp_path, env=env, start_new_session=True)
    try:
        deadline = time.monotonic() + 90
        while not list(scratch.glob("**/navtool-plans/*.plan.json")):
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.2)
        time.sleep(1.0)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=90)
    finally:
        _stop(proc)
    assert proc.returncode == 143, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert lines and lines[-1].startswith("navtool: interrupted (SIGTERM)"), err
    cp = out.with_name("c.checkpoint.json")
    assert cp.is_file() and not out.exists()
    assert json.loads(cp.read_text())["status"] == "interrupted"


def test_a_worker_with_other_tables_names_the_table(loaded, plan2, tmp_path, local_engine):
    from navtool.errors import TableError
    from navtool.io import dask_engine as de
    from navtool.io.catalog_file import default_tables_dir

    catalog = json.loads((default_tables_dir() / "catalog.json").read_text())
    used = json.loads(plan2.read_text())["legs"][0]["table"]["id"]
    for entry in catalog["tables"]:
        if entry["id"] == used:
            entry["sha256"] = "0" * 64  # this worker's catalog holds another table
    other = tmp_path / "other"
    other.mkdir()
    (other / "catalog.json").write_text(json.dumps(catalog))
    data = plan2.read_bytes()
    key = de.plan_key(data, str(other))
    plugin = de.PlanPlugin(key, data, str(other))
    plugin.setup(None)
    try:
        with pytest.raises(TableError, match=used):
            de.worker_legs(key)
    finally:
        plugin.teardown(None)
    with pytest.raises(de.EngineError, match="was not given plan"):
        de.worker_legs(key)
    # through the cluster: the workers' error comes back as one line naming them
    plan, rate, legs = loaded
    runner = local_engine.runner(legs, data, other)
    with pytest.raises(de.EngineError, match=f"the Dask worker tcp://127.0.0.1:.* cannot "
                                             f"load the plan: .*{used}"):
        certify(legs, plan["start"], control_rate=rate, paths=256, seed=1, runner=runner)


def test_plan_require_on_a_local_cluster_gives_the_threads_verdict(plan2, local_engine):
    """plan --require's rounds run on the engine: same plan and certificate bytes."""
    mission = plan2.with_name("two_legs.toml")
    docs = []
    for engine in (ThreadEngine(1), local_engine):
        result = navtool.plan(mission, require=0.9, paths=512, seed=3, rounds=2,
                              engine=engine)
        cert = dict(result.certificate.data)
        cert.pop("selection", None)  # its rounds record wall-clock seconds
        docs.append((result.to_json(), json.dumps(cert, sort_keys=True)))
    assert docs[0] == docs[1]
    assert json.loads(docs[0][1])["mission"]["decision"] in ("PASS", "FAIL", "UNDECIDED")
