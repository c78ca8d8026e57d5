"""Sweeps: planning (ranges, product/zip, chains), validation before anything runs, and a
three-point parallel sweep into a temporary MLflow store, twice."""

from __future__ import annotations

import csv

import pytest

from climbopt.cli import main
from climbopt.errors import SpecError
from climbopt.studies.sweep_plan import plan

BASE = {"experiment": {"name": "sweep3"}, "task": {"stride_time": 0.14},
        "phases": {"segments": 4}}


def _plan(sweep, workers=2):
    return plan({**BASE, "sweep": sweep}, workers=workers)


def test_range_with_extra_values():
    p = _plan({"task.jump_height": {"start": 0.04, "stop": 0.06, "step": 0.01,
                                    "extra": [0.055, 0.05]}})
    assert [q.values["task.jump_height"] for q in p.points] == [0.04, 0.05, 0.055, 0.06]


def test_product_and_zip():
    prod = _plan({"task.jump_height": [0.04, 0.05], "limits.power_max": [0.5, 1.0, 2.0]})
    assert len(prod.points) == 6
    assert {(q.spec.task.jump_height, q.spec.limits.power_max) for q in prod.points} == {
        (a, b) for a in (0.04, 0.05) for b in (0.5, 1.0, 2.0)}
    z = _plan({"task.jump_height": [0.04, 0.05], "limits.power_max": [0.5, 1.0],
               "mode": "zip"})
    assert [(q.spec.task.jump_height, q.spec.limits.power_max) for q in z.points] == [
        (0.04, 0.5), (0.05, 1.0)]


def test_nested_table_form():
    p = _plan({"morphology": {"params": {"r": [0.5e-4, 1e-4]}}})
    assert [q.spec.morphology.params["r"] for q in p.points] == [0.5e-4, 1e-4]


def test_chains_are_ordered_along_the_axis():
    p = _plan({"task.jump_height": [0.07, 0.03, 0.05, 0.04, 0.06, 0.08]}, workers=2)
    by = {q.index: q for q in p.points}
    for q in p.points:  # each warm start comes from a neighbour on the axis, in the same chain
        if q.warm_from is not None:
            src = by[q.warm_from]
            assert src.chain == q.chain
            assert abs(src.values["task.jump_height"] - q.values["task.jump_height"]) < 0.0101
    assert len({q.chain for q in p.points}) == 2
    assert sum(q.warm_from is None for q in p.points) == 2
    one = _plan({"task.jump_height": [0.03, 0.04, 0.05]}, workers=1)
    assert [q.warm_from for q in one.points] == [1, None, 1]  # one chain, outward from the middle
    again = _plan({"task.jump_height": [0.07, 0.03, 0.05, 0.04, 0.06, 0.08]}, workers=2)
    assert [(q.chain, q.warm_from) for q in again.points] == [(q.chain, q.warm_from)
                                                               for q in p.points]


@pytest.mark.parametrize("sweep,field", [
    ({}, "sweep"),
    ({"task.jump_heigth": [0.04]}, "task.jump_heigth"),
    ({"task.jump_height": [0.04, -0.01]}, "task.jump_height"),
    ({"task.jump_height": []}, "sweep.task.jump_height"),
    ({"task.jump_height": {"start": 0.05, "stop": 0.04, "step": 0.01}}, "sweep.task.jump_height"),
    ({"task.jump_height": {"start": 0.04, "stop": 0.05}}, "sweep.task.jump_height"),
    ({"task.jump_height": [0.04], "mode": "grid"}, "sweep.mode"),
    ({"task.jump_height": [0.04, 0.05], "limits.power_max": [1.0], "mode": "zip"},
     "sweep.mode"),
    ({"nosuch.key": [1]}, "sweep.nosuch.key"),
])
def test_bad_sweeps_fail_before_running(sweep, field):
    with pytest.raises(SpecError) as ei:
        _plan(sweep)
    assert field in ei.value.field


def _sweep_file(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('[experiment]\nname = "sweep3"\n[task]\nstride_time = 0.14\n'
                 '[phases]\nsegments = 4\n'
                 '[sweep]\n"task.jump_height" = [0.03, 0.04, 0.12]\n')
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
