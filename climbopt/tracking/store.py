"""MLflow tracking: every run is an MLflow run.

Default store: an embedded sqlite database ``runs/mlflow.db`` under the current directory, each
experiment's artifacts under ``runs/mlartifacts/<experiment>``; ``MLFLOW_TRACKING_URI``
overrides it (for example an ``mlflow server``). The store is created and migrated before any
run touches it. Metrics, params and tags go in one ``log_batch`` each (per-step logging costs
seconds a run).
"""

from __future__ import annotations

import math
import os
import subprocess
import time
from pathlib import Path
from typing import Any

MLFLOW_STATUS = {"optimal": "FINISHED", "infeasible": "FINISHED", "max_iterations": "FINISHED",
                 "failed": "FAILED", "killed": "KILLED"}


def tracking_uri(root: Path | None = None) -> str:
    uri = os.environ.get("MLFLOW_TRACKING_URI")
    if uri:
        return uri
    root = Path(root or Path.cwd())
    return f"sqlite:///{(root / 'runs' / 'mlflow.db').resolve()}"


def _is_local_sqlite(uri: str) -> bool:
    return uri.startswith("sqlite:///")


_CLIENTS: dict[str, Any] = {}


def client(uri: str | None = None):
    """An MlflowClient on a created and migrated store (one per URI and process: opening a
    sqlite store checks its schema, which costs about a second)."""
    uri = uri or tracking_uri()
    if uri not in _CLIENTS:
        _CLIENTS[uri] = _new_client(uri)
    return _CLIENTS[uri]


def _new_client(uri: str):
    import logging

    logging.getLogger("alembic").setLevel(logging.WARNING)
    logging.getLogger("mlflow").setLevel(logging.WARNING)
    from mlflow.tracking import MlflowClient

    if _is_local_sqlite(uri):
        Path(uri[len("sqlite:///"):]).parent.mkdir(parents=True, exist_ok=True)
    c = MlflowClient(tracking_uri=uri)
    c.search_experiments(max_results=1)  # creates and migrates the store now
    if _is_local_sqlite(uri):
        _wal(Path(uri[len("sqlite:///"):]))
    return c


def _wal(db: Path) -> None:
    """WAL journal mode: readers (the UI) never block the writer (the sweep's parent)."""
    import sqlite3

    con = sqlite3.connect(db, timeout=30)
    try:
        if con.execute("PRAGMA journal_mode").fetchone()[0].lower() != "wal":
            con.execute("PRAGMA journal_mode=WAL")
    finally:
        con.close()


def experiment_id(c, name: str) -> str:
    exp = c.get_experiment_by_name(name)
    if exp is not None:
        return exp.experiment_id
    loc = None
    uri = c.tracking_uri if hasattr(c, "tracking_uri") else tracking_uri()
    if _is_local_sqlite(str(uri)):
        db = Path(str(uri)[len("sqlite:///"):])
        loc = (db.parent / "mlartifacts" / name).resolve().as_uri()
    try:
        return c.create_experiment(name, artifact_location=loc)
    except Exception:  # created meanwhile by another process
        exp = c.get_experiment_by_name(name)
        if exp is None:
            raise
        return exp.experiment_id


def flatten(d: dict[str, Any], prefix: str = "") -> dict[str, str]:
    out: dict[str, str] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and v:
            out.update(flatten(v, key + "."))
        else:
            out[key] = str(v)[:6000]
    return out


def numeric_metrics(summary: dict[str, Any]) -> dict[str, float]:
    """The summary's numbers as metrics (dicts flattened: work.alpha_A, ...)."""
    out: dict[str, float] = {}
    for k, v in summary.items():
        if k in ("spec", "phases", "versions", "plugins", "resim_by_phase"):
            continue
        if isinstance(v, bool):
            out[k] = float(v)
        elif isinstance(v, (int, float)) and v is not None:
            out[k] = float(v)
        elif isinstance(v, dict):
            for kk, vv in v.items():
                if isinstance(vv, (int, float)) and not isinstance(vv, bool):
                    out[f"{k}.{kk}"] = float(vv)
    for i, ph in enumerate(summary.get("phases", [])):
        out[f"duration.{ph.get('name', i)}"] = float(ph.get("duration", math.nan))
    return out


def git_commit() -> str:
    try:
        here = Path(__file__).resolve().parent
        return subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True,
                              text=True, timeout=5).stdout.strip() or "unknown"
    except Exception:
        return "unknown"


class TrackedRun:
    """One MLflow run: opened before the solve (so an interrupted run ends KILLED), closed
    with params, metrics, tags and artifacts in batches."""

    def __init__(self, experiment: str, run_name: str | None = None,
                 tags: dict[str, str] | None = None, parent_run_id: str | None = None,
                 uri: str | None = None):
        self.c = client(uri)
        self.experiment_id = experiment_id(self.c, experiment)
        t = dict(tags or {})
        if parent_run_id:
            t["mlflow.parentRunId"] = parent_run_id
        if run_name:
            t["mlflow.runName"] = run_name
        self.run = self.c.create_run(self.experiment_id, tags=t, run_name=run_name)
        self.run_id = self.run.info.run_id

    def log(self, params: dict[str, Any] | None = None, metrics: dict[str, float] | None = None,
            tags: dict[str, Any] | None = None) -> None:
        from mlflow.entities import Metric, Param, RunTag

        now = int(time.time() * 1000)
        ms = [Metric(k, float(v), now, 0) for k, v in (metrics or {}).items()]
        ps = [Param(k, str(v)[:6000]) for k, v in (params or {}).items()]
        ts = [RunTag(k, str(v)[:5000]) for k, v in (tags or {}).items()]
        for i in range(0, max(len(ms), len(ps), len(ts), 1), 100):  # MLflow batch limits
            self.c.log_batch(self.run_id, metrics=ms[i:i + 100], params=ps[i:i + 100],
                             tags=ts[i:i + 100])

    def artifacts(self, folder: Path, path: str | None = None) -> None:
        self.c.log_artifacts(self.run_id, str(folder), artifact_path=path)

    def end(self, status: str = "FINISHED") -> None:
        self.c.set_terminated(self.run_id, status)


def log_run(experiment: str, params: dict[str, Any], metrics: dict[str, float],
            tags: dict[str, Any], artifacts_dir: Path | None = None, status: str = "FINISHED",
            run_name: str | None = None, parent_run_id: str | None = None) -> str:
    """Log a finished piece of work as one MLflow run; returns its run id."""
    run = TrackedRun(experiment, run_name, parent_run_id=parent_run_id)
    run.log(params, metrics, tags)
    if artifacts_dir is not None:
        run.artifacts(Path(artifacts_dir))
    run.end(status)
    return run.run_id


def _sidecar_main(conn, experiment, run_name, tags, parent_run_id, uri) -> None:
    """The tracking process of one run: opens the store (about 2-3 s of imports and schema
    checks, in parallel with the solve), creates the run, then performs what it is sent."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the solver's; we log "killed"
    try:
        run = TrackedRun(experiment, run_name, tags, parent_run_id, uri)
        conn.send(("ready", run.run_id))
    except BaseException as exc:  # noqa: BLE001 - reported to the parent
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
        return
    while True:
        try:
            verb, args = conn.recv()
        except EOFError:  # the parent died: nothing marks the run complete
            run.end("KILLED")
            return
        try:
            getattr(run, verb)(*args)
            conn.send(("ok", None))
        except BaseException as exc:  # noqa: BLE001
            conn.send(("error", f"{type(exc).__name__}: {exc}"))
        if verb == "end":
            return


class BackgroundRun:
    """A :class:`TrackedRun` opened in a forked helper process, so that MLflow's import and
    store checks overlap the build and solve; the same ``log``/``artifacts``/``end`` verbs,
    each performed in order and confirmed. Falls back to an in-process run where fork is not
    available."""

    def __init__(self, experiment: str, run_name: str | None = None,
                 tags: dict[str, str] | None = None, parent_run_id: str | None = None,
                 uri: str | None = None):
        import multiprocessing as mp

        uri = uri or tracking_uri()
        self._run_id: str | None = None
        self._local: TrackedRun | None = None
        if "fork" not in mp.get_all_start_methods():
            self._local = TrackedRun(experiment, run_name, tags, parent_run_id, uri)
            return
        ctx = mp.get_context("fork")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_sidecar_main, daemon=True,
                                 args=(child, experiment, run_name, tags, parent_run_id, uri))
        self._proc.start()
        child.close()

    def _reply(self):
        kind, value = self._conn.recv()
        if kind == "error":
            raise RuntimeError(f"MLflow tracking failed: {value}")
        return value

    @property
    def run_id(self) -> str:
        if self._local is not None:
            return self._local.run_id
        if self._run_id is None:
            self._run_id = self._reply()
        return self._run_id

    def _call(self, verb: str, *args) -> None:
        if self._local is not None:
            getattr(self._local, verb)(*args)
            return
        _ = self.run_id  # the run exists before anything is logged to it
        self._conn.send((verb, args))
        self._reply()

    def log(self, params=None, metrics=None, tags=None) -> None:
        self._call("log", params, metrics, tags)

    def artifacts(self, folder: Path, path: str | None = None) -> None:
        self._call("artifacts", Path(folder), path)

    def end(self, status: str = "FINISHED") -> None:
        self._call("end", status)
        if self._local is None:
            self._proc.join(30)
