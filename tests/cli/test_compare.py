"""`climbopt compare` on the small fixture: CSV, figure, exit codes, and the warm-started
cross-backend check (the same NLP on casadi and pyomo: CoT agrees to a relative 1e-6)."""

from __future__ import annotations

import csv

import pytest

from climbopt.cli import main
from climbopt.studies.compare import XCHECK_RTOL
from climbopt.testing.fixtures import PAPER_SETS, cli_sets

SMALL = ["--set", "phases.segments=4", "--set", "task.jump_height=0.04",
         "--set", "task.stride_time=0.14", *cli_sets(PAPER_SETS)]


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    out = tmp_path_factory.mktemp("cmp") / "cmp"
    code = main(["compare", "runs/paper/nominal.toml", "--out", str(out), "--no-track", *SMALL])
    return code, out


def test_compare_writes_one_row_per_pair(compared):
    code, out = compared
    assert code == 0
    rows = list(csv.DictReader((out / "compare.csv").open()))
    assert {(r["transcription"], r["backend"]) for r in rows} == {
        (t, b) for t in ("collocation", "multiple_shooting") for b in ("casadi", "pyomo")}
    for col in ("status", "success", "cot", "iterations", "build_seconds", "solve_seconds",
                "n_variables", "n_constraints", "max_violation", "resim_error_m",
                "work_fraction.alpha_A", "work_fraction.alpha_B", "work_fraction.alpha_C"):
        assert col in rows[0], col
    assert all(r["status"] == "optimal" for r in rows)
    assert (out / "trajectories.png").stat().st_size > 0


def test_cross_check_warm_agrees(compared):
    _, out = compared
    rows = list(csv.DictReader((out / "cross_check.csv").open()))
    assert len(rows) == 4
    for r in rows:
        assert r["status"] == "optimal"
        assert float(r["rel_diff"]) <= XCHECK_RTOL, r


def test_compare_bad_pair_exits_2_before_solving(tmp_path):
    out = tmp_path / "cmp"
    code = main(["compare", "runs/paper/nominal.toml", "--out", str(out), "--no-track",
                 "--transcriptions", "multiple_shooting", "--backends", "pyomo",
                 "--set", "transcription.integrator=casadi", *SMALL])
    assert code == 2
    assert not out.exists()


def test_compare_tracks_parent_and_children(tmp_path, monkeypatch):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    from climbopt.tracking.store import client

    out = tmp_path / "cmp"
    code = main(["compare", "runs/paper/nominal.toml", "--out", str(out), "--no-cross-check",
                 "--transcriptions", "collocation", "--backends", "casadi,pyomo", *SMALL])
    assert code == 0
    c = client()
    exp = c.get_experiment_by_name("nominal-printed")
    runs = c.search_runs([exp.experiment_id])
    parents = [r for r in runs if r.data.tags.get("climbopt.kind") == "compare"]
    assert len(parents) == 1
    kids = [r for r in runs if r.data.tags.get("mlflow.parentRunId") == parents[0].info.run_id]
    assert len(kids) == 2
