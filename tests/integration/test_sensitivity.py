"""Sensitivities of the optimum (climbopt.runs.sensitivity): the envelope theorem's dJ*/dp,
from the solved NLP and no re-solves, checked against central finite differences of warm
re-solves for every parameter and limit, to 1 %; and what a run writes of them."""

from __future__ import annotations

import json

import pytest

from climbopt.problem.resolve import load_spec
from climbopt.runs.problem import Problem
from climbopt.runs.sensitivity import parameters, sensitivities

NOMINAL = "runs/paper/nominal.toml"
# the paper's reading at 3 torque pieces a phase, solved tightly (the finite differences
# divide the solves' own error by the step)
SMALL = ["accuracy.mesh=paper", "initial_guess.strategy=default", "phases.segments=3",
         "task.jump_height=0.04", "backend.options.print_level=0", "backend.options.tol=1e-10"]
FD_STEP = 1e-3  # relative: large enough over the re-solves' error, small against curvature


@pytest.fixture(scope="module")
def optimum():
    problem = Problem(load_spec(NOMINAL, SMALL))
    sol = problem.solve()
    assert sol.summary["status"] == "optimal"
    return problem, sol


def _warm_cot(problem, sol, spec) -> float:
    a = sol.arrays
    ws = {"x": a["nlp_x"], "lam_x": a["nlp_lam_x"], "lam_g": a["nlp_lam_g"]}
    s = Problem(spec, problem.refine).solve({"print_level": 0}, warm_start=ws).summary
    assert s["status"] == "optimal", (spec, s["status"])
    return s["objective"]


def test_envelope_derivatives_match_finite_differences_of_re_solves(optimum):
    problem, sol = optimum
    out = sensitivities(problem, sol.arrays, sol.summary)
    assert out["sensitivity"]["available"], out["sensitivity"]
    assert not out["sensitivity"]["skipped"], out["sensitivity"]
    J = sol.summary["objective"]
    pars = parameters(problem.spec, problem.model)
    keys = {p.key for p in pars}
    assert {"params.l_tail", "params.r", "limits.power_max", "limits.torque_max",
            "task.jump_height", "task.stride_time", "pose.body_x"} <= keys
    assert set(out["dobjective_d"]) == keys
    bad = {}
    for p in pars:
        h = FD_STEP * abs(p.value) if p.value else 1e-3 if p.unit == "m" else 1e-2
        lo = p.value - h if p.value - h >= 0 or p.unit == "rad" else p.value
        hi = p.value + h
        up = _warm_cot(problem, sol, p.set(problem.spec, hi))
        down = J if lo == p.value else _warm_cot(problem, sol, p.set(problem.spec, lo))
        fd = (up - down) / (hi - lo)
        env = out["dobjective_d"][p.key]
        # compared as elasticities (dimensionless), 1 % of the larger plus a floor for ~0 ones
        scale = (abs(p.value) or h) / J
        e_fd, e_env = fd * scale, env * scale
        if abs(e_env - e_fd) > 0.01 * max(abs(e_fd), abs(e_env)) + 2e-4:
            bad[p.key] = (env, fd)
    assert not bad, bad
    # the limit that is active moves the optimum; one that is slack does not
    assert abs(out["elasticity"]["limits.power_max"]) > 0.1
    assert abs(out["elasticity"]["limits.torque_max"]) < 1e-3
    assert out["dcot_d"] == out["dobjective_d"]  # the objective is the CoT


def _fd_cot(problem, sol, p) -> float:
    """dCoT*/dp by a central difference of warm re-solves (forward where p - h < 0)."""
    h = FD_STEP * abs(p.value) if p.value else 1e-3 if p.unit == "m" else 1e-2
    lo = p.value - h if p.value - h >= 0 or p.unit == "rad" else p.value
    a = sol.arrays
    ws = {"x": a["nlp_x"], "lam_x": a["nlp_lam_x"], "lam_g": a["nlp_lam_g"]}

    def cot(v):
        s = Problem(p.set(problem.spec, v), problem.refine).solve(
            {"print_level": 0}, warm_start=ws).summary
        assert s["status"] == "optimal", (p.key, v, s["status"])
        return s["cot"]

    down = sol.summary["cot"] if lo == p.value else cot(lo)
    return (cot(p.value + h) - down) / (p.value + h - lo)


def test_the_cot_under_another_objective_through_dx_dp():
    """Under eq. 19's J = CoT + loss the CoT's derivative is not J's: it is taken through
    dx*/dp of the KKT system, and matches finite differences of warm re-solves' CoT to 1 %
    for every parameter, where J's own derivative misses some by more."""
    problem = Problem(load_spec(NOMINAL, SMALL + ["objective.name=cot_torque2"]))
    sol = problem.solve()
    assert sol.summary["status"] == "optimal"
    out = sensitivities(problem, sol.arrays, sol.summary)
    assert "KKT" in out["sensitivity"]["cot"], out["sensitivity"]
    C = sol.summary["cot"]
    bad, apart = {}, {}
    for p in parameters(problem.spec, problem.model):
        fd = _fd_cot(problem, sol, p)
        scale = (abs(p.value) or 1e-3) / C  # as elasticities, with a floor for ~0 ones
        e_fd, e_kkt = fd * scale, out["dcot_d"][p.key] * scale
        e_env = out["dobjective_d"][p.key] * scale
        if abs(e_kkt - e_fd) > 0.01 * max(abs(e_fd), abs(e_kkt)) + 2e-4:
            bad[p.key] = (out["dcot_d"][p.key], fd)
        if abs(e_env - e_fd) > 0.02 * max(abs(e_fd), abs(e_env)) + 2e-4:
            apart[p.key] = (out["dobjective_d"][p.key], fd)
    assert not bad, bad
    assert apart, "J's derivative is the CoT's here too: the check cannot tell them apart"


def test_the_kkt_route_agrees_with_the_envelope_for_the_cot(optimum):
    """Where the objective is the CoT, dCoT*/dp through dx*/dp equals dJ*/dp (to 1e-4)."""
    problem, sol = optimum
    out = sensitivities(problem, sol.arrays, sol.summary, kkt=True)
    env = sensitivities(problem, sol.arrays, sol.summary)["dobjective_d"]
    J = sol.summary["objective"]
    for p in parameters(problem.spec, problem.model):
        scale = (abs(p.value) or 1e-3) / J
        assert out["dcot_d"][p.key] * scale == pytest.approx(env[p.key] * scale,
                                                             rel=1e-4, abs=1e-7), p.key


def test_a_run_writes_its_sensitivities(tmp_path):
    from climbopt.runs.runner import run

    sol, folder = run(load_spec(NOMINAL, SMALL), out=tmp_path / "out", track=False)
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["status"] == "optimal"
    assert summary["sensitivity"]["available"], summary["sensitivity"]
    assert summary["elasticity"] and summary["dcot_d"]
    assert summary["sensitivity"]["units"]["limits.power_max"] == "W"
    assert (folder / "sensitivity.png").stat().st_size > 0


def test_the_rebuilds_in_worker_processes_give_the_serial_figures(optimum):
    """The envelope route's rebuilds run in processes (two here); every figure, the skipped
    parameters and the one-sided ones are the serial run's, to the last bit."""
    problem, sol = optimum
    serial = sensitivities(problem, sol.arrays, sol.summary, workers=1)
    parallel = sensitivities(problem, sol.arrays, sol.summary, workers=2)
    assert serial["sensitivity"]["workers"] == 1 and parallel["sensitivity"]["workers"] == 2
    assert parallel["dobjective_d"] == serial["dobjective_d"]
    assert parallel["elasticity"] == serial["elasticity"]
    for k in ("skipped", "one_sided"):
        assert parallel["sensitivity"].get(k) == serial["sensitivity"].get(k)
