"""The nominal climb end to end (dy = 66 mm, dt = 0.1375 s, tail, CoT, collocation on CasADi),
solved through the Python API (the same climb through ``climbopt run``:
tests/cli/test_nominal_cli.py).

Constraint tests read the NLP's own values at the points where each constraint is imposed
(``Problem.checked``, SI); the nodes in solution.npz are for users.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import climbopt
from climbopt.problem.resolve import load_spec
from climbopt.runs.problem import Problem
from climbopt.runs.solution import Solution
from climbopt.runs.verify import resimulate
from climbopt.testing.fixtures import PAPER_NOMINAL_SETS

NOMINAL = "runs/paper/nominal.toml"
TOL = 1e-6  # SI


@pytest.fixture(scope="module")
def solved():
    problem = Problem(load_spec(NOMINAL, PAPER_NOMINAL_SETS))
    sol = problem.solve({"print_level": 0})
    return problem, sol


def test_nominal_converges(solved):
    _, sol = solved
    assert sol.summary["status"] == "optimal", sol.summary["return_status"]
    assert sol.summary["iterations"] < 500


def test_every_imposed_constraint_holds_in_si(solved):
    problem, _ = solved
    kinds = {ch.constraint.kind for ch in problem.checked}
    for kind in ("torque", "power", "force", "wall", "continuity", "impact", "touchdown",
                 "liftoff", "final_pose", "final_rest", "stride_time", "slack"):
        assert kind in kinds, f"no {kind} constraint recorded"
    worst = {}
    for ch in problem.checked:
        v = ch.violation
        worst[ch.constraint.kind] = max(worst.get(ch.constraint.kind, 0.0),
                                        float(np.max(v)) if v.size else 0.0)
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
