"""The one small executor that sweeps go through: a future per point.

Locally it is the loky reusable executor that joblib uses (a process pool that survives a
worker's death: only that point's future fails, unlike joblib's ``Parallel``, which gives up the
whole batch); on a cluster it is Dask's ``Client.submit`` (:class:`DaskExecutor`,
docs/cluster.md). Points are plain specs in and plain results (dicts) out; the parent process
owns the MLflow store and does all the logging.
"""

from __future__ import annotations

import os
from concurrent.futures import CancelledError, Future
from pathlib import Path
from typing import Any, Protocol

from climbopt.errors import SpecError


class Executor(Protocol):
    workers: int

    def submit(self, fn, *args: Any) -> Future: ...

    def shutdown(self, cancel: bool = False) -> None: ...


def default_workers() -> int:
    return max(os.cpu_count() or 1, 1)


def die_with_driver(driver: int) -> None:
    """A local worker's initializer: the kernel kills the worker (SIGKILL) as soon as the
    driver that started it dies, even in the middle of a solve (Linux ``prctl``
    ``PR_SET_PDEATHSIG``); loky's resource trackers then see EOF and exit. Elsewhere the
    point's own watcher (``studies.sweep``) stops it within seconds."""
    import signal
    import sys

    if sys.platform.startswith("linux"):
        import ctypes

        try:
            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover - no prctl: the watcher remains
            pass
    if os.getppid() != driver:  # the driver died before that
        os._exit(1)
    # a worker's own work stays in it (climbopt.runs.sensitivity: its siblings have the cores)
    os.environ["CLIMBOPT_WORKER"] = "1"


class LocalExecutor:
    """loky's reusable process pool (joblib.externals.loky); its workers die with the driver
    (:func:`die_with_driver`)."""

    def __init__(self, workers: int | None = None):
        from joblib.externals.loky import get_reusable_executor

        self.workers = workers or default_workers()
        self._ex = get_reusable_executor(max_workers=self.workers, timeout=60, reuse=False,
                                         initializer=die_with_driver,
                                         initargs=(os.getpid(),))

    def submit(self, fn, *args):
        return self._ex.submit(fn, *args)

    def shutdown(self, cancel: bool = False) -> None:
        self._ex.shutdown(wait=not cancel, kill_workers=cancel)


_WATCHED: list[int] = []


def watch_driver() -> None:
    """In a worker process: when the driver that started it dies (SIGKILL, OOM), stop solving:
    SIGTERM ends the point ``killed`` (its folder says so), and the worker exits soon after.
    (Where :func:`die_with_driver` took, the kernel has killed the worker first.)"""
    import threading
    import time

    if _WATCHED or threading.current_thread() is not threading.main_thread():
        return
    driver = os.getppid()
    _WATCHED.append(driver)

    def watch():
        import signal

        while os.getppid() == driver:
            time.sleep(1.0)
        _WATCHED.append(-1)
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(10.0)
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="climbopt-driver-watch").start()


def driver_gone() -> bool:
    """In a worker: whether :func:`watch_driver` saw the driver die."""
    return bool(_WATCHED) and _WATCHED[-1] == -1


def quarantine_pool():
    """A one-process pool of its own for a point suspected of killing its worker."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    return ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"),
                               initializer=die_with_driver, initargs=(os.getpid(),))


class RenewingPool:
    """The sweep's pool: a local loky pool broken by a worker's death is replaced by a fresh
    one, when the death is seen (:meth:`renew_after`) or, if a submission comes first (a point
    finished in the same instant and its continuation child is due), on that submission.

    ``generation`` counts the pools; a future remembers the generation it was submitted to, so
    that the deaths of several futures of one broken pool replace it only once. A given
    ``executor`` (Dask) is never replaced: its futures fail one by one.
    """

    def __init__(self, executor: Executor | None, jobs: int | None):
        self.owned = executor is None
        self.jobs = jobs
        self.ex: Executor = executor or LocalExecutor(jobs)
        self.generation = 0

    def submit(self, fn, *args: Any) -> tuple[Future, int]:
        try:
            return self.ex.submit(fn, *args), self.generation
        except Exception as exc:
            if not (self.owned and is_worker_death(exc)):
                raise
            self.renew_after(self.generation)
            return self.ex.submit(fn, *args), self.generation

    def renew_after(self, generation: int) -> None:
        """A future of pool ``generation`` died: replace that pool unless it already was."""
        if self.owned and generation == self.generation:
            self.ex = LocalExecutor(self.jobs)  # reuse=False: loky gives a fresh pool
            self.generation += 1

    def shutdown(self, cancel: bool = False) -> None:
        self.ex.shutdown(cancel=cancel)


def is_worker_death(exc: BaseException) -> bool:
    """A worker killed (OOM, signal) rather than an exception raised by the point itself."""
    name = type(exc).__name__
    return name in ("TerminatedWorkerError", "BrokenProcessPool", "ShutdownExecutorError",
                    "CancelledError", "KilledWorker", "FutureCancelledError")


# --------------------------------------------------------------------------------------------
# Dask: the same protocol on a cluster (docs/cluster.md)

CONNECT_TIMEOUT = 10.0  # seconds to reach a scheduler (and, with --jobs, for workers to join)


def _environment(plugins: bool) -> dict[str, str]:
    """What a process must share with the driver; runs on the scheduler and on every worker.

    Kept free of module-level references so that it travels by value (cloudpickle) and still
    answers on a process where climbopt is missing or broken.
    """
    import os
    import sys

    out = {"python": f"{sys.version_info[0]}.{sys.version_info[1]}"}
    try:
        import climbopt

        out["climbopt"] = climbopt.__version__
    except Exception as exc:  # noqa: BLE001 - reported as a mismatch, not raised
        out["climbopt"] = f"not importable ({type(exc).__name__}: {exc})"
    try:
        import casadi

        out["casadi"] = casadi.__version__
    except Exception as exc:  # noqa: BLE001
        out["casadi"] = f"not importable ({type(exc).__name__}: {exc})"
    if plugins:
        out["CLIMBOPT_PLUGINS"] = os.environ.get("CLIMBOPT_PLUGINS", "all")
        try:
            from climbopt.plugin.registry import registry

            reg = registry()
            for table in reg.plugins.values():
                for i in table.values():
                    out[f"plugin {i.kind}.{i.name}"] = f"{i.package} {i.version}"
        except Exception as exc:  # noqa: BLE001
            out["plugins"] = f"failed to load ({type(exc).__name__}: {exc})"
    return out


def _by_value(fn):
    """``fn`` as a closure-free copy that cloudpickle ships by value, not by module reference
    (a worker without climbopt can still run it and say so)."""
    import types

    return types.FunctionType(fn.__code__, {"__builtins__": __builtins__}, fn.__name__)


def _mismatches(driver: dict[str, str], where: str, got: dict[str, str]) -> list[str]:
    out = []
    for k, v in driver.items():
        if k == "CLIMBOPT_PLUGINS":
            continue  # the loaded plugins below are what matters
        w = got.get(k, "missing")
        if w != v:
            out.append(f"{where}: {k} {w} (driver: {v})")
    return out


class DaskExecutor:
    """Dask futures (``distributed.Client.submit``) behind the executor protocol.

    ``address`` is a scheduler address (``tcp://host:8786``) or ``"local"`` for a
    ``distributed.LocalCluster`` of ``jobs`` single-threaded worker processes on this machine.
    On connecting, the scheduler and every worker must run the driver's climbopt, casadi and
    Python versions and load the driver's plugins (same package versions: the scheduler
    unpickles the specs, plugin option classes included); otherwise, or when
    the scheduler cannot be reached within ``timeout`` seconds, a SpecError on ``--scheduler``
    says what differs, before anything is written. ``workers`` is the number of Dask workers
    (one task each at a time with ``--nthreads 1``, as docs/cluster.md asks).

    ``submit`` returns a ``concurrent.futures.Future`` completed from the Dask future, so the
    sweep waits on it as on a local one. Arguments must pickle (plain specs in, plain dicts
    out); a point that does not is refused with a SpecError rather than left to hang.
    """

    def __init__(self, address: str = "local", jobs: int | None = None,
                 timeout: float | None = None):
        try:
            import distributed
        except ImportError:  # pragma: no cover - depends on the install
            raise SpecError("--scheduler", "needs Dask: pip install 'climbopt[dask]'") from None
        import threading

        timeout = CONNECT_TIMEOUT if timeout is None else timeout
        self.address = address
        self._cluster = None
        self._pending: dict[Future, Any] = {}
        self._lock = threading.Lock()
        self._closed = False
        try:
            if address == "local":
                self._cluster = distributed.LocalCluster(
                    n_workers=jobs or default_workers(), threads_per_worker=1, processes=True,
                    dashboard_address=":0", scheduler_kwargs={"allowed_failures": 0})
                self.client = distributed.Client(self._cluster, timeout=timeout,
                                                 set_as_default=False)
            else:
                self.client = distributed.Client(address, timeout=timeout,
                                                 set_as_default=False)
        except Exception as exc:  # noqa: BLE001 - any failure to connect is a bad --scheduler
            self._close_quietly()
            raise SpecError("--scheduler", f"cannot connect to {address!r} within {timeout:g} s "
                            f"({type(exc).__name__}: {exc})") from None
        try:
            self._wait_for_workers(jobs if address != "local" else None, timeout)
            self._check_environment()
        except BaseException:
            self._close_quietly()
            raise
        nthreads = self.client.nthreads()
        self.workers = len(nthreads)
        busy = {w: n for w, n in nthreads.items() if n != 1}
        if busy:
            import sys

            print(f"climbopt: warning: Dask workers with more than one thread {busy}; solves "
                  "on one worker then share its process (start workers with --nthreads 1)",
                  file=sys.stderr)

    def _wait_for_workers(self, n: int | None, timeout: float) -> None:
        want = n or 1
        try:
            self.client.wait_for_workers(want, timeout=timeout)
        except Exception:  # noqa: BLE001 - a timeout, reworded
            have = len(self.client.nthreads())
            raise SpecError("--scheduler", f"{self.address!r}: {have} worker(s) connected after "
                            f"{timeout:g} s; waiting for {want}") from None

    def _check_environment(self) -> None:
        driver = _environment(plugins=True)
        problems = []
        try:  # the scheduler unpickles the specs, plugin option classes included
            sched = self.client.run_on_scheduler(_by_value(_environment), True)
            workers = self.client.run(_by_value(_environment), True)
        except Exception as exc:  # noqa: BLE001
            raise SpecError("--scheduler", f"{self.address!r}: could not query the versions on "
                            f"the cluster ({type(exc).__name__}: {exc})") from None
        problems += _mismatches(driver, "scheduler", sched)
        for w, got in sorted(workers.items()):
            problems += _mismatches(driver, f"worker {w}", got)
        if problems:
            raise SpecError("--scheduler", f"{self.address!r}: the scheduler and every worker "
                            "need the driver's climbopt, casadi, Python and plugins "
                            "(CLIMBOPT_PLUGINS); differences:\n  " + "\n  ".join(problems))

    @staticmethod
    def check_args(*args: Any, label: str = "point") -> None:
        """Refuse what cannot travel: only picklable, plain data goes to the workers."""
        import pickle

        for k, a in enumerate(args):
            try:
                pickle.dumps(a)
            except Exception as exc:  # noqa: BLE001 - every pickling failure is the same error
                raise SpecError(label, f"argument {k} ({type(a).__name__}) cannot be sent to a "
                                f"Dask worker: {type(exc).__name__}: {exc}; only plain specs "
                                "and data travel (never CasADi or Pyomo objects)") from None

    def submit(self, fn, *args: Any) -> Future:
        label = next((f"sweep point {Path(a).name}" for a in args[1:2] if isinstance(a, str)),
                     f"task {getattr(fn, '__name__', fn)}")
        self.check_args(fn, *args, label=label)
        df = self.client.submit(fn, *args, pure=False, retries=0)
        cf: Future = Future()
        cf.set_running_or_notify_cancel()
        with self._lock:
            self._pending[cf] = df  # a Dask future released too early would be forgotten

        def done(d) -> None:
            try:
                if d.status == "finished":
                    cf.set_result(d.result())
                elif d.status == "cancelled":
                    cf.set_exception(CancelledError(f"Dask task {d.key} was cancelled"))
                else:
                    cf.set_exception(d.exception())
            except BaseException as exc:  # noqa: BLE001 - fetching the outcome failed
                if not cf.done():
                    cf.set_exception(exc)
            finally:
                with self._lock:
                    self._pending.pop(cf, None)

        df.add_done_callback(done)
        return cf

    def shutdown(self, cancel: bool = False) -> None:
        if self._closed:
            return
        with self._lock:
            pending = dict(self._pending)
        try:
            if pending:
                if cancel:
                    self.client.cancel(list(pending.values()), force=True)
                else:
                    import distributed

                    distributed.wait(list(pending.values()))
        finally:
            for cf in pending:
                if not cf.done():
                    cf.set_exception(CancelledError("the Dask executor was shut down"))
            self._close_quietly()

    def _close_quietly(self) -> None:
        self._closed = True
        for obj in (getattr(self, "client", None), self._cluster):
            if obj is not None:
                try:
                    obj.close()
                except Exception:  # noqa: BLE001, S110 - closing is best effort
                    pass

    def joblib_backend(self):
        """``with ex.joblib_backend(): joblib.Parallel(...)`` runs plain joblib code on this
        cluster (joblib's dask backend; check that its arguments pickle first: it hangs on
        one that does not, rather than failing)."""
        import joblib

        return joblib.parallel_config(backend="dask", client=self.client)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.shutdown(cancel=exc[0] is not None)
