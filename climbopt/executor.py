"""The one small executor that sweeps go through: a future per point.

Locally it is the loky reusable executor that joblib uses (a process pool that survives a
worker's death: only that point's future fails, unlike joblib's ``Parallel``, which gives up the
whole batch). Points are plain specs in and plain results (dicts) out; the parent process owns
the MLflow store and does all the logging.
"""

from __future__ import annotations

import os
from concurrent.futures import Future
from typing import Any, Protocol


class Executor(Protocol):
    workers: int

    def submit(self, fn, *args: Any) -> Future: ...

    def shutdown(self, cancel: bool = False) -> None: ...


def default_workers() -> int:
    return max(os.cpu_count() or 1, 1)


class LocalExecutor:
    """loky's reusable process pool (joblib.externals.loky)."""

    def __init__(self, workers: int | None = None):
        from joblib.externals.loky import get_reusable_executor

        self.workers = workers or default_workers()
        self._ex = get_reusable_executor(max_workers=self.workers, timeout=60, reuse=False)

    def submit(self, fn, *args):
        return self._ex.submit(fn, *args)

    def shutdown(self, cancel: bool = False) -> None:
        self._ex.shutdown(wait=not cancel, kill_workers=cancel)


def is_worker_death(exc: BaseException) -> bool:
    """A worker killed (OOM, signal) rather than an exception raised by the point itself."""
    name = type(exc).__name__
    return name in ("TerminatedWorkerError", "BrokenProcessPool", "ShutdownExecutorError",
                    "CancelledError")
