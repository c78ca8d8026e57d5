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
    return Path("runs") / "out" / spec.experiment.name / f"{stamp}-{spec.hash()[:8]}"


def check_out(out: Path) -> Path:
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise SpecError("--out", f"{str(out)!r} exists and is not a folder")
    if out.is_dir() and (out / "summary.json").exists():
        raise SpecError("--out", f"{str(out)!r} already holds a run; choose another folder")
    return out


def _write_summary(folder: Path, summary: dict[str, Any]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "summary.json").write_text(json.dumps(_jsonable(summary), indent=2))


def run(spec: Spec, out: Path | None = None, track: bool = True,
        solver_options: dict[str, Any] | None = None, warm_start: Any = None,
        parent_run_id: str | None = None, figures: bool = True, progress: Any = None,
        run_name: str | None = None) -> tuple[Solution, Path]:
    """Solve ``spec``; returns the solution and its run folder (written in every case).

    ``progress``: a callable given each solver iteration (``ON_ITERATION``, for backends that
    report progress); ``run_name``: the MLflow run's name (default: the folder's)."""
    from climbopt.runs.problem import Problem

    folder = check_out(Path(out) if out is not None else default_out(spec))
    base = {"spec": spec.to_dict(), "plugins": plugin_names(spec), "versions": versions(),
            "spec_hash": spec.hash(), "complete": False}
    tracked = None
    if track:
        from climbopt.tracking.store import BackgroundRun

        tracked = BackgroundRun(spec.experiment.name, run_name=run_name or folder.name,
                                parent_run_id=parent_run_id,
                                tags={"climbopt.spec_hash": spec.hash(),
                                      "climbopt.folder": str(folder)})
    folder.mkdir(parents=True, exist_ok=True)
    sol = None
    problem = None
    try:
        problem = Problem(spec)
        if warm_start is None and spec.initial_guess.from_run is not None:
            from climbopt.nlp.guess import warm_start_from

            warm_start = warm_start_from(Solution.load(spec.initial_guess.from_run), problem)
        opts = {"output_file": folder / "ipopt.log", **(solver_options or {})}
        if progress is not None and problem.resolved.backend_cls.reports_progress:
            from climbopt.plugin.interfaces import ON_ITERATION

            opts[ON_ITERATION] = progress
        if spec.accuracy.certify:  # refine the state resolution until the tolerances hold
            from climbopt.runs.certify import certify

            problem, sol = certify(spec, opts, warm_start, problem)
        else:
            sol = problem.solve(opts, warm_start=warm_start)
        sol.summary.update(base)
        _verify_and_save(problem, sol, folder, figures)
        sol.summary["complete"] = True
        if tracked:
            sol.summary["mlflow_run_id"] = tracked.run_id
        sol.save(folder)
    except KeyboardInterrupt:
        summary = {**base, **(sol.summary if sol else {}), "status": "killed",
                   "success": False, "complete": False, "message": "interrupted (Ctrl-C)"}
        if tracked:
            summary["mlflow_run_id"] = tracked.run_id
        _write_summary(folder, summary)
        if tracked:
            log_summary(tracked, summary, folder, "killed")
        raise
    except Exception as exc:
        summary = {**base, **(sol.summary if sol else {}), "status": "failed", "success": False,
                   "message": f"{type(exc).__name__}: {exc}"}
        (folder / "traceback.txt").write_text(traceback.format_exc())
        if tracked:
            summary["mlflow_run_id"] = tracked.run_id
        _write_summary(folder, summary)
        sol = Solution({}, summary)
    if tracked:
        log_summary(tracked, sol.summary, folder, sol.summary["status"])
    return sol, folder


def _verify_and_save(problem, sol: Solution, folder: Path, figures: bool) -> None:
    from climbopt.runs.verify import resimulate

    model, phases = problem.model, problem.ocp.phases
    ver = resimulate(model, sol, phases)
    ver.pop("trajectory")
    sol.summary.update(ver)
    (folder / "active_constraints.json").write_text(
        json.dumps(_jsonable(problem.active_report()), indent=2))
    sol.save(folder)
    if figures:
        from climbopt import plots

        plots.stick_figure(model, sol, folder / "trajectory.png", phases=phases)
        plots.energy_work(model, sol, phases, folder / "energy_work.png")


def log_summary(tracked, summary: dict[str, Any], folder: Path, status: str) -> None:
    from climbopt.tracking.store import MLFLOW_STATUS, flatten, git_commit, numeric_metrics

    params = flatten(summary.get("spec", {}))
    params.update({f"plugin.{k}": v for k, v in summary.get("plugins", {}).items()})
    tags = {"status": status, "climbopt.commit": git_commit(),
            **{f"version.{k}": v for k, v in summary.get("versions", {}).items()}}
    tracked.log(params, numeric_metrics(summary), tags)
    tracked.artifacts(folder)
    tracked.end(MLFLOW_STATUS.get(status, "FAILED"))
