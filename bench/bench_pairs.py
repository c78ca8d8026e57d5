"""Benchmark: build and solve seconds per transcription x backend pair (median of N runs), and
the ratio to casadi/collocation. Not a test; run it on its own:

    .venv/bin/python bench/bench_pairs.py [--spec runs/paper/nominal.toml] [--repeat 3] [--small]
        [--set section.key=value ...]

``--small`` uses the test fixture (4 segments per phase, dy = 0.04 m, dt = 0.14 s). The pyomo
backend's solve time includes writing the NL file and loading it into ASL (shown apart as nl).
"""

from __future__ import annotations

import argparse
import statistics
import time

from climbopt.runs.problem import Problem
from climbopt.studies.compare import DEFAULT_BACKENDS, DEFAULT_TRANSCRIPTIONS, pair_specs

SMALL = ["phases.segments=4", "task.jump_height=0.04", "task.stride_time=0.14"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default="runs/paper/nominal.toml")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--small", action="store_true")
    ap.add_argument("--transcriptions", default=",".join(DEFAULT_TRANSCRIPTIONS))
    ap.add_argument("--backends", default=",".join(DEFAULT_BACKENDS))
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    a = ap.parse_args(argv)
    overrides = (SMALL if a.small else []) + a.overrides
    specs = pair_specs(a.spec, a.transcriptions.split(","), a.backends.split(","), overrides)
    res = {}
    for (t, b), spec in specs.items():
        build, solve, nl, info = [], [], [], None
        for _ in range(a.repeat):
            t0 = time.perf_counter()
            problem = Problem(spec)
            build.append(time.perf_counter() - t0)
            r = problem.backend.solve({"print_level": 0})
            solve.append(r.solve_seconds)
            nl.append(float(r.stats.get("nl_build_seconds", 0.0)))
            info = r
        res[(t, b)] = (statistics.median(build), statistics.median(solve),
                       statistics.median(nl), info)
    ref = res.get(("collocation", "casadi"))
    print(f"{'pair':<30}{'status':<10}{'obj':>9}{'iter':>6}{'build s':>9}{'solve s':>9}"
          f"{'nl s':>7}{'x build':>9}{'x solve':>9}")
    for (t, b), (bs, ss, nls, r) in res.items():
        rb = f"{bs / ref[0]:.2f}" if ref else "-"
        rs = f"{ss / ref[1]:.2f}" if ref else "-"
        print(f"{t + ' x ' + b:<30}{r.status:<10}{r.objective:>9.4g}{r.iterations:>6}"
              f"{bs:>9.3f}{ss:>9.3f}{nls:>7.2f}{rb:>9}{rs:>9}")
    print(f"(median of {a.repeat}; ratios to collocation x casadi)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
