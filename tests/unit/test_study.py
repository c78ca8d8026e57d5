"""The reproduction study's file, design and scoring (climbopt.studies.study, .scoring) on plain
data: no solve. The study run itself: tests/cli/test_reproduce.py."""

from __future__ import annotations

from pathlib import Path

import pytest

from climbopt.errors import SpecError
from climbopt.studies import scoring
from climbopt.studies.claims import parse_claims
from climbopt.studies.study import ASSUMPTIONS, AssumptionSet, load_study

ROOT = Path(__file__).resolve().parents[2]

CLAIMS = """version = 1
[runs.nominal]
spec = "{spec}"
[sweeps.jump_height]
spec = "{spec}"
x = "task.jump_height"
[[claim]]
id = "flight"
words = "w"
where = "s"
paper = 0.5
measure = {{ run = "nominal", field = "flight_fraction" }}
compare = "at_least"
[[claim]]
id = "torque"
words = "w"
where = "s"
paper = 0.1
measure = {{ run = "nominal", field = "peak_torque" }}
compare = "approx"
tolerance = 0.01
[[claim]]
id = "reach"
words = "w"
where = "s"
paper = 0.045
measure = {{ sweep = "jump_height", reduce = "max_feasible" }}
compare = "at_least"
"""


def _study(tmp_path, body: str) -> Path:
    printed = ROOT / "runs" / "paper" / "nominal.toml"
    (tmp_path / "claims.toml").write_text(CLAIMS.format(spec=printed))
    p = tmp_path / "study.toml"
    p.write_text('version = 1\nclaims = "claims.toml"\n' + body)
    return p


TWO = ('[assumptions."limits.power_at"]\nlevels = ["link"]\n'
       '[assumptions."objective.work"]\nlevels = ["positive"]\n')


def test_the_repository_study_loads_within_its_ranges():
    s = load_study(ROOT / "runs" / "paper" / "study.toml")
    assert s.sets[0].name == "printed" and s.sets[0].changes == ()
    assert len({x.name for x in s.sets}) == len(s.sets)
    for x in s.sets:
        for field, value in x.changes:
            assert ASSUMPTIONS[field].check(value, field) == value
    assert s.sweep_values["jump_height"] == (0.04, 0.06, 0.083, 0.098)


def test_design_one_at_a_time_combinations_and_factorial(tmp_path):
    s = load_study(_study(tmp_path, TWO + '[design]\nfactorial = ["limits.power_at", '
                          '"objective.work"]\ncombinations = [{ "limits.power_at" = "link", '
                          '"objective.work" = "positive" }]\n'))
    # the listed combination is the factorial's corner: solved once
    assert [x.name for x in s.sets] == ["printed", "power_at=link", "work=positive",
                                        "power_at=link + work=positive"]
    assert s.sets[3].overrides() == ['limits.power_at="link"', 'objective.work="positive"']
    s = load_study(_study(tmp_path, TWO + '[design]\none_at_a_time = false\n'))
    assert [x.name for x in s.sets] == ["printed"]


@pytest.mark.parametrize("body, field, words", [
    ('[assumptions."limits.power_cap"]\nlevels = [1]\n', "assumptions.limits.power_cap",
     "not an open assumption"),
    ('[assumptions."limits.power_at"]\nlevels = ["wheel"]\n',
     "assumptions.limits.power_at.levels[0]", "'motor', 'link'"),
    ('[assumptions."morphology.pose.body_x"]\nlevels = [0.03]\n',
     "assumptions.morphology.pose.body_x.levels[0]", "[0.007, 0.02]"),
    ('[assumptions."morphology.damped"]\nlevels = [["alpha_Z"]]\n',
     "assumptions.morphology.damped.levels[0]", "distinct joints"),
    ('[assumptions."limits.power_at"]\nlevels = ["motor"]\n',
     "assumptions.limits.power_at.levels", "printed level"),
    ('select = ["flight", "speed"]\n' + TWO, "select", "no claim 'speed'"),
    (TWO + '[design]\ncombinations = [{ "limits.power_at" = "link", '
     '"limits.wall" = "contact_points" }]\n', "design.combinations[0].limits.wall",
     "not a declared assumption"),
    (TWO + '[design]\nfactorial = ["limits.power_at", "limits.wall"]\n', "design.factorial",
     "'limits.wall' is not a declared"),
    (TWO + '[sweeps.damping]\nvalues = [1e-4]\n', "sweeps.damping", "no sweep 'damping'"),
    ('set = ["limits.power_at=\\"link\\""]\n' + TWO, "set", "sets an assumption"),
    ('speed = 1\n' + TWO, "speed", "unknown key"),
])
def test_bad_study_files_name_the_field(tmp_path, body, field, words):
    with pytest.raises(SpecError) as e:
        load_study(_study(tmp_path, body))
    assert e.value.field == field and words in e.value.message, str(e.value)


def _claims():
    import tomllib

    return parse_claims(tomllib.loads(CLAIMS.format(spec="x.toml")))


def _data(flight, torque, top):
    runs = {"nominal": {"status": "optimal", "flight_fraction": flight, "peak_torque": torque}}
    rows = [{"task.jump_height": x, "status": "optimal" if x <= top else "infeasible"}
            for x in (0.035, 0.045)]
    return runs, {"jump_height": rows}


SETS = (AssumptionSet("printed"), AssumptionSet("a=1", (("limits.power_at", "link"),)),
        AssumptionSet("b=1", (("objective.work", "positive"),)),
        AssumptionSet("a=1 + b=1", (("limits.power_at", "link"), ("objective.work", "positive"))))


def test_scoring_table_best_set_and_sensitivity(tmp_path):
    claims = _claims()
    data = {"printed": _data(0.45, 0.10, 0.035), "a=1": _data(0.55, 0.10, 0.045),
            "b=1": _data(0.45, 0.13, 0.035), "a=1 + b=1": _data(0.60, 0.10, 0.045)}
    v = scoring.score(claims, data)
    assert {n: scoring.counts(x) for n, x in v.items()} == {
        "printed": (1, 2, 0), "a=1": (3, 0, 0), "b=1": (0, 3, 0), "a=1 + b=1": (3, 0, 0)}
    assert v["a=1"]["reach"].measured == 0.045 and v["printed"]["reach"].measured == 0.035
    # a tie on claims met goes to the set with fewer changes
    assert scoring.best_set(v, SETS) == "a=1"
    sens = {(r["claim"], r["from"], r["assumption"]): r["effect"]
            for r in scoring.sensitivity(claims, v, SETS) if r["from"] == "printed"}
    assert sens == {("flight", "printed", "limits.power_at"): "flips to met",
                    ("torque", "printed", "limits.power_at"): "no change",
                    ("reach", "printed", "limits.power_at"): "flips to met",
                    ("flight", "printed", "objective.work"): "no change",
                    ("torque", "printed", "objective.work"): "flips to missed",
                    ("reach", "printed", "objective.work"): "no change"}
    # the combination is a one-change neighbour of each single change
    pairs = {(r["from"], r["assumption"]) for r in scoring.sensitivity(claims, v, SETS)}
    assert pairs == {("printed", "limits.power_at"), ("printed", "objective.work"),
                     ("a=1", "objective.work"), ("b=1", "limits.power_at")}
    flight = [r for r in scoring.sensitivity(claims, v, SETS)
              if r["from"] == "a=1" and r["claim"] == "flight"]
    assert flight[0]["effect"] == "moves" and flight[0]["measured"] == 0.60
    md = scoring.table_md(claims, v)
    assert md[0] == "| claim | paper | `printed` | `a=1` | `b=1` | `a=1 + b=1` |"
    assert md[2] == "| flight | 0.5 | missed 0.45 | met 0.55 | missed 0.45 | met 0.6 |"
    assert md[-1].startswith("| **met / missed / undecided** | | **1 / 2 / 0** |")
    scoring.write_table_csv(tmp_path / "t.csv", claims, v)
    lines = (tmp_path / "t.csv").read_text().splitlines()
    assert len(lines) == 1 + 3 * 4 and lines[1].startswith("flight,printed,False,0.45,0.5,")


def test_missing_data_are_undecided_never_met():
    claims = _claims()
    runs, sweeps = _data(0.55, 0.10, 0.045)
    v = scoring.score(claims, {"printed": ({"nominal": {"status": "killed"}}, sweeps),
                               "a=1": (runs, {})})
    assert [x.met for x in v["printed"].values()] == [None, None, True]
    assert [x.met for x in v["a=1"].values()] == [True, True, None]
    assert scoring.counts(v["a=1"]) == (2, 0, 1)
    rows = scoring.sensitivity(claims, v, SETS)
    assert {r["effect"] for r in rows} == {"undecided"}
