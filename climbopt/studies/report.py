"""``climbopt report``: the paper's Fig. 5, 7, 8, 9 and Table III regenerated from fresh runs.

Every run and sweep goes through the one run path and is tracked in the MLflow experiment
``report`` (the report's own run holds the page and figures as artifacts). The specs are read from
``--specs`` (default ``runs/``): the nominal climb at the paper's printed reading
(``paper/nominal.toml``, P_max at the motor like every other spec here; the main job
``nominal.toml`` reads it at the link), torque2 (warm-started from the nominal optimum, so the
two optima share a start), no_tail, damping, jump_height, mesh, and the variants at dy = 40 mm,
dt = 0.14 s where the printed limits are feasible for every model.
"""

from __future__ import annotations

import csv
import json
import shutil
import sys
from pathlib import Path
from typing import Any

from climbopt.errors import SpecError
from climbopt.problem.resolve import load_spec
from climbopt.problem.spec import read_toml
from climbopt.runs.solution import solution_figure

EASY = ["task.jump_height=0.04", "task.stride_time=0.14"]
SINGLES = (  # (key, spec file, overrides, warm-start from key, label)
    ("nominal", "paper/nominal.toml", (), None, "tail, CoT (Fig. 5)"),
    ("torque2", "torque2.toml", (), "nominal", "tail, CoT + tau^2 / R (Fig. 8)"),
    ("no_tail", "no_tail.toml", (), None, "no tail, ankle D (Fig. 9)"),
    ("tail_40", "paper/nominal.toml", EASY, None, "tail, CoT, dy 40 mm, dt 0.14 s"),
    ("torque2_40", "torque2.toml", EASY, "tail_40", "tail, CoT + tau^2 / R, dy 40 mm"),
    ("no_tail_40", "no_tail.toml", EASY, None, "no tail, ankle D, dy 40 mm"),
)
SWEEPS = ("damping", "jump_height", "mesh")


def _specs(specs_dir: Path) -> None:
    for _, f, *_ in SINGLES:
        if not (specs_dir / f).is_file():
            raise SpecError("--specs", f"no {f} in {str(specs_dir)!r}")
    for s in SWEEPS:
        if not (specs_dir / f"{s}.toml").is_file():
            raise SpecError("--specs", f"no {s}.toml in {str(specs_dir)!r}")


def report(out: Path, specs_dir: Path = Path("runs"), jobs: int | None = None,
           track: bool = True, sweeps: tuple[str, ...] = SWEEPS,
           sets: tuple[str, ...] = ()) -> tuple[int, Path]:
    """Run everything, write ``out/report.md`` and the figures; returns (exit code, page).
    ``sets`` (``KEY=VALUE``) apply to every run and sweep, e.g. ``limits.wall=contact_points``
    for the paper's wall, certified, or ``accuracy.mesh=paper`` for the paper's reading."""
    from climbopt.runs.runner import check_out, run
    from climbopt.studies.executor import default_workers
    from climbopt.studies.sweep import exit_code, run_sweep
    from climbopt.studies.sweep_plan import plan

    _specs(specs_dir)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise SpecError("--out", f"{str(out)!r} exists and is not a folder")
    if (out / "report.md").exists():
        raise SpecError("--out", f"{str(out)!r} already holds a report; choose another folder")
    name = [*sets, "experiment.name=report"]
    specs = {k: load_spec(specs_dir / f, [*ov, *name]) for k, f, ov, *_ in SINGLES}
    plans = {s: plan(read_toml(specs_dir / f"{s}.toml"), name, workers=jobs or default_workers())
             for s in sweeps}
    out.mkdir(parents=True, exist_ok=True)
    parent = None
    if track:
        from climbopt.tracking.store import TrackedRun

        parent = TrackedRun("report", run_name=out.name, tags={"climbopt.kind": "report"})
    pid = parent.run_id if parent else None
    results: dict[str, dict[str, Any]] = {}
    folders: dict[str, Path] = {}
    for key, _, _, warm, _ in SINGLES:
        spec = specs[key]
        if warm is not None and results[warm].get("status") == "optimal":
            from dataclasses import replace

            spec = replace(spec, initial_guess=replace(spec.initial_guess,
                                                       from_run=str(folders[warm])))
        print(f"report: {key} ...", file=sys.stderr, flush=True)
        sol, folder = run(spec, out=check_out(out / "runs" / key), track=track,
                          parent_run_id=pid)
        results[key], folders[key] = sol.summary, folder
    rows: dict[str, list[dict[str, Any]]] = {}
    for s in sweeps:
        print(f"report: sweep {s} ({len(plans[s].points)} points) ...", file=sys.stderr,
              flush=True)
        rows[s], _ = run_sweep(plans[s], out / "sweeps" / s, jobs=jobs, track=track)
    page = _write(out, results, folders, rows, plans)
    code = 3 if any(r.get("status") in ("failed", "killed") for r in results.values()) else 0
    code = max([code] + [exit_code(r) for r in rows.values()])
    if parent is not None:
        from climbopt.tracking.store import numeric_metrics

        parent.log(metrics={f"{k}.{m}": v for k, s in results.items()
                            for m, v in numeric_metrics(s).items()
                            if m in ("cot", "peak_torque", "flight_fraction")},
                   tags={"status": "complete" if code == 0 else "incomplete"})
        _log_page(parent, out)
        parent.end("FINISHED")
    return code, page


def _log_page(parent, out: Path) -> None:
    for f in sorted(out.glob("*.png")) + [out / "report.md", out / "table3.csv"]:
        if f.exists():
            parent.c.log_artifact(parent.run_id, str(f))


def _share(s: dict[str, Any]) -> str:
    from climbopt.labels import work_shares

    return work_shares(s, " / ")


def _active(folder: Path) -> str:
    f = folder / "active_constraints.json"
    if not f.exists():
        return ""
    rep = json.loads(f.read_text())
    hits = [f"{ph}: {kind}" for ph, kinds in rep.items() for kind, r in kinds.items()
            if r.get("active", 0) > 0 and kind != "wall"]
    return "; ".join(hits)


def _num(v: Any, fmt: str = "{:.3g}") -> str:
    return fmt.format(v) if isinstance(v, (int, float)) else ""


def sweep_table(axis: str, rows: list[dict[str, Any]]) -> list[str]:
    """The report's table of one sweep (Markdown lines); a point that is not optimal has its
    status and no figures (its rows hold None, sweep.csv an empty cell)."""
    lines = [f"| {axis} | status | CoT | iterations | solve s | resim m |",
             "|---|---|---|---|---|---|"]
    for x in rows:
        ok = x["status"] == "optimal"
        lines.append(f"| {x[axis]} | {x['status']} | {_num(x.get('cot')) if ok else ''} | "
                     f"{_num(x.get('iterations'), '{:.0f}')} | {_num(x.get('solve_seconds'))} | "
                     f"{_num(x.get('resim_error_m')) if ok else ''} |")
    return lines


def _write(out, results, folders, rows, plans,
           heading: str = "Regenerated by `climbopt report`") -> Path:
    """The page, its figures and table3.csv; a run absent from ``results`` is left out."""
    from climbopt import plots
    from climbopt.runs.solution import Solution

    figs: list[tuple[str, str]] = []
    nominal = folders.get("nominal", out / "absent")
    for src, dst, cap in (("trajectory.png", "fig5_trajectory.png", "Fig. 5: nominal stride"),
                          ("energy_work.png", "fig5_energy_work.png",
                           "Fig. 5: energies and work per actuator")):
        if (nominal / src).exists():
            shutil.copy(nominal / src, out / dst)
            figs.append((dst, cap))
    for key, cap in (("torque2", "Fig. 8: CoT + tau^2 objective"),
                     ("no_tail", "Fig. 9: no tail, ankle D"),
                     ("no_tail_40", "Fig. 9 at dy = 40 mm, dt = 0.14 s")):
        if results.get(key, {}).get("status") == "optimal" and \
                (folders[key] / "trajectory.png").exists():
            shutil.copy(folders[key] / "trajectory.png", out / f"{key}.png")
            figs.append((f"{key}.png", cap))
    sols = {k: Solution.load(folders[k]) for k in ("nominal", "torque2", "tail_40", "torque2_40")
            if results.get(k, {}).get("status") == "optimal"}
    if sols:
        plots.trajectory_overlay(sols, out / "fig8_overlay.png",
                                 title="Fig. 8: body paths, CoT against CoT + tau\u00b2")
        figs.append(("fig8_overlay.png", "Fig. 8: body paths, CoT against CoT + tau^2"))
    for s in rows:
        src = out / "sweeps" / s / "sweep.png"
        if src.exists():
            shutil.copy(src, out / f"fig7_{s}.png")
            figs.append((f"fig7_{s}.png", f"Fig. 7: {s} sweep ({plans[s].metric})"))
    table = []
    for key, _, _, _, label in SINGLES:
        if key not in results:
            continue
        s = results[key]
        ok = s.get("status") == "optimal"  # not a solution: empty cells, not its last iterate
        dx = solution_figure(s, "liftoff_dx")
        table.append({"variation": label, "status": s.get("status"),
                      "certified": s.get("certified"),
                      "cot": solution_figure(s, "cot"), "work shares": _share(s) if ok else None,
                      "peak torque N m": solution_figure(s, "peak_torque"),
                      "flight": solution_figure(s, "flight_fraction"),
                      "lift-off dx mm": None if dx is None else dx * 1e3,
                      "active limits": _active(folders[key]) if ok else None,
                      "folder": str(folders[key])})
    with open(out / "table3.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(table[0]) if table else ["variation"])
        w.writeheader()
        w.writerows(table)
    lines = ["# climbopt reproduction report", "",
             f"{heading}; every number below is from the runs in this "
             "folder.", "", "## Table III: variations", "",
             "| variation | status | certified | CoT | work shares | peak torque (N m) | flight | "
             "lift-off dx (mm) | limits at their bound |",
             "|---|---|---|---|---|---|---|---|---|"]
    for t in table:
        cert = {True: "yes", False: "no"}.get(t["certified"], "")
        lines.append(f"| {t['variation']} | {t['status']} | {cert} | {_num(t['cot'])} | "
                     f"{t['work shares'] or ''} | {_num(t['peak torque N m'])} | "
                     f"{_num(t['flight'], '{:.0%}')} | {_num(t['lift-off dx mm'], '{:.2f}')} | "
                     f"{t['active limits'] or ''} |")
    for s, r in rows.items():
        axis = list(plans[s].axes)[0]
        lines += ["", f"## Sweep `{s}` ({axis})", "", *sweep_table(axis, r)]
    lines += ["", "## Figures", ""]
    lines += [f"![{cap}]({f})\n\n{cap}\n" for f, cap in figs]
    page = out / "report.md"
    page.write_text("\n".join(lines) + "\n")
    return page
