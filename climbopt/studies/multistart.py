"""Multi-start: one spec solved from several named initial guesses in parallel, best kept.

The nominal climb has several local optima (docs/paper.md: different guesses converge to different
CoT). ``multistart(spec, guesses, out)`` solves ``spec`` once per named strategy of
:mod:`climbopt.nlp.guess` (each through the one run path, untracked, in its own folder
``out/guess-<name>``), in parallel through :class:`climbopt.studies.executor.LocalExecutor`, writes
every result to ``out/multistart.csv`` and ``out/multistart.json`` and names the best: the lowest
CoT among the optimal solves (ties: the order of ``guesses``). Deterministic: which guess wins does
not depend on which job finishes first.
"""

from __future__ import annotations

import csv
import json
from dataclasses import replace
from pathlib import Path
from typing import Any

from climbopt.runs.solution import _jsonable, solution_figure

COLUMNS = ("guess", "status", "success", "cot", "objective", "iterations", "solve_seconds",
           "build_seconds", "max_violation", "folder", "best")


def solve_guess(spec, strategy: str, folder: str) -> dict[str, Any]:
    """Worker: ``spec`` from the named cold start ``strategy``, on its first level only (not
    certified: the NLP a certified run starts on, so that the run warm-started from the best
    guess gets its multipliers too, and refines once, not once per guess); returns its
    summary."""
    from climbopt.runs.runner import run

    spec = replace(spec, initial_guess=replace(spec.initial_guess, strategy=strategy,
                                               from_run=None),
                   accuracy=replace(spec.accuracy, certify=False))
    sol, _ = run(spec, out=Path(folder), track=False, figures=False, sensitivity=False)
    return _jsonable(sol.summary)


def best_index(rows: list[dict[str, Any]]) -> int | None:
    """The row with the lowest CoT among the optimal ones (first on ties), or None."""
    ok = [(r["cot"], i) for i, r in enumerate(rows)
          if r.get("status") == "optimal" and isinstance(r.get("cot"), (int, float))]
    return min(ok)[1] if ok else None


def multistart(spec, guesses: list[str] | tuple[str, ...], out: Path, jobs: int | None = None,
               executor=None) -> tuple[list[dict[str, Any]], int | None]:
    """Solve ``spec`` from every guess; returns the rows (one per guess, in order) and the
    index of the best (None when no guess reached an optimum)."""
    from climbopt.nlp.guess import STRATEGIES
    from climbopt.studies.executor import LocalExecutor

    unknown = [g for g in guesses if g not in STRATEGIES]
    if unknown:
        from climbopt.errors import SpecError

        raise SpecError("initial_guess.multistart", f"unknown strategies {unknown}; known: "
                        f"{', '.join(sorted(STRATEGIES))}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ex = executor or LocalExecutor(jobs or min(len(guesses), _cores()))
    try:
        futs = [ex.submit(solve_guess, spec, g, str(out / f"guess-{g}")) for g in guesses]
        summaries = []
        for f in futs:
            try:
                summaries.append(f.result())
            except Exception as exc:  # noqa: BLE001 - a guess's failure is a result
                summaries.append({"status": "failed", "success": False,
                                  "message": f"{type(exc).__name__}: {exc}"})
    finally:
        if executor is None:
            ex.shutdown()
    rows = []
    for g, s in zip(guesses, summaries):
        rows.append({"guess": g, **{k: solution_figure(s, k) for k in COLUMNS[1:-2]},
                     "folder": f"guess-{g}", "best": False})
    best = best_index(rows)
    if best is not None:
        rows[best]["best"] = True
    with open(out / "multistart.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)
    (out / "multistart.json").write_text(json.dumps(_jsonable(
        {"guesses": list(guesses), "best": None if best is None else rows[best]["guess"],
         "rows": rows}), indent=2))
    return rows, best


def parse_guesses(text: str) -> list[str]:
    """``"default,hold"`` -> names, each a registered strategy (SpecError otherwise)."""
    from climbopt.errors import SpecError
    from climbopt.nlp.guess import STRATEGIES

    guesses = [g.strip() for g in str(text).split(",") if g.strip()]
    if not guesses or len(set(guesses)) != len(guesses):
        raise SpecError("--multistart", f"needs distinct strategy names, e.g. default,hold; "
                        f"known: {', '.join(sorted(STRATEGIES))}")
    unknown = [g for g in guesses if g not in STRATEGIES]
    if unknown:
        raise SpecError("--multistart", f"unknown strategies {', '.join(unknown)}; known: "
                        f"{', '.join(sorted(STRATEGIES))}")
    return guesses


def run_multistart(spec, guesses_text: str, out=None, track: bool = True,
                   figures: bool = True, progress=None, run_name: str | None = None,
                   solver_options=None, sensitivity: bool = True):
    """``climbopt run --multistart``: every guess solved on the first level (in
    ``<run>/multistart``; :func:`solve_guess`), then the run itself, through the one run path
    (certified under the defaults), warm-started from the best optimum (cold from the spec's
    own strategy if no guess reached one). In MLflow the run has one child per guess and
    ``multistart.csv`` among its artifacts. Returns (Solution, run folder)."""
    from climbopt.runs.runner import check_out, default_out, log_summary, run

    guesses = parse_guesses(guesses_text)
    folder = check_out(Path(out) if out is not None else default_out(spec))
    rows, best = multistart(spec, guesses, folder / "multistart")
    final = spec
    if best is not None:
        warm = str((folder / "multistart" / rows[best]["folder"]).resolve())
        final = replace(spec, initial_guess=replace(spec.initial_guess, from_run=warm))
    sol, folder = run(final, out=folder, track=track, figures=figures, progress=progress,
                      run_name=run_name, solver_options=solver_options, sensitivity=sensitivity)
    sol.summary["multistart"] = [{k: r[k] for k in ("guess", "status", "cot", "iterations",
                                                    "best")} for r in rows]
    sol.save(folder)
    parent = sol.summary.get("mlflow_run_id")
    if track and parent:
        from climbopt.tracking.store import TrackedRun

        for r in rows:
            gf = folder / "multistart" / r["folder"]
            f = gf / "summary.json"
            s = json.loads(f.read_text()) if f.exists() else {"status": r["status"]}
            child = TrackedRun(spec.experiment.name,
                               run_name=f"{run_name or folder.name}: guess={r['guess']}",
                               parent_run_id=parent, tags={"climbopt.nlp.guess": r["guess"]})
            log_summary(child, s, gf, s.get("status", "failed"))
    return sol, folder


def _cores() -> int:
    from climbopt.studies.executor import default_workers

    return default_workers()


def table(rows: list[dict[str, Any]], folder: Path | None = None) -> list[str]:
    """The per-guess table ``climbopt run --multistart`` prints (best marked *), with why
    each non-optimal guess ended as it did."""
    from climbopt.runs.explain import why

    out = [f"{'guess':<12}{'status':<16}{'CoT':>10}{'iter':>6}{'solve s':>9}"]
    for r in rows:
        cot = r.get("cot") if r.get("status") == "optimal" else None
        cs = f"{cot:10.4g}" if isinstance(cot, (int, float)) else f"{'':>10}"
        it, sec = r.get("iterations"), r.get("solve_seconds")
        it = "" if it is None else it
        ss = f"{sec:9.2f}" if isinstance(sec, (int, float)) else f"{'':>9}"
        out.append(f"{r['guess']:<12}{r.get('status')!s:<16}{cs}{it!s:>6}{ss}"
                   + ("  * best" if r.get("best") else ""))
        if r.get("status") != "optimal" and folder is not None:
            f = Path(folder) / r["folder"] / "summary.json"
            s = json.loads(f.read_text()) if f.is_file() else r
            out += ["  " + w for w in why(s, Path(folder) / r["folder"])]
    return out
