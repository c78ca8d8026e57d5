"""Sweeps: one spec fanned out over a ``[sweep]`` table, run in parallel, tracked as one MLflow
parent run with a child run per point.

The ``[sweep]`` table maps spec fields (``section.key``, nested keys allowed) to a list of values
or a range ``{start, stop, step}`` (``stop`` included when it falls on the grid) with optional
``extra`` values merged in (sorted, duplicates dropped). Reserved keys:

- ``mode``: ``"product"`` (default, every combination) or ``"zip"`` (the i-th value of each).
- ``continuation``: ``true`` (default) warm-starts each point from its predecessor along the
  first swept axis; ``false`` solves every point cold.
- ``chains``: how many continuation chains a one-axis sweep is split into (default: the number
  of workers). Chains grow outward from evenly spaced seeds, each ordered along the axis; a
  multi-axis sweep has one chain per combination of the other axes. The chain layout, not the
  order in which jobs finish, decides every warm start, so a sweep with the same layout gives the
  same results every time. The layout is recorded in ``sweep.csv`` (``chain``, ``warm_from``).
- ``metric``: the summary number plotted against the first axis (default ``"cot"``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from climbopt.errors import SpecError
from climbopt.problem.resolve import validate
from climbopt.problem.spec import SECTIONS, Spec, apply_overrides

RESERVED = ("mode", "continuation", "chains", "metric")
#: the summary numbers a sweep can plot (columns of sweep.csv, climbopt.studies.sweep.COLUMNS)
METRICS = ("cot", "objective", "iterations", "solve_seconds", "build_seconds", "max_violation",
           "resim_error_m", "flight_fraction", "liftoff_dx", "peak_torque", "peak_power_resim")


@dataclass(frozen=True)
class SweepPoint:
    """One point of a sweep: its index, the values it sets, the validated spec."""

    index: int
    values: dict[str, Any]
    spec: Spec
    chain: int = 0
    warm_from: int | None = None  # index of the point this one warm-starts from


@dataclass(frozen=True)
class SweepPlan:
    axes: dict[str, list[Any]]
    mode: str
    continuation: bool
    metric: str
    points: list[SweepPoint] = field(default_factory=list)


def _range(field_: str, r: dict[str, Any]) -> list[float]:
    allowed = {"start", "stop", "step", "extra"}
    for k in r:
        if k not in allowed:
            raise SpecError(f"sweep.{field_}.{k}", f"unknown key; a range has "
                            f"{', '.join(sorted(allowed))}")
    try:
        start, stop, step = (float(r[k]) for k in ("start", "stop", "step"))
    except KeyError as exc:
        raise SpecError(f"sweep.{field_}", f"a range needs start, stop and step; missing "
                        f"{exc.args[0]}") from None
    except (TypeError, ValueError):
        raise SpecError(f"sweep.{field_}", "start, stop and step must be numbers") from None
    if not all(math.isfinite(v) for v in (start, stop, step)) or step <= 0 or stop < start:
        raise SpecError(f"sweep.{field_}", f"needs finite start <= stop and step > 0; got "
                        f"start={start}, stop={stop}, step={step}")
    n = int(math.floor((stop - start) / step + 1e-9)) + 1
    if n > 10000:
        raise SpecError(f"sweep.{field_}", f"{n} values; at most 10000")
    vals = [round(start + i * step, 12) for i in range(n)]
    extra = r.get("extra", [])
    bad = [v for v in extra if isinstance(v, bool) or not isinstance(v, (int, float))
           or not math.isfinite(v)] if isinstance(extra, list) else [extra]
    if bad:
        raise SpecError(f"sweep.{field_}.extra", f"must be a list of finite numbers; got "
                        f"{extra!r}")
    return sorted(set(vals) | {float(v) for v in extra})


def _axis(field_: str, v: Any) -> list[Any]:
    if isinstance(v, dict):
        return _range(field_, v)
    if isinstance(v, list) and v:
        return list(v)
    raise SpecError(f"sweep.{field_}", f"must be a non-empty list or a range "
                    f"{{start, stop, step}}; got {v!r}")


def _flat_axes(table: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """``[sweep] limits.power_max = [...]`` and ``[sweep.limits] power_max = [...]`` alike."""
    out: dict[str, Any] = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and not ({"start", "stop", "step"} & set(v)):
            out.update(_flat_axes(v, key + "."))
        else:
            out[key] = v
    return out


def plan(data: dict[str, Any], overrides=(), workers: int = 1) -> SweepPlan:
    """Expand and validate every point of a spec's sweep before anything runs."""
    data = apply_overrides(data, overrides)
    sweep = data.pop("sweep", None)
    if not isinstance(sweep, dict) or not sweep:
        raise SpecError("sweep", "a sweep spec needs a [sweep] table mapping spec fields to "
                        "value lists or ranges")
    mode = sweep.get("mode", "product")
    if mode not in ("product", "zip"):
        raise SpecError("sweep.mode", f"must be 'product' or 'zip'; got {mode!r}")
    cont = sweep.get("continuation", True)
    if not isinstance(cont, bool):
        raise SpecError("sweep.continuation", f"must be true or false; got {cont!r}")
    chains = sweep.get("chains", workers)
    if isinstance(chains, bool) or not isinstance(chains, int) or chains < 1:
        raise SpecError("sweep.chains", f"must be an integer >= 1; got {chains!r}")
    metric = sweep.get("metric", "cot")
    if not isinstance(metric, str) or not (metric in METRICS or
                                           metric.startswith("work_fraction.")):
        raise SpecError("sweep.metric", f"must be a number of each point's summary: "
                        f"{', '.join(METRICS)} or work_fraction.JOINT; got {metric!r}")
    axes = {}
    for k, v in _flat_axes({k: v for k, v in sweep.items() if k not in RESERVED}).items():
        if k.split(".")[0] not in SECTIONS or k.count(".") < 1 or k.startswith("sweep."):
            raise SpecError(f"sweep.{k}", "must name a spec field as section.key, e.g. "
                            "task.jump_height")
        axes[k] = _axis(k, v)
    if not axes:
        raise SpecError("sweep", "no swept field; add e.g. task.jump_height = [0.04, 0.05]")
    names = list(axes)
    if mode == "zip":
        lens = {len(v) for v in axes.values()}
        if len(lens) != 1:
            raise SpecError("sweep.mode", f"zip needs lists of one length; got "
                            f"{ {k: len(v) for k, v in axes.items()} }")
        combos = [dict(zip(names, vals)) for vals in zip(*axes.values())]
    else:
        combos = [{}]
        for k in names:
            combos = [{**c, k: v} for c in combos for v in axes[k]]
    points = []
    for i, values in enumerate(combos):
        items = [f"{k}={_literal(v)}" for k, v in values.items()]
        try:
            spec = validate(apply_overrides(data, items))
        except SpecError as exc:
            raise SpecError(f"sweep point {i} ({', '.join(items)}): {exc.field}",
                            exc.message) from None
        points.append(SweepPoint(i, values, spec))
    return SweepPlan(axes, mode, cont, metric, _chain(points, names, mode, cont, chains))


def warm_source(p: SweepPoint, by_index, status, folders) -> str | None:
    """The folder of the nearest point before ``p`` in its continuation chain whose ``status(i)``
    is optimal (``by_index``: the plan's points by index; ``folders``: their folders), or None,
    so that ``p`` starts from its named guesses."""
    i = p.warm_from
    while i is not None:
        if status(i) == "optimal":
            return str(folders[i])
        i = by_index[i].warm_from
    return None


def _literal(v: Any) -> str:
    if isinstance(v, str):
        return '"' + v.replace('"', '\\"') + '"'
    if isinstance(v, bool):
        return "true" if v else "false"
    return repr(v)


def _chain(points: list[SweepPoint], names: list[str], mode: str, cont: bool,
           chains: int) -> list[SweepPoint]:
    """Assign chains and predecessors (see the module docstring)."""
    if not cont:
        return [SweepPoint(p.index, p.values, p.spec, p.index, None) for p in points]
    first = names[0]
    groups: dict[tuple, list[SweepPoint]] = {}
    for p in points:
        rest = tuple(repr(p.values[k]) for k in names[1:]) if mode == "product" else ()
        groups.setdefault(rest, []).append(p)
    out: dict[int, SweepPoint] = {}
    chain_id = 0
    for members in groups.values():
        members = sorted(members, key=lambda p: _sort_key(p.values[first]))
        k = min(chains, len(members)) if len(groups) == 1 else 1
        # k seeds evenly spaced; each seed's chain runs outward to the midpoints with neighbours
        seeds = [round((j + 0.5) * len(members) / k - 0.5) for j in range(k)]
        owner = [min(range(k), key=lambda j: (abs(i - seeds[j]), j)) for i in range(len(members))]
        for j in range(k):
            s = seeds[j]
            out[members[s].index] = _with(members[s], chain_id + j, None)
            for direction in (-1, 1):
                prev, i = s, s + direction
                while 0 <= i < len(members) and owner[i] == j:
                    out[members[i].index] = _with(members[i], chain_id + j, members[prev].index)
                    prev, i = i, i + direction
        chain_id += k
    return [out[p.index] for p in points]


def _with(p: SweepPoint, chain: int, warm_from: int | None) -> SweepPoint:
    return SweepPoint(p.index, p.values, p.spec, chain, warm_from)


def _sort_key(v: Any):
    return (0, float(v), "") if isinstance(v, (int, float)) else (1, 0.0, repr(v))
