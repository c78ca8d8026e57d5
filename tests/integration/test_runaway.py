"""The runaway guard of the backends that drive IPOPT (docs/backends.md, "The runaway guard"):
a solve whose Hessian regularisation stays large is stopped and solved again with the robust
linear-solver options. The real runaway (the nominal climb at 8 substeps, cold) takes a
10,203-variable NLP and is in tests/integration/test_fine_shooting.py (slow); here the
criterion is made to trip on the small fixture, to test the plumbing of every backend that has
the guard."""

from __future__ import annotations

import dataclasses

import pytest
from climbopt_plugins.backends import runaway

from climbopt.plugin.registry import registry
from climbopt.problem.resolve import validate
from climbopt.problem.spec import apply_overrides, read_toml
from climbopt.runs.problem import Problem
from climbopt.studies.compare import pair_data
from climbopt.testing.fixtures import PAPER_SETS

SMALL = ["phases.segments=4", "task.jump_height=0.04", "task.stride_time=0.14", *PAPER_SETS]
GUARDED = [b for b in registry().names("backend")
           if "runaway" in {f.name for f in dataclasses.fields(registry().get("backend", b)
                                                             .Options)}]


def _problem(backend: str, extra=()) -> Problem:
    data = pair_data(read_toml("runs/paper/nominal.toml"), "collocation", backend)
    return Problem(validate(apply_overrides(data, [*SMALL, *extra])))


def test_the_guard_counts_consecutive_large_regularisations():
    g, big = runaway.Guard(), runaway.REGULARISATION
    for k, rg in enumerate([0.0, big / 2, big, big / 10] + [2 * big] * (runaway.RUN - 1)):
        assert not g(k, rg), k
    assert g.longest == runaway.RUN - 1 and g.stopped_at is None
    assert g(99, runaway.REGULARISATION)
    assert g.stopped_at == 99 and g(100, 0.0)  # once stopped, it stays stopped


def test_the_guard_stands_aside_when_the_spec_chooses_the_linear_algebra():
    assert runaway.guard_for("off", {}) is None
    assert isinstance(runaway.guard_for("restart", {"tol": 1e-8}), runaway.Guard)
    for key in runaway.USER_CHOICES:
        assert runaway.guard_for("restart", {key: "x"}) is None, key
        assert runaway.guard_for("restart", {f"ipopt.{key}": "x"}) is None, key


@pytest.mark.parametrize("backend", GUARDED)
def test_a_runaway_is_solved_again_with_the_robust_options(backend, monkeypatch):
    direct = _problem(backend, [f"backend.options.{k}={v!r}".replace("'", '"')
                                for k, v in runaway.ROBUST.items()])
    want = direct.solve({"print_level": 0}).summary
    assert want["status"] == "optimal" and want["restarts"] == []
    # every iteration counts as a large regularisation: the guard trips at iteration 2
    monkeypatch.setattr(runaway, "REGULARISATION", 0.0)
    monkeypatch.setattr(runaway, "RUN", 3)
    s = _problem(backend).solve({"print_level": 0}).summary
    assert s["status"] == "optimal", s["return_status"]
    (r,) = s["restarts"]
    assert r["stopped_at"] == 2 and r["options"] == runaway.ROBUST
    assert r["why"] == "runaway Hessian regularisation"
    # the second solve is the robust one from the same start: its iterates are the direct
    # solve's, and the answer counts both solves' iterations
    assert s["iterations"] == r["iterations"] + want["iterations"]
    assert s["cot"] == pytest.approx(want["cot"], rel=1e-9)


@pytest.mark.parametrize("backend", GUARDED)
def test_no_guard_when_it_is_off(backend, monkeypatch):
    monkeypatch.setattr(runaway, "REGULARISATION", 0.0)
    monkeypatch.setattr(runaway, "RUN", 3)
    s = _problem(backend, ['backend.runaway="off"']).solve({"print_level": 0}).summary
    assert s["status"] == "optimal" and s["restarts"] == []


@pytest.mark.parametrize("backend", GUARDED)
def test_the_restart_keeps_within_max_iter(backend, monkeypatch):
    monkeypatch.setattr(runaway, "REGULARISATION", 0.0)
    monkeypatch.setattr(runaway, "RUN", 3)
    s = _problem(backend).solve({"print_level": 0, "max_iter": 6}).summary
    assert s["status"] == "max_iterations" and s["iterations"] <= 6
    assert s["restarts"][0]["iterations"] == 2


def test_the_guard_option_at_its_default_keeps_the_spec_hash():
    """Runs recorded before the guard existed keep their resume keys (Spec.hash)."""
    def spec(*extra):
        return validate(apply_overrides(read_toml("runs/paper/nominal.toml"), list(extra)))

    assert spec('backend.runaway="restart"').hash() == spec().hash()
    assert spec('backend.runaway="off"').hash() != spec().hash()
