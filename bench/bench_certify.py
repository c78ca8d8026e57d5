"""Time to a certified answer (docs/accuracy.md): the certification loop on a few climbs, with
each level's CoT, iterations, variables, seconds and worst figures.

    .venv/bin/python bench/bench_certify.py                 # every point below
    .venv/bin/python bench/bench_certify.py --only nominal  # or small, 40mm, printed,
                                                            # paper-wall (repeatable)
    .venv/bin/python bench/bench_certify.py --set initial_guess.strategy=default

Every point runs with the defaults (certified, every shape out of the wall, bounds at each
piece's start and end, the best of the named guesses) unless ``--set`` says otherwise;
``nominal`` is the main job, runs/nominal.toml, as it is (10 torque pieces per phase, P_max at
the link); ``printed`` is the printed reading, runs/paper/nominal.toml (P_max at the motor; kept
out of the wall it ends infeasible), ``paper-wall`` the printed reading with the paper's wall
(foot and tail tip only); ``small`` and ``40mm`` are the printed reading with 3 and 10 pieces at
dy = 40 mm. Prints a markdown table per point; nothing is written or tracked.
"""

from __future__ import annotations

import argparse
import time

MAIN, PRINTED = "runs/nominal.toml", "runs/paper/nominal.toml"
POINTS = {  # name: (spec file, --set overrides)
    "small": (PRINTED, ["phases.segments=3", "task.jump_height=0.04", "task.stride_time=0.14"]),
    "40mm": (PRINTED, ["phases.segments=10", "task.jump_height=0.04", "task.stride_time=0.14"]),
    "nominal": (MAIN, []),
    "printed": (PRINTED, []),
    "paper-wall": (PRINTED, ["limits.wall=contact_points"]),
}
BASE = ["backend.options.print_level=0"]


def run(name: str, extra: list[str]) -> None:
    from climbopt.problem.resolve import load_spec
    from climbopt.runs.certify import certify

    path, sets = POINTS[name]
    spec = load_spec(path, BASE + sets + extra)
    t0 = time.perf_counter()
    _, sol = certify(spec)
    total = time.perf_counter() - t0
    s = sol.summary
    print(f"\n{name}: {s['status']}, certified {s['certified']}, CoT {s['cot']:.4f}, "
          f"{total:.1f} s to the answer")
    print("| level | status | CoT | iterations | variables | refined segments | s | body m | "
          "joint rates rad/s | power over bound | force N | wall m | segments missed |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for h in s["refinement"]:
        f = {k: h.get(k, float("nan")) for k in ("body", "joint_rate", "power", "force",
                                                  "wall")}
        print(f"| {h['level']} | {h['status']} | {h['cot']:.4f} | {h['iterations']} | "
              f"{h['n_variables']} | {h['refined_segments']} | {h['seconds']:.2f} | "
              f"{f['body']:.1e} | {f['joint_rate']:.3g} | {f['power']:+.2%} | "
              f"{f['force']:.1e} | {f['wall']:.1e} | {h.get('missed', '-')} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=sorted(POINTS), action="append")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
    a = ap.parse_args()
    for name in a.only or list(POINTS):
        run(name, a.sets)


if __name__ == "__main__":
    main()
