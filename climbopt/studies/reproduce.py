"""``climbopt reproduce``: run a study (:mod:`climbopt.studies.study`) and score the paper's
claims under every assumption set.

Each assumption set is one sweep of the sweep executor (:func:`climbopt.studies.sweep.
run_sweep`): its points are the claims file's runs (a run's ``warm_from`` is its continuation
predecessor) and the points of its sweeps (their own continuation chains), all with the set's
overrides. The sets run one after the other, each nested under the study's one MLflow parent;
``--resume`` finishes a study in ``--out`` without solving again what ended with a status.
The study folder holds ``study.md`` (the claims x sets table, the best-matching set, the
sensitivities, the figures side by side), ``table.csv``, ``sensitivity.csv``, ``sets/NAME``
(each set's sweep) and ``figures/NAME`` (the report's Fig. 5, 7, 8, 9 and Table III for the
printed and the best-matching set).
"""

from __future__ import annotations

import csv
import json
import re
import sys
import time
from pathlib import Path
from typing import Any

from climbopt.errors import SpecError
from climbopt.studies.study import AssumptionSet, Study, load_study
from climbopt.studies.sweep_plan import SweepPlan, SweepPoint


def slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.=+-]+", "_", name)


def plan_set(study: Study, s: AssumptionSet, workers: int = 1) -> SweepPlan:
    """Every point of one assumption set, validated (a SpecError names the set and field)."""
    from climbopt.problem.resolve import load_spec
    from climbopt.problem.spec import read_toml
    from climbopt.studies.sweep_plan import plan

    common = [*study.set, *s.overrides(), f"experiment.name={study.experiment}"]
    points: list[SweepPoint] = []
    index: dict[str, int] = {}
    where = "runs"
    try:
        for name, src in study.claims.runs.items():
            where = name
            spec = load_spec(src.path, [*src.set, *common])
            index[name] = len(points)
            points.append(SweepPoint(len(points), {"source": name}, spec, len(points), None))
        for name, src in study.claims.runs.items():
            if src.warm_from is not None:  # two optima compared from a shared start
                p, w = points[index[name]], index[src.warm_from]
                points[index[name]] = SweepPoint(p.index, p.values, p.spec, points[w].chain, w)
        for name, src in study.claims.sweeps.items():
            where = name
            data = read_toml(src.path)
            if name in study.sweep_values:
                if src.x not in data.get("sweep", {}):
                    raise SpecError(f"sweeps.{name}", f"the sweep spec has no flat key "
                                    f"{src.x!r} to thin")
                data["sweep"][src.x] = list(study.sweep_values[name])
            pl = plan(data, [*src.set, *common], workers=workers)
            off, chains = len(points), 1 + max(p.chain for p in points) if points else 0
            points += [SweepPoint(off + p.index, {"source": name, **p.values}, p.spec,
                                  chains + p.chain,
                                  None if p.warm_from is None else off + p.warm_from)
                       for p in pl.points]
    except SpecError as exc:
        raise SpecError(f"set {s.name!r}, {where}: {exc.field}", exc.message) from None
    return SweepPlan({"source": list(dict.fromkeys(p.values["source"] for p in points))},
                     "study", True, "cot", points)


def select_sets(study: Study, only: list[str] | None) -> Study:
    if not only:
        return study
    names = [s.name for s in study.sets]
    for n in only:
        if n not in names:
            raise SpecError("--sets", f"no set {n!r} in the study; its sets: "
                            + ", ".join(repr(x) for x in names))
    from dataclasses import replace

    return replace(study, sets=tuple(s for s in study.sets
                                     if s.name == "printed" or s.name in only))


def check_out(out: Path, resume: bool) -> Path:
    from climbopt.studies.sweep import check_sweep_out

    return check_sweep_out(out, resume, marker="study.json", what="study")


def reproduce(study_path, out: Path, jobs: int | None = None, track: bool = True,
              resume: bool = False, executor=None, point_fn=None,
              only: list[str] | None = None, score_only: bool = False) -> tuple[int, Path]:
    """Run the study, write its pages; returns (exit code, study.md). Nothing is written
    before the study file and every point of every set are valid. ``only``: run these sets
    of the study (and the printed one, every comparison's reference). ``score_only``: solve
    nothing, score what ``out`` holds (a point not finished there is undecided data)."""
    from climbopt.runs.files import write_json
    from climbopt.studies.executor import default_workers
    from climbopt.studies.sweep import exit_code, run_sweep, solve_point

    study = select_sets(load_study(study_path), only)
    workers = executor.workers if executor is not None else jobs or default_workers()
    plans = {s.name: plan_set(study, s, workers) for s in study.sets}
    if score_only:
        if not (Path(out) / "study.json").is_file():
            raise SpecError("--score-only", f"{str(out)!r} holds no study to score")
        rows = {s.name: _saved_rows(Path(out) / "sets" / slug(s.name), plans[s.name])
                for s in study.sets}
        code = max(exit_code(r) for r in rows.values())
        return code, write_pages(Path(out), study, plans, rows, 0.0)
    out = check_out(out, resume)
    if executor is not None:
        for s, pl in plans.items():
            for p in pl.points:
                executor.check_args(p.spec, label=f"set {s!r} point {p.index}")
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "study.json", {
        "study": study.path, "claims": study.claims_path, "set": list(study.set),
        "sets": [{"name": s.name, "folder": f"sets/{slug(s.name)}",
                  "overrides": s.overrides(), "points": len(plans[s.name].points)}
                 for s in study.sets]})
    parent = guard = None
    if track:
        from climbopt.tracking.background import RunGuard
        from climbopt.tracking.store import TrackedRun

        parent = TrackedRun(study.experiment, run_name=out.name,
                            tags={"climbopt.kind": "study", "climbopt.study": study.path})
        guard = RunGuard(parent.run_id)
    rows: dict[str, list[dict[str, Any]]] = {}
    t0, code = time.perf_counter(), 0
    try:
        for i, s in enumerate(study.sets):
            print(f"reproduce: set {i + 1}/{len(study.sets)} {s.name!r} "
                  f"({len(plans[s.name].points)} points)", file=sys.stderr, flush=True)
            rows[s.name], _ = run_sweep(
                plans[s.name], out / "sets" / slug(s.name), jobs=jobs, track=track,
                executor=executor, resume=resume, point_fn=point_fn or solve_point,
                parent_run_id=parent.run_id if parent else None, plot=False)
            code = max(code, exit_code(rows[s.name]))
    except KeyboardInterrupt:
        if parent is not None:
            parent.end("KILLED")
            guard.close()
        raise
    seconds = time.perf_counter() - t0
    page = write_pages(out, study, plans, rows, seconds)
    if parent is not None:
        for f in ("study.md", "table.csv", "sensitivity.csv"):
            parent.c.log_artifact(parent.run_id, str(out / f))
        parent.log(tags={"status": "complete" if code == 0 else "incomplete"},
                   metrics={"seconds": seconds})
        parent.end("FINISHED")
        guard.close()
    return code, page


def _saved_rows(folder: Path, plan: SweepPlan) -> list[dict[str, Any]]:
    """A set's rows as its sweep.csv holds them, matched to the plan by spec hash; a point
    not there is ``killed`` (never ran)."""
    saved = {}
    if (folder / "sweep.csv").is_file():
        with open(folder / "sweep.csv") as fh:
            saved = {r["spec_hash"]: r for r in csv.DictReader(fh)}
    return [saved.get(p.spec.hash(), {"status": "killed", "folder": str(folder / "absent")})
            for p in plan.points]


def collect(study: Study, plans: dict[str, SweepPlan],
            rows: dict[str, list[dict[str, Any]]]) -> dict[str, tuple[dict, dict]]:
    """set -> (runs: name -> summary, sweeps: name -> summaries with their x value)."""
    data = {}
    for name, rs in rows.items():
        runs: dict[str, Any] = {}
        sweeps: dict[str, list[Any]] = {}
        for p, r in zip(plans[name].points, rs):
            f = Path(r["folder"]) / "summary.json"
            try:
                s = json.loads(f.read_text())
            except (OSError, ValueError):
                s = {"status": r.get("status") or "failed"}
            src = p.values["source"]
            if src in study.claims.runs:
                runs[src] = s
            else:
                x = study.claims.sweeps[src].x
                sweeps.setdefault(src, []).append({**s, x: p.values[x]})
        data[name] = (runs, sweeps)
    return data


def write_pages(out: Path, study: Study, plans, rows, seconds: float) -> Path:
    from climbopt.runs.files import atomic
    from climbopt.studies import scoring

    data = collect(study, plans, rows)
    verdicts = scoring.score(study.claims, data)
    best = scoring.best_set(verdicts, study.sets)
    sens = scoring.sensitivity(study.claims, verdicts, study.sets)
    scoring.write_table_csv(out / "table.csv", study.claims, verdicts)
    with atomic(out / "sensitivity.csv") as tmp:
        with open(tmp, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=["claim", "from", "assumption", "level",
                                               "effect", "printed", "measured"])
            w.writeheader()
            w.writerows({k: scoring.fmt(v) for k, v in r.items()} for r in sens)
    figs = {n: figures(out / "figures" / slug(n), study, plans[n], rows[n], data[n])
            for n in dict.fromkeys(["printed", best]) if n in rows}
    never = [c.id for c in study.claims.claims
             if not any(verdicts[n][c.id].met for n in verdicts)]
    met, missed, und = scoring.counts(verdicts[best])
    lines = ["# Reproduction study", "",
             f"`climbopt reproduce {study.path}`: {len(study.sets)} assumption sets, "
             f"{sum(len(p.points) for p in plans.values())} points, "
             f"{seconds:.0f} s (solved in this invocation; resumed points are not timed).", ""]
    if study.set:
        lines += ["Overrides on every point: " + ", ".join(f"`{s}`" for s in study.set), ""]
    if study.sweep_values:
        lines += ["Thinned sweeps: " + "; ".join(
            f"{k} at {', '.join(f'{v:g}' for v in vs)}" for k, vs in study.sweep_values.items())
            + ".", ""]
    lines += ["## Assumption sets", "", "| set | changes from the printed reading |", "|---|---|"]
    lines += [f"| `{s.name}` | {', '.join(f'`{o}`' for o in s.overrides()) or 'none'} |"
              for s in study.sets]
    lines += ["", "## Claims x assumption sets", "",
              "Each cell: met, missed or undecided (data missing), and the measured value; "
              "the paper's value in its own column (table.csv: how each was decided).", "",
              *scoring.table_md(study.claims, verdicts), "",
              f"**Best-matching set: `{best}`** ({met} met, {missed} missed, {und} undecided "
              f"of {len(study.claims.claims)}).", ""]
    miss = [v for v in verdicts[best].values() if v.met is not True]
    if miss:
        lines += ["What it still misses:", ""]
        lines += [f"- {v.claim}: {v.why}" for v in miss]
        lines += [""]
    lines += ["Met by no set: " + (", ".join(never) if never else "none") + ".", "",
              "## Sensitivity (one assumption at a time)", "",
              *scoring.sensitivity_md(sens), "", "## Figures: printed and best-matching", ""]
    lines += side_by_side(out, figs)
    page = out / "study.md"
    with atomic(page) as tmp:
        Path(tmp).write_text("\n".join(lines) + "\n")
    return page


def figures(folder: Path, study: Study, plan: SweepPlan, rows, data) -> Path:
    """The report's page (Fig. 5, 7, 8, 9, Table III) for one set, from its points."""
    from climbopt.plots import sweep_plot
    from climbopt.studies.report import _write

    runs, _ = data
    folders = {}
    for p, r in zip(plan.points, rows):
        src = p.values["source"]
        if src in study.claims.runs:
            folders[src] = Path(r["folder"])
            if runs[src].get("status") == "optimal":
                draw_run(folders[src])
    sweep_rows, sweep_plans = {}, {}
    for name, src in study.claims.sweeps.items():
        pts = [(p, r) for p, r in zip(plan.points, rows) if p.values["source"] == name]
        sp = SweepPlan({src.x: [p.values[src.x] for p, _ in pts]}, "product", True, "cot",
                       [p for p, _ in pts])
        # a point not solved yet (a partial set) has a row without its swept value
        sweep_rows[name] = [{src.x: p.values[src.x], **r} for p, r in pts]
        sweep_plans[name] = sp
        (folder / "sweeps" / name).mkdir(parents=True, exist_ok=True)
        sweep_plot(sp, sweep_rows[name], folder / "sweeps" / name / "sweep.png")
    folder.mkdir(parents=True, exist_ok=True)
    return _write(folder, {k: runs[k] for k in folders}, folders, sweep_rows, sweep_plans,
                  heading=f"Set `{folder.name}` of a `climbopt reproduce` study")


def draw_run(folder: Path) -> None:
    """A point's trajectory and energy figures (sweep points are solved without them)."""
    from climbopt import plots
    from climbopt.runs.export import load_run
    from climbopt.runs.files import atomic

    if (folder / "trajectory.png").exists() and (folder / "energy_work.png").exists():
        return
    sol, model, phases = load_run(folder)
    with atomic(folder / "trajectory.png") as tmp:
        plots.stick_figure(model, sol, tmp, phases=phases)
    with atomic(folder / "energy_work.png") as tmp:
        plots.energy_work(model, sol, phases, tmp)


def side_by_side(out: Path, pages: dict[str, Path]) -> list[str]:
    names = list(pages)
    files: list[str] = []
    for page in pages.values():
        files += [f.name for f in sorted(page.parent.glob("*.png")) if f.name not in files]
    lines = ["| figure | " + " | ".join(f"`{n}`" for n in names) + " |",
             "|---|" + "---|" * len(names)]
    for f in files:
        cells = [f"![{f}]({(pages[n].parent / f).relative_to(out)})"
                 if (pages[n].parent / f).exists() else "(no solution)" for n in names]
        lines.append(f"| {f} | " + " | ".join(cells) + " |")
    lines += ["", "Table III of each: " + ", ".join(
        f"[`{n}`]({pages[n].relative_to(out)})" for n in names) + "."]
    return lines


def add_parser(sub) -> None:
    p = sub.add_parser("reproduce", help="run a reproduction study: the paper's claims under "
                       "each reading of its open assumptions")
    p.add_argument("study", nargs="?", type=Path, default=Path("runs/paper/study.toml"),
                   help="study file (default runs/paper/study.toml)")
    p.add_argument("--out", type=Path, default=None, help="study folder (default "
                   "runs/out/reproduce/study-STAMP)")
    p.add_argument("--jobs", type=int, default=None, help="parallel workers (default: all "
                   "cores)")
    p.add_argument("--resume", action="store_true", help="finish the study in --out: points "
                   "that ended with a status are not solved again")
    p.add_argument("--executor", choices=("local", "dask"), default="local",
                   help="local processes (default) or a Dask cluster (--scheduler)")
    p.add_argument("--scheduler", default="local", metavar="ADDRESS|local",
                   help="with --executor dask: tcp://host:8786, or 'local' for a LocalCluster "
                   "of --jobs workers (docs/cluster.md)")
    p.add_argument("--sets", default=None, metavar="NAME;NAME;...",
                   help="run only these sets of the study (';'-separated names as study.md "
                   "lists them; the printed set is always run); --resume adds to them")
    p.add_argument("--score-only", action="store_true", help="solve nothing: score what the "
                   "study in --out holds (unfinished points are undecided) and rewrite its pages")
    p.add_argument("--no-track", action="store_true", help="do not log to MLflow")


def main_reproduce(args) -> int:
    import datetime as dt

    if args.jobs is not None and args.jobs < 1:
        raise SpecError("--jobs", f"must be >= 1; got {args.jobs}")
    for flag in ("resume", "score_only"):
        if getattr(args, flag) and args.out is None:
            raise SpecError(f"--{flag.replace('_', '-')}", "needs --out, the folder of the "
                            "study")
    if args.score_only:
        code, page = reproduce(args.study, args.out, score_only=True,
                               only=[n.strip() for n in (args.sets or "").split(";")
                                     if n.strip()] or None)
        print(f"saved         {page}")
        return code
    only = [n.strip() for n in args.sets.split(";") if n.strip()] if args.sets else None
    select_sets(load_study(args.study), only)  # bad input: exit 2 before a cluster starts
    out = args.out or Path("runs/out/reproduce") / \
        f"study-{dt.datetime.now(dt.UTC).strftime('%Y%m%d-%H%M%S')}"
    check_out(out, args.resume)
    executor = None
    if args.executor == "dask":
        from climbopt.studies.executor import DaskExecutor

        executor = DaskExecutor(args.scheduler, jobs=args.jobs)
        out = Path(out).resolve()  # the workers write the point folders
    try:
        code, page = reproduce(args.study, out, args.jobs, track=not args.no_track,
                               resume=args.resume, executor=executor, only=only)
    except KeyboardInterrupt:
        print("climbopt: interrupted; finish the study with --resume", file=sys.stderr)
        return 3
    finally:
        if executor is not None:
            executor.shutdown()
    print(f"saved         {page}")
    return code
