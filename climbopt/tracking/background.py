"""Tracking from forked helper processes, so that a run never waits for the store and never
leaves its MLflow run RUNNING: :class:`BackgroundRun` (a helper that opens the store, creates
the run and logs for it while the solve goes on) and :class:`RunGuard` (a watcher that ends a
run KILLED when the process that opened it dies).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from climbopt.tracking.store import TrackedRun, check_store, tracking_uri


def _detach(parent_end) -> int:
    """In a forked helper: close the caller's end of the pipe, give up the caller's terminal and
    pipes (stdin, stdout, stderr to /dev/null), leave Ctrl-C to the caller (it logs "killed");
    the caller's process id, to notice when it goes."""
    import signal

    parent_end.close()
    parent = os.getppid()
    null = os.open(os.devnull, os.O_RDWR)
    for fd in (0, 1, 2):
        os.dup2(null, fd)
    os.close(null)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    return parent


def _fork(target, *args) -> int:
    """``target(*args)`` in a forked child; its process id. Not a ``multiprocessing.Process``:
    at the caller's exit multiprocessing would SIGTERM a daemonic helper (a run still being
    created is then lost) or wait for a non-daemonic one (which waits for the caller)."""
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child
        code = 0
        try:
            target(*args)
        except BaseException:  # noqa: BLE001 - nobody to tell
            code = 1
        finally:
            os._exit(code)
    return pid


def _reap(pid: int, timeout: float) -> None:
    """Collect the helper ``pid`` once it has exited (up to ``timeout`` s)."""
    import time

    deadline = time.monotonic() + timeout
    while True:
        try:
            done, _ = os.waitpid(pid, os.WNOHANG)
        except ChildProcessError:
            return
        if done or time.monotonic() > deadline:
            return
        time.sleep(0.02)


def _sidecar_main(conn, parent_end, experiment, run_name, tags, parent_run_id, uri) -> None:
    """The tracking process of one run: opens the store (about 2-3 s of imports and schema
    checks, in parallel with the solve), creates the run, then performs what it is sent.

    It holds only its own end of the socket pair and none of the caller's terminal or pipes
    (stdin, stdout, stderr go to /dev/null), and ends its run KILLED when the caller goes,
    however it goes: EOF on the socket, a new parent process id, or SIGTERM."""
    import signal

    parent = _detach(parent_end)
    state: dict[str, Any] = {"run": None, "ended": False}

    def killed(*_):
        if state["run"] is not None and not state["ended"]:
            state["ended"] = True
            try:
                state["run"].end("KILLED")
            except BaseException:  # noqa: BLE001, S110 - nothing left to tell
                pass
        os._exit(0)

    def term(*_):  # before the run exists, SIGTERM waits for it: it is ended, not lost
        if state["run"] is None:
            state["term"] = True
        else:
            killed()

    signal.signal(signal.SIGTERM, term)
    try:
        run = TrackedRun(experiment, run_name, tags, parent_run_id, uri)
        state["run"] = run
    except BaseException as exc:  # noqa: BLE001 - reported to the parent
        try:
            conn.send(("error", f"{type(exc).__name__}: {exc}"))
        except OSError:
            pass
        return
    try:
        if os.getppid() != parent or state.get("term"):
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
        self._conn, child = mp.Pipe()
        self._pending = 1  # "ready"
        self._pid = _fork(_sidecar_main, child, self._conn, experiment, run_name, tags,
                          parent_run_id, uri)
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

    def log(self, params=None, metrics=None, tags=None, steps=None) -> None:
        self._call("log", params, metrics, tags, steps)

    def artifacts(self, folder: Path, path: str | None = None) -> None:
        self._call("artifacts", Path(folder), path)

    def end(self, status: str = "FINISHED") -> None:
        self._call("end", status)
        if self._local is None:
            _reap(self._pid, 30)


def _guard_main(conn, parent_end, run_id: str, uri: str) -> None:
    """Wait for the caller to say it is done; if it dies first (EOF, a new parent process id,
    SIGTERM), end its run KILLED unless it has ended."""
    import signal

    parent = _detach(parent_end)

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
