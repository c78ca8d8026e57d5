"""The paper's variations at dy = 40 mm, dt = 0.14 s, where an independent implementation
found every variant feasible (docs/paper.md). Two optima are compared from a shared start
(docs/architecture.md, "Tests")."""

from __future__ import annotations

import pytest

from climbopt.problem.resolve import load_spec
from climbopt.runs.runner import run
from climbopt.testing.fixtures import PAPER_SETS

EASY = ["task.jump_height=0.04", "task.stride_time=0.14", *PAPER_SETS]


def _solve(path, tmp, name, extra=()):
    spec = load_spec(path, [*EASY, *extra])
    sol, folder = run(spec, out=tmp / name, track=False, figures=False)
    assert sol.summary["status"] == "optimal", (name, sol.summary.get("return_status"))
    return sol.summary, folder


@pytest.fixture(scope="module")
def tail_cot(tmp_path_factory):
    return _solve("runs/paper/nominal.toml", tmp_path_factory.mktemp("tail"), "tail")


def test_no_tail_costs_more_than_tail(tail_cot, tmp_path):
    ankle, _ = _solve("runs/no_tail.toml", tmp_path, "ankle")
    assert ankle["cot"] > tail_cot[0]["cot"]
    assert set(ankle["work"]) == {"alpha_A", "alpha_B", "alpha_D"}
    assert [p["contacts"] for p in ankle["phases"]][0] == ["foot_x", "foot_y", "foot_angle"]


def test_torque_squared_trades_cot_for_torque(tail_cot, tmp_path):
    """cot_torque2 warm-started from the cot optimum: higher CoT, lower peak torque."""
    base, folder = tail_cot
    t2, _ = _solve("runs/torque2.toml", tmp_path, "t2", [f'initial_guess.from="{folder}"'])
    assert t2["cot"] > base["cot"]
    assert t2["peak_torque"] < base["peak_torque"]
    assert t2["objective"] > t2["cot"]  # the torque term is positive
    assert t2["spec"]["objective"] == {"name": "cot_torque2", "R": 1e-4, "work": "absolute",
                                       "loss": "energy"}


def test_more_damping_does_not_lower_cot(tail_cot, tmp_path):
    """The r = 0.5e-4 problem, warm-started from the r = 1e-4 optimum, ends no higher."""
    base, folder = tail_cot
    low, _ = _solve("runs/paper/nominal.toml", tmp_path, "r05",
                    ["morphology.params.r=0.5e-4", f'initial_guess.from="{folder}"'])
    assert base["cot"] >= low["cot"]


def test_sweep_specs_plan():
    from climbopt.problem.spec import read_toml
    from climbopt.studies.sweep_plan import plan

    jh = plan(read_toml("runs/jump_height.toml"), workers=2)
    dys = [p.values["task.jump_height"] for p in jh.points]
    assert dys[0] == 0.04 and dys[-1] == 0.1 and {0.083, 0.0961, 0.098} <= set(dys)
    assert all(b - a <= 0.005 + 1e-12 for a, b in zip(dys, dys[1:]))
    assert {p.spec.task.stride_time for p in jh.points} == {0.14}
    damping = plan(read_toml("runs/damping.toml"), workers=2)
    assert [p.spec.morphology.params["r"] for p in damping.points] == [0.5e-4, 1e-4, 2e-4, 4e-4]
    mesh = plan(read_toml("runs/mesh.toml"), workers=2)
    assert [p.spec.phases.segments for p in mesh.points] == [10, 20, 40]
    assert all(p.warm_from is None for p in mesh.points)
