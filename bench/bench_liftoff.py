"""The many-substep stall (docs/accuracy.md, "Multiple shooting at many substeps"): IPOPT's
iterations on the small fixture (the paper's reading, 3 torque pieces a phase, dy = 40 mm, the
default guess, at most 400 iterations) as the state resolution under each torque piece is
refined: with the paper's lift-off (every released contact force zero at the first stance's
last node), with ``phases.liftoff = "free"``, and with the push's duration held
(``phases.durations``) at the one the coarsest resolution chose, the rest as before.

    .venv/bin/python bench/bench_liftoff.py                    # shooting 2/4/8, collocation 1/2/4
    .venv/bin/python bench/bench_liftoff.py --only shooting

Prints a markdown table; nothing is written or tracked.
"""

from __future__ import annotations

import argparse
import re
import tempfile
import time
from pathlib import Path

SMALL = ["accuracy.mesh=paper", "initial_guess.strategy=default", "phases.segments=3",
         "task.jump_height=0.04", "backend.options.print_level=0",
         "backend.options.max_iter=400"]
ROWS = {"shooting": ("transcription.substeps", (2, 4, 8)),
        "collocation": ("transcription.intervals", (1, 2, 4))}


def spec_path(kind: str, tmp: Path) -> Path:
    """The printed nominal climb, its [transcription] replaced by multiple shooting's defaults."""
    if kind == "collocation":
        return Path("runs/paper/nominal.toml")
    text = Path("runs/paper/nominal.toml").read_text()
    text = re.sub(r"\[transcription\][^\[]*", '[transcription]\nname = "multiple_shooting"\n\n',
                  text)
    path = tmp / "shooting.toml"
    path.write_text(text)
    return path


def main() -> None:
    from climbopt.problem.resolve import load_spec
    from climbopt.runs.problem import Problem

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", choices=sorted(ROWS))
    args = ap.parse_args()
    print("| transcription | variant | resolution | status | CoT | iterations | solve s |")
    print("|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for kind, (field, levels) in ROWS.items():
            if args.only and kind != args.only:
                continue
            path = spec_path(kind, Path(tmp))
            push = None  # the push's duration at the coarsest resolution, lift-off "zero"
            for variant in ("zero", "free", "held"):
                for n in levels:
                    extra = {"zero": [], "free": ['phases.liftoff="free"'],
                             "held": [f"phases.durations={{push={push!r}}}"]}[variant]
                    t0 = time.perf_counter()
                    s = Problem(load_spec(path, [*SMALL, f"{field}={n}", *extra])).solve().summary
                    if push is None:
                        push = s["phases"][0]["duration"]
                    label = {"zero": "lift-off zero", "free": "lift-off free",
                             "held": f"push held at {push * 1e3:.3f} ms"}[variant]
                    print(f"| {kind} | {label} | {field.split('.')[1]} {n} | {s['status']} | "
                          f"{s['cot']:.4g} | {s['iterations']} | "
                          f"{time.perf_counter() - t0:.1f} |", flush=True)


if __name__ == "__main__":
    main()
