"""``climbopt compare``: the same problem solved with every transcription x backend pair.

Each pair is a plain ``climbopt run`` (folder ``DIR/<transcription>-<backend>``, an MLflow child
run of one parent). The spec's own ``[transcription]`` / ``[backend]`` options are kept for the
pair that names them; another transcription starts from its defaults, another backend keeps the
spec's backend options (``solver``, ``options``). Every pair is validated before anything is
solved (exit 2 naming the supported pairs).

Cross-check (docs/architecture.md, "Tests"): for every transcription solved on two backends, each
backend is warm-started from the other's solution (primal and multipliers: the backends declare
the same NLP in the same order) and the CoT must agree to a relative 1e-6; the cold solves are
reported beside them. Results: ``DIR/compare.csv`` (one row per pair), ``DIR/cross_check.csv``,
``DIR/trajectories.png`` (body paths overlaid), all three written in every case:
``cross_check.csv`` says why a transcription has no cross-check, and a pair that did not end
optimal has no CoT (an empty cell, not 0). A backend that cannot solve on this machine
(``Backend.unavailable``, e.g. pyomo without cyipopt's PyNumero) is skipped, its pairs recorded
as ``skipped`` and its install command printed. Exit codes: 0 when every pair that ran ended
with a status (infeasible is a result), 3 if any is failed or killed, 2 bad input.
"""

from __future__ import annotations

import copy
import csv
import datetime as _dt
import math
import time
from pathlib import Path
from typing import Any

from climbopt.errors import SpecError
from climbopt.problem.resolve import validate
from climbopt.problem.spec import Spec, apply_overrides, read_toml
from climbopt.runs.solution import solution_figure

DEFAULT_TRANSCRIPTIONS = ("collocation", "multiple_shooting")
DEFAULT_BACKENDS = ("casadi", "pyomo")
COLUMNS = ["transcription", "backend", "status", "success", "return_status", "cot", "objective",
           "iterations", "build_seconds", "solve_seconds", "n_variables", "n_constraints",
           "max_violation", "resim_error_m", "resim_error_rad", "resim_error_rate",
           "peak_power", "peak_power_resim"]
XCHECK_RTOL = 1e-6


def pair_data(data: dict[str, Any], transcription: str, backend: str) -> dict[str, Any]:
    d = copy.deepcopy(data)
    t = dict(d.get("transcription", {}) or {})
    if t.get("name", "collocation") != transcription:
        t = {}
    t["name"] = transcription
    d["transcription"] = t
    b = dict(d.get("backend", {}) or {})
    b["name"] = backend
    d["backend"] = b
    return d


def pair_specs(spec_path, transcriptions, backends, overrides=()) -> dict[tuple[str, str], Spec]:
    """Validated specs, one per pair (SpecError on the first bad one, before any solve)."""
    raw = read_toml(spec_path)
    base = Path(spec_path).parent
    out = {}
    for t in transcriptions:
        for b in backends:
            d = apply_overrides(pair_data(raw, t, b), overrides)
            out[(t, b)] = validate(d, base_dir=base)
    return out


XCHECK_COLUMNS = ["transcription", "backend", "warm_from", "status", "cot_warm", "cot_source",
                  "cot_cold", "rel_diff", "agree_1e-6", "iterations", "seconds", "note"]


def unavailable_backends(backends, specs: dict[tuple[str, str], Spec]) -> dict[str, str]:
    """{backend: why it cannot solve here (with its install command)} for the named ones."""
    from climbopt.plugin.registry import registry

    out = {}
    for b in backends:
        spec = next((s for (_, bb), s in specs.items() if bb == b), None)
        if spec is None:
            continue
        why = registry().get("backend", b).unavailable(spec.backend.options)
        if why:
            out[b] = why
    return out


def _row(t: str, b: str, s: dict[str, Any], folder: Path) -> dict[str, Any]:
    row = {"transcription": t, "backend": b}
    for k in COLUMNS[2:]:  # not a solution: no CoT (an empty cell) rather than a number
        row[k] = solution_figure(s, k)
    for k in s.get("work_fraction") or {}:
        row[f"work_fraction.{k}"] = solution_figure(s, f"work_fraction.{k}")
    row["folder"] = str(folder)
    return row


def _warm(spec: Spec, src) -> dict[str, Any]:
    """Solve ``spec`` warm-started from solution ``src`` (primal and multipliers), on the NLP
    ``src`` was solved on: a certified answer's refined segments included."""
    from climbopt.runs.problem import Problem

    problem = Problem(spec).refined_as(src.summary.get("resolution"))
    a = src.arrays
    ws = {"x": a["nlp_x"], "lam_x": a.get("nlp_lam_x"), "lam_g": a.get("nlp_lam_g")}
    sol = problem.solve({"print_level": 0}, warm_start=ws)
    return sol.summary


def compare(spec_path, transcriptions=DEFAULT_TRANSCRIPTIONS, backends=DEFAULT_BACKENDS,
            out: Path | None = None, overrides=(), track: bool = True,
            cross_check: bool = True, figures: bool = False, echo=print) -> dict[str, Any]:
    """Run every pair; returns {"rows", "cross_check", "folder", "exit_code"}."""
    from climbopt import plots
    from climbopt.runs.runner import run

    specs = pair_specs(spec_path, transcriptions, backends, overrides)
    first = next(iter(specs.values()))
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%d-%H%M%S-%f")
    folder = Path(out) if out is not None else (Path("runs") / "out" / first.experiment.name
                                                / f"compare-{stamp}")
    if (folder / "compare.csv").exists():
        raise SpecError("--out", f"{str(folder)!r} already holds a comparison; choose another")
    folder.mkdir(parents=True, exist_ok=True)
    parent = None
    if track:
        from climbopt.tracking.store import TrackedRun

        parent = TrackedRun(first.experiment.name, run_name=f"compare-{folder.name}",
                            tags={"climbopt.kind": "compare"})
    rows, sols = [], {}
    status = "FINISHED"
    from climbopt.runs.explain import install_hint, why

    missing = unavailable_backends(backends, specs)
    for b, reason in missing.items():
        hint = install_hint(reason)
        echo(f"skipped       backend {b!r} is not installed here: "
             f"{reason.partition('Install')[0].strip().rstrip(';')}")
        if hint:
            echo(f"install       {hint}")
    try:
        for (t, b), spec in specs.items():
            if b in missing:
                rows.append({"transcription": t, "backend": b, "status": "skipped",
                             "success": False, "return_status": "not installed",
                             **{k: None for k in COLUMNS[5:]}, "folder": "",
                             "message": missing[b]})
                continue
            echo(f"-- {t} x {b}")
            sol, run_folder = run(spec, out=folder / f"{t}-{b}", track=track,
                                  parent_run_id=parent.run_id if parent else None,
                                  figures=figures, run_name=f"{t} x {b}")
            rows.append(_row(t, b, sol.summary, run_folder))
            for line in why(sol.summary, run_folder):
                echo(f"   {line}")
            sols[(t, b)] = sol
        xrows = []
        if cross_check:
            for t in transcriptions:
                pairs = [b for b in backends if sols.get((t, b)) is not None
                         and sols[(t, b)].summary.get("status") == "optimal"]
                for i, b1 in enumerate(pairs):
                    for b2 in pairs[i + 1:]:
                        for dst, src in ((b1, b2), (b2, b1)):
                            t0 = time.perf_counter()
                            s = _warm(specs[(t, dst)], sols[(t, src)])
                            cot_src = sols[(t, src)].summary["cot"]
                            cot_warm = solution_figure(s, "cot")  # None: not optimal
                            rel = (None if cot_warm is None
                                   else abs(cot_warm - cot_src) / abs(cot_src))
                            xrows.append({
                                "transcription": t, "backend": dst, "warm_from": src,
                                "status": s["status"], "cot_warm": cot_warm,
                                "cot_source": cot_src,
                                "cot_cold": sols[(t, dst)].summary["cot"],
                                "rel_diff": rel,
                                "agree_1e-6": rel is not None and rel <= XCHECK_RTOL,
                                "iterations": s["iterations"],
                                "seconds": time.perf_counter() - t0})
            for t in transcriptions:  # say why a transcription has no cross-check
                solved = [b for b in backends if sols.get((t, b)) is not None
                          and sols[(t, b)].summary.get("status") == "optimal"]
                if len(solved) < 2 and len(backends) > 1:
                    xrows.append({"transcription": t, "backend": ",".join(backends),
                                  "status": "not run",
                                  "note": f"needs two backends that solved {t} to optimal; "
                                  f"had {', '.join(solved) or 'none'}"})
        _write_csv(folder / "compare.csv", rows)
        _write_csv(folder / "cross_check.csv", xrows, XCHECK_COLUMNS)
        ok = {f"{t} x {b}": s for (t, b), s in sols.items()  # solutions only
              if s.summary.get("status") == "optimal" and len(s.arrays.get("q", [])) > 0}
        plots.trajectory_overlay(ok, folder / "trajectories.png",
                                 title=f"body paths: {Path(spec_path).name}")
        _print(rows, xrows, echo)
        # a skipped pair (backend not installed) is said on the console; not a failure
        bad = any(r["status"] in ("failed", "killed", None) for r in rows)
        code = 3 if bad else 0
        if parent:
            metrics = {}
            for r in rows:
                key = f"{r['transcription']}.{r['backend']}"
                for k in ("cot", "iterations", "build_seconds", "solve_seconds",
                          "max_violation", "resim_error_m"):
                    v = r.get(k)
                    if isinstance(v, (int, float)) and not isinstance(v, bool) \
                            and math.isfinite(v):
                        metrics[f"{key}.{k}"] = float(v)
            for x in xrows:
                if isinstance(x.get("rel_diff"), float):
                    metrics[f"xcheck.{x['transcription']}.{x['backend']}_from_"
                            f"{x['warm_from']}.rel_diff"] = x["rel_diff"]
            parent.log({"spec": str(spec_path), "transcriptions": ",".join(transcriptions),
                        "backends": ",".join(backends)}, metrics,
                       {"status": "failed" if bad else "finished"})
            for name in ("compare.csv", "cross_check.csv", "trajectories.png"):
                if (folder / name).exists():
                    parent.c.log_artifact(parent.run_id, str(folder / name))
    except KeyboardInterrupt:
        status = "KILLED"
        raise
    finally:
        if parent:
            parent.end(status)
    return {"rows": rows, "cross_check": xrows, "folder": folder, "exit_code": code}


def _write_csv(path: Path, rows: list[dict[str, Any]], columns=()) -> None:
    keys: list[str] = list(columns)
    for r in rows:
        for k in r:
            if k not in keys:
                keys.append(k)
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow(r)


def _fmt(v, f="{:.4g}"):
    if v is None:
        return "-"
    return f.format(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else str(v)


def _print(rows, xrows, echo) -> None:
    echo(f"{'transcription':<18}{'backend':<8}{'status':<15}{'CoT':>9}{'iter':>6}"
         f"{'build s':>9}{'solve s':>9}{'nx':>7}{'ng':>7}{'viol':>9}{'resim m':>10}")
    for r in rows:
        echo(f"{r['transcription']:<18}{r['backend']:<8}{r['status']!s:<15}"
             f"{_fmt(r['cot']):>9}{_fmt(r['iterations']):>6}"
             f"{_fmt(r['build_seconds'], '{:.2f}'):>9}{_fmt(r['solve_seconds'], '{:.2f}'):>9}"
             f"{_fmt(r['n_variables']):>7}{_fmt(r['n_constraints']):>7}"
             f"{_fmt(r['max_violation'], '{:.1e}'):>9}{_fmt(r['resim_error_m'], '{:.2e}'):>10}")
    for x in xrows:
        if x.get("status") == "not run":
            echo(f"cross-check {x['transcription']}: not run ({x['note']})")
            continue
        if x["cot_warm"] is None:
            echo(f"cross-check {x['transcription']} on {x['backend']} warm from "
                 f"{x['warm_from']}: {x['status']} after {x['iterations']} iterations (no CoT)")
            continue
        echo(f"cross-check {x['transcription']} on {x['backend']} warm from {x['warm_from']}: "
             f"CoT {x['cot_warm']:.10g} vs {x['cot_source']:.10g} (rel {x['rel_diff']:.1e}, "
             f"{x['iterations']} iterations; cold {x['cot_cold']:.6g})")


def add_parser(sub) -> None:
    c = sub.add_parser("compare", help="solve one spec with every transcription x backend pair")
    c.add_argument("spec", help="run spec (TOML)")
    c.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="SECTION.KEY=VALUE", help="override a spec field (repeatable)")
    c.add_argument("--transcriptions", default=",".join(DEFAULT_TRANSCRIPTIONS),
                   help="comma-separated transcription names")
    c.add_argument("--backends", default=",".join(DEFAULT_BACKENDS),
                   help="comma-separated backend names")
    c.add_argument("--out", type=Path, default=None, help="folder (default runs/out/...)")
    c.add_argument("--no-track", action="store_true", help="do not log to MLflow")
    c.add_argument("--no-cross-check", action="store_true",
                   help="skip the warm-started cross-backend check")


def main_compare(args) -> int:
    ts = [s.strip() for s in args.transcriptions.split(",") if s.strip()]
    bs = [s.strip() for s in args.backends.split(",") if s.strip()]
    if not ts or not bs:
        raise SpecError("--transcriptions/--backends", "name at least one of each")
    try:
        res = compare(args.spec, ts, bs, out=args.out, overrides=args.overrides,
                      track=not args.no_track, cross_check=not args.no_cross_check)
    except KeyboardInterrupt:
        print("climbopt: interrupted", flush=True)
        return 3
    print(f"saved         {res['folder'] / 'compare.csv'}")
    return res["exit_code"]
