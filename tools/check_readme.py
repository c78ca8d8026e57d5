"""Check the figures README.md quotes against what the commands print today.

    python tools/check_readme.py            # the nominal run's printout ("What the nominal run
                                            # prints"), from `climbopt run runs/nominal.toml`
    python tools/check_readme.py --compare  # also the table of `climbopt compare`

Each quoted line is compared with the fresh one word by word (the joints by the morphology's
names: ``hip A``, not ``alpha_A``) and number by number: every figure must be the same
as printed (the README rounds as the command does), except times in seconds, which may differ
by a factor of up to ``--time-factor`` (default 3: machines and load differ), and round-off
below 1e-12 (the impact error), which only has to stay below it. The ``saved`` and
``solver log`` lines (the run's folder) are not compared. Exit 0 when the README agrees, 1
with the lines that disagree, 2 when README.md lacks a quoted block. Runs in a scratch
folder, untracked, so nothing in runs/ changes.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?%?")
TINY = 1e-12
#: lines that name the run's own folder, which differs per run: not compared
PATHS = ("saved", "solver")
#: the README's compare command: the paper's reading of the nominal climb from one guess
PAPER = ["--set", "accuracy.mesh=paper", "--set", "phases.segments=10",
         "--set", "initial_guess.strategy=default"]


def nominal_block(readme: str) -> list[str]:
    """The lines of the fenced block under "What the nominal run prints"."""
    m = re.search(r"## What the nominal run prints.*?```\n(.*?)```", readme, flags=re.S)
    if not m:
        raise LookupError("README.md has no fenced block under 'What the nominal run prints'")
    return [ln for ln in m.group(1).splitlines() if ln.strip()]


def compare_table(readme: str) -> dict[str, list[str]]:
    """{"collocation x casadi": [cells...]} from the README's table of `climbopt compare`."""
    m = re.search(r"## Transcriptions and backends.*?\n(\| pair \|.*?)\n\n", readme, flags=re.S)
    if not m:
        raise LookupError("README.md has no table of `climbopt compare`")
    rows = {}
    for ln in m.group(1).splitlines()[2:]:
        cells = [c.strip() for c in ln.strip().strip("|").split("|")]
        rows[cells[0]] = cells[1:]
    return rows


def _numbers(text: str) -> list[tuple[str, bool]]:
    """(number, is a time in s) for each number in ``text``."""
    out = []
    for m in NUMBER.finditer(text):
        after = text[m.end():m.end() + 3]
        out.append((m.group(0), after.startswith(" s") and not after.startswith(" s/")))
    return out


def same_number(quoted: str, fresh: str, is_time: bool, time_factor: float) -> bool:
    if quoted == fresh:
        return True
    try:
        a, b = float(quoted.rstrip("%")), float(fresh.rstrip("%"))
    except ValueError:
        return False
    if abs(a) < TINY and abs(b) < TINY:
        return True
    if is_time:
        lo, hi = sorted((abs(a), abs(b)))
        return hi <= max(lo, 0.01) * time_factor
    return False


def diff_lines(quoted: list[str], fresh: list[str], time_factor: float = 3.0) -> list[str]:
    """What disagrees between the quoted and the fresh printout, matched by each line's
    first word (``status``, ``CoT``, ``solve``, ...)."""
    def key(ln):  # the first word; "level N" lines by their level
        w = ln.split()
        return " ".join(w[:2]) if w[:1] == ["level"] else (w[0] if w else "")

    fresh_by = {key(ln): ln for ln in fresh}
    problems = []
    for q in quoted:
        k = key(q)
        if k in PATHS:
            continue
        f = fresh_by.get(k)
        if f is None:
            problems.append(f"README: {q}\n  the command printed no {k!r} line")
            continue
        qn, fn = _numbers(q), _numbers(f)
        words_q, words_f = NUMBER.sub("#", q).split(), NUMBER.sub("#", f).split()
        if words_q != words_f or len(qn) != len(fn) or not all(
                same_number(a, b, t, time_factor) for (a, t), (b, _) in zip(qn, fn)):
            problems.append(f"README: {q}\nprints: {f}")
    return problems


def diff_compare(quoted: dict[str, list[str]], printed: str, time_factor: float = 3.0
                 ) -> list[str]:
    """The README's compare table against `climbopt compare`'s printed table."""
    problems = []
    fresh = {}
    for ln in printed.splitlines():
        parts = ln.split()
        if len(parts) >= 11 and parts[2] in ("optimal", "infeasible", "failed", "skipped",
                                              "max_iterations"):
            fresh[f"{parts[0]} x {parts[1]}"] = parts[2:]
    for pair, cells in quoted.items():
        f = fresh.get(pair)
        if f is None:
            problems.append(f"README: {pair}: the command printed no row for it")
            continue
        status, cot, it, build, solve, nx, ng, _viol, resim = f[:9]
        q_status, q_cot, q_it, q_build, q_solve, q_size, q_resim = cells[:7]
        checks = [("status", q_status, status, False), ("CoT", q_cot, cot, False),
                  ("iterations", q_it, it, False), ("build s", q_build, build, True),
                  ("solve s", q_solve, solve, True),
                  ("variables / constraints", q_size, f"{nx} / {ng}", False)]
        for name, a, b, is_time in checks:
            if name == "variables / constraints" or not is_time and not NUMBER.fullmatch(a):
                ok = a == b
            else:
                ok = same_number(a, b, is_time, time_factor)
            if not ok:
                problems.append(f"README: {pair}: {name} {a}; prints {b}")
        if f"{float(q_resim):.1e}" != f"{float(resim):.1e}":
            problems.append(f"README: {pair}: resim body m {q_resim}; prints {resim}")
    return problems


def _climbopt(args: list[str]) -> str:
    cmd = [sys.executable, "-m", "climbopt.cli", *args]
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    if p.returncode not in (0, 3):
        sys.stderr.write(p.stderr)
        raise SystemExit(f"check_readme: {' '.join(args)} exited {p.returncode}")
    return p.stdout


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--compare", action="store_true", help="also check the compare table")
    ap.add_argument("--time-factor", type=float, default=3.0,
                    help="how far times in s may differ (a factor; default 3)")
    args = ap.parse_args(argv)
    readme = (ROOT / "README.md").read_text()
    try:
        quoted = nominal_block(readme)
        table = compare_table(readme) if args.compare else {}
    except LookupError as exc:
        print(f"check_readme: {exc}", file=sys.stderr)
        return 2
    problems = []
    with tempfile.TemporaryDirectory() as tmp:
        out = _climbopt(["run", "runs/nominal.toml", "--no-track", "--quiet",
                         "--out", str(Path(tmp) / "nominal")])
        problems += diff_lines(quoted, out.splitlines(), args.time_factor)
        if args.compare:
            printed = _climbopt(["compare", "runs/paper/nominal.toml", *PAPER, "--no-track",
                                 "--no-cross-check", "--out", str(Path(tmp) / "compare")])
            problems += diff_compare(table, printed, args.time_factor)
    if problems:
        print("README.md disagrees with what the commands print:\n" + "\n".join(problems))
        return 1
    print("README.md agrees with `climbopt run runs/nominal.toml`"
          + (" and `climbopt compare runs/paper/nominal.toml` (paper's reading)"
             if args.compare else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
