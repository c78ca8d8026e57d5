"""Scoring a reproduction study: every claim decided for every assumption set, the set that
meets the most, and each claim's sensitivity to each one-at-a-time change (plain data in, plain
data and text out; :mod:`climbopt.studies.reproduce` runs the points)."""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from climbopt.studies.claims import Claims, Verdict, evaluate
from climbopt.studies.study import AssumptionSet

#: name -> (runs: name -> summary, sweeps: name -> rows)
SetData = Mapping[str, tuple[Mapping[str, Mapping[str, Any]],
                             Mapping[str, Sequence[Mapping[str, Any]]]]]


def score(claims: Claims, data: SetData) -> dict[str, dict[str, Verdict]]:
    """set -> claim id -> Verdict."""
    return {name: {c.id: evaluate(c, runs, sweeps) for c in claims.claims}
            for name, (runs, sweeps) in data.items()}


def counts(v: Mapping[str, Verdict]) -> tuple[int, int, int]:
    """(met, missed, undecided) of one set."""
    met = sum(1 for x in v.values() if x.met is True)
    missed = sum(1 for x in v.values() if x.met is False)
    return met, missed, len(v) - met - missed


def best_set(verdicts: Mapping[str, Mapping[str, Verdict]],
             sets: Sequence[AssumptionSet]) -> str:
    """The set meeting the most claims; ties go to fewer undecided claims, then fewer changes
    from the printed reading, then the order of the study file."""
    order = {s.name: i for i, s in enumerate(sets)}
    nchg = {s.name: len(s.changes) for s in sets}
    return min(verdicts, key=lambda n: (-counts(verdicts[n])[0], counts(verdicts[n])[2],
                                        nchg.get(n, 0), order.get(n, 0)))


def _moved(a: Any, b: Any) -> bool:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) \
            and not isinstance(a, bool) and not isinstance(b, bool):
        return not math.isclose(a, b, rel_tol=1e-3, abs_tol=1e-9)
    return a != b


def sensitivity(claims: Claims, verdicts: Mapping[str, Mapping[str, Verdict]],
                sets: Sequence[AssumptionSet]) -> list[dict[str, Any]]:
    """For each claim and each one-at-a-time change, from the printed reading or from another
    set of the study (a combination is its one-change neighbours' change too): does the change
    flip the claim (met <-> missed), move its measured value, or leave it?"""
    rows = []
    run = [s for s in sets if s.name in verdicts]
    for base in run:
        for s in run:
            extra = set(s.changes) - set(base.changes)
            if len(s.changes) != len(base.changes) + 1 or len(extra) != 1 \
                    or not set(base.changes) <= set(s.changes):
                continue
            (field, level), = extra
            for c in claims.claims:
                a, b = verdicts[base.name][c.id], verdicts[s.name][c.id]
                if a.met is None or b.met is None:
                    effect = "undecided"
                elif a.met != b.met:
                    effect = "flips to met" if b.met else "flips to missed"
                elif _moved(a.measured, b.measured):
                    effect = "moves"
                else:
                    effect = "no change"
                rows.append({"claim": c.id, "from": base.name, "assumption": field,
                             "level": level, "effect": effect, "printed": a.measured,
                             "measured": b.measured})
    return rows


def fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def cell(v: Verdict) -> str:
    mark = {True: "met", False: "missed", None: "undecided"}[v.met]
    return f"{mark} {fmt(v.measured)}" if v.measured is not None else mark


def table_md(claims: Claims, verdicts: Mapping[str, Mapping[str, Verdict]]) -> list[str]:
    """The claims x assumption-set table (Markdown lines): met or not, measured value; the
    paper's value in its own column; a last row of counts."""
    names = list(verdicts)
    lines = ["| claim | paper | " + " | ".join(f"`{n}`" for n in names) + " |",
             "|---|---|" + "---|" * len(names)]
    for c in claims.claims:
        lines.append(f"| {c.id} | {fmt(c.paper)} | "
                     + " | ".join(cell(verdicts[n][c.id]) for n in names) + " |")
    lines.append("| **met / missed / undecided** | | " + " | ".join(
        "**{} / {} / {}**".format(*counts(verdicts[n])) for n in names) + " |")
    return lines


def write_table_csv(path: Path, claims: Claims,
                    verdicts: Mapping[str, Mapping[str, Verdict]]) -> None:
    """Long form: one row per claim and set (met, measured, paper, how it was decided)."""
    from climbopt.runs.files import atomic

    with atomic(path) as tmp:
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["claim", "set", "met", "measured", "paper", "why"])
            for n, vs in verdicts.items():
                for c in claims.claims:
                    v = vs[c.id]
                    w.writerow([c.id, n, "" if v.met is None else v.met, fmt(v.measured),
                                fmt(c.paper), v.why])


def sensitivity_md(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """Each claim's line: what each one-at-a-time change does to it."""
    by: dict[str, list[str]] = {}
    for r in rows:
        if r["effect"] == "no change":
            continue
        what = r["effect"] if r["effect"] != "moves" else \
            f"moves {fmt(r['printed'])} -> {fmt(r['measured'])}"
        if r["effect"].startswith("flips"):
            what += f" ({fmt(r['printed'])} -> {fmt(r['measured'])})"
        at = "" if r["from"] == "printed" else f" (from `{r['from']}`)"
        by.setdefault(r["claim"], []).append(
            f"`{r['assumption'].split('.')[-1]}={fmt(r['level'])}`{at} {what}")
    claims = list(dict.fromkeys(r["claim"] for r in rows))
    lines = ["| claim | what each one-at-a-time change does (from the printed reading unless "
             "said; the others: no change) |",
             "|---|---|"]
    lines += [f"| {c} | {'; '.join(by.get(c, [])) or 'nothing moves it'} |" for c in claims]
    return lines
