"""Tracking that loses nothing: a 16-point parallel sweep into sqlite and into an `mlflow server`,
a worker killed mid-sweep, resume by spec hash, the same spec solved twice."""

from __future__ import annotations

import csv
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from climbopt.problem.resolve import validate
from climbopt.studies.executor import RenewingPool, is_worker_death
from climbopt.studies.sweep import exit_code, run_sweep
from climbopt.studies.sweep_plan import plan
from climbopt.testing.faults import answer, die, die_on
from climbopt.testing.fixtures import PAPER_TABLES, PAPER_TOML
from climbopt.tracking.store import client

BASE = {"task": {"stride_time": 0.14}, "phases": {"segments": 3}, **PAPER_TABLES}
METRICS = ("cot", "iterations", "solve_seconds", "build_seconds", "max_violation",
           "resim_error_m", "resim_error_rad", "impact_error", "flight_fraction")


def _plan(name, heights, workers=2):
    return plan({**BASE, "experiment": {"name": name},
                 "sweep": {"task.jump_height": heights}}, workers=workers)


def _children(c, parent_id, exp_name):
    exp = c.get_experiment_by_name(exp_name)
    runs = c.search_runs([exp.experiment_id], max_results=1000)
    return [r for r in runs if r.data.tags.get("mlflow.parentRunId") == parent_id]


def _parent_ids(c, exp_name):
    exp = c.get_experiment_by_name(exp_name)
    runs = c.search_runs([exp.experiment_id], max_results=1000,
                         order_by=["attributes.start_time ASC"])
    return [r.info.run_id for r in runs if r.data.tags.get("climbopt.kind") == "sweep"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def mlflow_server(tmp_path):
    """An `mlflow server` on loopback with its own sqlite store and served artifacts."""
    port = _free_port()
    env = {**os.environ, "MLFLOW_SERVER_ENABLE_JOB_EXECUTION": "false"}
    proc = subprocess.Popen(
        [str(Path(sys.executable).with_name("mlflow")), "server", "--host", "127.0.0.1",
         "--port", str(port), "--workers", "1",
         "--backend-store-uri", f"sqlite:///{tmp_path / 'server.db'}",
         "--artifacts-destination", str(tmp_path / "server-artifacts")],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    url = f"http://127.0.0.1:{port}"
    deadline = time.time() + 90
    while True:
        try:
            with urllib.request.urlopen(url + "/health", timeout=2) as r:
                if r.status == 200:
                    break
        except OSError:
            pass
        if time.time() > deadline or proc.poll() is not None:
            os.killpg(proc.pid, signal.SIGKILL)
            pytest.fail("mlflow server did not start")
        time.sleep(0.5)
    yield url
    os.killpg(proc.pid, signal.SIGTERM)
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)


def test_sqlite_store_uses_wal(tmp_path):
    client(f"sqlite:///{tmp_path / 'm.db'}")
    con = sqlite3.connect(tmp_path / "m.db")
    assert con.execute("PRAGMA journal_mode").fetchone()[0].lower() == "wal"


@pytest.mark.parametrize("store", ["sqlite", "server"])
def test_sixteen_point_sweep_logs_every_point(store, tmp_path, monkeypatch, request):
    uri = (f"sqlite:///{tmp_path / 'mlflow.db'}" if store == "sqlite"
           else request.getfixturevalue("mlflow_server"))
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    heights = [round(0.030 + 0.001 * i, 3) for i in range(16)]
    rows, _ = run_sweep(_plan("sixteen", heights), tmp_path / "sweep", jobs=2)
    assert exit_code(rows) == 0 and len(rows) == 16
    c = client(uri)
    (parent,) = _parent_ids(c, "sixteen")
    kids = _children(c, parent, "sixteen")
    assert len(kids) == 16
    for k in kids:
        assert all(m in k.data.metrics for m in METRICS), set(METRICS) - set(k.data.metrics)
        arts = {a.path for a in c.list_artifacts(k.info.run_id)}
        assert {"summary.json", "solution.npz", "ipopt.log"} <= arts
    got = sorted(float(k.data.params["task.jump_height"]) for k in kids)
    assert got == heights


def test_killed_worker_is_recorded_and_the_sweep_resumes(tmp_path, monkeypatch):
    """A point that kills its worker (twice: once retried) is recorded killed; every other point
    finishes; the same sweep again solves only that point (checked by MLflow run counts)."""
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    pl = _plan("resume", [0.03, 0.035, 0.04, 0.045])
    victim = pl.points[1]
    out = tmp_path / "sweep"
    rows, _ = run_sweep(pl, out, jobs=2, point_fn=die_on({victim.spec.hash()}))
    by = {int(r["index"]): r for r in rows}
    assert by[1]["status"] == "killed" and by[1]["worker_deaths"] == 2
    assert all(by[i]["status"] == "optimal" for i in (0, 2, 3))
    assert exit_code(rows) == 3
    rows2, _ = run_sweep(_plan("resume", [0.03, 0.035, 0.04, 0.045]), out, jobs=2, resume=True)
    assert [r["status"] for r in rows2] == ["optimal"] * 4
    assert [r["resumed"] for r in rows2] == [True, False, True, True]
    assert exit_code(rows2) == 0
    c = client(uri)
    first, second = _parent_ids(c, "resume")
    assert len(_children(c, first, "resume")) == 4
    assert len(_children(c, second, "resume")) == 1  # only the killed point solved again
    for r0, r1 in zip(rows, rows2):
        if r0["status"] == "optimal":
            assert r0["cot"] == r1["cot"]
    with open(out / "sweep.csv") as fh:
        assert len(list(csv.DictReader(fh))) == 4


def _loky_workers(pid: int) -> list[int]:
    out = []
    for child in subprocess.run(["pgrep", "-P", str(pid)], capture_output=True,
                                text=True).stdout.split():
        try:
            cmd = Path(f"/proc/{child}/cmdline").read_text()
        except OSError:
            continue
        if "popen_loky_posix" in cmd:
            out.append(int(child))
    return out


def test_a_pool_broken_by_a_death_takes_the_next_point():
    """The race that CI once hit: a point finishes, and its continuation child is submitted after
    another worker died but before that death was seen. The submission must go to a fresh pool,
    not raise the broken pool's error."""
    pool = RenewingPool(None, 1)
    fut, gen = pool.submit(die)
    exc = fut.exception(timeout=60)
    assert exc is not None and is_worker_death(exc)
    fut2, gen2 = pool.submit(answer, 7)  # the death not yet handled: the pool is broken
    assert fut2.result(timeout=60) == 7
    assert gen2 == gen + 1
    pool.renew_after(gen)  # seeing the death afterwards must not replace the fresh pool
    assert pool.generation == gen2
    pool.shutdown()


def test_external_sigkill_of_a_worker_loses_no_point(tmp_path):
    """SIGKILL one worker of a running `climbopt sweep`: the points in flight are solved again
    (each alone) and every point ends with a status (exit 0)."""
    spec = tmp_path / "s.toml"
    # a solve is fast (0.1 s at 4 segments), so the sweep holds points that take longer (10
    # segments; 0.10-0.13 m end infeasible after 100-300 iterations): the kill lands mid-sweep
    spec.write_text('[experiment]\nname = "sigkill"\n[task]\nstride_time = 0.14\n'
                    '[phases]\nsegments = 10\n'
                    '[sweep]\n"task.jump_height" = [0.04, 0.05, 0.10, 0.11, 0.12, 0.13]\n'
                    + PAPER_TOML)
    env = {**os.environ, "MLFLOW_TRACKING_URI": f"sqlite:///{tmp_path / 'mlflow.db'}"}
    proc = subprocess.Popen([sys.executable, "-m", "climbopt.cli", "sweep", str(spec), "--out",
                             str(tmp_path / "out"), "--jobs", "2"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while not _loky_workers(proc.pid) and time.time() < deadline and proc.poll() is None:
        time.sleep(0.1)
    time.sleep(0.5)  # let the worker get into a solve
    workers = _loky_workers(proc.pid)
    assert workers, "no loky worker found"
    os.kill(workers[0], signal.SIGKILL)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    with open(tmp_path / "out" / "sweep.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 6
    assert all(r["status"] in ("optimal", "infeasible", "max_iterations") for r in rows), rows
    assert sum(int(r["worker_deaths"]) for r in rows) >= 1


def test_same_spec_twice_gives_the_same_cot():
    from climbopt.runs.problem import Problem

    spec = validate({**BASE, "task": {"stride_time": 0.14, "jump_height": 0.04}})
    a = Problem(spec).solve({"print_level": 0}).summary["cot"]
    b = Problem(spec).solve({"print_level": 0}).summary["cot"]
    assert abs(a - b) <= 1e-9 * abs(a)


def test_background_run_logs_in_order_and_reports_errors(tmp_path):
    """The run's tracking process: params, metrics, artifacts and end land in the store."""
    from climbopt.tracking.background import BackgroundRun

    uri = f"sqlite:///{tmp_path / 'bg.db'}"
    run = BackgroundRun("background", run_name="r", tags={"t": "1"}, uri=uri)
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "x.txt").write_text("x")
    run.log({"p": 1}, {"cot": 2.5}, {"status": "optimal"})
    run.artifacts(tmp_path / "a")
    run.end("FINISHED")
    c = client(uri)
    r = c.get_run(run.run_id)
    assert r.info.status == "FINISHED" and r.data.metrics["cot"] == 2.5
    assert r.data.params["p"] == "1" and r.data.tags["t"] == "1"
    assert [a.path for a in c.list_artifacts(run.run_id)] == ["x.txt"]
    bad = BackgroundRun("background", uri="nosuchscheme://x")
    with pytest.raises(RuntimeError, match="MLflow tracking failed"):
        bad.log({}, {"cot": 1.0}, {})
