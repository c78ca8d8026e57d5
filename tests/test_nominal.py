"""The nominal climb end to end (dy = 66 mm, dt = 0.1375 s, tail, CoT, collocation on CasADi).

Constraint tests read the NLP's own values at the points where each constraint is imposed
(``Problem.last_checks``, SI); the nodes in solution.npz are for users.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import climbopt
from climbopt.cli import main
from climbopt.problem.resolve import load_spec
from climbopt.runs.problem import Problem
from climbopt.runs.solution import Solution
from climbopt.runs.verify import resimulate

NOMINAL = "runs/nominal.toml"
TOL = 1e-6  # SI


@pytest.fixture(scope="module")
def solved():
    problem = Problem(load_spec(NOMINAL))
    sol = problem.solve({"print_level": 0})
    return problem, sol


def test_nominal_converges(solved):
    _, sol = solved
    assert sol.summary["status"] == "optimal", sol.summary["return_status"]
    assert sol.summary["iterations"] < 500


def test_every_imposed_constraint_holds_in_si(solved):
    problem, _ = solved
    kinds = {c.kind for c, *_ in problem.last_checks}
    for kind in ("torque", "power", "force", "wall", "continuity", "impact", "touchdown",
                 "liftoff", "final_pose", "final_rest", "stride_time", "slack"):
        assert kind in kinds, f"no {kind} constraint recorded"
    worst = {}
    for c, _v, _lb, _ub, viol in problem.last_checks:
        worst[c.kind] = max(worst.get(c.kind, 0.0), float(np.max(viol)) if viol.size else 0.0)
    assert max(worst.values()) < TOL, worst


def test_boundary_poses_and_rest(solved):
    problem, sol = solved
    q, qd = sol.arrays["q"], sol.arrays["qd"]
    ocp = problem.ocp
    np.testing.assert_allclose(q[0], climbopt.morphology("tail").default_pose(), atol=1e-12)
    np.testing.assert_array_equal(qd[0], 0.0)
    np.testing.assert_allclose(q[-1], ocp.q_end, rtol=0, atol=TOL)
    np.testing.assert_allclose(q[-1] - q[0], [0, 0.066, 0, 0, 0, 0], rtol=0, atol=TOL)
    np.testing.assert_allclose(qd[-1], 0.0, rtol=0, atol=TOL)


def test_contacts_hold_at_every_stance_node(solved):
    problem, sol = solved
    m, q, ph = problem.model, sol.arrays["q"], sol.arrays["phase"]
    for iph, phase in enumerate(problem.ocp.phases):
        if not phase.contacts:
            continue
        c = np.array([m.constraint_values(q[i], phase.contacts) for i in np.where(ph == iph)[0]])
        np.testing.assert_allclose(c, c[:1].repeat(len(c), 0), rtol=0, atol=TOL)


def test_stride_time_and_phases(solved):
    _, sol = solved
    phases = sol.summary["phases"]
    assert [p["name"] for p in phases] == ["push", "flight", "landing"]
    assert phases[1]["contacts"] == [] and phases[0]["contacts"] == ["foot_x", "foot_y",
                                                                     "tail_x"]
    assert abs(sum(p["duration"] for p in phases) - 0.1375) < TOL
    t = sol.arrays["t"]
    assert abs(t[-1] - 0.1375) < TOL and np.all(np.diff(t) >= 0)


def test_cost_of_transport_above_one(solved):
    """The work cannot be less than the potential energy gained (eq. 15)."""
    _, sol = solved
    s = sol.summary
    assert s["cot"] > 1.0
    assert s["cot"] == pytest.approx(s["objective"], rel=1e-6)  # s+ s- = 0 to tol
    assert sum(s["work"].values()) == pytest.approx(s["cot"] * s["potential_energy"], rel=1e-9)
    assert sum(s["work_fraction"].values()) == pytest.approx(1.0)


def test_limits_respected_at_nodes(solved):
    _, sol = solved
    assert sol.summary["peak_torque"] <= 0.23 + TOL
    assert sol.summary["peak_power"] <= 0.5 + TOL


def test_resimulation_within_target(solved):
    problem, sol = solved
    ver = resimulate(problem.model, sol, problem.ocp.phases)
    assert ver["resim_error_m"] < 1e-3 and np.isfinite(ver["resim_error_rad"])
    assert [p["phase"] for p in ver["resim_by_phase"]] == ["push", "flight", "landing"]
    assert ver["impact_error"] < 1e-6
    assert ver["peak_power_resim"] > 0


def test_solution_round_trip(solved, tmp_path):
    _, sol = solved
    sol.save(tmp_path)
    back = Solution.load(tmp_path)
    for key in ("schema_version", "coordinates", "actuated", "t", "q", "qd", "phase", "t_seg",
                "seg_phase", "tau", "lam", "lam_names"):
        a, b = sol.arrays[key], back.arrays[key]
        assert a.dtype.kind == b.dtype.kind, key
        np.testing.assert_array_equal(a, b, err_msg=key)
    with np.load(tmp_path / "solution.npz", allow_pickle=False) as z:  # no pickled objects
        assert z["tau"].shape == (30, 3) and z["lam"].shape[1] == len(z["lam_names"])
    assert json.loads((tmp_path / "summary.json").read_text())["cot"] == sol.summary["cot"]


# -- the command line into a temporary MLflow store ---------------------------------------------
@pytest.fixture
def store(tmp_path, monkeypatch):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    from climbopt.tracking.store import client

    return client(uri)


def _runs(c, name="nominal"):
    exp = c.get_experiment_by_name(name)
    return [] if exp is None else c.search_runs([exp.experiment_id])


def test_cli_run_end_to_end(store, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", NOMINAL, "--out", str(out)]) == 0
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
                 "--set", "backend.options.max_iter=3"])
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
                 "--set", "phases.segments=4"])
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
    assert main(["run", NOMINAL, "--out", str(out), "--no-figures"]) == 3
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "killed" and s["complete"] is False
    (run,) = _runs(store)
    assert run.info.status == "KILLED" and run.data.tags["status"] == "killed"
