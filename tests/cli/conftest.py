"""Fixtures of the command tests: a Dask cluster on loopback (tests/cli/test_dask.py,
tests/cli/test_shared_server.py)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from climbopt.tracking.ui import free_port


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory):
    """``dask scheduler`` and ``dask worker --nworkers 2 --nthreads 1`` as subprocesses on
    127.0.0.1, inheriting this environment (CLIMBOPT_PLUGINS, set by conftest.py)."""
    import distributed

    d = tmp_path_factory.mktemp("cluster")
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    dask = str(Path(sys.executable).with_name("dask"))
    env = {**os.environ, "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "0"}
    procs = []
    logs = [open(d / "scheduler.log", "w"), open(d / "worker.log", "w")]
    try:
        procs.append(subprocess.Popen(
            [dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
            env=env, stdout=logs[0], stderr=subprocess.STDOUT, cwd=d))
        procs.append(subprocess.Popen(
            [dask, "worker", address, "--nworkers", "2", "--nthreads", "1", "--no-dashboard",
             "--local-directory", str(d)], env=env, stdout=logs[1], stderr=subprocess.STDOUT,
            cwd=d))
        deadline = time.monotonic() + 30
        while True:  # the scheduler takes a moment to listen
            try:
                with distributed.Client(address, timeout=5, set_as_default=False) as c:
                    c.wait_for_workers(2, timeout=max(deadline - time.monotonic(), 1))
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.3)
        yield address
    finally:
        try:  # the scheduler tells its workers to close, then exits
            with distributed.Client(address, timeout=5, set_as_default=False) as c:
                c.shutdown()
        except Exception:  # noqa: BLE001 - fall back on signals
            pass
        for p in reversed(procs):  # workers first
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.terminate()
                try:
                    p.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
        for f in logs:
            f.close()
