"""`climbopt run --multistart`: every guess solved and logged, the run warm-started from the
best optimum."""

from __future__ import annotations

import csv
import json

from climbopt.cli import main
from climbopt.testing.fixtures import PAPER_SETS, cli_sets

SMALL = ["--set", "phases.segments=4", "--set", "task.jump_height=0.04",
         "--set", "task.stride_time=0.14", "--set", "experiment.name=multistart",
         *cli_sets(PAPER_SETS)]


def test_multistart_run_keeps_the_best_and_logs_every_guess(tmp_path, monkeypatch):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    out = tmp_path / "run"
    assert main(["run", "runs/paper/nominal.toml", "--out", str(out), "--no-figures",
                 "--multistart", "default,hold", *SMALL]) == 0
    with open(out / "multistart" / "multistart.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["guess"] for r in rows] == ["default", "hold"]
    optimal = [float(r["cot"]) for r in rows if r["status"] == "optimal"]
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "optimal" and abs(s["cot"] - min(optimal)) <= 1e-6 * min(optimal)
    assert s["spec"]["initial_guess"]["from"].endswith(
        [r["folder"] for r in rows if r["best"] == "True"][0])
    from climbopt.tracking.store import client

    c = client(uri)
    exp = c.get_experiment_by_name("multistart")
    runs = c.search_runs([exp.experiment_id])
    kids = [r for r in runs if r.data.tags.get("mlflow.parentRunId") == s["mlflow_run_id"]]
    assert sorted(r.data.tags["climbopt.nlp.guess"] for r in kids) == ["default", "hold"]
    assert all("cot" in r.data.metrics for r in kids)


def test_multistart_unknown_guess_exits_2_and_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    out = tmp_path / "run"
    assert main(["run", "runs/paper/nominal.toml", "--out", str(out), "--multistart",
                 "default,random"]) == 2
    assert not out.exists() and not (tmp_path / "mlflow.db").exists()
