"""``climbopt run`` on the nominal climb into a temporary MLflow store: the run folder, the
tracked run, and the exit codes (2: bad input, nothing written; 3: saved and tracked, not optimal;
a Ctrl-C'd run recorded killed). The solution itself is tested in tests/integration/test_nominal.py.
"""

from __future__ import annotations

import json

import pytest

from climbopt.cli import main
from climbopt.runs.problem import Problem
from climbopt.testing.fixtures import PAPER_NOMINAL_SETS, cli_sets

NOMINAL = "runs/paper/nominal.toml"
# the paper's reading of the nominal climb, one fast solve (the certified main job:
# tests/integration/test_certify.py, marked slow)
PAPER = cli_sets(PAPER_NOMINAL_SETS)


@pytest.fixture
def store(tmp_path, monkeypatch):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    from climbopt.tracking.store import client

    return client(uri)


def _runs(c, name="nominal-printed"):
    exp = c.get_experiment_by_name(name)
    return [] if exp is None else c.search_runs([exp.experiment_id])


def test_cli_run_end_to_end(store, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", NOMINAL, "--out", str(out), *PAPER]) == 0
    printed = capsys.readouterr().out
    assert "optimal" in printed and "CoT" in printed
    for f in ("solution.npz", "summary.json", "ipopt.log", "active_constraints.json",
              "trajectory.png", "energy_work.png"):
        assert (out / f).is_file(), f
    s = json.loads((out / "summary.json").read_text())
    for key in ("status", "success", "cot", "work", "work_fraction", "potential_energy",
                "flight_fraction", "liftoff_dx", "peak_torque", "iterations", "build_seconds",
                "solve_seconds", "n_variables", "n_constraints", "max_violation",
                "resim_error_m", "resim_error_rad", "resim_error_rate", "resim_by_phase",
                "peak_power_resim", "impact_error", "spec", "plugins", "versions", "phases"):
        assert key in s, key
    assert s["status"] == "optimal" and s["complete"] is True
    assert "EXIT" in (out / "ipopt.log").read_text()
    (run,) = _runs(store)
    assert run.info.status == "FINISHED" and run.data.tags["status"] == "optimal"
    assert run.data.metrics["cot"] == pytest.approx(s["cot"])
    assert run.data.params["task.jump_height"] == "0.066"
    assert run.data.params["plugin.morphology"].startswith("tail")
    assert "version.casadi" in run.data.tags and "climbopt.commit" in run.data.tags
    names = {a.path for a in store.list_artifacts(run.info.run_id)}
    assert {"solution.npz", "summary.json", "ipopt.log"} <= names


@pytest.mark.parametrize("args", [
    ["run", "runs/no-such-spec.toml"],
    ["run", NOMINAL, "--set", "task.jump_height=-0.01"],
    ["run", NOMINAL, "--set", "morphology.name=snake"],
    ["run", NOMINAL, "--set", "nonsense"],
    ["run", NOMINAL, "--bogus-flag"],
    ["frobnicate"],
])
def test_exit_2_writes_nothing(store, tmp_path, args, capsys):
    out = tmp_path / "run"
    with_out = args + ["--out", str(out)] if args[0] == "run" else args
    try:
        code = main(with_out)
    except SystemExit as exc:  # argparse errors
        code = exc.code
    assert code == 2
    assert "error" in capsys.readouterr().err
    assert not out.exists() and _runs(store) == []


def test_exit_3_max_iterations_is_saved_and_tracked(store, tmp_path):
    out = tmp_path / "run"
    code = main(["run", NOMINAL, "--out", str(out), "--no-figures",
                 "--set", "backend.options.max_iter=3", *PAPER])
    assert code == 3
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "max_iterations" and s["success"] is False
    (run,) = _runs(store)
    assert run.data.tags["status"] == "max_iterations"


def test_exit_3_physically_impossible_jump_is_infeasible(store, tmp_path):
    """dy = 120 mm in 0.14 s is above the ballistic limit g dt^2 / 2 = 96 mm: valid spec,
    infeasible solve, still saved and tracked."""
    out = tmp_path / "run"
    code = main(["run", NOMINAL, "--out", str(out), "--no-figures",
                 "--set", "task.jump_height=0.12", "--set", "task.stride_time=0.14",
                 "--set", "phases.segments=4", *PAPER])
    assert code == 3
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "infeasible"
    (run,) = _runs(store)
    assert run.data.tags["status"] == "infeasible"


def test_out_folder_holding_a_run_is_refused(store, tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "summary.json").write_text("{}")
    assert main(["run", NOMINAL, "--out", str(out)]) == 2
    assert _runs(store) == []


def test_interrupted_run_is_recorded_killed(store, tmp_path, monkeypatch):
    """Ctrl-C during the solve: exit 3, a summary that says killed and not complete, and an
    MLflow run ended KILLED."""

    def interrupted(self, *a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(Problem, "solve", interrupted)
    out = tmp_path / "run"
    assert main(["run", NOMINAL, "--out", str(out), "--no-figures", *PAPER]) == 3
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "killed" and s["complete"] is False
    (run,) = _runs(store)
    assert run.info.status == "KILLED" and run.data.tags["status"] == "killed"
