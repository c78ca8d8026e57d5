"""MLflow tracking: every run is an MLflow run.

Default store: an embedded sqlite database ``runs/mlflow.db`` under the current directory, each
experiment's artifacts under ``runs/mlartifacts/<experiment>``; ``MLFLOW_TRACKING_URI``
overrides it (for example an ``mlflow server``). The store is created and migrated before any
run touches it. Metrics, params and tags go in one ``log_batch`` each (per-step logging costs
seconds a run).
"""

from __future__ import annotations

import contextlib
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


class StoreError(RuntimeError):
    """The tracking store cannot be used (unwritable, ...): said at once, not after retries."""


def check_store(uri: str | None = None,
                hint: str = "set MLFLOW_TRACKING_URI or use --no-track") -> None:
    """Fail fast on a local sqlite store that cannot be created or written (MLflow would retry
    for about 100 s and end in a traceback); ``hint`` ends the message. Other stores are not
    probed."""
    uri = uri or tracking_uri()
    if not _is_local_sqlite(uri):
        return
    db = Path(uri[len("sqlite:///"):])
    probe = db if db.exists() else db.parent
    while not probe.exists():
        probe = probe.parent
    if probe == db:
        if not db.is_file():
            raise StoreError(f"MLflow store {str(db)!r} is not a file")
        ok = os.access(db, os.R_OK | os.W_OK) and os.access(db.parent, os.W_OK | os.X_OK)
    else:
        ok = probe.is_dir() and os.access(probe, os.W_OK | os.X_OK)
    try:
        ok = ok and not os.statvfs(probe).f_flag & os.ST_RDONLY
    except OSError:
        pass
    if not ok:
        raise StoreError(f"MLflow store {str(db)!r} cannot be written ({hint})")


def _new_client(uri: str):
    import logging

    logging.getLogger("alembic").setLevel(logging.WARNING)
    logging.getLogger("mlflow").setLevel(logging.WARNING)
    from mlflow.tracking import MlflowClient

    if not _is_local_sqlite(uri):
        c = MlflowClient(tracking_uri=uri)
        c.search_experiments(max_results=1)
        return c
    check_store(uri)
    db = Path(uri[len("sqlite:///"):])
    db.parent.mkdir(parents=True, exist_ok=True)
    with store_lock(db):  # creating and migrating the schema: one process at a time
        c = MlflowClient(tracking_uri=uri)
        c.search_experiments(max_results=1)  # creates and migrates the store now
        _wal(db)
    return c


@contextlib.contextmanager
def store_lock(db: Path):
    """An exclusive fcntl lock on ``<db>.lock`` beside a local store: concurrent first starts
    on a fresh store would otherwise race in its migrations (``table ... already exists``)."""
    import fcntl

    fd = os.open(f"{db}.lock", os.O_CREAT | os.O_RDWR, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        try:
            fcntl.flock(fd, fcntl.LOCK_UN)
        finally:
            os.close(fd)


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
        root = (db.parent / "mlartifacts").resolve()
        where = (root / name).resolve()
        if not name or "\0" in name or where.parent != root:  # artifacts stay under the root
            raise ValueError(f"experiment name {name!r} would put artifacts outside {root}")
        loc = where.as_uri()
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


def step_metrics(summary: dict[str, Any]) -> dict[str, list[float]]:
    """A certified run's refinement history as metric series, one step a level
    (``refinement.cot``, ``refinement.iterations``, ``refinement.joint_rate``, ...)."""
    levels = summary.get("refinement") or []
    keys = sorted({k for lv in levels for k, v in lv.items()
                   if isinstance(v, (int, float)) and not isinstance(v, bool) and k != "level"})
    return {f"refinement.{k}": [float(lv.get(k, math.nan)) for lv in levels] for k in keys}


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
            tags: dict[str, Any] | None = None,
            steps: dict[str, list[float]] | None = None) -> None:
        """Params, metrics and tags in batches; ``steps`` maps a metric to its values at steps
        0, 1, ... (a series, such as a certified run's refinement levels)."""
        from mlflow.entities import Metric, Param, RunTag

        now = int(time.time() * 1000)
        ms = [Metric(k, float(v), now, 0) for k, v in (metrics or {}).items()]
        ms += [Metric(k, float(v), now, i) for k, vs in (steps or {}).items()
               for i, v in enumerate(vs)]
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


def end_killed(run_id: str, uri: str | None = None) -> None:
    """End ``run_id`` and its children KILLED where they are still RUNNING."""
    c = client(uri)
    run = c.get_run(run_id)
    kids = c.search_runs([run.info.experiment_id],
                         f"tags.`mlflow.parentRunId` = '{run_id}' and attributes.status = "
                         "'RUNNING'")
    for r in [run, *kids]:
        if r.info.status == "RUNNING":
            c.set_terminated(r.info.run_id, "KILLED")


def find_run(experiment: str, run_name: str, uri: str | None = None) -> str | None:
    """The id of a run of ``experiment`` named ``run_name``, if the store has one."""
    c = client(uri)
    exp = c.get_experiment_by_name(experiment)
    if exp is None or "'" in run_name:
        return None
    runs = c.search_runs([exp.experiment_id], f"tags.`mlflow.runName` = '{run_name}'",
                         max_results=1)
    return runs[0].info.run_id if runs else None
