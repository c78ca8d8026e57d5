"""Faults: nothing lost, nobody in (issue 16).

Signals at each stage of ``climbopt run`` (the small fixture; a subprocess signalled when
``$CLIMBOPT_STAGE_FILE`` names the stage), a killed run's tracking helper, a killed sweep driver
and ``--resume``, concurrent first starts on a fresh store, an unwritable store, a full disk,
output paths and the compiler's command line. Bad spec inputs: tests/cli/test_bad_input.py."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from climbopt.testing.fixtures import PAPER_SETS, PAPER_TOML, cli_sets

pytestmark = pytest.mark.faults  # the fault suite (.ci/run also runs its slow part)

ROOT = Path(__file__).resolve().parents[2]
NOMINAL = str(ROOT / "runs" / "paper" / "nominal.toml")
SMALL = ["--set", "phases.segments=3", "--set", "task.jump_height=0.04",
         "--set", "task.stride_time=0.14", *cli_sets(PAPER_SETS)]
CLI = [sys.executable, "-m", "climbopt.cli"]


def _env(tmp_path, **extra):
    env = {**os.environ, "MLFLOW_TRACKING_URI": f"sqlite:///{tmp_path / 'mlflow.db'}",
           "CLIMBOPT_STAGE_FILE": str(tmp_path / "stages"), **extra}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "plugins"), str(ROOT),
                                         env.get("PYTHONPATH", "")])
    return env


def _stages(tmp_path) -> list[str]:
    try:
        return (tmp_path / "stages").read_text().split()
    except FileNotFoundError:
        return []


def _signal_at(tmp_path, stage: str, sig: int, args=(), delay: float = 0.0, timeout=180,
               then: tuple[str, int, float] | None = None):
    """Run ``climbopt run`` and send ``sig`` as soon as it begins ``stage`` (and, with
    ``then = (stage2, sig2, delay2)``, ``sig2`` once it begins ``stage2``); (exit code,
    stderr, stages seen)."""
    out = tmp_path / "run"
    p = subprocess.Popen([*CLI, "run", NOMINAL, *SMALL, *args, "--out", str(out)],
                         env=_env(tmp_path), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, cwd=tmp_path)
    plan = [(stage, sig, delay), *([then] if then else [])]
    t0 = time.time()
    while p.poll() is None and time.time() - t0 < timeout and plan:
        if plan[0][0] in _stages(tmp_path):
            time.sleep(plan[0][2])
            p.send_signal(plan.pop(0)[1])
        time.sleep(0.005)
    _, err = p.communicate(timeout=60)
    assert not plan, f"stage {plan[0][0]!r} never began: {_stages(tmp_path)}; {err}"
    return p.returncode, err, _stages(tmp_path)


def _mlflow_statuses(tmp_path, wait: float = 0.0) -> list[str]:
    """Statuses of every run in the store (waiting up to ``wait`` s for none to be RUNNING)."""
    db = tmp_path / "mlflow.db"
    deadline = time.time() + wait
    while True:
        try:
            con = sqlite3.connect(db, timeout=30)
            try:
                st = [r[0] for r in con.execute("select status from runs")]
            finally:
                con.close()
        except sqlite3.OperationalError:
            st = []
        if time.time() >= deadline or (st and "RUNNING" not in st):
            return st
        time.sleep(0.25)


def _summary(folder: Path) -> dict:
    return json.loads((folder / "summary.json").read_text())


def _killed_run_checks(tmp_path, code, err, stage):
    s = _summary(tmp_path / "run")
    assert code == 3, err
    assert s["status"] == "killed" and s["complete"] is False, s.get("message")
    assert "Traceback" not in err, err
    assert _mlflow_statuses(tmp_path, wait=20) == ["KILLED"]
    said = s["message"].rsplit(" during ", 1)[-1]
    order = ["build", "solve", "resimulate", "sensitivity", "figures", "save", "logging"]
    assert order.index(said) >= order.index(stage), s["message"]
    # nothing computed after the stage it names
    if order.index(said) <= order.index("resimulate"):
        assert not (tmp_path / "run" / "trajectory.png").exists()
    if said == "build":
        assert not (tmp_path / "run" / "solution.npz").exists()
    return s


@pytest.mark.parametrize("stage,sig", [
    pytest.param("build", signal.SIGINT, marks=pytest.mark.slow, id="build-int"),
    pytest.param("resimulate", signal.SIGINT, id="resimulate-int"),  # CVODES swallows it
    pytest.param("figures", signal.SIGTERM, id="figures-term"),
    pytest.param("logging", signal.SIGINT, marks=pytest.mark.slow, id="logging-int")])
def test_signal_at_a_stage_ends_killed(tmp_path, stage, sig):
    code, err, _ = _signal_at(tmp_path, stage, sig)
    s = _killed_run_checks(tmp_path, code, err, stage)
    assert s.get("resim_error_m", 0) < 1e300  # never CVODES's swallowed interrupt as a figure


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["int", "term"])
def test_signal_while_the_sensitivities_run_in_worker_processes(tmp_path, sig, monkeypatch):
    """The sensitivities' rebuilds run in worker processes (forced: this NLP is small enough
    for one): a signal then still ends the run killed (exit 3, no traceback), with no
    sensitivities written."""
    monkeypatch.setenv("CLIMBOPT_SENSITIVITY_WORKERS", "2")
    code, err, _ = _signal_at(tmp_path, "sensitivity", sig, delay=1.0)
    s = _killed_run_checks(tmp_path, code, err, "sensitivity")
    assert "during sensitivity" in s["message"]
    assert "dobjective_d" not in s


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["int", "term"])
def test_signal_inside_ipopt_is_killed_not_failed(tmp_path, sig):
    """IPOPT catches the interrupt (NonIpopt_Exception_Thrown); the run still ends killed."""
    code, err, stages = _signal_at(tmp_path, "solve", sig, ["--set", "phases.segments=40"],
                                   delay=1.5)
    s = _killed_run_checks(tmp_path, code, err, "solve")
    assert "during solve" in s["message"]
    assert [s for s in stages if s != "ending"][-1] == "solve"  # nothing re-simulated, drawn


@pytest.mark.parametrize("first,second,delay", [
    pytest.param("build", signal.SIGTERM, 0.2, id="build-then-term"),
    pytest.param("figures", signal.SIGINT, 0.0, marks=pytest.mark.slow, id="figures-then-int")])
def test_second_signal_while_logging_the_killed_run(tmp_path, first, second, delay):
    """A second signal while the run records itself killed (its summary, then its MLflow run,
    whose helper may still be opening the store) still ends it killed: exit 3, no traceback,
    the MLflow run KILLED (not lost, not RUNNING)."""
    code, err, stages = _signal_at(tmp_path, first, signal.SIGINT,
                                   then=("ending", second, delay))
    _killed_run_checks(tmp_path, code, err, first)
    assert "ending" in stages


def _read_with_timeout(stream, seconds: float) -> bool:
    """True if ``stream`` reaches EOF within ``seconds`` (nobody else holds its write end)."""
    done = threading.Event()

    def read():
        stream.read()
        done.set()

    threading.Thread(target=read, daemon=True).start()
    return done.wait(seconds)


def test_sigkill_of_a_run_ends_its_mlflow_run_killed_and_frees_its_pipes(tmp_path):
    """The tracking helper holds neither the caller's stdout nor the caller's socket end: a
    pipe reader ends with the caller, and the MLflow run ends KILLED."""
    p = subprocess.Popen([*CLI, "run", NOMINAL, *SMALL, "--out", str(tmp_path / "run")],
                         env=_env(tmp_path), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         cwd=tmp_path)
    t0 = time.time()
    while "solve" not in _stages(tmp_path) and time.time() - t0 < 60:
        time.sleep(0.005)
    p.send_signal(signal.SIGKILL)
    p.wait(30)
    assert _read_with_timeout(p.stdout, 10) and _read_with_timeout(p.stderr, 10)
    s = _summary(tmp_path / "run")
    assert s["status"] == "killed" and s["complete"] is False
    assert _mlflow_statuses(tmp_path, wait=30) == ["KILLED"]


@pytest.mark.slow
def test_run_interrupted_before_the_run_starts_exits_3_without_traceback(tmp_path):
    p = subprocess.Popen([*CLI, "run", NOMINAL, *SMALL, "--out", str(tmp_path / "run")],
                         env=_env(tmp_path), stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    time.sleep(1.0)  # importing, reading the spec
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 3 and "Traceback" not in err, err
    if (tmp_path / "run" / "summary.json").exists():
        assert _summary(tmp_path / "run")["status"] == "killed"


# -- sweeps ------------------------------------------------------------------------------------
def _sweep_spec(tmp_path, n=4):
    p = tmp_path / "s.toml"
    heights = ", ".join(f"{0.03 + 0.005 * i:.3f}" for i in range(n))
    p.write_text('[experiment]\nname = "faults"\n[task]\nstride_time = 0.14\n'
                 f'[phases]\nsegments = 3\n[sweep]\n"task.jump_height" = [{heights}]\n'
                 'continuation = false\n' + PAPER_TOML)
    return p


def _pool_processes(session: int) -> list[str]:
    """Live loky workers and resource trackers in a session (zombies are already dead)."""
    ps = subprocess.run(["ps", "-o", "stat=,args=", "-s", str(session)], capture_output=True,
                        text=True).stdout.splitlines()
    return [line for line in ps if not line.startswith("Z") and
            ("popen_loky" in line or "resource_tracker" in line)]


@pytest.mark.slow
def test_sigkill_of_a_sweep_driver_then_resume(tmp_path):
    """Killed outright: the parent run ends KILLED (its watcher), the workers stop; --resume
    finishes the sweep and every point has its MLflow run."""
    spec, out = _sweep_spec(tmp_path, 6), tmp_path / "sw"
    env = _env(tmp_path)
    p = subprocess.Popen([*CLI, "sweep", str(spec), "--out", str(out), "--jobs", "2"],
                         env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         cwd=tmp_path, start_new_session=True)
    t0 = time.time()
    while time.time() - t0 < 120 and len(list(out.glob("point-*/summary.json"))) < 2:
        time.sleep(0.05)
    p.send_signal(signal.SIGKILL)
    p.wait(30)
    # the workers die with it, mid-solve, and so do loky's resource trackers (on EOF)
    deadline, left = time.time() + 3, ["?"]
    while time.time() < deadline and left:
        time.sleep(0.25)
        left = _pool_processes(p.pid)
    assert not left, left
    st = _mlflow_statuses(tmp_path, wait=30)
    assert "RUNNING" not in st and "KILLED" in st, st
    # no worker goes on solving
    deadline = time.time() + 30
    while time.time() < deadline:
        left = subprocess.run(["pgrep", "-s", str(p.pid)], capture_output=True, text=True)
        if not left.stdout.strip():
            break
        time.sleep(0.5)
    assert not left.stdout.strip(), left.stdout
    r = subprocess.run([*CLI, "sweep", str(spec), "--out", str(out), "--jobs", "2",
                        "--resume"], env=env, capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    from climbopt.tracking.store import client

    c = client(env["MLFLOW_TRACKING_URI"])
    exp = c.get_experiment_by_name("faults")
    runs = c.search_runs([exp.experiment_id])
    names = {r.data.tags.get("mlflow.runName") for r in runs}
    for folder in out.glob("point-*"):
        if folder.is_dir() and ".attempt-" not in folder.name:
            assert f"{out.name}/{folder.name}" in names, folder.name
    assert all(r.info.status != "RUNNING" for r in runs)


@pytest.mark.slow
def test_ctrl_c_of_a_sweep_leaves_no_run_running(tmp_path):
    spec, out = _sweep_spec(tmp_path, 6), tmp_path / "sw"
    p = subprocess.Popen([*CLI, "sweep", str(spec), "--out", str(out), "--jobs", "2"],
                         env=_env(tmp_path), stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True, cwd=tmp_path,
                         start_new_session=True)
    t0 = time.time()
    while time.time() - t0 < 120 and len(list(out.glob("point-*/summary.json"))) < 2:
        time.sleep(0.05)
    os.killpg(p.pid, signal.SIGINT)  # as a terminal does: the whole group
    _, err = p.communicate(timeout=120)
    assert p.returncode == 3, err
    st = _mlflow_statuses(tmp_path, wait=10)
    assert st and "RUNNING" not in st, st


# -- the store ---------------------------------------------------------------------------------
def test_concurrent_first_starts_on_a_fresh_store(tmp_path):
    """Three processes open a store that does not exist yet: all succeed (the creation and
    migration are serialised by a lock beside the db)."""
    uri = f"sqlite:///{tmp_path / 'fresh' / 'mlflow.db'}"
    code = ("import sys; from climbopt.tracking.store import TrackedRun; "
            "r = TrackedRun('race', run_name=sys.argv[1]); r.end('FINISHED')")
    env = _env(tmp_path, MLFLOW_TRACKING_URI=uri)
    procs = [subprocess.Popen([sys.executable, "-c", code, f"r{i}"], env=env,
                              stderr=subprocess.PIPE, text=True) for i in range(3)]
    errs = [p.communicate(timeout=180)[1] for p in procs]
    assert [p.returncode for p in procs] == [0] * 3, errs
    assert uri.endswith("mlflow.db")
    con = sqlite3.connect(tmp_path / "fresh" / "mlflow.db")
    assert sorted(r[0] for r in con.execute("select name from runs")) == ["r0", "r1", "r2"]


def _read_only_dir(tmp_path) -> Path:
    """A read-only bind mount (root ignores permission bits), or a skip saying why not."""
    src, ro = tmp_path / "src", tmp_path / "ro"
    src.mkdir()
    ro.mkdir()
    r = subprocess.run(["mount", "--bind", str(src), str(ro)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot bind-mount here: {r.stderr.strip()}")
    r = subprocess.run(["mount", "-o", "remount,bind,ro", str(ro)], capture_output=True,
                       text=True)
    if r.returncode != 0:
        subprocess.run(["umount", str(ro)])
        pytest.skip(f"cannot remount read-only: {r.stderr.strip()}")
    return ro


def test_unwritable_store_fails_fast_then_climbopt_log(tmp_path):
    ro = _read_only_dir(tmp_path)
    try:
        env = _env(tmp_path, MLFLOW_TRACKING_URI=f"sqlite:///{ro / 'mlflow.db'}")
        t0 = time.time()
        r = subprocess.run([*CLI, "run", NOMINAL, *SMALL, "--no-figures", "--out",
                            str(tmp_path / "run")], env=env, capture_output=True, text=True,
                           cwd=tmp_path)
        assert time.time() - t0 < 60
        assert r.returncode == 0 and "cannot be written" in r.stderr, r.stderr
        assert "Traceback" not in r.stderr
        s = _summary(tmp_path / "run")
        assert s["complete"] is True and s["status"] == "optimal" and "tracking_error" in s
        r = subprocess.run([*CLI, "log", str(tmp_path / "run")], env=_env(tmp_path),
                           capture_output=True, text=True, cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        assert _mlflow_statuses(tmp_path) == ["FINISHED"]
        assert _summary(tmp_path / "run")["mlflow_run_id"]
    finally:
        subprocess.run(["umount", str(ro)])


def test_ui_on_an_unwritable_store_is_exit_2_at_once(tmp_path, capsys):
    from climbopt.cli import main
    from climbopt.tracking.ui import free_port

    ro = _read_only_dir(tmp_path)
    try:
        t0 = time.time()
        assert main(["ui", "--store", f"sqlite:///{ro / 'mlflow.db'}",
                     "--port", str(free_port())]) == 2
        assert time.time() - t0 < 20
        err = capsys.readouterr().err
        assert "--store" in err and "cannot be written" in err and "Traceback" not in err, err
    finally:
        subprocess.run(["umount", str(ro)])


def test_full_disk_is_reported_and_nothing_is_half_written(tmp_path):
    small = tmp_path / "small"
    small.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=48k", "tmpfs", str(small)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    try:
        r = subprocess.run([*CLI, "run", NOMINAL, *SMALL, "--out", str(small / "run")],
                           env=_env(tmp_path), capture_output=True, text=True, cwd=tmp_path)
        assert r.returncode == 3, r.stderr
        assert "not written" in r.stderr and "Traceback" not in r.stderr, r.stderr
        for f in (small / "run").iterdir():
            assert f.stat().st_size > 0 or f.name == "ipopt.log", f  # never a 0-byte file
            assert not f.name.startswith("."), f  # no temporary file left
        s = _summary(small / "run")
        assert s["complete"] is False
        assert _mlflow_statuses(tmp_path, wait=10) != []  # the MLflow run is written
    finally:
        subprocess.run(["umount", str(small)])


# -- paths -------------------------------------------------------------------------------------
@pytest.mark.parametrize("where", ["under-a-file", "proc", "read-only"])
def test_out_that_cannot_be_written_is_exit_2(tmp_path, where, capsys):
    from climbopt.cli import main

    os.environ["MLFLOW_TRACKING_URI"] = f"sqlite:///{tmp_path / 'mlflow.db'}"
    ro = None
    try:
        if where == "under-a-file":
            (tmp_path / "f").write_text("x")
            out = tmp_path / "f" / "run"
        elif where == "proc":
            out = Path("/proc/climbopt-run")
        else:
            ro = _read_only_dir(tmp_path)
            out = ro / "run"
        assert main(["run", NOMINAL, *SMALL, "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert "--out" in err and "Traceback" not in err
        assert not out.exists() and not (tmp_path / "mlflow.db").exists()
    finally:
        del os.environ["MLFLOW_TRACKING_URI"]
        if ro is not None:
            subprocess.run(["umount", str(ro)])


def test_compiler_command_is_an_argument_list(tmp_path):
    """A quote, ``$(...)`` or ``;`` in the cache path reaches the compiler as one argument."""
    from climbopt_plugins.backends import codegen

    folder = tmp_path / "it's \"$(touch PWNED1)\"; touch PWNED2; '"
    folder.mkdir()
    fake = tmp_path / "cc.py"  # a compiler that writes its -o target
    fake.write_text("import sys\nopen(sys.argv[sys.argv.index('-o') + 1], 'w').write('so')\n")
    cc = tmp_path / "cc"
    cc.write_text(f"#!/bin/sh\nexec {sys.executable} {fake} \"$@\"\n")
    cc.chmod(0o755)
    cfile, so, lock = folder / "x.c", folder / "x.so", folder / "x.lock"
    cfile.write_text("int x;")
    lock.write_text("")
    job = codegen._command(str(cc), cfile, so)
    assert isinstance(job, list) and str(cfile) in job
    codegen._run_jobs([job], background=False)
    assert so.read_text() == "so"
    assert not cfile.exists() and not lock.exists()
    assert not list(tmp_path.rglob("PWNED*")) and not list(Path.cwd().glob("PWNED*"))


def test_log_refuses_a_folder_whose_experiment_name_escapes(tmp_path, monkeypatch, capsys):
    """``climbopt log`` reads the experiment name from the folder: it is checked like a spec's,
    and the store keeps artifacts under its own root whatever it is given."""
    from climbopt.cli import main
    from climbopt.tracking.store import client, experiment_id

    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    run = tmp_path / "run"
    run.mkdir()
    (run / "summary.json").write_text(json.dumps(
        {"status": "optimal", "spec": {"experiment": {"name": "../../escape"}}}))
    assert main(["log", str(run)]) == 2
    assert "experiment.name" in capsys.readouterr().err
    for name in ("../x", "/abs", "a/b"):
        with pytest.raises(ValueError):
            experiment_id(client(uri), name)
    assert not (tmp_path / "escape").exists() and not Path("/abs").exists()
