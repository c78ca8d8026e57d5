"""The reproduction study's five stalled points solved again (docs/reproduction.md, "The run on
this page"): the points that ended ``max_iterations`` (by the study's 600 s budget or IPOPT's
2000 iterations) without a solution and without an infeasible verdict. Each is solved with its
warm-start chain (torque2 from its set's nominal optimum; a damping point from the points before
it in its set's continuation chain), through the study's own plan (``climbopt.studies.reproduce.
plan_set``), at the certified defaults and the study's time budget, so with today's default
runaway guard (docs/backends.md, "The runaway guard"). ``--guard off`` solves them with
``backend.runaway = "off"``, as the study ran them.

    .venv/bin/python bench/bench_study_stalls.py --out /tmp/stalls        # about 15 minutes
    .venv/bin/python bench/bench_study_stalls.py --out /tmp/stalls --only nominal,torque2
    .venv/bin/python bench/bench_study_stalls.py --out /tmp/p7 --only damping_5e-5 --alone \
        [--guard off]

A point starts from the nearest optimal point before it in its chain, as in the study, or from
its named guesses when there is none. ``damping_5e-5`` (not one of the five; ``--only`` it) is
the point the guard cost its verdict in the re-run, until a robust solve without a verdict gave
way to IPOPT's own settings (infeasible again: 712 iterations, 652 s; 243 s with ``--guard
off``): its chain's sources are infeasible, so ``--alone`` solves it as the study does.

The first four points with their chains took 169 s on the 2-core machine (2026-12-24);
the no-tail point runs to its 600 s budget (docs/reproduction.md has the figures).

Prints a markdown table (the point, each solve of its chain: status, CoT, iterations, restarts,
seconds). The points' folders (summary.json, solution files) go under ``--out``; nothing is
tracked.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

#: (name, assumption set as study.md names it, source, damping r or None)
STALLED = (
    ("nominal", "wall=contact_points + power_bound=positive", "nominal", None),
    ("torque2", "wall=contact_points + power_bound=positive", "torque2", None),
    ("damping_1e-4", "wall=contact_points + liftoff=free", "damping", 1e-4),
    ("damping_4e-4", "wall=contact_points + power_at=link", "damping", 4e-4),
    ("no_tail", "body_x=0.019", "no_tail", None),
)
#: a point the guard once cost its verdict (docs/reproduction.md); ``--only`` it
EXTRA = (("damping_5e-5", "body_x=0.019", "damping", 5e-5),)


def _find(points, source: str, r: float | None):
    for p in points:
        if p.values.get("source") != source:
            continue
        if r is None or abs(float(p.values.get("morphology.params.r", -1.0)) - r) < 1e-12:
            return p
    raise SystemExit(f"no point {source} r={r} in the plan")


def _chain(points, p) -> list:
    out = [p]
    while out[-1].warm_from is not None:
        out.append(points[out[-1].warm_from])
    return out[::-1]


def main() -> None:
    from dataclasses import replace

    from climbopt.studies.reproduce import plan_set
    from climbopt.studies.study import load_study
    from climbopt.studies.sweep import solve_point
    from climbopt.studies.sweep_plan import warm_source

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True, help="folder for the points' runs")
    ap.add_argument("--only", help="comma-separated names: "
                    + ", ".join(s[0] for s in STALLED + EXTRA))
    ap.add_argument("--alone", action="store_true",
                    help="solve each point alone from its named guesses, not its chain (what the "
                         "study does when no point before it in its chain is optimal)")
    ap.add_argument("--guard", choices=("restart", "off"), default="restart")
    ap.add_argument("--study", default="runs/paper/study.toml")
    ap.add_argument("--jobs", type=int, default=2,
                    help="build the chains the study builds for this many workers (its run on "
                         "docs/reproduction.md used --jobs 2)")
    args = ap.parse_args()
    study = load_study(args.study)
    study = replace(study, set=(*study.set, f'backend.runaway="{args.guard}"'))
    out = Path(args.out)
    only = set(args.only.split(",")) if args.only else None
    print("| point | set | solve | status | CoT | iterations | restarted after | seconds |")
    print("|---|---|---|---|---|---|---|---|")
    done: dict[str, dict[int, Path]] = {}
    status: dict[str, dict[int, str]] = {}
    for name, set_name, source, r in STALLED + EXTRA:
        if (only and name not in only) or (not only and (name, set_name, source, r) in EXTRA):
            continue
        plan = plan_set(study, study.get(set_name), workers=args.jobs)
        target = _find(plan.points, source, r)
        folders, statuses = done.setdefault(set_name, {}), status.setdefault(set_name, {})
        for p in [target] if args.alone else _chain(plan.points, target):
            if p.index in folders:
                continue
            folder = out / f"{sum(map(len, done.values())):02d}_{name}_{p.index}"
            warm = None if args.alone else warm_source(
                p, {q.index: q for q in plan.points}, statuses.get, folders)
            t0 = time.perf_counter()
            s = solve_point(p.spec, str(folder), warm)
            folders[p.index], statuses[p.index] = folder, s["status"]
            cot = f"{s['cot']:.4g}" if s.get("cot") is not None else "-"
            after = ", ".join(str(x["iterations"]) for x in s.get("restarts") or []) or "-"
            what = "target" if p is target else "chain"
            label = ", ".join(f"{k}={v}" for k, v in p.values.items())
            print(f"| {name} | {set_name} | {what}: {label} | {s['status']} | {cot} | "
                  f"{s['iterations']} | {after} | {time.perf_counter() - t0:.0f} |", flush=True)
            (folder / "bench.json").write_text(json.dumps({"point": name, "set": set_name,
                                                           "values": p.values}, default=str))


if __name__ == "__main__":
    main()
