"""``climbopt sweep``: a three-point parallel sweep into a temporary MLflow store, twice, and bad
input that writes nothing. The planning: tests/unit/test_sweep_plan.py."""

from __future__ import annotations

import csv

from climbopt.cli import main
from climbopt.testing.fixtures import PAPER_TOML


def _sweep_file(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('[experiment]\nname = "sweep3"\n[task]\nstride_time = 0.14\n'
                 '[phases]\nsegments = 4\n'
                 '[sweep]\n"task.jump_height" = [0.03, 0.04, 0.12]\n' + PAPER_TOML)
    return p


def _rows(folder):
    with open(folder / "sweep.csv") as fh:
        return list(csv.DictReader(fh))


def test_three_point_parallel_sweep_twice(tmp_path, monkeypatch):
    """One child run per point with complete metrics; an infeasible point is a result (exit 0);
    with continuation the same sweep gives the same CoT per point twice."""
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    spec = _sweep_file(tmp_path)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "a"), "--jobs", "2"]) == 0
    assert main(["sweep", str(spec), "--out", str(tmp_path / "b"), "--jobs", "2"]) == 0
    a, b = _rows(tmp_path / "a"), _rows(tmp_path / "b")
    assert [r["status"] for r in a] == ["optimal", "optimal", "infeasible"]
    assert [r["cot"] for r in a[:2]] == [r["cot"] for r in b[:2]]  # bit for bit, as text
    assert a[2]["cot"] == a[2]["peak_torque"] == "" and a[2]["iterations"]  # no figures
    assert (tmp_path / "a" / "sweep.png").is_file()
    from climbopt.tracking.store import client

    c = client(uri)
    exp = c.get_experiment_by_name("sweep3")
    runs = c.search_runs([exp.experiment_id])
    parents = [r for r in runs if r.data.tags.get("climbopt.kind") == "sweep"]
    assert len(parents) == 2
    for parent in parents:
        kids = [r for r in runs if r.data.tags.get("mlflow.parentRunId") == parent.info.run_id]
        assert len(kids) == 3
        for k in kids:
            for m in ("cot", "iterations", "solve_seconds", "max_violation", "resim_error_m"):
                assert m in k.data.metrics, m
            assert k.data.tags["status"] in ("optimal", "infeasible")
        assert parent.data.metrics["n_points"] == 3 and parent.data.metrics["n_infeasible"] == 1
        names = {x.path for x in c.list_artifacts(parent.info.run_id)}
        assert {"sweep.csv", "sweep.png"} <= names


def test_sweep_bad_input_exit_2_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    spec = _sweep_file(tmp_path)
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--set",
                 "sweep.task.jump_height=[0.04, -1]"]) == 2
    assert main(["sweep", str(spec), "--out", str(out), "--jobs", "0"]) == 2
    assert not out.exists()
