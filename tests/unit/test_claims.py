"""The paper's claims as data (runs/paper/claims.toml, climbopt.studies.claims): the file
validates, and each kind of claim is decided on hand-made summaries and sweep tables: met, not
met, and undecided (None) when the data are missing."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest

from climbopt.errors import SpecError
from climbopt.studies.claims import evaluate, load_claims, parse_claims
from climbopt.studies.measure import spearman

ROOT = Path(__file__).resolve().parents[2]
CLAIMS = ROOT / "runs" / "paper" / "claims.toml"


@pytest.fixture(scope="module")
def claims():
    return load_claims(CLAIMS)


def _summary(**kw):
    s = {"status": "optimal", "cot": 10.0, "flight_fraction": 0.7, "liftoff_dx": -0.0012,
         "peak_torque": 0.04, "work_fraction": {"alpha_A": 0.5, "alpha_B": 0.3, "alpha_C": 0.2},
         "work_fraction_by_phase": {"push": {"alpha_A": 0.4, "alpha_B": 0.35, "alpha_C": 0.25}},
         "power_load_by_phase": {"push": 0.5, "flight": 0.1, "landing": 0.2},
         "spec": {"limits": {"power_max": 0.5, "torque_max": 0.23}}}
    s.update(kw)
    return s


def test_the_repository_file_lists_every_reported_result(claims):
    ids = [c.id for c in claims.claims]
    assert len(ids) == len(set(ids)) == 20
    assert set(claims.runs) == {"nominal", "torque2", "no_tail"}
    assert {k: s.x for k, s in claims.sweeps.items()} == {"jump_height": "task.jump_height",
                                                          "damping": "morphology.params.r"}
    assert claims.runs["torque2"].warm_from == "nominal"
    for src in [*claims.runs.values(), *claims.sweeps.values()]:
        assert Path(src.path).is_file()
    for c in claims.claims:
        assert c.words.strip() and ("Sec." in c.where or "Discussion" in c.where), c.id


def test_run_claims_met_not_met_and_missing(claims):
    flight = claims.get("nominal-flight-share")
    v = evaluate(flight, {"nominal": _summary()})
    assert (v.met, v.measured, v.paper) == (True, 0.7, 0.72)
    assert evaluate(flight, {"nominal": _summary(flight_fraction=0.5)}).met is False
    missing = evaluate(flight, {})
    assert missing.met is None and "no run 'nominal'" in missing.why
    assert evaluate(flight, {"nominal": _summary(flight_fraction=None)}).met is None
    no_solution = evaluate(flight, {"nominal": _summary(status="infeasible")})
    assert no_solution.met is False and "infeasible" in no_solution.why
    assert evaluate(flight, {"nominal": _summary(status="killed")}).met is None
    power = evaluate(claims.get("nominal-power-at-pmax"), {"nominal": _summary()})
    assert power.met is True and power.measured == pytest.approx(1.0)  # a ratio to the spec
    hip_tail = evaluate(claims.get("nominal-hip-tail-work"), {"nominal": _summary()})
    assert hip_tail.met is True and hip_tail.measured == pytest.approx(0.65)  # a sum


def test_ratio_and_difference_claims(claims):
    runs = {"nominal": _summary(), "torque2": _summary(cot=15.5, liftoff_dx=-0.003),
            "no_tail": _summary(cot=30.0, work_fraction={"alpha_D": 0.6})}
    r = evaluate(claims.get("torque2-cot-ratio"), runs)
    assert r.met is True and r.measured == pytest.approx(1.55)
    d = evaluate(claims.get("torque2-towards-trunk"), runs)
    assert d.met is True and d.measured == pytest.approx(-0.0018)
    assert evaluate(claims.get("no-tail-cot-ratio"), runs).met is False  # 3x, not about 2x
    assert evaluate(claims.get("no-tail-ankle-work"), runs).met is True
    assert evaluate(claims.get("torque2-cot-ratio"), {"torque2": runs["torque2"]}).met is None


def _row(dy, status, cot):
    """A row of sweep.csv: every value a string, as csv.DictReader gives it."""
    return {"task.jump_height": str(dy), "status": status, "cot": str(cot) if cot else ""}


JUMPS = [_row(0.04, "optimal", 9.0), _row(0.06, "optimal", 8.0), _row(0.083, "optimal", 7.5),
         _row(0.09, "optimal", 7.9), _row(0.0961, "infeasible", None),
         _row(0.098, "infeasible", None)]


def test_sweep_claims_on_a_csv_table(claims):
    sweeps = {"jump_height": JUMPS}
    v = evaluate(claims.get("jump-cot-minimum"), {}, sweeps)
    assert (v.met, v.measured) == (True, 0.083)
    assert evaluate(claims.get("jump-feasible-to-83mm"), {}, sweeps).measured == 0.09
    assert evaluate(claims.get("jump-98mm-infeasible"), {}, sweeps).met is True
    falls = evaluate(claims.get("jump-cot-falls"), {}, sweeps)
    assert falls.met is True and falls.measured == pytest.approx(-1.0)
    early = [_row(0.04, "optimal", 9.0), _row(0.06, "infeasible", None),
             _row(0.083, "infeasible", None), _row(0.098, "optimal", 5.0)]
    assert evaluate(claims.get("jump-98mm-infeasible"), {}, {"jump_height": early}).met is False
    assert evaluate(claims.get("jump-cot-minimum"), {}, {"jump_height": early}).met is False
    # A complete sweep with too few solutions for a trend is a result, not missing data: the
    # paper shows solutions there, so the claim is missed (re-running would change nothing).
    few = evaluate(claims.get("jump-cot-falls"), {}, {"jump_height": early})
    assert few.met is False and "1 optimal point" in few.why
    gone = [r for r in JUMPS if r["task.jump_height"] != "0.098"]
    assert evaluate(claims.get("jump-98mm-infeasible"), {}, {"jump_height": gone}).met is None
    assert evaluate(claims.get("jump-cot-minimum"), {}, {}).met is None
    failed = [*JUMPS[:3], {**JUMPS[3], "status": "failed"}]
    assert evaluate(claims.get("jump-cot-minimum"), {}, {"jump_height": failed}).met is None
    inside = [JUMPS[0], {**JUMPS[1], "status": "failed"}, *JUMPS[2:]]
    assert evaluate(claims.get("jump-cot-falls"), {}, {"jump_height": inside}).met is None


def test_sweep_claims_on_summaries(claims):
    """Rows may be the points' summaries: x is read from their spec."""
    rows = []
    for r, cot, b, status in [(0.5e-4, 8.0, 0.2, "optimal"), (1e-4, 9.0, 0.3, "optimal"),
                              (2e-4, 11.0, 0.35, "optimal"), (4e-4, None, None, "infeasible")]:
        s = _summary(status=status, cot=cot, work_fraction={"alpha_B": b})
        s["spec"] = {"morphology": {"params": {"r": r}}}
        rows.append(s)
    sweeps = {"damping": rows}
    for cid in ("damping-feasible-at-2e-4", "damping-infeasible-above-2e-4",
                "damping-cot-rises", "damping-knee-share-rises"):
        assert evaluate(claims.get(cid), {}, sweeps).met is True, cid
    later = copy.deepcopy(rows)
    later[3]["status"] = "optimal"
    later[3]["cot"], later[3]["work_fraction"] = 12.0, {"alpha_B": 0.1}
    assert evaluate(claims.get("damping-infeasible-above-2e-4"), {}, {"damping": later}).met \
        is False
    knee = evaluate(claims.get("damping-knee-share-rises"), {}, {"damping": later})
    assert knee.met is False and knee.measured == pytest.approx(-0.2)


def test_spearman_with_ties():
    assert spearman([1, 2, 3, 4], [10, 20, 30, 40]) == pytest.approx(1.0)
    assert spearman([1, 2, 3, 4], [4, 3, 2, 1]) == pytest.approx(-1.0)
    assert spearman([1, 2, 3], [1, 1, 1]) == 0.0
    assert spearman([1, 2, 3, 4], [1, 2, 2, 3]) == pytest.approx(0.9486832980505138)


BASE = {"runs": {"a": {"spec": "runs/paper/nominal.toml"}},
        "sweeps": {"s": {"spec": "runs/jump_height.toml", "x": "task.jump_height"}}}
GOOD = {"id": "c-1", "words": "The paper's words.", "where": "Sec. I", "paper": 1.0,
        "measure": {"run": "a", "field": "cot"}, "compare": "approx", "tolerance": 0.1}


@pytest.mark.parametrize("change,field,words", [
    ({"measure": {"run": "b", "field": "cot"}}, "claim 'c-1'.measure.run", "no run 'b'"),
    ({"words": "  "}, "claim 'c-1'.words", "empty"),
    ({"compare": "roughly"}, "claim 'c-1'.compare", "'approx'"),
    ({"compare": "is"}, "claim 'c-1'.paper", "true or false"),
    ({"compare": "at_least", "paper": "most"}, "claim 'c-1'.limit", "no number"),
    ({"tolerance": -1}, "claim 'c-1'.tolerance", ">= 0"),
    ({"measure": {"run": "a"}}, "claim 'c-1'.measure.field", "summary field"),
    ({"measure": {"run": "a", "sweep": "s", "field": "cot"}}, "claim 'c-1'.measure",
     "exactly one"),
    ({"measure": {"sweep": "s", "field": "cot"}}, "claim 'c-1'.measure.reduce", "argmin"),
    ({"measure": {"sweep": "s", "reduce": "feasible_at"}}, "claim 'c-1'.measure.at", "x value"),
    ({"measure": {"sweep": "s", "reduce": "argmin"}}, "claim 'c-1'.measure.field", "one field"),
    ({"measure": {"run": "a", "field": "cot", "per": {"run": "z", "field": "cot"}}},
     "claim 'c-1'.measure.per.run", "no run 'z'"),
    ({"measure": {"run": "a", "field": "cot", "bogus": 1}}, "claim 'c-1'.measure.bogus",
     "unknown key"),
    ({"id": "Has Spaces"}, "claim 'Has Spaces'.id", "lower-case"),
    ({"where": None}, "claim 'c-1'.where", "required"),
])
def test_malformed_claims_name_the_claim_and_field(change, field, words):
    claim = {**GOOD, **change}
    claim = {k: v for k, v in claim.items() if v is not None}
    with pytest.raises(SpecError) as ei:
        parse_claims({**BASE, "claim": [claim]}, ROOT)
    assert ei.value.field == field and words in ei.value.message, ei.value


@pytest.mark.parametrize("data,field", [
    ({**BASE, "claim": [GOOD, GOOD]}, "claim 'c-1'.id"),
    ({**BASE, "claims": []}, "claims"),
    ({"runs": {"a": {"spec": "runs/none.toml"}}}, "runs.a.spec"),
    ({"sweeps": {"s": {"spec": "runs/jump_height.toml"}}}, "sweeps.s.x"),
    ({"sweeps": {"s": {"spec": "runs/jump_height.toml", "x": "tsak.jump_height"}}},
     "sweeps.s.x"),
    ({"runs": {"a": {"spec": "runs/paper/nominal.toml", "warm_from": "b"}}}, "runs.a.warm_from"),
    ({"version": 2}, "version"),
])
def test_malformed_files_name_the_field(data, field):
    with pytest.raises(SpecError) as ei:
        parse_claims(data, ROOT)
    assert ei.value.field == field, ei.value
