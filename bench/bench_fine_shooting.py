"""Multiple shooting at a uniformly fine state resolution, from the cold guess (docs/accuracy.md,
"Found on the nominal climb: MUMPS's pivot tolerance"): the main job's climb
(runs/nominal.toml with multiple shooting, the paper's mesh, the default guess, at most 800
iterations) at 2 / 4 / 8 / 16 substeps per torque piece: with IPOPT's defaults alone
(``backend.runaway = "off"``), with the backend's default runaway guard (a solve whose Hessian
regularisation runs away is solved again with the options below; docs/backends.md, "The runaway
guard"), and with ``mumps_pivtol = 0.01`` and ``mu_strategy = "adaptive"`` from the start.
``--transcription collocation`` refines Legendre collocation's ``intervals`` per torque piece
instead.

    .venv/bin/python bench/bench_fine_shooting.py                  # over an hour (below)
    .venv/bin/python bench/bench_fine_shooting.py --substeps 2,8 --only tuned
    .venv/bin/python bench/bench_fine_shooting.py --transcription collocation --substeps 2,4
    .venv/bin/python bench/bench_fine_shooting.py --backend pyomo --substeps 16 --only guarded

The 16-substep solves without both options set from the start are the slow ones: 5 of their
iterations took 178 s, and the guarded one takes about 9 minutes through casadi (22 through
pyomo), most of it in the iterations before the guard stops it (docs/accuracy.md).
Prints a markdown table; nothing is written or tracked.
"""

from __future__ import annotations

import argparse
import time

BASE = ["accuracy.mesh=paper", "initial_guess.strategy=default", "backend.options.print_level=0",
        "backend.options.max_iter=800"]
VARIANTS = {"defaults": ['backend.runaway="off"'],
            "guarded": [],
            "tuned": ["backend.options.mumps_pivtol=0.01",
                      'backend.options.mu_strategy="adaptive"']}


def main() -> None:
    from climbopt.problem.resolve import validate
    from climbopt.problem.spec import apply_overrides, read_toml
    from climbopt.runs.problem import Problem
    from climbopt.studies.compare import pair_data

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--substeps", default="2,4,8,16",
                    help="substeps (collocation: intervals) per piece, comma-separated")
    ap.add_argument("--only", choices=sorted(VARIANTS))
    ap.add_argument("--transcription", choices=("multiple_shooting", "collocation"),
                    default="multiple_shooting")
    ap.add_argument("--backend", choices=("casadi", "pyomo"), default="casadi",
                    help="the IPOPT backend (pyomo: through cyipopt; its solve s include the "
                         "NL file)")
    args = ap.parse_args()
    data = pair_data(read_toml("runs/nominal.toml"), args.transcription, args.backend)
    field = "substeps" if args.transcription == "multiple_shooting" else "intervals"
    print(f"| IPOPT options | {field} | status | CoT | iterations | restarted after | solve s |")
    print("|---|---|---|---|---|---|---|")
    for name, extra in VARIANTS.items():
        if args.only and name != args.only:
            continue
        for n in (int(v) for v in args.substeps.split(",")):
            spec = validate(apply_overrides(data, [*BASE, f"transcription.{field}={n}",
                                                   *extra]))
            t0 = time.perf_counter()
            s = Problem(spec).solve().summary
            cot = f"{s['cot']:.4g}" if s.get("cot") is not None else "-"
            after = ", ".join(str(r["iterations"]) for r in s.get("restarts") or []) or "-"
            print(f"| {name} | {n} | {s['status']} | {cot} | {s['iterations']} | {after} | "
                  f"{time.perf_counter() - t0:.1f} |", flush=True)


if __name__ == "__main__":
    main()
