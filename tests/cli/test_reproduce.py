"""``climbopt reproduce`` on a small study: two assumptions one at a time (three sets), three
claims, a coarse task at the paper's uncertified mesh and three torque pieces (about a second a
point), into a temporary MLflow store; its table, best set and sensitivities checked against
the points' own summaries; then ``--resume`` solves nothing new. Bad study files: exit 2,
nothing written. The full study (runs/paper/study.toml, about an hour and more): slow."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from climbopt.cli import main

ROOT = Path(__file__).resolve().parents[2]

CLAIMS = f"""version = 1
[runs.nominal]
spec = "{ROOT / 'runs' / 'paper' / 'nominal.toml'}"
[sweeps.jump_height]
spec = "{ROOT / 'runs' / 'jump_height.toml'}"
x = "task.jump_height"
[[claim]]
id = "flight-half"
words = "more than half of the stride in flight"
where = "test"
paper = 0.5
measure = {{ run = "nominal", field = "flight_fraction" }}
compare = "at_least"
[[claim]]
id = "torque-below-max"
words = "torques not approaching tau_max"
where = "test"
paper = 0.177
compare = "at_most"
limit = 0.5
[claim.measure]
run = "nominal"
field = "peak_torque"
per = {{ run = "nominal", field = "spec.limits.torque_max" }}
[[claim]]
id = "reach-45mm"
words = "solutions up to 45 mm"
where = "test"
paper = 0.045
measure = {{ sweep = "jump_height", reduce = "max_feasible" }}
compare = "at_least"
"""

STUDY = """version = 1
claims = "claims.toml"
experiment = "reproduce_small"
set = ["task.jump_height=0.04", "task.stride_time=0.14", "accuracy.mesh=\\"paper\\"",
       "phases.segments=3", "initial_guess.strategy=\\"linear\\""]
[sweeps.jump_height]
values = [0.045]
[assumptions."limits.power_at"]
levels = ["link"]
[assumptions."objective.work"]
levels = ["positive"]
"""
SETS = ["printed", "power_at=link", "work=positive"]


def _files(d: Path, study: str = STUDY) -> Path:
    (d / "claims.toml").write_text(CLAIMS)
    (d / "study.toml").write_text(study)
    return d / "study.toml"


def _csv(p: Path) -> list[dict[str, str]]:
    with open(p) as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    d = tmp_path_factory.mktemp("study")
    mp = pytest.MonkeyPatch()
    mp.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{d / 'mlflow.db'}")
    try:
        code = main(["reproduce", str(_files(d)), "--out", str(d / "out"), "--jobs", "1"])
        stamps = {f: f.stat().st_mtime_ns for f in (d / "out" / "sets").glob("*/*/summary.json")}
        again = main(["reproduce", str(d / "study.toml"), "--out", str(d / "out"), "--jobs",
                      "1", "--resume"])
    finally:
        mp.undo()
    return d, code, again, stamps


def test_table_scores_every_claim_from_the_points(study):
    d, code, _, _ = study
    out = d / "out"
    assert code == 0
    rows = _csv(out / "table.csv")
    assert [(r["claim"], r["set"]) for r in rows] == [
        (c, s) for s in SETS for c in ("flight-half", "torque-below-max", "reach-45mm")]
    info = json.loads((out / "study.json").read_text())
    for entry in info["sets"]:
        pts = _csv(out / entry["folder"] / "sweep.csv")
        assert [p["status"] for p in pts] == ["optimal"] * 2  # the small task is feasible
        nominal = json.loads((Path(pts[0]["folder"]) / "summary.json").read_text())
        got = {r["claim"]: r for r in rows if r["set"] == entry["name"]}
        flight = nominal["flight_fraction"]
        assert float(got["flight-half"]["measured"]) == pytest.approx(flight, rel=1e-3)
        assert got["flight-half"]["met"] == str(flight >= 0.5)
        ratio = nominal["peak_torque"] / nominal["spec"]["limits"]["torque_max"]
        assert float(got["torque-below-max"]["measured"]) == pytest.approx(ratio, rel=1e-3)
        assert got["reach-45mm"]["met"] == "True" and got["reach-45mm"]["paper"] == "0.045"


def test_best_set_and_sensitivity_follow_the_table(study):
    d, _, _, _ = study
    out = d / "out"
    rows = _csv(out / "table.csv")
    met = {s: sum(r["met"] == "True" for r in rows if r["set"] == s) for s in SETS}
    best = max(SETS, key=lambda s: (met[s], -SETS.index(s)))  # ties: printed, then file order
    page = (out / "study.md").read_text()
    assert f"**Best-matching set: `{best}`** ({met[best]} met" in page
    by = {(r["claim"], r["set"]): r for r in rows}
    for r in _csv(out / "sensitivity.csv"):
        s = {"limits.power_at": "power_at=link", "objective.work": "work=positive"}[
            r["assumption"]]
        assert r["from"] == "printed"
        a, b = by[(r["claim"], "printed")], by[(r["claim"], s)]
        if a["met"] != b["met"]:
            assert r["effect"] == ("flips to met" if b["met"] == "True" else "flips to missed")
        elif r["effect"] == "moves":  # by more than 0.1 %
            assert a["measured"] != b["measured"]
        else:
            assert r["effect"] == "no change"
            assert float(a["measured"]) == pytest.approx(float(b["measured"]), rel=2e-3)
    assert len(_csv(out / "sensitivity.csv")) == 3 * 2
    for f in ("fig5_trajectory.png", "fig7_jump_height.png", "report.md"):
        assert (out / "figures" / "printed" / f).is_file(), f
    assert "figures/printed/fig5_trajectory.png" in page


def test_resume_solves_nothing_new_and_one_parent(study):
    d, _, again, stamps = study
    out = d / "out"
    assert again == 0 and len(stamps) == 6
    assert {f: f.stat().st_mtime_ns for f in stamps} == stamps  # no point written again
    for entry in json.loads((out / "study.json").read_text())["sets"]:
        assert {p["resumed"] for p in _csv(out / entry["folder"] / "sweep.csv")} == {"True"}
    from climbopt.tracking.store import client

    c = client(f"sqlite:///{d / 'mlflow.db'}")
    runs = c.search_runs([c.get_experiment_by_name("reproduce_small").experiment_id])
    parents = [r for r in runs if r.data.tags.get("climbopt.kind") == "study"]
    assert len(parents) == 2 and {r.info.status for r in parents} == {"FINISHED"}
    first = min(parents, key=lambda r: r.info.start_time)
    sets = [r for r in runs if r.data.tags.get("mlflow.parentRunId") == first.info.run_id]
    assert sorted(r.info.run_name for r in sets) == sorted(
        Path(e["folder"]).name for e in json.loads((out / "study.json").read_text())["sets"])
    points = [r for r in runs if r.data.tags.get("mlflow.parentRunId") in
              {s.info.run_id for s in sets}]
    assert len(points) == 6  # each point logged once, under the first study's sets


@pytest.mark.parametrize("edit, words", [
    (('levels = ["positive"]', 'levels = ["negative"]'), "objective.work"),
    (('"objective.work"', '"objective.speed"'), "not an open assumption"),
    (("version = 1\n", 'version = 1\nselect = ["reach-98mm"]\n'), "no claim 'reach-98mm'"),
])
def test_bad_study_file_exit_2_writes_nothing(tmp_path, monkeypatch, capsys, edit, words):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    monkeypatch.chdir(tmp_path)
    p = _files(tmp_path, STUDY.replace(*edit, 1))
    before = sorted(tmp_path.iterdir())
    assert main(["reproduce", str(p), "--out", str(tmp_path / "out"), "--jobs", "1"]) == 2
    assert words in capsys.readouterr().err
    assert sorted(tmp_path.iterdir()) == before  # no study folder, no store


@pytest.mark.slow
def test_the_full_study(tmp_path, monkeypatch):
    """runs/paper/study.toml at the certified defaults: every claim scored for every set."""
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    code = main(["reproduce", str(ROOT / "runs" / "paper" / "study.toml"), "--out",
                 str(tmp_path / "out"), "--jobs", "2"])
    assert code in (0, 3)
    from climbopt.studies.study import load_study

    s = load_study(ROOT / "runs" / "paper" / "study.toml")
    rows = _csv(tmp_path / "out" / "table.csv")
    assert len(rows) == len(s.sets) * len(s.claims.claims)
    assert "Best-matching set" in (tmp_path / "out" / "study.md").read_text()


def test_score_only_solves_nothing_and_scores_the_same(study, capsys):
    d, _, _, stamps = study
    out = d / "out"
    table = (out / "table.csv").read_text()
    assert main(["reproduce", str(d / "study.toml"), "--out", str(out), "--score-only"]) == 0
    assert (out / "table.csv").read_text() == table
    assert {f: f.stat().st_mtime_ns for f in stamps} == stamps
    # a set without its folder: every claim undecided, nothing solved
    (d / "study2.toml").write_text((d / "study.toml").read_text().replace(
        'levels = ["positive"]', 'levels = ["positive"]\n[design]\ncombinations = [{ '
        '"limits.power_at" = "link", "objective.work" = "positive" }]'))
    assert main(["reproduce", str(d / "study2.toml"), "--out", str(out), "--score-only"]) == 3
    rows = [r for r in _csv(out / "table.csv") if r["set"] == "power_at=link + work=positive"]
    assert len(rows) == 3 and {r["met"] for r in rows} == {""}
    assert not (out / "sets" / "power_at=link_+_work=positive").exists()


def test_score_only_draws_a_partial_set(study, tmp_path):
    """A set whose sweep point is not solved yet (an interrupted study) is scored and drawn:
    the point's row has no swept value of its own (it raised KeyError in the sweep plot)."""
    import shutil

    d = study[0]
    out = tmp_path / "out"
    shutil.copytree(d / "out", out)
    table = out / "sets" / "printed" / "sweep.csv"  # figures: the printed and the best set
    rows = _csv(table)
    keep = [r for r in rows if r["source"] != "jump_height"]  # the sweep point never ran
    assert len(keep) == len(rows) - 1
    with open(table, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(keep)
    code = main(["reproduce", str(d / "study.toml"), "--out", str(out), "--score-only"])
    assert code in (0, 3)
    rows = {r["claim"]: r for r in _csv(out / "table.csv") if r["set"] == "printed"}
    assert rows["reach-45mm"]["met"] == ""  # undecided: its point is missing
    assert (out / "study.md").is_file()
