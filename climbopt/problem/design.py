"""[design]: morphology parameters the optimiser chooses, within bounds (docs/design.md,
"Design questions").

    [design]
    params = { l_tail = { min = 0.02, max = 0.08 } }   # m; the initial guess: the spec's value
    fixed_mass = false   # true: the total mass held at the spec's, e.g. for free mass fractions
    # linear rows between free parameters of one unit: min <= sum coef * param <= max (SI)
    constraints = [{ terms = { l_leg1 = 1.0, l_leg2 = 1.0 }, max = 0.024 }]

Each listed parameter of the morphology becomes one bounded NLP variable that replaces its entry
of the parameter vector p the dynamics, limits, wall clearance, impact and start pose take
(climbopt.nlp.design). Validated here against the morphology plugin's declared parameters; what
needs the derived model (the start pose solvable at the bounds) is checked by
:func:`climbopt.problem.resolve.resolve`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from climbopt.errors import SpecError

#: the parameters no design question may free, and why
NOT_DESIGN = {"g": "gravity is the environment's, not the morphology's"}
#: the backends (and their solvers) that carry design variables: the parameter vector mixes
#: fixed entries and variables, an expression only the CasADi SX backend builds
BACKENDS = {"casadi": ("ipopt",)}


@dataclass(frozen=True)
class DesignParam:
    """One free morphology parameter: its name and bounds (SI, the parameter's unit)."""

    name: str
    min: float
    max: float
    unit: str = ""


@dataclass(frozen=True)
class DesignConstraint:
    """One linear row between free parameters of one unit: min <= sum_j coef_j p_j <= max
    (SI, the parameters' unit; min == max an equality, an infinite side absent)."""

    terms: tuple[tuple[str, float], ...]
    min: float = -math.inf
    max: float = math.inf
    unit: str = ""

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"terms": dict(self.terms)}
        out.update({k: getattr(self, k) for k in ("min", "max")
                    if math.isfinite(getattr(self, k))})
        return out


@dataclass(frozen=True)
class DesignSpec:
    """[design]: the free parameters, in the order the spec lists them, whether the total
    mass is held at the spec's (``fixed_mass``), and linear rows between the parameters
    (``constraints``)."""

    params: tuple[DesignParam, ...] = ()
    fixed_mass: bool = False
    constraints: tuple[DesignConstraint, ...] = ()

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(d.name for d in self.params)

    def bounds(self, name: str) -> tuple[float, float]:
        d = next(d for d in self.params if d.name == name)
        return d.min, d.max

    def to_dict(self) -> dict[str, Any]:
        """The TOML spelling (what ``Spec.to_dict`` records and :func:`parse_design` reads)."""
        out: dict[str, Any] = {"params": {d.name: {"min": d.min, "max": d.max}
                                          for d in self.params},
                               "fixed_mass": self.fixed_mass}
        if self.constraints:  # absent when there are none: earlier specs keep their hash
            out["constraints"] = [c.to_dict() for c in self.constraints]
        return out


def _number(v: Any, field: str, unit: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise SpecError(field, f"must be a finite number ({unit}); got {v!r}")
    return float(v)


def parse_design(table: Any, mcls: type, given: dict[str, float], backend: str,
                 solver: str | None) -> DesignSpec | None:
    """The [design] table checked against the morphology class ``mcls`` (its ``params``), the
    spec's parameter values ``given`` (the initial guess: ``morphology.params`` or the
    default) and the backend; None when there is nothing to choose (an absent or empty
    table), so that every spec without a design question keeps its hash."""
    if table is None:
        return None
    if not isinstance(table, dict):
        raise SpecError("design", f"must be a table ([design]); got {table!r}")
    for key in table:
        if key not in ("params", "fixed_mass", "constraints"):
            raise SpecError(f"design.{key}", "unknown key; allowed here: params, fixed_mass, "
                            "constraints")
    raw = table.get("params", {})
    if not isinstance(raw, dict):
        raise SpecError("design.params", f"must be a table of {{ min, max }} tables; got {raw!r}")
    fixed = table.get("fixed_mass", False)
    if not isinstance(fixed, bool):
        raise SpecError("design.fixed_mass", f"must be true or false; got {fixed!r}")
    if not raw:
        if table.get("constraints"):
            raise SpecError("design.constraints", "rows between free parameters: list them "
                            "in design.params")
        if fixed:
            raise SpecError("design.fixed_mass", "holds the total mass while masses are free: "
                            "list at least two mass parameters in design.params")
        return None
    declared = getattr(mcls, "params", None) or {}
    out = []
    for name, b in raw.items():
        field = f"design.params.{name}"
        if name not in declared:
            raise SpecError(field, f"unknown parameter of morphology {mcls.name!r}; known: "
                            f"{', '.join(k for k in declared if k not in NOT_DESIGN)}")
        if name in NOT_DESIGN:
            raise SpecError(field, f"cannot be a design variable: {NOT_DESIGN[name]}")
        par = declared[name]
        if not isinstance(b, dict) or set(b) - {"min", "max"} or not {"min", "max"} <= set(b):
            raise SpecError(field, f"must be a table {{ min = ..., max = ... }} ({par.unit}); "
                            f"got {b!r}")
        lo = _number(b["min"], f"{field}.min", par.unit)
        hi = _number(b["max"], f"{field}.max", par.unit)
        low_ok = lo > par.lower if par.strict else lo >= par.lower
        if not low_ok:
            raise SpecError(f"{field}.min", f"must be {'>' if par.strict else '>='} "
                            f"{par.lower:g} {par.unit} ({par.doc or name}); got {lo!r}")
        if not lo < hi:
            raise SpecError(f"{field}.max", f"must be > min = {lo:g} {par.unit}; got {hi!r}")
        v = float(given.get(name, par.value))
        if not lo <= v <= hi:
            raise SpecError(f"morphology.params.{name}", f"the initial guess of design "
                            f"variable {name!r} (the spec's value) must lie in [min, max] = "
                            f"[{lo:g}, {hi:g}] {par.unit}; got {v:g}")
        out.append(DesignParam(name, lo, hi, par.unit))
    if fixed and sum(d.unit == "kg" for d in out) < 2:
        raise SpecError("design.fixed_mass", "holds the total mass while masses are free: list "
                        "at least two mass parameters (kg) in design.params; got "
                        f"{', '.join(d.name for d in out if d.unit == 'kg') or 'none'}")
    if backend not in BACKENDS or (solver is not None and solver not in BACKENDS[backend]):
        allowed = ", ".join(f"{b} (solver {', '.join(s)})" for b, s in BACKENDS.items())
        raise SpecError("design", f"design variables run on backend {allowed} only; got "
                        f"{backend!r}" + (f" with solver {solver!r}" if solver else ""))
    rows = parse_constraints(table.get("constraints", []), out)
    return DesignSpec(tuple(out), fixed, rows)


def parse_constraints(raw: Any, params: list[DesignParam]) -> tuple[DesignConstraint, ...]:
    """``design.constraints``: a list of { terms = { name = coef, ... }, min, max } over the
    free parameters, each row's parameters of one unit, feasible within their bounds."""
    if not isinstance(raw, list):
        raise SpecError("design.constraints", "must be a list of { terms = { NAME = coef }, "
                        f"min = ..., max = ... }} tables; got {raw!r}")
    free = {d.name: d for d in params}
    rows = []
    for i, row in enumerate(raw):
        field = f"design.constraints[{i}]"
        if not isinstance(row, dict) or set(row) - {"terms", "min", "max"}:
            raise SpecError(field, "must be a table with keys terms, min, max; got "
                            f"{row!r}")
        terms = row.get("terms")
        if not isinstance(terms, dict) or not terms:
            raise SpecError(f"{field}.terms", "must be a non-empty table { NAME = coef } of "
                            f"free parameters; got {terms!r}")
        pairs = []
        for name, c in terms.items():
            if name not in free:
                raise SpecError(f"{field}.terms.{name}", "not a free parameter; free here: "
                                f"{', '.join(free)}")
            c = _number(c, f"{field}.terms.{name}", "dimensionless coefficient")
            if c == 0.0:
                raise SpecError(f"{field}.terms.{name}", "coefficient must be non-zero")
            pairs.append((name, c))
        units = {free[n].unit for n, _ in pairs}
        if len(units) > 1:
            raise SpecError(f"{field}.terms", "one row sums parameters of one unit; got "
                            f"{', '.join(f'{n} ({free[n].unit})' for n, _ in pairs)}")
        unit = units.pop()
        if "min" not in row and "max" not in row:
            raise SpecError(field, f"needs min, max or both ({unit})")
        lo = _number(row["min"], f"{field}.min", unit) if "min" in row else -math.inf
        hi = _number(row["max"], f"{field}.max", unit) if "max" in row else math.inf
        if lo > hi:
            raise SpecError(f"{field}.max", f"must be >= min = {lo:g} {unit}; got {hi:g}")
        reach = (sum(min(c * free[n].min, c * free[n].max) for n, c in pairs),
                 sum(max(c * free[n].min, c * free[n].max) for n, c in pairs))
        if reach[0] > hi or reach[1] < lo:
            raise SpecError(field, f"cannot hold within the parameters' bounds: the sum "
                            f"ranges over [{reach[0]:g}, {reach[1]:g}] {unit}, the row asks "
                            f"[{lo:g}, {hi:g}]")
        rows.append(DesignConstraint(tuple(pairs), lo, hi, unit))
    return tuple(rows)
