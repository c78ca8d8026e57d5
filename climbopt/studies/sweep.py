"""Running a planned sweep: parallel points, deterministic continuation, one MLflow parent run.

Every point follows the one run path (:func:`climbopt.runs.runner.run`, untracked in the worker);
the parent schedules a point when its predecessor in the chain has finished, warm-starting it from
the nearest optimal ancestor in that chain (cold if there is none), then logs it as a child run.
A failed, infeasible or killed point is recorded with its status and never stops the sweep.
"""

from __future__ import annotations

import csv
import datetime as _dt
import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from climbopt.errors import SpecError
from climbopt.problem.spec import TIME_BUDGET
from climbopt.runs.files import atomic, write_json
from climbopt.runs.solution import _jsonable, solution_figure
from climbopt.studies.executor import RenewingPool, is_worker_death, quarantine_pool
from climbopt.studies.sweep_plan import SweepPlan, SweepPoint, warm_source

COLUMNS = ("index", "chain", "warm_from", "status", "success", "certified", "cot", "objective",
           "iterations",
           "solve_seconds", "build_seconds", "max_violation", "resim_error_m",
           "flight_fraction", "liftoff_dx", "peak_torque", "peak_power_resim", "folder")


def solve_point(spec, folder: str, warm_folder: str | None) -> dict[str, Any]:
    """Worker: one point through the run path; returns its summary (plain data)."""
    from climbopt.runs.runner import run
    from climbopt.studies.executor import driver_gone, watch_driver

    watch_driver()
    if warm_folder is not None:
        spec = replace(spec, initial_guess=replace(spec.initial_guess, from_run=warm_folder))
    try:
        sol, _ = run(spec, out=Path(folder), track=False, figures=False, sensitivity=False)
    except KeyboardInterrupt:
        if driver_gone():  # its folder says killed
            import os

            os._exit(3)
        raise
    return _jsonable(sol.summary)


def default_sweep_out(spec) -> Path:
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%d-%H%M%S")
    return Path("runs") / "out" / spec.experiment.name / f"sweep-{stamp}"


def check_sweep_out(out: Path, resume: bool = False, marker: str = "sweep.json",
                    what: str = "sweep") -> Path:
    """``--out`` of a resumable study (a sweep; ``climbopt reproduce`` with its own
    ``marker`` file): a writable folder that holds no earlier one unless ``resume``."""
    from climbopt.runs.files import check_writable

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise SpecError("--out", f"{str(out)!r} exists and is not a folder")
    if not resume and (out / marker).exists():
        raise SpecError("--out", f"{str(out)!r} already holds a {what}; choose another folder, "
                        "or pass --resume to finish it")
    return check_writable(out)


def finished_points(out: Path) -> dict[str, tuple[Path, dict[str, Any]]]:
    """Points of an earlier sweep in ``out`` that ended with a status (not failed or killed),
    keyed by the hash of their resolved spec (README, "Statuses and exit codes": resume)."""
    found: dict[str, tuple[Path, dict[str, Any]]] = {}
    if not (out / "sweep.json").exists():
        return found
    for pt in json.loads((out / "sweep.json").read_text()).get("points", []):
        folder = out / pt.get("folder", f"point-{pt['index']:04d}")
        f = folder / "summary.json"
        if not f.exists():
            continue
        try:
            s = json.loads(f.read_text())
        except json.JSONDecodeError:
            continue
        if s.get("status") not in (None, "failed", "killed") and s.get("complete"):
            found[pt["spec_hash"]] = (folder, s)
    return found


def needs_more_time(saved: dict[str, Any], spec) -> bool:
    """Whether a finished point (its summary) ran out of the solver's time budget
    (``max_iterations`` under ``backend.options`` max_wall_time / max_cpu_time) and ``spec``,
    which shares its hash, gives it more: then resume solves it again (absent is unlimited)."""
    if saved.get("status") != "max_iterations":
        return False
    old = ((saved.get("spec") or {}).get("backend") or {}).get("options") or {}
    new = spec.to_dict()["backend"].get("options") or {}
    return any(float(new.get(k, math.inf)) > float(old.get(k, math.inf)) for k in TIME_BUDGET)


class _Progress:
    def __init__(self, n: int, stream=sys.stderr):
        self.n, self.k, self.t0, self.stream = n, 0, time.perf_counter(), stream

    def update(self, p: SweepPoint, s: dict[str, Any]) -> None:
        self.k += 1
        width = 24
        done = int(width * self.k / self.n)
        vals = ", ".join(f"{k}={v}" for k, v in p.values.items())
        cot = solution_figure(s, "cot")
        cot_s = f"CoT {cot:.4g}" if isinstance(cot, (int, float)) else ""
        print(f"[{'#' * done}{'.' * (width - done)}] {self.k}/{self.n} "
              f"{time.perf_counter() - self.t0:6.1f}s  point {p.index} ({vals}): "
              f"{s.get('status')} {cot_s}", file=self.stream, flush=True)


def run_sweep(plan: SweepPlan, out: Path, jobs: int | None = None, track: bool = True,
              executor=None, resume: bool = False,
              point_fn=solve_point, parent_run_id: str | None = None,
              plot: bool = True) -> tuple[list[dict[str, Any]], Path]:
    """Run every point; returns the rows of sweep.csv and the sweep folder.

    ``resume``: points of an earlier sweep in ``out`` that ended with a status are recognised by
    the hash of their resolved spec and not solved again. A worker that dies (killed, OOM,
    segfault) breaks loky's pool and every point in flight with it: those points are submitted
    once more on a fresh pool, and a point in flight at a second worker death is recorded
    ``killed`` with the reason. ``point_fn(spec, folder, warm_folder) -> summary`` runs a point
    in the worker (default :func:`solve_point`). ``parent_run_id``: the sweep's own MLflow run
    is nested under that run (a study of several sweeps); ``plot``: draw sweep.png.

    Ctrl-C and SIGTERM stop the sweep: unfinished points are recorded ``killed``, the parent
    MLflow run ends KILLED. Should the driver die outright, a watcher ends the parent run
    KILLED and the workers stop their points (``killed``); ``--resume`` then logs every
    finished point that has no MLflow run yet.
    """
    from climbopt.runs import interrupt

    with interrupt.handling():
        return _run_sweep(plan, out, jobs, track, executor, resume, point_fn, parent_run_id,
                          plot)


def _run_sweep(plan, out, jobs, track, executor, resume, point_fn, parent_run_id=None,
               plot=True):
    out = check_sweep_out(out, resume)
    done_before = finished_points(out) if resume else {}
    for p in plan.points:  # out of time before, and given more now: solved again
        if p.spec.hash() in done_before and needs_more_time(done_before[p.spec.hash()][1], p.spec):
            del done_before[p.spec.hash()]
    out.mkdir(parents=True, exist_ok=True)
    base = plan.points[0].spec
    folders = {p.index: out / f"point-{p.index:04d}-{p.spec.hash()[:8]}" for p in plan.points}
    for p in plan.points:
        if p.spec.hash() in done_before:
            folders[p.index] = done_before[p.spec.hash()][0]
    write_json(out / "sweep.json", _jsonable({
        "axes": plan.axes, "mode": plan.mode, "continuation": plan.continuation,
        "metric": plan.metric, "spec": base.to_dict(),
        "points": [{"index": p.index, "values": p.values, "chain": p.chain,
                    "warm_from": p.warm_from, "spec_hash": p.spec.hash(),
                    "folder": folders[p.index].name} for p in plan.points],
    }))
    parent = guard = None
    if track:
        from climbopt.tracking.background import RunGuard
        from climbopt.tracking.store import TrackedRun, flatten

        parent = TrackedRun(base.experiment.name, run_name=out.name,
                            tags={"climbopt.kind": "sweep"}, parent_run_id=parent_run_id)
        guard = RunGuard(parent.run_id)
        parent.log(params={**flatten(base.to_dict()),
                           **{f"sweep.{k}": v for k, v in plan.axes.items()},
                           "sweep.mode": plan.mode, "sweep.continuation": plan.continuation})
    pool = RenewingPool(executor, jobs)
    summaries: dict[int, dict[str, Any]] = {}
    deaths: dict[int, int] = {}
    resumed: set[int] = set()
    by_index = {p.index: p for p in plan.points}
    children: dict[int, list[SweepPoint]] = {}
    for p in plan.points:
        if p.warm_from is not None:
            children.setdefault(p.warm_from, []).append(p)
    progress = _Progress(len(plan.points))
    running: dict[Any, SweepPoint] = {}

    def warm(p: SweepPoint) -> str | None:
        return warm_source(p, by_index, lambda i: summaries.get(i, {}).get("status"), folders)

    generation: dict[Any, int] = {}
    suspects: list[SweepPoint] = []  # in flight when a worker died: re-run one at a time, alone
    quarantine: dict[str, Any] = {"pool": None, "busy": False}

    def submit(p: SweepPoint) -> None:
        if p.spec.hash() in done_before:  # resumed: finished in an earlier sweep
            finish(p, done_before[p.spec.hash()][1],
                   log=parent is not None and not _logged(p, folders[p.index]))
            resumed.add(p.index)
            return
        _set_aside(folders[p.index])
        fut, gen = pool.submit(point_fn, p.spec, str(folders[p.index]), warm(p))
        running[fut] = p
        generation[fut] = gen

    def next_suspect() -> None:
        """A suspect runs alone in a one-process pool of its own, so that a second death
        names the point that causes it and nobody else."""
        if quarantine["busy"] or not suspects:
            return
        p = suspects.pop(0)
        if quarantine["pool"] is None:
            quarantine["pool"] = quarantine_pool()
        _set_aside(folders[p.index])
        fut = quarantine["pool"].submit(point_fn, p.spec, str(folders[p.index]), warm(p))
        running[fut] = p
        generation[fut] = -1
        quarantine["busy"] = True

    def finish(p: SweepPoint, summary: dict[str, Any], log: bool = True) -> None:
        summaries[p.index] = summary
        progress.update(p, summary)
        if log:
            _log_child(parent, p, summary, folders[p.index])
        for c in children.get(p.index, []):
            submit(c)

    interrupted = False
    try:
        from concurrent.futures import FIRST_COMPLETED, wait

        for p in plan.points:
            if p.warm_from is None:
                submit(p)
        while running:
            done, _ = wait(list(running), return_when=FIRST_COMPLETED)
            for fut in sorted(done, key=lambda f: running[f].index):
                p = running.pop(fut)
                gen = generation.pop(fut)
                if gen == -1:
                    quarantine["busy"] = False
                exc = fut.exception()
                if exc is not None and is_worker_death(exc):
                    deaths[p.index] = deaths.get(p.index, 0) + 1
                    if gen == -1:
                        quarantine["pool"].shutdown(wait=False)
                        quarantine["pool"] = None
                    else:
                        pool.renew_after(gen)
                    if deaths[p.index] < 2:
                        suspects.append(p)
                        next_suspect()
                        continue
                finish(p, _result(fut, p, folders[p.index], deaths.get(p.index, 0)))
                next_suspect()
    except KeyboardInterrupt:
        interrupted = True
        _mask_signals()  # the bookkeeping below is short; a second Ctrl-C would lose it
        pool.shutdown(cancel=True)
    finally:
        if executor is None and not interrupted:
            pool.shutdown()
        if quarantine["pool"] is not None:
            quarantine["pool"].shutdown(wait=not interrupted, cancel_futures=True)
    for p in plan.points:  # points that never ran (interrupted) are recorded as killed
        if p.index not in summaries:
            summaries[p.index] = _recorded(folders[p.index], "killed", "sweep interrupted")
            _log_child(parent, p, summaries[p.index], folders[p.index])
    rows = [_row(p, summaries[p.index], folders[p.index], p.index in resumed,
                 deaths.get(p.index, 0)) for p in plan.points]
    _write(out, plan, rows, plot)
    if parent is not None:
        from climbopt.tracking.store import MLFLOW_STATUS

        counts = _counts(rows)
        counts["resumed"] = len(resumed)
        parent.log(metrics={f"n_{k}": float(v) for k, v in counts.items()},
                   tags={"status": "killed" if interrupted else "complete"})
        parent.c.log_artifact(parent.run_id, str(out / "sweep.csv"))
        if (out / "sweep.png").exists():
            parent.c.log_artifact(parent.run_id, str(out / "sweep.png"))
        parent.end(MLFLOW_STATUS["killed"] if interrupted else "FINISHED")
    if guard is not None:
        guard.close()
    if interrupted:
        raise KeyboardInterrupt
    return rows, out


def _set_aside(folder: Path) -> None:
    """An unfinished earlier attempt (failed, killed) is kept as ``<folder>.attempt-K``."""
    if (folder / "summary.json").exists():
        k = 1
        while folder.with_name(f"{folder.name}.attempt-{k}").exists():
            k += 1
        folder.rename(folder.with_name(f"{folder.name}.attempt-{k}"))


def _recorded(folder: Path, status: str, message: str) -> dict[str, Any]:
    """A summary for a point whose worker died or never ran."""
    s = {"status": status, "success": False, "complete": False, "message": message}
    folder.mkdir(parents=True, exist_ok=True)
    old = {}
    if (folder / "summary.json").exists():
        try:
            old = json.loads((folder / "summary.json").read_text())
        except (OSError, ValueError):
            old = {}
    if not old or old.get("complete") is False and old.get("status") == "killed":
        write_json(folder / "summary.json", {**old, **s})
    return s


def _mask_signals() -> None:
    import signal

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)


def _logged(p: SweepPoint, folder: Path) -> bool:
    """Whether a point of an earlier attempt of this sweep has its MLflow run already."""
    from climbopt.tracking.store import find_run

    try:
        return find_run(p.spec.experiment.name, f"{folder.parent.name}/{folder.name}") \
            is not None
    except Exception:  # noqa: BLE001 - when in doubt, log it
        return False


def _result(fut, p: SweepPoint, folder: Path, deaths: int = 0) -> dict[str, Any]:
    try:
        return fut.result()
    except BaseException as exc:  # noqa: BLE001 - a point's failure is a result
        status = "killed" if is_worker_death(exc) else "failed"
        why = f"worker died {deaths} times while solving it; " if deaths else ""
        return _recorded(folder, status, f"{why}{type(exc).__name__}: {exc}")


def _log_child(parent, p: SweepPoint, s: dict[str, Any], folder: Path) -> None:
    if parent is None:
        return
    from climbopt.runs.runner import log_summary
    from climbopt.tracking.store import TrackedRun

    child = TrackedRun(p.spec.experiment.name, run_name=f"{folder.parent.name}/{folder.name}",
                       parent_run_id=parent.run_id,
                       tags={"climbopt.spec_hash": p.spec.hash(),
                             **{f"sweep.{k}": str(v) for k, v in p.values.items()}})
    if "spec" not in s:
        s = {**s, "spec": p.spec.to_dict()}
    try:
        log_summary(child, s, folder, s.get("status", "failed"))
    except BaseException:
        child.end("KILLED")  # never left RUNNING
        raise


def _row(p: SweepPoint, s: dict[str, Any], folder: Path, resumed: bool = False,
         deaths: int = 0) -> dict[str, Any]:
    row: dict[str, Any] = {"index": p.index, "chain": p.chain,
                           "warm_from": "" if p.warm_from is None else p.warm_from,
                           "resumed": resumed, "worker_deaths": deaths,
                           "spec_hash": p.spec.hash()}
    row.update(p.values)
    for k in COLUMNS[3:-1]:  # None (an empty cell): not a solution's figure, or missing
        row[k] = solution_figure(s, k)
    for k in s.get("work_fraction") or {}:
        row[f"work_fraction.{k}"] = solution_figure(s, f"work_fraction.{k}")
    row["folder"] = str(folder)
    return row


def _counts(rows) -> dict[str, int]:
    out = {"points": len(rows)}
    for st in ("optimal", "infeasible", "max_iterations", "failed", "killed"):
        out[st] = sum(1 for r in rows if r["status"] == st)
    return out


def _write(out: Path, plan: SweepPlan, rows: list[dict[str, Any]], plot: bool = True) -> None:
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with atomic(out / "sweep.csv") as tmp:
        with open(tmp, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=keys)
            w.writeheader()
            w.writerows(rows)
    if not plot:
        return
    from climbopt.plots import sweep_plot

    with atomic(out / "sweep.png") as tmp:
        sweep_plot(plan, rows, tmp)


def exit_code(rows) -> int:
    """0 when every point ended with a status; 3 when any is failed or killed."""
    return 3 if any(r["status"] in ("failed", "killed") for r in rows) else 0
