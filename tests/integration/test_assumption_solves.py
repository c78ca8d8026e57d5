"""Each open assumption of the paper (docs/paper.md, "Decisions the text leaves open") moves the
optimum the way its physics says, on the small fixture (3 torque pieces per phase, dy = 40 mm,
dt = 0.14 s; about a second a solve). Two optima are compared from a shared start: each variant
is warm-started from the printed reading's optimum (docs/architecture.md, "Tests"). The new
rows reach both backends through the one symbolic path: casadi and pyomo agree to 1e-6."""

from __future__ import annotations

import pytest

from climbopt.problem.resolve import load_spec
from climbopt.runs.problem import Problem
from climbopt.runs.runner import run
from climbopt.testing.fixtures import PAPER_SETS

SMALL = ["phases.segments=3", "task.jump_height=0.04", "task.stride_time=0.14", *PAPER_SETS]
NOMINAL = "runs/paper/nominal.toml"


def _run(tmp, name, extra=(), warm=None):
    warm_set = [] if warm is None else [f'initial_guess.from="{warm}"']
    sol, folder = run(load_spec(NOMINAL, [*SMALL, *extra, *warm_set]), out=tmp / name,
                      track=False, figures=False)
    s = sol.summary
    assert s["status"] == "optimal", (name, s.get("return_status"))
    assert s["max_violation"] < 1e-6, (name, s["max_violation"])
    return sol, folder


@pytest.fixture(scope="module")
def printed(tmp_path_factory):
    """The printed reading's optimum and its folder (the shared start)."""
    return _run(tmp_path_factory.mktemp("printed"), "printed")


def test_power_at_the_link_frees_the_damping_loss(printed, tmp_path):
    """Bounded at the link, the damping loss r qd^2 no longer counts against P_max: the push
    still reaches P_max, now at the link, and the CoT falls."""
    base, folder = printed
    sol, _ = _run(tmp_path, "link", ['limits.power_at="link"'], folder)
    s = sol.summary
    assert s["cot"] < base.summary["cot"] - 0.1
    assert s["power_load_by_phase"]["push"] == pytest.approx(0.5, rel=1e-6)
    assert s["peak_power"] == pytest.approx(0.5, rel=1e-6)  # the link's, as measured


def test_positive_only_power_bound_is_a_relaxation(printed, tmp_path):
    """|P| <= P_max -> P <= P_max never raises the optimum (here braking never reaches -P_max,
    so the optimum stays where it is)."""
    base, folder = printed
    sol, _ = _run(tmp_path, "positive", ['limits.power_bound="positive"'], folder)
    assert sol.summary["cot"] <= base.summary["cot"] * (1 + 1e-8)


def test_positive_work_counting_trades_the_two_cots(printed, tmp_path):
    base, folder = printed
    s = _run(tmp_path, "work", ['objective.work="positive"'], folder)[0].summary
    b = base.summary
    assert s["work_counting"] == "positive" and s["cot"] == s["cot_positive"]
    assert s["cot_positive"] < b["cot_positive"] - 1e-6  # what it minimises falls
    assert s["cot_absolute"] > b["cot_absolute"] + 1e-6  # what it no longer counts rises
    assert sum(s["work_fraction"].values()) == pytest.approx(1.0)


def test_fewer_damped_joints_cost_less(printed, tmp_path):
    base, folder = printed
    no_b, no_b_folder = _run(tmp_path, "no_b", ['morphology.damped=["alpha_A", "alpha_C"]'],
                             folder)
    none = _run(tmp_path, "none", ["morphology.damped=[]"], no_b_folder)[0]
    assert none.summary["cot"] < no_b.summary["cot"] < base.summary["cot"]
    assert none.summary["cot"] > 0.5  # the potential energy is still paid (the mesh is coarse)


def test_pose_parameters_move_the_start_and_the_optimum(printed, tmp_path):
    """The body 3 mm closer to the wall shortens the lever arm of the hip (the paper's
    Discussion A-1): a cheaper push. A pitched start changes nothing with the hip and tail joint
    at the body centre, where the pitch only relabels the joint angles."""
    base, folder = printed
    near, _ = _run(tmp_path, "near", ["morphology.pose={body_x=0.012}"], folder)
    q0 = near.arrays["q"][0]
    assert q0[0] == pytest.approx(0.012, abs=1e-9) and near.summary["cot"] < base.summary["cot"]
    pitched, _ = _run(tmp_path, "pitched", ["morphology.pose={pitch=0.1}"], folder)
    assert pitched.arrays["q"][0][2] == pytest.approx(0.1, abs=1e-9)
    assert pitched.summary["cot"] == pytest.approx(base.summary["cot"], rel=1e-6)


def test_free_liftoff_is_a_relaxation_that_breaks_loaded_contacts(printed, tmp_path):
    base, folder = printed
    sol, _ = _run(tmp_path, "free", ['phases.liftoff="free"'], folder)
    s, b = sol.summary, base.summary
    assert max(abs(v) for v in b["liftoff_forces"].values()) < 1e-9
    assert max(abs(v) for v in s["liftoff_forces"].values()) > 1e-3
    assert s["liftoff_forces"]["tail_x"] >= 1e-6 * (1 - 1e-6)  # the tail bound still holds
    assert s["cot"] < b["cot"]


def test_loss_per_weight_and_height_weighs_torque_more(printed, tmp_path):
    """eq. 19's loss divided by m0 g dy (about 280 times stronger at dy = 40 mm): more CoT for
    less torque than the loss as printed."""
    _, folder = printed
    t2 = ['objective.name="cot_torque2"']
    printed_loss = _run(tmp_path, "energy", t2, folder)[0].summary
    per = _run(tmp_path, "transport", [*t2, 'objective.loss="transport"'], folder)[0].summary
    assert per["cot"] > printed_loss["cot"] and per["peak_torque"] < printed_loss["peak_torque"]


def test_the_summary_splits_work_and_power_by_phase(printed):
    """Per phase: the work per actuator sums to the stride's, the shares to one in each phase,
    and the power load reaches P_max in the push (what the claims read)."""
    s = printed[0].summary
    names = [p["name"] for p in s["phases"]]
    assert list(s["work_by_phase"]) == names == list(s["power_load_by_phase"])
    for a, w in s["work"].items():
        assert sum(s["work_by_phase"][ph][a] for ph in names) == pytest.approx(w, rel=1e-12)
    for ph in names:
        assert sum(s["work_fraction_by_phase"][ph].values()) == pytest.approx(1.0)
    assert s["power_load_by_phase"]["push"] == pytest.approx(0.5, rel=1e-6)
    assert max(s["power_load_by_phase"].values()) == pytest.approx(s["peak_power"])
    assert s["cot"] == s["cot_absolute"] > s["cot_positive"] and s["work_counting"] == "absolute"


def test_resimulation_checks_the_bounds(printed):
    """The re-simulated motion is checked against the bounds the spec holds (the NLP holds
    them only at its points: the figures are positive, and the tail bound is missed between
    them, as docs/accuracy.md explains)."""
    s = printed[0].summary
    assert s["power_load_resim"] == pytest.approx(s["peak_power_resim"])
    assert s["power_load_resim"] > 0.5 and s["force_excess_resim"] > 0


def test_both_backends_hold_the_same_nlp_with_every_assumption_changed():
    """Link power shared through slacks, a free lift-off, positive work, two damped joints and
    a pose by its parameters: pyomo, warm-started from casadi's optimum (primal and
    multipliers), agrees to 1e-6."""
    combo = [*SMALL, 'limits.power_at="link"', 'limits.power_limit="shared"',
             'phases.liftoff="free"', 'objective.work="positive"',
             'morphology.damped=["alpha_A", "alpha_B"]',
             "morphology.pose={body_x=0.013, foot_below=0.006}"]
    ref = Problem(load_spec(NOMINAL, combo))
    sol = ref.solve({"print_level": 0})
    assert sol.summary["status"] == "optimal"
    other = Problem(load_spec(NOMINAL, [*combo, 'backend.name="pyomo"']))
    assert other.structure.n_variables == ref.structure.n_variables
    a = sol.arrays
    warm = other.solve({"print_level": 0}, warm_start={
        "x": a["nlp_x"], "lam_x": a["nlp_lam_x"], "lam_g": a["nlp_lam_g"]})
    assert warm.summary["status"] == "optimal"
    assert warm.summary["cot"] == pytest.approx(sol.summary["cot"], rel=1e-6)


@pytest.mark.slow
def test_a_foot_that_cannot_pull_cannot_cling(printed):
    """A friction cone at the foot (no pull): the start and end at rest need a pulling foot
    (tests/unit/test_assumptions.py), so IPOPT finds the problem infeasible (5-20 s)."""
    _, folder = printed
    problem = Problem(load_spec(NOMINAL, [*SMALL, "limits.friction={foot=1.0}",
                                          f'initial_guess.from="{folder}"']))
    s = problem.solve({"print_level": 0}).summary
    assert s["status"] == "infeasible", s["return_status"]
