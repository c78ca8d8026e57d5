"""What a claim measures (climbopt.studies.claims), read out of plain data: run summaries
(dicts as in summary.json) and sweep tables (rows: the points' summaries, or the rows of
sweep.csv, whose numbers are strings).

A run measure is a summary field (a dotted path, or a list of them summed), optionally over
(``per``) or less (``minus``) another run's field. A sweep measure reduces the table over its x
column (the swept spec field): ``argmin`` / ``argmax`` of a field among the optimal points,
``max_feasible`` / ``min_infeasible``, ``feasible_at`` / ``value_at`` a given x, or the ``trend``
(Spearman's rank correlation of a field with x over the optimal points), within an optional
``[lo, hi]`` of x.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

REDUCES = ("argmin", "argmax", "max_feasible", "min_infeasible", "feasible_at", "value_at",
           "trend")
#: statuses with no result to measure at all (the study must re-run them)
NO_RESULT = ("failed", "killed")


@dataclass(frozen=True)
class Other:
    """Another run's field, for a ratio (``per``) or a difference (``minus``)."""

    run: str
    field: str


@dataclass(frozen=True)
class Measure:
    """What a claim measures: a run's ``field`` (with ``per`` or ``minus``), or a ``sweep``
    reduced (``reduce``, at x = ``at``, ``within`` [lo, hi] of its x column ``x``)."""

    run: str | None = None
    sweep: str | None = None
    field: str | tuple[str, ...] | None = None
    per: Any = None  # an Other
    minus: Any = None  # an Other
    reduce: Literal["argmin", "argmax", "max_feasible", "min_infeasible", "feasible_at",
                    "value_at", "trend"] | None = None
    at: float | None = None
    within: tuple[float, ...] | None = None
    x: str | None = None  # the sweep table's x column (default: the sweep's declared x)


class Missing(Exception):
    """The data to decide a claim are not there (a run or sweep not given, a field absent)."""


class NoSolution(Exception):
    """The run or point to measure ended without a solution (infeasible, out of iterations)."""


def measure(m: Measure, runs: Mapping[str, Mapping[str, Any]],
            sweeps: Mapping[str, Sequence[Mapping[str, Any]]]):
    """The value ``m`` measures (a number or true/false; None where a reduction finds no point
    to name); :class:`Missing` or :class:`NoSolution` when it cannot be measured."""
    if m.run is not None:
        value = _run_value(runs, m.run, m.field)
        for op, other in (("per", m.per), ("minus", m.minus)):
            if other is not None:
                o = _run_value(runs, other.run, other.field)
                if op == "per":
                    if o == 0:
                        raise Missing(f"{other.run}.{other.field} is 0: no ratio")
                    value = value / o
                else:
                    value = value - o
        return value
    if m.sweep not in sweeps:
        raise Missing(f"no sweep {m.sweep!r} given")
    xf = m.x
    if xf is None:
        raise Missing(f"the x column of sweep {m.sweep!r} is not known")
    rows = [(_number(_lookup(r, xf, spec_too=True)), r) for r in sweeps[m.sweep]]
    if any(x is None for x, _ in rows):
        raise Missing(f"a row of sweep {m.sweep!r} has no {xf}")
    if m.within is not None:
        rows = [(x, r) for x, r in rows if m.within[0] <= x <= m.within[1]]
    rows.sort(key=lambda xr: xr[0])
    if any(str(r.get("status")) in NO_RESULT for _, r in rows):
        raise Missing(f"sweep {m.sweep!r} has failed or killed points")
    feasible = [(x, r) for x, r in rows if r.get("status") == "optimal"]
    if m.reduce in ("feasible_at", "value_at"):
        hit = [r for x, r in rows if math.isclose(x, m.at, rel_tol=1e-9, abs_tol=1e-15)]
        if not hit:
            raise Missing(f"sweep {m.sweep!r} has no point at {xf} = {m.at:g}")
        if m.reduce == "feasible_at":
            return hit[0].get("status") == "optimal"
        if hit[0].get("status") != "optimal":
            raise NoSolution(f"the point at {xf} = {m.at:g} ended {hit[0].get('status')}")
        return _field(hit[0], m.field, f"sweep {m.sweep!r} at {m.at:g}")
    if m.reduce == "max_feasible":
        if not rows:
            raise Missing(f"sweep {m.sweep!r} has no point")
        return max((x for x, _ in feasible), default=None)
    if m.reduce == "min_infeasible":
        top = max((x for x, _ in feasible), default=-math.inf)
        return min((x for x, r in rows if x > top and r.get("status") != "optimal"),
                   default=None)
    vals = [(x, _field(r, m.field, f"sweep {m.sweep!r}")) for x, r in feasible]
    if m.reduce in ("argmin", "argmax"):
        if not vals:
            raise NoSolution(f"sweep {m.sweep!r} has no optimal point")
        pick = min if m.reduce == "argmin" else max
        return pick(vals, key=lambda xv: xv[1])[0]
    if len(vals) < 3:  # trend; every point has a status here, so this is a result
        n = len(vals)
        raise NoSolution(f"sweep {m.sweep!r} has {n} optimal point{'s' if n != 1 else ''} "
                         "in range; a trend needs 3")
    return spearman([x for x, _ in vals], [v for _, v in vals])


def _run_value(runs, name: str, fields):
    if name not in runs:
        raise Missing(f"no run {name!r} given")
    s = runs[name]
    status = s.get("status")
    if status in NO_RESULT or status is None:
        raise Missing(f"run {name!r} has no result (status {status})")
    if status != "optimal" and not any(f.startswith("spec.") for f in _as_list(fields)):
        raise NoSolution(f"run {name!r} ended {status}: no solution to measure")
    return sum(_field(s, f, f"run {name!r}") for f in _as_list(fields))


def _as_list(fields) -> list[str]:
    return [fields] if isinstance(fields, str) else list(fields)


def _field(row, name: str, where: str) -> float:
    v = _number(_lookup(row, name))
    if v is None:
        raise Missing(f"{where} has no number {name!r}")
    return v


def _lookup(row, name: str, spec_too: bool = False):
    """A flat column (sweep.csv) or a dotted path (summary.json; with ``spec_too``, under
    ``spec.`` as well)."""
    if name in row:
        return row[name]
    for path in ([name, f"spec.{name}"] if spec_too else [name]):
        node: Any = row
        for part in path.split("."):
            if not isinstance(node, Mapping) or part not in node:
                node = None
                break
            node = node[part]
        if node is not None:
            return node
    return None


def _number(v):
    """A float from a number or a sweep.csv string; bools stay bools; else None."""
    if isinstance(v, bool):
        return v
    if isinstance(v, (int, float)):
        return float(v)
    if isinstance(v, str):
        if v in ("True", "true", "False", "false"):
            return v in ("True", "true")
        try:
            return float(v)
        except ValueError:
            return None
    return None


def spearman(x: Sequence[float], y: Sequence[float]) -> float:
    """Spearman's rank correlation (average ranks for ties); 0 when either is constant."""
    def ranks(v):
        order = sorted(range(len(v)), key=lambda i: v[i])
        r = [0.0] * len(v)
        i = 0
        while i < len(order):
            j = i
            while j + 1 < len(order) and v[order[j + 1]] == v[order[i]]:
                j += 1
            for k in range(i, j + 1):
                r[order[k]] = (i + j) / 2
            i = j + 1
        return r
    rx, ry = ranks(list(x)), ranks(list(y))
    mx, my = sum(rx) / len(rx), sum(ry) / len(ry)
    sxy = sum((a - mx) * (b - my) for a, b in zip(rx, ry))
    sxx = sum((a - mx) ** 2 for a in rx)
    syy = sum((b - my) ** 2 for b in ry)
    return 0.0 if sxx == 0 or syy == 0 else sxy / math.sqrt(sxx * syy)
