"""The experiment browser: the MLflow UI on the project's store (docs/ui.md).

``climbopt ui [--port P] [--host H] [--store URI]`` runs ``mlflow server`` as a child process on
the project's tracking store (``climbopt.tracking.store.tracking_uri()``, created and migrated
first), bound to 127.0.0.1 by default, with one worker and MLflow's job execution off
(``MLFLOW_SERVER_ENABLE_JOB_EXECUTION=false``): measured on a 2-core machine, the default server
starts 11 processes and 2.7 GB; this one 2 processes and about 0.5 GB, and the UI works.

``start_server`` starts it and returns once it answers HTTP; ``stop_server`` stops it (the whole
process group: the ``mlflow`` command and its uvicorn worker). The browser test reuses both.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from dataclasses import dataclass
from pathlib import Path

from climbopt.errors import SpecError

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 5000


class ServerError(RuntimeError):
    """The MLflow server did not start or did not answer in time."""


@dataclass
class Server:
    """A running MLflow UI: the child process, its URL and the store it serves."""

    proc: subprocess.Popen
    url: str
    store: str
    log: Path | None = None

    def alive(self) -> bool:
        return self.proc.poll() is None


def check_port(host: str, port: int) -> None:
    """A SpecError (exit 2) for a port out of range or one that is already taken."""
    if not isinstance(port, int) or not 1 <= port <= 65535:
        raise SpecError("--port", f"must be an integer in 1..65535; got {port!r}")
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except PermissionError as exc:
            raise SpecError("--port", f"{port} on {host} needs privileges ({exc.strerror}); "
                            "choose a port above 1023") from None
        except OSError as exc:
            raise SpecError("--port", f"cannot listen on {host}:{port} ({exc.strerror}); "
                            "choose another with --port") from None


def free_port(host: str = DEFAULT_HOST) -> int:
    """A port that is free on ``host`` now (for tests)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def _artifacts_destination(store: str) -> str | None:
    """For the local sqlite store: runs/mlartifacts beside the database, so that an experiment
    made from the UI keeps its artifacts where the project's own do."""
    if store.startswith("sqlite:///"):
        return str(Path(store[len("sqlite:///"):]).resolve().parent / "mlartifacts")
    return None


def server_command(store: str, host: str, port: int) -> list[str]:
    cmd = [sys.executable, "-m", "mlflow", "server", "--backend-store-uri", store,
           "--host", host, "--port", str(port), "--workers", "1"]
    dest = _artifacts_destination(store)
    if dest is not None:
        cmd += ["--artifacts-destination", dest]
    return cmd


def _url(host: str, port: int) -> str:
    shown = "127.0.0.1" if host in ("0.0.0.0", "") else host
    if ":" in shown:
        shown = f"[{shown}]"
    return f"http://{shown}:{port}"


def _answers(url: str, timeout: float = 2.0) -> bool:
    try:
        with urllib.request.urlopen(url + "/health", timeout=timeout) as r:
            return r.status == 200
    except (urllib.error.URLError, OSError):
        return False


def migrate(store: str, timeout: float = 120.0) -> None:
    """Create and migrate the store (``climbopt.tracking.store.client``) in a short child process,
    so that the long-lived ``climbopt ui`` process never imports MLflow (about 170 MB less)."""
    code = "import sys; from climbopt.tracking.store import client; client(sys.argv[1])"
    r = subprocess.run([sys.executable, "-c", code, store], capture_output=True, text=True,
                       timeout=timeout, stdin=subprocess.DEVNULL)
    if r.returncode != 0:
        raise ServerError(f"cannot open the tracking store {store}:\n{r.stderr[-2000:]}")


def start_server(store: str | None = None, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                 timeout: float = 60.0, log: Path | None = None) -> Server:
    """Start the MLflow UI on ``store`` (default: the project's tracking URI) and wait until it
    answers HTTP. Raises SpecError for a bad port, ServerError if it does not come up."""
    from climbopt.tracking.store import tracking_uri

    store = store or tracking_uri()
    check_port(host, port)
    if not store.startswith(("http://", "https://")):
        from climbopt.tracking.store import StoreError, check_store

        try:  # an unwritable local store is a bad --store (exit 2), said at once
            check_store(store, hint="choose another with --store")
        except StoreError as exc:
            raise SpecError("--store", str(exc)) from None
        migrate(store)
    env = dict(os.environ)
    env["MLFLOW_SERVER_ENABLE_JOB_EXECUTION"] = "false"
    env.pop("MLFLOW_TRACKING_URI", None)  # the server serves --backend-store-uri, nothing else
    out = open(log, "ab") if log is not None else None  # the child keeps its own copy
    try:
        proc = subprocess.Popen(server_command(store, host, port), env=env,
                                stdout=out, stderr=subprocess.STDOUT if out else None,
                                stdin=subprocess.DEVNULL, start_new_session=True)
    finally:
        if out is not None:
            out.close()
    server = Server(proc, _url(host, port), store, log)
    deadline = time.monotonic() + timeout
    try:
        while time.monotonic() < deadline:
            if not server.alive():
                tail = log.read_text(errors="replace")[-2000:] if log and log.exists() else ""
                raise ServerError(f"mlflow server exited with code {proc.returncode}" +
                                  (f":\n{tail}" if tail else ""))
            if _answers(server.url):
                return server
            time.sleep(0.25)
    except BaseException:  # Ctrl-C while it starts: leave nothing behind
        stop_server(server)
        raise
    stop_server(server)
    raise ServerError(f"mlflow server did not answer at {server.url} within {timeout:.0f} s")


def stop_server(server: Server, timeout: float = 15.0) -> int:
    """Stop the server and its workers (SIGTERM to its process group, SIGKILL after
    ``timeout``); returns its exit code."""
    proc = server.proc
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            proc.wait()
    try:  # workers left behind by a server that died on its own
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    return proc.returncode


def add_parser(sub) -> None:
    u = sub.add_parser("ui", help="open the experiment browser (the MLflow UI on the store)")
    u.add_argument("--port", type=int, default=DEFAULT_PORT,
                   help=f"port to listen on (default {DEFAULT_PORT})")
    u.add_argument("--host", default=DEFAULT_HOST,
                   help=f"interface to bind (default {DEFAULT_HOST}, this machine only)")
    u.add_argument("--store", default=None, metavar="URI",
                   help="tracking store (default: MLFLOW_TRACKING_URI or runs/mlflow.db)")


def main_ui(args) -> int:
    """``climbopt ui``: serve until Ctrl-C (exit 0); 2 on a bad port; 3 if the server fails."""

    def _terminate(signum, frame):  # `kill PID` stops it as cleanly as Ctrl-C
        raise KeyboardInterrupt

    # SIGINT too: a shell starts background commands with SIGINT ignored, which Python inherits
    previous = {s: signal.signal(s, _terminate) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return _serve(args)
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def _serve(args) -> int:
    try:
        server = start_server(args.store, args.host, args.port)
    except ServerError as exc:
        print(f"climbopt: error: {exc}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        return 0
    print(f"experiment browser at {server.url}  (store {server.store}; Ctrl-C stops it)",
          flush=True)
    code = 0
    try:
        while server.alive():
            time.sleep(0.5)
        print(f"climbopt: error: mlflow server exited with code {server.proc.returncode}",
              file=sys.stderr)
        code = 3
    except KeyboardInterrupt:
        print("stopping the experiment browser", file=sys.stderr)
    finally:
        stop_server(server)
    return code
