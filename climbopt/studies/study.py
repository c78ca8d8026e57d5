"""A reproduction study: which reading of the paper's open assumptions gives its results.

A study file (``runs/paper/study.toml``) names a claims file (:mod:`climbopt.studies.claims`),
the assumptions to vary (spec fields of docs/paper.md, "Decisions the text leaves open", each
with the levels to try besides the printed one) and the design::

    version = 1
    claims = "claims.toml"
    experiment = "reproduce"          # the MLflow experiment of every point
    set = []                          # overrides on every point (recorded on the page)

    [sweeps.jump_height]              # optional: a claims-file sweep's values, thinned
    values = [0.04, 0.06, 0.083, 0.098]

    [assumptions."limits.power_at"]
    levels = ["link"]                 # the printed level ("motor") is always included

    [design]
    one_at_a_time = true              # each level alone, the others printed
    combinations = [{ "limits.wall" = "contact_points", "limits.power_at" = "link" }]
    factorial = []                    # assumptions crossed in full (the others printed)

Only the fields of :data:`ASSUMPTIONS` can be varied, each within its declared range (the
values the text allows, docs/paper.md); nothing else is tuned. Every error names the field.
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from climbopt.errors import SpecError
from climbopt.problem.spec import SECTIONS
from climbopt.studies.claims import Claims, check_header, load_claims, read_file

JOINTS = ("alpha_A", "alpha_B", "alpha_C", "alpha_D")


@dataclass(frozen=True)
class Domain:
    """What an assumption may take: one of ``choices``, a number in [lo, hi] (SI), or a
    subset of ``joints``; ``printed`` is the printed reading (the spec's default)."""

    printed: Any
    choices: tuple[Any, ...] = ()
    lo: float | None = None
    hi: float | None = None
    joints: tuple[str, ...] = ()
    unit: str = ""
    meaning: str = ""

    def check(self, value: Any, where: str) -> Any:
        if self.choices:
            if value not in self.choices:
                raise SpecError(where, f"must be one of {', '.join(map(repr, self.choices))}; "
                                f"got {value!r}")
            return value
        if self.joints:
            if not isinstance(value, list) or not all(v in self.joints for v in value) \
                    or len(set(value)) != len(value):
                raise SpecError(where, f"must be a list of distinct joints from "
                                f"{', '.join(self.joints)}; got {value!r}")
            return list(value)
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value) or not self.lo <= value <= self.hi:
            raise SpecError(where, f"must be a number in [{self.lo:g}, {self.hi:g}] "
                            f"{self.unit}; got {value!r}")
        return float(value)


_DEG15 = math.radians(15.0)
#: the open assumptions a study may vary, and their ranges (docs/paper.md)
ASSUMPTIONS: dict[str, Domain] = {
    "limits.power_limit": Domain("per_actuator", ("per_actuator", "shared"),
                                 meaning="P_max per actuator, or on the sum"),
    "limits.power_at": Domain("motor", ("motor", "link"),
                              meaning="power at the motor, or after the joint's damping"),
    "limits.power_bound": Domain("two_sided", ("two_sided", "positive"),
                                 meaning="|P| <= P_max, or P <= P_max only"),
    "objective.work": Domain("absolute", ("absolute", "positive"),
                             meaning="the CoT counts |tau qd|, or its positive part"),
    "phases.liftoff": Domain("zero", ("zero", "free"),
                             meaning="contact forces zero at lift-off, or only within bounds"),
    "limits.wall": Domain("shapes", ("shapes", "contact_points"),
                          meaning="every shape kept out of the wall, or the foot and tail tip"),
    "morphology.damped": Domain(None, joints=JOINTS,
                                meaning="the joints that carry the damping r"),
    "morphology.pose.body_x": Domain(0.015, lo=0.007, hi=0.020, unit="m",
                                     meaning="start pose: body centre's distance to the wall"),
    "morphology.pose.pitch": Domain(0.0, lo=-_DEG15, hi=_DEG15, unit="rad",
                                    meaning="start pose: body pitch"),
    "morphology.pose.foot_below": Domain(0.005, lo=0.0, hi=0.020, unit="m",
                                         meaning="start pose: foot below the body centre"),
}


@dataclass(frozen=True)
class AssumptionSet:
    """One reading: a name and the assumptions it changes from the printed one."""

    name: str
    changes: tuple[tuple[str, Any], ...] = ()

    def overrides(self) -> list[str]:
        return [f"{k}={literal(v)}" for k, v in self.changes]

    @property
    def changed(self) -> dict[str, Any]:
        return dict(self.changes)


@dataclass(frozen=True)
class Study:
    path: str
    claims_path: str
    claims: Claims
    experiment: str
    set: tuple[str, ...]
    levels: dict[str, tuple[Any, ...]]  # assumption -> levels besides the printed one
    sets: tuple[AssumptionSet, ...]
    sweep_values: dict[str, tuple[float, ...]]  # a claims-file sweep's thinned values

    def get(self, name: str) -> AssumptionSet:
        return next(s for s in self.sets if s.name == name)


def literal(v: Any) -> str:
    """A value as ``--set`` reads it (TOML)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (str, list)):
        return json.dumps(v)
    return repr(v)


def label(field: str, value: Any) -> str:
    short = field.split(".")[-1]
    if isinstance(value, list):
        value = "+".join(j.replace("alpha_", "") for j in value) or "none"
    return f"{short}={value:g}" if isinstance(value, float) else f"{short}={value}"


def load_study(path) -> Study:
    p = Path(path)
    data = read_file(p, "study")
    check_header(data, ("version", "claims", "select", "experiment", "set", "sweeps",
                        "assumptions", "design"), "study")
    if not isinstance(data.get("claims"), str):
        raise SpecError("claims", "the claims file, relative to the study file, e.g. "
                        "claims = \"claims.toml\"")
    cpath = p.parent / data["claims"]
    if not cpath.is_file():
        raise SpecError("claims", f"no claims file at {str(cpath)!r}")
    claims = _select(load_claims(cpath), data.get("select"))
    experiment = data.get("experiment", "reproduce")
    if not isinstance(experiment, str) or not experiment.replace("_", "").replace(
            "-", "").isalnum():
        raise SpecError("experiment", f"letters, digits, '-' and '_'; got {experiment!r}")
    sets = data.get("set", [])
    if not isinstance(sets, list) or not all(isinstance(s, str) and "=" in s for s in sets):
        raise SpecError("set", "a list of \"section.key=value\" overrides")
    for s in sets:
        if s.split("=", 1)[0].strip() in ASSUMPTIONS:
            raise SpecError("set", f"{s!r} sets an assumption; vary it under [assumptions]")
        if s.split(".")[0] not in SECTIONS:
            raise SpecError("set", f"{s!r}: not a spec field (section.key=value)")
    levels = _levels(data.get("assumptions", {}))
    design = _design(data.get("design", {}), levels)
    sweep_values = _sweeps(data.get("sweeps", {}), claims)
    return Study(str(p), str(cpath), claims, experiment, tuple(sets), levels, design,
                 sweep_values)


def _select(claims: Claims, ids: Any) -> Claims:
    """The claims a study scores (``select``; default all), and the runs and sweeps they
    need."""
    if ids is None:
        return claims
    if not isinstance(ids, list) or not ids or not all(isinstance(i, str) for i in ids):
        raise SpecError("select", "a non-empty list of claim ids")
    known = [c.id for c in claims.claims]
    for i in ids:
        if i not in known:
            raise SpecError("select", f"no claim {i!r} in the claims file; ids: "
                            f"{', '.join(known)}")
    chosen = tuple(c for c in claims.claims if c.id in ids)
    runs, sweeps = set(), set()
    for c in chosen:
        m = c.measure
        runs |= {m.run} | {o.run for o in (m.per, m.minus) if o is not None}
        sweeps |= {m.sweep}
    for r in list(runs):  # a warm start's source is run too
        w = claims.runs[r].warm_from if r in claims.runs else None
        if w is not None:
            runs.add(w)
    return Claims({k: v for k, v in claims.runs.items() if k in runs},
                  {k: v for k, v in claims.sweeps.items() if k in sweeps}, chosen)


def _levels(table: Any) -> dict[str, tuple[Any, ...]]:
    if not isinstance(table, dict) or not table:
        raise SpecError("assumptions", "a table per assumption varied, e.g. "
                        "[assumptions.\"limits.power_at\"] levels = [\"link\"]; known: "
                        + ", ".join(ASSUMPTIONS))
    out = {}
    for name, t in _flat(table).items():
        where = f"assumptions.{name}"
        if name not in ASSUMPTIONS:
            raise SpecError(where, f"not an open assumption; known: {', '.join(ASSUMPTIONS)}")
        if not isinstance(t, dict) or set(t) != {"levels"}:
            raise SpecError(where, "a table with one key, levels = [...] (the values to try "
                            "besides the printed one)")
        lv = t["levels"]
        if not isinstance(lv, list) or not lv:
            raise SpecError(f"{where}.levels", "a non-empty list")
        dom = ASSUMPTIONS[name]
        vals = tuple(dom.check(v, f"{where}.levels[{i}]") for i, v in enumerate(lv))
        if dom.printed in vals:
            raise SpecError(f"{where}.levels", f"{dom.printed!r} is the printed level, always "
                            "included; list the others")
        out[name] = vals
    return out


def _flat(table: dict, prefix: str = "") -> dict[str, Any]:
    """``[assumptions."limits.power_at"]`` and ``[assumptions.limits.power_at]`` alike."""
    out: dict[str, Any] = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and "levels" not in v and key not in ASSUMPTIONS:
            out.update(_flat(v, key + "."))
        else:
            out[key] = v
    return out


def _design(d: Any, levels: dict[str, tuple[Any, ...]]) -> tuple[AssumptionSet, ...]:
    if not isinstance(d, dict):
        raise SpecError("design", "must be a table")
    for k in d:
        if k not in ("one_at_a_time", "combinations", "factorial"):
            raise SpecError(f"design.{k}", "unknown key; allowed: one_at_a_time, "
                            "combinations, factorial")
    sets = [AssumptionSet("printed")]
    oat = d.get("one_at_a_time", True)
    if not isinstance(oat, bool):
        raise SpecError("design.one_at_a_time", f"true or false; got {oat!r}")
    if oat:
        sets += [AssumptionSet(label(k, v), ((k, v),)) for k, vs in levels.items() for v in vs]
    combos = d.get("combinations", [])
    if not isinstance(combos, list) or not all(isinstance(c, dict) for c in combos):
        raise SpecError("design.combinations", "a list of tables { assumption = level, ... }")
    for i, c in enumerate(combos):
        where = f"design.combinations[{i}]"
        if len(c) < 2:
            raise SpecError(where, "a combination changes two assumptions or more")
        sets.append(_set(c, levels, where))
    fact = d.get("factorial", [])
    if not isinstance(fact, list) or not all(isinstance(f, str) for f in fact):
        raise SpecError("design.factorial", "a list of assumption names")
    for f in fact:
        if f not in levels:
            raise SpecError("design.factorial", f"{f!r} is not a declared assumption; "
                            f"declared: {', '.join(levels)}")
    if len(fact) == 1:
        raise SpecError("design.factorial", "crosses two assumptions or more")
    for combo in itertools.product(*[(None, *levels[f]) for f in fact]) if fact else ():
        c = {f: v for f, v in zip(fact, combo) if v is not None}
        if len(c) >= 2:
            sets.append(_set(c, levels, "design.factorial"))
    unique: dict[tuple, AssumptionSet] = {}
    for s in sets:  # a combination met twice (factorial and listed) is solved once
        unique.setdefault(tuple(sorted((k, literal(v)) for k, v in s.changes)), s)
    return tuple(unique.values())


def _set(c: dict[str, Any], levels, where: str) -> AssumptionSet:
    changes = []
    for k, v in c.items():
        if k not in levels:
            raise SpecError(f"{where}.{k}", f"not a declared assumption; declared: "
                            f"{', '.join(levels)}")
        v = ASSUMPTIONS[k].check(v, f"{where}.{k}")
        if v not in levels[k]:
            raise SpecError(f"{where}.{k}", f"{v!r} is not among its declared levels "
                            f"{list(levels[k])}")
        changes.append((k, v))
    changes.sort(key=lambda kv: list(levels).index(kv[0]))
    return AssumptionSet(" + ".join(label(k, v) for k, v in changes), tuple(changes))


def _sweeps(t: Any, claims: Claims) -> dict[str, tuple[float, ...]]:
    if not isinstance(t, dict):
        raise SpecError("sweeps", "tables [sweeps.NAME] values = [...]")
    out = {}
    for name, v in t.items():
        where = f"sweeps.{name}"
        if name not in claims.sweeps:
            raise SpecError(where, f"no sweep {name!r} in the claims file; declared: "
                            f"{', '.join(claims.sweeps) or 'none'}")
        if not isinstance(v, dict) or set(v) != {"values"} or not isinstance(v["values"], list) \
                or not v["values"] or not all(isinstance(x, (int, float)) and
                                              not isinstance(x, bool) for x in v["values"]):
            raise SpecError(f"{where}.values", "a non-empty list of numbers (the swept "
                            "field's values)")
        out[name] = tuple(sorted(float(x) for x in v["values"]))
    return out
