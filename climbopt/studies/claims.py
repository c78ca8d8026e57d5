"""The paper's reported results as data: measurable predicates over a study's output.

A claims file (``runs/paper/claims.toml``) names the runs and sweeps a study needs (each a spec
file, relative to the claims file, with optional ``--set`` overrides) and lists the claims::

    [runs.nominal]
    spec = "nominal.toml"

    [sweeps.jump_height]
    spec = "../jump_height.toml"
    x = "task.jump_height"            # the swept spec field: the sweep table's x column

    [[claim]]
    id = "nominal-flight-share"
    words = "The time without contact (flying phase) is longer for the model 72 % ..."
    where = "Sec. IV-A-3"
    paper = 0.72                      # the paper's number (or true/false, or its words)
    measure = { run = "nominal", field = "flight_fraction" }
    compare = "approx"
    tolerance = 0.05

A **run measure** reads ``field`` (a dotted path into summary.json, or a list of them, summed)
of one run, optionally over (``per``) or less (``minus``) another run's field, e.g.
``per = { run = "nominal", field = "spec.limits.power_max" }``; a **sweep measure** reduces a
sweep table over its x column (``reduce``: argmin, argmax, max_feasible, min_infeasible,
feasible_at, value_at, trend; :mod:`climbopt.studies.measure`).

Comparisons: ``approx`` (|m - p| <= tolerance, or rel_tolerance |p|), ``at_least`` /
``at_most`` (m >= / <= limit, the limit defaulting to p -/+ tolerance), ``above`` / ``below``
(strictly), ``is`` (m == p, for true/false) and ``same_sign`` (sign(m) = sign(p) and
|m| >= tolerance, for trends: p = 1 rises, -1 falls).

The interface is two functions: :func:`load_claims` (validates the file: a
:class:`~climbopt.errors.SpecError` names the claim and field) and :func:`evaluate` (one claim
against run summaries and sweep tables given as plain data, returning a :class:`Verdict`: met
True, False, or None when the data to decide are missing).
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

from climbopt import options as opt
from climbopt.errors import SpecError
from climbopt.problem.spec import SECTIONS
from climbopt.studies.measure import REDUCES, Measure, Missing, NoSolution, Other, measure

COMPARES = ("approx", "at_least", "at_most", "above", "below", "is", "same_sign")
_ID = re.compile(r"^[a-z0-9][a-z0-9-]*$")


@dataclass(frozen=True)
class Source:
    """A run or a sweep of the study: its spec file (as written), ``--set`` overrides, a
    sweep's swept spec field ``x`` and the spec's resolved ``path``."""

    spec: str
    set: tuple[str, ...] = ()
    x: str | None = None
    #: a run that starts from another run's optimum (two optima compared from a shared start)
    warm_from: str | None = None
    path: str | None = None


@dataclass(frozen=True)
class Claim:
    id: str
    words: str
    where: str
    paper: float | bool | str
    measure: Any  # a Measure (built and checked by the loader)
    compare: Literal["approx", "at_least", "at_most", "above", "below", "is", "same_sign"]
    tolerance: float = opt.num(0.0, "", "absolute tolerance", min=0.0)
    rel_tolerance: float = opt.num(0.0, "1", "tolerance relative to the paper's value", min=0.0)
    limit: float | None = None
    note: str = ""


@dataclass(frozen=True)
class Claims:
    runs: dict[str, Source]
    sweeps: dict[str, Source]
    claims: tuple[Claim, ...] = field(default=())

    def get(self, claim_id: str) -> Claim:
        for c in self.claims:
            if c.id == claim_id:
                return c
        raise KeyError(claim_id)


@dataclass(frozen=True)
class Verdict:
    """One claim decided: ``met`` (None: undecided, ``why`` says what is missing), the value
    measured, the paper's, and how it was decided."""

    claim: str
    met: bool | None
    measured: Any
    paper: Any
    why: str


# -- loading ---------------------------------------------------------------------------------
def load_claims(path) -> Claims:
    """Read and validate a claims file (every error names the claim and field)."""
    p = Path(path)
    return parse_claims(read_file(p, "claims"), p.parent)


def read_file(p: Path, field: str) -> dict[str, Any]:
    """A TOML file's tables; unreadable or malformed: a SpecError naming ``field``."""
    try:
        return tomllib.loads(p.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise SpecError(field, f"cannot read {str(p)!r}: {exc}") from None


def check_header(data: Mapping[str, Any], allowed: tuple[str, ...], what: str) -> None:
    """A study-like file's top level: only ``allowed`` keys, ``version`` 1 (SpecErrors naming
    the key; ``what`` names the kind of file in the message)."""
    for key in data:
        if key not in allowed:
            raise SpecError(key, f"unknown key; allowed: {', '.join(allowed)}")
    if data.get("version", 1) != 1:
        raise SpecError("version", f"this climbopt reads {what} version 1; got "
                        f"{data.get('version')!r}")


def parse_claims(data: Mapping[str, Any], base: Path | None = None) -> Claims:
    check_header(data, ("version", "runs", "sweeps", "claim"), "claims")
    runs = {k: _source(v, f"runs.{k}", base, sweep=False) for k, v in _tables(data, "runs")}
    for k, r in runs.items():
        if r.warm_from is not None and (r.warm_from not in runs or r.warm_from == k):
            raise SpecError(f"runs.{k}.warm_from", f"must name another declared run; declared: "
                            f"{', '.join(runs)}")
    sweeps = {k: _source(v, f"sweeps.{k}", base, sweep=True)
              for k, v in _tables(data, "sweeps")}
    items = data.get("claim", [])
    if not isinstance(items, list) or not all(isinstance(c, dict) for c in items):
        raise SpecError("claim", "must be an array of tables ([[claim]])")
    claims: list[Claim] = []
    for i, raw in enumerate(items):
        cid = raw.get("id")
        where = f"claim {cid!r}" if isinstance(cid, str) else f"claim[{i}]"
        c = _claim(dict(raw), where, runs, sweeps)
        if any(o.id == c.id for o in claims):
            raise SpecError(f"{where}.id", "is used by an earlier claim; ids must be unique")
        claims.append(c)
    return Claims(runs, sweeps, tuple(claims))


def _tables(data, key):
    t = data.get(key, {})
    if not isinstance(t, dict) or not all(isinstance(v, dict) for v in t.values()):
        raise SpecError(key, f"must be tables ([{key}.NAME])")
    return t.items()


def _source(t: dict, where: str, base: Path | None, sweep: bool) -> Source:
    t = dict(t)
    if sweep and "x" not in t:
        raise SpecError(f"{where}.x", "a sweep names its swept spec field, e.g. "
                        "x = \"task.jump_height\"")
    if not sweep and "x" in t:
        raise SpecError(f"{where}.x", "only a sweep has an x")
    if "path" in t:
        raise SpecError(f"{where}.path", "unknown key; allowed here: spec, set" +
                        (", x" if sweep else ""))
    s = opt.build(Source, t, where)
    if s.x is not None and s.x.split(".")[0] not in SECTIONS:
        raise SpecError(f"{where}.x", f"must be a spec field (section.key); sections: "
                        f"{', '.join(SECTIONS)}")
    resolved = (base / s.spec) if base is not None else Path(s.spec)
    if base is not None and not resolved.is_file():
        raise SpecError(f"{where}.spec", f"no spec file at {str(resolved)!r}")
    return replace(s, path=str(resolved))


def _claim(raw: dict, where: str, runs, sweeps) -> Claim:
    for key in ("id", "words", "where", "paper", "measure", "compare"):
        if key not in raw:
            raise SpecError(f"{where}.{key}", "is required")
    m = raw.pop("measure")
    if not isinstance(m, dict):
        raise SpecError(f"{where}.measure", "must be a table")
    m = dict(m)
    for k in ("per", "minus"):
        if k in m:
            if not isinstance(m[k], dict):
                raise SpecError(f"{where}.measure.{k}", "must be a table { run, field }")
            m[k] = opt.build(Other, m[k], f"{where}.measure.{k}")
    measure = opt.build(Measure, m, f"{where}.measure")
    if measure.sweep in sweeps and measure.x is None:
        measure = replace(measure, x=sweeps[measure.sweep].x)
    c = opt.build(Claim, {**raw, "measure": measure}, where)
    if not _ID.match(c.id):
        raise SpecError(f"{where}.id", "lower-case letters, digits and '-'")
    for k in ("words", "where"):
        if not getattr(c, k).strip():
            raise SpecError(f"{where}.{k}", "must not be empty")
    _check_measure(c, where, runs, sweeps)
    return c


def _check_measure(c: Claim, where: str, runs, sweeps) -> None:
    m, w = c.measure, f"{where}.measure"
    if (m.run is None) == (m.sweep is None):
        raise SpecError(w, "names exactly one of run and sweep")
    for name, known, key in ((m.run, runs, "run"), (m.sweep, sweeps, "sweep")):
        if name is not None and name not in known:
            raise SpecError(f"{w}.{key}", f"no {key} {name!r} declared; declared: "
                            f"{', '.join(known) or 'none'}")
    for k in ("per", "minus"):
        o = getattr(m, k)
        if o is not None and o.run not in runs:
            raise SpecError(f"{w}.{k}.run", f"no run {o.run!r} declared")
    if m.per is not None and m.minus is not None:
        raise SpecError(w, "per and minus exclude each other")
    if m.run is not None:
        if m.field is None:
            raise SpecError(f"{w}.field", "a run measure reads a summary field")
        if m.reduce is not None or m.at is not None or m.within is not None:
            raise SpecError(f"{w}.reduce", "reduce, at and within belong to sweep measures")
    else:
        if m.reduce is None:
            raise SpecError(f"{w}.reduce", f"a sweep measure says how: {', '.join(REDUCES)}")
        needs_field = m.reduce not in ("max_feasible", "min_infeasible", "feasible_at")
        if needs_field and not isinstance(m.field, str):
            raise SpecError(f"{w}.field", f"{m.reduce} reads one field of the sweep table")
        if m.reduce in ("feasible_at", "value_at") and m.at is None:
            raise SpecError(f"{w}.at", f"{m.reduce} needs the x value to read")
        if m.per is not None or m.minus is not None:
            raise SpecError(w, "per and minus belong to run measures")
    if m.within is not None and (len(m.within) != 2 or m.within[0] > m.within[1]):
        raise SpecError(f"{w}.within", "must be [lo, hi] with lo <= hi")
    numeric = isinstance(c.paper, (int, float)) and not isinstance(c.paper, bool)
    if c.compare == "is" and not isinstance(c.paper, bool):
        raise SpecError(f"{where}.paper", "'is' compares with true or false")
    if c.compare in ("approx", "same_sign") and not numeric:
        raise SpecError(f"{where}.paper", f"{c.compare!r} needs the paper's number")
    if c.compare in ("at_least", "at_most", "above", "below") and c.limit is None \
            and not numeric:
        raise SpecError(f"{where}.limit", f"{c.compare!r} needs a limit when the paper gives "
                        "no number")


# -- evaluating ------------------------------------------------------------------------------
def evaluate(claim: Claim, runs: Mapping[str, Mapping[str, Any]],
             sweeps: Mapping[str, Sequence[Mapping[str, Any]]] | None = None) -> Verdict:
    """Decide ``claim`` on ``runs`` (name -> summary dict, as in summary.json) and ``sweeps``
    (name -> rows: the points' summaries or the rows of sweep.csv). Missing data give
    ``met = None``; a run that ended without a solution (infeasible, out of iterations) fails a
    value claim; failed or killed runs are missing data (to re-run)."""
    try:
        measured = measure(claim.measure, runs, sweeps or {})
    except Missing as exc:
        return Verdict(claim.id, None, None, claim.paper, str(exc))
    except NoSolution as exc:
        return Verdict(claim.id, False, None, claim.paper, str(exc))
    met, how = _compare(claim, measured)
    return Verdict(claim.id, met, measured, claim.paper, how)


def _compare(c: Claim, m) -> tuple[bool | None, str]:
    if m is None:
        return False, "nothing to measure (no optimal point)"
    p = c.paper
    if c.compare == "is":
        return bool(m) == p, f"{m} {'is' if bool(m) == p else 'is not'} {p}"
    if isinstance(m, bool):
        return None, f"measured {m}, a truth value, where {c.compare!r} needs a number"
    tol = max(c.tolerance, c.rel_tolerance * abs(p) if isinstance(p, (int, float)) else 0.0)
    if c.compare == "approx":
        ok = abs(m - p) <= tol
        return ok, f"|{m:.4g} - {p:.4g}| = {abs(m - p):.3g} {'<=' if ok else '>'} {tol:.3g}"
    if c.compare == "same_sign":
        ok = m != 0 and math.copysign(1.0, m) == math.copysign(1.0, p) and abs(m) >= tol
        return ok, (f"{m:.3g} has the sign of {p:g} and |.| >= {tol:g}" if ok else
                    f"{m:.3g}: not the sign of {p:g} with |.| >= {tol:g}")
    if c.limit is not None:
        lim = c.limit
    else:
        lim = p - tol if c.compare == "at_least" else p + tol if c.compare == "at_most" else p
    ops = {"at_least": (m >= lim, ">=", "<"), "at_most": (m <= lim, "<=", ">"),
           "above": (m > lim, ">", "<="), "below": (m < lim, "<", ">=")}
    ok, yes, no = ops[c.compare]
    return bool(ok), f"{m:.4g} {yes if ok else no} {lim:.4g}"
