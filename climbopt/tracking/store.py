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


def check_store(uri: str | None = None) -> None:
    """Fail fast on a local sqlite store that cannot be created or written (MLflow would retry
    for about 100 s and end in a traceback). Other stores are not probed."""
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
        raise StoreError(f"MLflow store {str(db)!r} cannot be written (set "
                         "MLFLOW_TRACKING_URI or use --no-track)")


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


def _sidecar_main(conn, parent_end, experiment, run_name, tags, parent_run_id, uri) -> None:
    """The tracking process of one run: opens the store (about 2-3 s of imports and schema
    checks, in parallel with the solve), creates the run, then performs what it is sent.

    It holds only its own end of the socket pair and none of the caller's terminal or pipes
    (stdin, stdout, stderr go to /dev/null), and ends its run KILLED when the caller goes,
    however it goes: EOF on the socket, a new parent process id, or SIGTERM."""
    import signal

    parent_end.close()
    parent = os.getppid()
    null = os.open(os.devnull, os.O_RDWR)
    for fd in (0, 1, 2):
        os.dup2(null, fd)
    os.close(null)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the caller's; it logs "killed"
    state: dict[str, Any] = {"run": None, "ended": False}

    def killed(*_):
        if state["run"] is not None and not state["ended"]:
            state["ended"] = True
            try:
                state["run"].end("KILLED")
            except BaseException:  # noqa: BLE001, S110 - nothing left to tell
                pass
        os._exit(0)

    signal.signal(signal.SIGTERM, killed)
    try:
        state["run"] = run = TrackedRun(experiment, run_name, tags, parent_run_id, uri)
    except BaseException as exc:  # noqa: BLE001 - reported to the parent
        try:
            conn.send(("error", f"{type(exc).__name__}: {exc}"))
        except OSError:
            pass
        return
    try:
        if os.getppid() != parent:
            killed()
        conn.send(("ready", run.run_id))
    except OSError:  # the caller died while the store opened
        killed()
    while True:
        try:
            while not conn.poll(1.0):
                if os.getppid() != parent:  # the caller died (SIGKILL): nobody will end it
                    killed()
            verb, args = conn.recv()
        except (EOFError, OSError):  # the caller died: nothing marks the run complete
            killed()
        try:
            getattr(run, verb)(*args)
            if verb == "end":
                state["ended"] = True
            conn.send(("ok", None))
        except OSError:
            killed()
        except BaseException as exc:  # noqa: BLE001
            try:
                conn.send(("error", f"{type(exc).__name__}: {exc}"))
            except OSError:
                killed()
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
        check_store(uri)  # an unwritable store is said now, not after the solve
        self._run_id: str | None = None
        self._error: str | None = None
        self._pending = 0  # replies not read yet (a call interrupted by a signal)
        self._local: TrackedRun | None = None
        if "fork" not in mp.get_all_start_methods():
            self._local = TrackedRun(experiment, run_name, tags, parent_run_id, uri)
            return
        ctx = mp.get_context("fork")
        self._conn, child = ctx.Pipe()
        self._pending = 1  # "ready"
        self._proc = ctx.Process(target=_sidecar_main, daemon=True,
                                 args=(child, self._conn, experiment, run_name, tags,
                                       parent_run_id, uri))
        self._proc.start()
        child.close()

    def _reply(self):
        if self._error is not None:
            raise RuntimeError(f"MLflow tracking failed: {self._error}")
        while self._pending:
            try:
                kind, value = self._conn.recv()
            except (EOFError, OSError) as exc:
                self._error = f"the tracking helper ended ({type(exc).__name__})"
                raise RuntimeError(f"MLflow tracking failed: {self._error}") from None
            self._pending -= 1
            if kind == "ready":
                self._run_id = value
            elif kind == "error":
                if self._run_id is None:
                    self._error = value
                raise RuntimeError(f"MLflow tracking failed: {value}")
        return None

    @property
    def run_id(self) -> str:
        if self._local is not None:
            return self._local.run_id
        if self._run_id is None:
            self._reply()
        if self._run_id is None:
            raise RuntimeError(f"MLflow tracking failed: {self._error or 'no run'}")
        return self._run_id

    def _call(self, verb: str, *args) -> None:
        if self._local is not None:
            getattr(self._local, verb)(*args)
            return
        _ = self.run_id  # the run exists before anything is logged to it
        self._reply()  # what an interrupted call left unread
        self._conn.send((verb, args))
        self._pending += 1
        self._reply()

    def log(self, params=None, metrics=None, tags=None) -> None:
        self._call("log", params, metrics, tags)

    def artifacts(self, folder: Path, path: str | None = None) -> None:
        self._call("artifacts", Path(folder), path)

    def end(self, status: str = "FINISHED") -> None:
        self._call("end", status)
        if self._local is None:
            self._proc.join(30)


def _guard_main(conn, parent_end, run_id: str, uri: str) -> None:
    """Wait for the caller to say it is done; if it dies first (EOF, a new parent process id,
    SIGTERM), end its run KILLED unless it has ended."""
    import signal

    parent_end.close()
    parent = os.getppid()
    null = os.open(os.devnull, os.O_RDWR)
    for fd in (0, 1, 2):
        os.dup2(null, fd)
    os.close(null)
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def killed(*_):
        import subprocess
        import sys

        # a fresh interpreter: the store connections inherited through fork are not ours
        try:
            subprocess.run([sys.executable, "-c", "import sys; from climbopt.tracking.store "
                            "import end_killed; end_killed(sys.argv[1], sys.argv[2])",
                            run_id, uri], timeout=300, stdin=subprocess.DEVNULL,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        except BaseException:  # noqa: BLE001, S110 - nothing left to tell
            pass
        os._exit(0)

    signal.signal(signal.SIGTERM, killed)
    while True:
        try:
            if conn.poll(1.0):
                conn.recv()
                os._exit(0)  # the caller ended the run itself
        except (EOFError, OSError):
            killed()
        if os.getppid() != parent:
            killed()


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


class RunGuard:
    """A forked watcher of an MLflow run opened in this process (a sweep's parent run): if this
    process dies before :meth:`close` (SIGKILL, OOM), the watcher ends the run KILLED."""

    def __init__(self, run_id: str, uri: str | None = None):
        import multiprocessing as mp

        self._conn = None
        if "fork" not in mp.get_all_start_methods():
            return
        ctx = mp.get_context("fork")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_guard_main, daemon=True,
                                 args=(child, self._conn, run_id, uri or tracking_uri()))
        self._proc.start()
        child.close()

    def close(self) -> None:
        if self._conn is None:
            return
        try:
            self._conn.send("done")
        except OSError:
            pass
        self._proc.join(10)
        self._conn.close()
        self._conn = None


def find_run(experiment: str, run_name: str, uri: str | None = None) -> str | None:
    """The id of a run of ``experiment`` named ``run_name``, if the store has one."""
    c = client(uri)
    exp = c.get_experiment_by_name(experiment)
    if exp is None or "'" in run_name:
        return None
    runs = c.search_runs([exp.experiment_id], f"tags.`mlflow.runName` = '{run_name}'",
                         max_results=1)
    return runs[0].info.run_id if runs else None
