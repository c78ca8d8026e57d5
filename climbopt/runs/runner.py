"""Every run follows one path: spec -> validated -> model built -> transcribed -> solved ->
verified by re-simulation -> files saved -> logged to MLflow.

A failed or infeasible solve is a result: its folder and MLflow run are written with that
status. Ctrl-C ends the MLflow run KILLED and leaves a summary that says ``killed`` and
``complete: false``.
"""

from __future__ import annotations

import datetime as _dt
import json
import traceback
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

from climbopt.errors import SpecError
from climbopt.plugin.registry import registry
from climbopt.problem.spec import Spec
from climbopt.runs.solution import Solution, _jsonable

PACKAGES = ("climbopt", "casadi", "numpy", "scipy", "mlflow", "pyomo", "pluggy")


def versions() -> dict[str, str]:
    out = {}
    for p in PACKAGES:
        try:
            out[p] = version(p)
        except PackageNotFoundError:
            out[p] = "not installed"
    return out


def plugin_names(spec: Spec) -> dict[str, str]:
    reg = registry()
    out = {}
    for kind, name in (("morphology", spec.morphology.name), ("phases", spec.phases.name),
                       ("objective", spec.objective.name),
                       ("transcription", spec.transcription.name),
                       ("backend", spec.backend.name)):
        info = reg.info(kind, name)
        out[kind] = f"{name} ({info.package} {info.version})"
    return out


def default_out(spec: Spec) -> Path:
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%d-%H%M%S-%f")
    from climbopt.runs.files import confined

    folder = Path("runs") / "out" / spec.experiment.name / f"{stamp}-{spec.hash()[:8]}"
    try:  # experiment names are checked with the spec; this keeps any other name inside too
        confined(Path("runs") / "out", spec.experiment.name, folder.name)
    except ValueError as exc:
        raise SpecError("experiment.name", str(exc)) from None
    return folder


def check_out(out: Path) -> Path:
    """``out`` as a new run folder: not a file, not a folder holding a run, creatable and
    writable (a SpecError naming ``--out`` otherwise; nothing is created)."""
    from climbopt.runs.files import check_writable

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise SpecError("--out", f"{str(out)!r} exists and is not a folder")
    if out.is_dir() and (out / "summary.json").exists():
        raise SpecError("--out", f"{str(out)!r} already holds a run; choose another folder")
    return check_writable(out)


def _write_summary(folder: Path, summary: dict[str, Any]) -> None:
    from climbopt.runs.files import write_json

    folder.mkdir(parents=True, exist_ok=True)
    write_json(folder / "summary.json", _jsonable(summary))


def _write_failed(summary: dict[str, Any], what: str, exc: BaseException) -> None:
    """Record a file that could not be written (disk full, ...) in the summary."""
    summary.setdefault("write_errors", []).append(f"{what}: {type(exc).__name__}: {exc}")


def run(spec: Spec, out: Path | None = None, track: bool = True,
        solver_options: dict[str, Any] | None = None, warm_start: Any = None,
        parent_run_id: str | None = None, figures: bool = True, progress: Any = None,
        run_name: str | None = None, sensitivity: bool = True) -> tuple[Solution, Path]:
    """Solve ``spec``; returns the solution and its run folder (written in every case).

    ``progress``: a callable given each solver iteration (``ON_ITERATION``, for backends that
    report progress); ``run_name``: the MLflow run's name (default: the folder's);
    ``sensitivity``: the optimum's sensitivities (:mod:`climbopt.runs.sensitivity`).

    Ctrl-C and SIGTERM at any stage (build, solve, re-simulation, figures, logging) stop the
    run: its summary says ``killed`` and ``complete: false``, its MLflow run ends KILLED, and
    :class:`climbopt.runs.interrupt.Interrupted` (a KeyboardInterrupt) is raised."""
    from climbopt.runs import interrupt

    with interrupt.handling():
        return _run(spec, out, track, solver_options, warm_start, parent_run_id, figures,
                    progress, run_name, sensitivity)


def _run(spec, out, track, solver_options, warm_start, parent_run_id, figures, progress,
         run_name, sensitivity):
    from climbopt.runs import interrupt
    from climbopt.runs.problem import Problem, start_resolution

    check = interrupt.check
    stage = "start"

    def begin(name: str) -> None:
        nonlocal stage
        stage = name
        _announce(name)

    folder = check_out(Path(out) if out is not None else default_out(spec))
    base = {"spec": spec.to_dict(), "plugins": plugin_names(spec), "versions": versions(),
            "spec_hash": spec.hash(), "complete": False}
    tracked = None
    sol = None
    try:
        folder.mkdir(parents=True, exist_ok=True)
        # until the run ends, its summary says it did not finish: a process killed outright
        # (SIGKILL, power loss) leaves a folder that says so
        _write_summary(folder, {**base, "status": "killed", "success": False,
                                "message": "the run did not finish (its process ended first)"})
        if track:
            from climbopt.tracking.background import BackgroundRun
            from climbopt.tracking.store import StoreError

            try:
                tracked = BackgroundRun(spec.experiment.name, run_name=run_name or folder.name,
                                        parent_run_id=parent_run_id,
                                        tags={"climbopt.spec_hash": spec.hash(),
                                              "climbopt.folder": str(folder)})
            except StoreError as exc:  # said now; the run goes on and its folder is complete
                _tracking_failed(base, exc)
        check()
        begin("build")
        source = (Solution.load(spec.initial_guess.from_run) if warm_start is None
                  and spec.initial_guess.from_run is not None else None)
        problem = Problem(spec, start_resolution(spec, source))
        check()
        if source is not None:
            from climbopt.nlp.guess import warm_start_from

            warm_start = warm_start_from(source, problem)
        begin("solve")
        opts = {"output_file": folder / "ipopt.log", **(solver_options or {})}
        if progress is not None and problem.resolved.backend_cls.reports_progress:
            from climbopt.plugin.interfaces import ON_ITERATION

            opts[ON_ITERATION] = progress
        if spec.accuracy.certify:  # refine the state resolution until the tolerances hold
            from climbopt.runs.certify import certify

            problem, sol = certify(spec, opts, warm_start, problem)
        else:
            sol = problem.solve(opts, warm_start=warm_start)
        check()  # IPOPT returns NonIpopt_Exception_Thrown on an interrupt it caught
        sol.summary.update(base)
        _verify_and_save(problem, sol, folder, figures, check, begin, sensitivity)
        begin("save")
        sol.summary["complete"] = not sol.summary.get("write_errors")
        tracked = _with_run_id(tracked, sol.summary)
        try:
            sol.save(folder)
        except OSError as exc:
            _write_failed(sol.summary, "solution files", exc)
            sol.summary["complete"] = False
        check()
        begin("logging")
        if tracked:
            _track(tracked, sol.summary, folder, sol.summary["status"])
            tracked = None
        check()
    except KeyboardInterrupt as exc:
        summary = {**base, **(sol.summary if sol else {}), "status": "killed",
                   "success": False, "complete": False,
                   "message": f"{interrupt.reason(exc)} during {stage}"}
        _end_killed(folder, summary, tracked)
        raise
    except Exception as exc:
        if interrupt.received() is not None:  # the interrupt, turned into another error in C
            why = interrupt.Interrupted(interrupt.received())
            summary = {**base, **(sol.summary if sol else {}), "status": "killed",
                       "success": False, "complete": False,
                       "message": f"{why.reason} during {stage}"}
            _end_killed(folder, summary, tracked)
            raise why from exc
        summary = {**base, **(sol.summary if sol else {}), "status": "failed", "success": False,
                   "complete": False, "message": f"{type(exc).__name__}: {exc}"}
        try:
            _end_failed(folder, summary, tracked)
        except KeyboardInterrupt as why:  # interrupted while it logged the failure: killed
            summary.update(status="killed", complete=False,
                           message=f"{interrupt.reason(why)} during logging ({summary['message']})")
            _end_killed(folder, summary, tracked)
            raise
        sol = Solution({}, summary)
    return sol, folder


def _end_failed(folder: Path, summary: dict[str, Any], tracked) -> None:
    """A failed run's traceback and summary, then its MLflow run ended FAILED."""
    tracked = _with_run_id(tracked, summary)
    try:
        write_text(folder / "traceback.txt", traceback.format_exc())
        _write_summary(folder, summary)
    except OSError as exc2:
        _write_failed(summary, "summary.json", exc2)
    if tracked:
        _track(tracked, summary, folder, "failed")


def _with_run_id(tracked, summary: dict[str, Any]):
    """Put the MLflow run id in the summary; a tracking helper that failed (store unwritable,
    ...) is reported in the summary and dropped: the run folder stays complete."""
    if tracked is None:
        return None
    try:
        summary["mlflow_run_id"] = tracked.run_id
        return tracked
    except Exception as exc:  # noqa: BLE001 - tracking never costs a run its files
        _tracking_failed(summary, exc)
        return None


def _tracking_failed(summary: dict[str, Any], exc: BaseException) -> None:
    import sys

    summary["tracking_error"] = str(exc)
    summary.pop("mlflow_run_id", None)
    print(f"climbopt: warning: not tracked ({exc}); the run folder is complete: log it later "
          f"with `climbopt log FOLDER`", file=sys.stderr)


def _track(tracked, summary: dict[str, Any], folder: Path, status: str) -> None:
    """Log the run; a failure of the store is reported in summary.json, never raised."""
    try:
        log_summary(tracked, summary, folder, status)
    except Exception as exc:  # noqa: BLE001
        _tracking_failed(summary, exc)
        try:
            _write_summary(folder, summary)
        except OSError:
            pass


def _end_killed(folder: Path, summary: dict[str, Any], tracked) -> None:
    """A killed run's summary, then its MLflow run ended KILLED. Further signals are recorded,
    not raised (``runs.interrupt``), except while this waits on the tracking helper: a second
    signal then cuts the logging short, and the helper, which outlives us, ends the MLflow run
    KILLED (creating it first if it was still opening the store)."""
    from climbopt.runs import interrupt

    _announce("ending")
    try:
        with interrupt.abortable():
            tracked = _with_run_id(tracked, summary)
    except KeyboardInterrupt:
        tracked = None
    try:
        _write_summary(folder, summary)
    except OSError as exc:
        _write_failed(summary, "summary.json", exc)
    if tracked:
        try:
            with interrupt.abortable():
                log_summary(tracked, summary, folder, "killed")
        except (KeyboardInterrupt, Exception):  # noqa: BLE001 - the helper ends it KILLED
            pass


def write_text(path: Path, text: str) -> None:
    from climbopt.runs.files import write_text as _w

    _w(path, text)


def _announce(stage: str) -> None:
    """``$CLIMBOPT_STAGE_FILE``, if set, gets a line per stage as it begins (the fault tests
    send their signals at a stage)."""
    import os

    path = os.environ.get("CLIMBOPT_STAGE_FILE")
    if path:
        with open(path, "a") as f:
            f.write(stage + "\n")


def _verify_and_save(problem, sol: Solution, folder: Path, figures: bool, check,
                     begin=_announce, sensitivity: bool = True) -> None:
    from climbopt.runs.extract import solution_model
    from climbopt.runs.files import atomic, write_json
    from climbopt.runs.verify import resimulate

    model, phases = solution_model(problem.model, sol.summary), problem.ocp.phases
    begin("resimulate")
    ver = resimulate(model, sol, phases, ocp=problem.ocp)
    check()  # CVODES swallows an interrupt: the re-simulation's numbers are then garbage
    ver.pop("trajectory")
    sol.summary.update(ver)
    if sensitivity and sol.summary.get("status") == "optimal":
        from climbopt.runs.sensitivity import attach

        begin("sensitivity")
        attach(problem, sol)
        check()
    try:
        write_json(folder / "active_constraints.json", _jsonable(problem.active_report()))
        sol.save(folder)
    except OSError as exc:
        _write_failed(sol.summary, "solution files", exc)
    check()
    if figures:
        from climbopt import plots

        begin("figures")
        for name, draw in (("trajectory.png",
                            lambda p: plots.stick_figure(model, sol, p, phases=phases)),
                           ("energy_work.png",
                            lambda p: plots.energy_work(model, sol, phases, p)),
                           ("sensitivity.png", lambda p: plots.sensitivity(sol.summary, p))):
            if name == "sensitivity.png" and not sol.summary.get("elasticity"):
                continue
            try:
                with atomic(folder / name) as tmp:
                    draw(tmp)
            except OSError as exc:
                _write_failed(sol.summary, name, exc)
            check()


def log_summary(tracked, summary: dict[str, Any], folder: Path, status: str) -> None:
    from climbopt.tracking.store import (
        MLFLOW_STATUS,
        flatten,
        git_commit,
        numeric_metrics,
        step_metrics,
    )

    params = flatten(summary.get("spec", {}))
    params.update({f"plugin.{k}": v for k, v in summary.get("plugins", {}).items()})
    tags = {"status": status, "climbopt.commit": git_commit(),
            **{f"version.{k}": v for k, v in summary.get("versions", {}).items()}}
    tracked.log(params, numeric_metrics(summary), tags, step_metrics(summary))
    tracked.artifacts(folder)
    tracked.end(MLFLOW_STATUS.get(status, "FAILED"))


def log_folders(folders) -> int:
    """``climbopt log RUN_DIR...``: log saved run folders to the MLflow store, each as one run
    with its summary's status (a folder already logged, by its ``mlflow_run_id`` in this
    store, is left alone). Exit 0 when every folder is logged, 2 when one is not a run folder,
    3 when the store refuses one."""
    import sys

    from climbopt.tracking.store import StoreError, TrackedRun, check_store, client

    code = 0
    try:
        check_store()
    except StoreError as exc:
        print(f"climbopt: error: {exc}", file=sys.stderr)
        return 3
    for f in map(Path, folders):
        try:
            s = json.loads((f / "summary.json").read_text())
            if not isinstance(s, dict) or "status" not in s:
                raise ValueError("no status")
        except (OSError, ValueError) as exc:
            print(f"climbopt: error: {f}: not a run folder ({exc})", file=sys.stderr)
            code = max(code, 2)
            continue
        rid = s.get("mlflow_run_id")
        if rid:
            try:
                client().get_run(rid)
                print(f"{f}: already logged ({rid})")
                continue
            except Exception:  # noqa: BLE001 - not in this store
                pass
        name = (s.get("spec", {}).get("experiment", {}) or {}).get("name", "climbopt")
        try:
            from climbopt.problem.spec import check_experiment_name

            check_experiment_name(str(name))
        except SpecError as exc:
            print(f"climbopt: error: {f}: {exc}", file=sys.stderr)
            code = max(code, 2)
            continue
        try:
            tracked = TrackedRun(name, run_name=f.name,
                                 tags={"climbopt.spec_hash": str(s.get("spec_hash", ""))})
            s["mlflow_run_id"] = tracked.run_id
            s.pop("tracking_error", None)
            _write_summary(f, s)
            log_summary(tracked, s, f, s["status"])
            print(f"{f}: logged ({tracked.run_id}, {s['status']})")
        except Exception as exc:  # noqa: BLE001
            print(f"climbopt: error: {f}: {exc}", file=sys.stderr)
            code = 3
    return code
