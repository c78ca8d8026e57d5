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


def _result(status: str, iterations: int, seconds: float, message: str = "x"):
    """A backend's result with only what :func:`runaway.guarded` reads filled in."""
    import numpy as np

    from climbopt.nlp.result import BackendResult

    return BackendResult(status, message, False, iterations, seconds, 1.0, np.zeros(1),
                         np.zeros(1), np.zeros(0), 1, 0)


#: IPOPT's regularisation in a solve of the test suite that converged (iterations 123-167 of
#: 190, recorded 2026-12-24): a spike to 2.5e8, then the need shrinks by IPOPT's factor 1/3 and
#: hovers at 1e3 - 3e4 before it falls away. 19 iterations in a row are at 1e3 or more.
HEALING = [1, 21.3333, 7.11111, 18.963, 50.5679, 16.856, 44.9492, 0, 2.52554e+08, 8.41848e+07,
           2.80616e+07, 9.35386e+06, 3.11795e+06, 1.03932e+06, 346439, 115480, 38493.3, 12831.1,
           4277.03, 11405.4, 3801.8, 10138.1, 27035.1, 9011.68, 3003.89, 8010.39, 2670.13,
           890.043, 2373.45, 6329.19, 2109.73, 5625.95, 1875.32, 5000.84, 1666.95, 555.649,
           1481.73, 493.911, 1317.09, 3512.25, 1170.75, 390.25, 130.083, 43.3611, 0]
#: the runaway: the nominal climb, multiple shooting at 8 substeps, cold, its first 31
#: iterations (recorded 2026-12-24). IPOPT alone stopped at 800 iterations.
RUNAWAY = [0, 1e+06, 3.33e+05, 1.11e+05, 2.96e+05, 9.88e+04, 3.29e+04, 8.78e+04, 2.34e+05,
           7.8e+04, 2.6e+04, 6.94e+04, 1.85e+05, 6.17e+04, 1.64e+05, 7.48e+07, 2.49e+07,
           1.77e+08, 5.91e+07, 1.97e+07, 6.57e+06, 2.19e+06, 7.3e+05, 3.32e+08, 1.11e+08,
           3.69e+07, 1.23e+07, 4.1e+06, 1.37e+06, 6.22e+08, 2.07e+08]

#: the runaway at 16 substeps (the same climb, cold; IPOPT's first 37 calls of its callback,
#: recorded 2026-12-24; 31 iterations, since IPOPT calls back once more, with the regularisation
#: it held before, when a restoration phase hands back): values of 1e11 - 3e14, with single
#: iterations of no regularisation at all between them around IPOPT's restoration phases.
#: Under the earlier rule, which never stopped it, the bench had printed nothing after 25
#: minutes.
SIXTEEN = [0.0, 0.0, 0.0, 3.64e13, 9.71e13, 2.59e14, 8.63e13, 0.0, 8.63e13, 2.3e14, 7.67e13, 0.0,
           7.67e13, 0.0, 2.27e13, 7.58e12, 2.02e13, 6.73e12, 0.0, 6.73e12, 0.0, 5.99e12, 2e12,
           5.32e12, 0.0, 5.32e12, 1.77e12, 5.91e11, 0.0, 5.91e11, 1.58e12, 4.2e12, 0.0, 4.2e12,
           0.0, 4.67e11, 1.56e11]


def _trips(values) -> int | None:
    g = runaway.Guard()
    return next((k for k, rg in enumerate(values) if g(k, rg)), None)


def test_the_guard_counts_the_large_regularisations_that_do_not_fall():
    g, big = runaway.Guard(), runaway.REGULARISATION
    rising = [0.0, big / 2, big, big / 10] + [2 * big] * (runaway.RISES - 1)
    for k, rg in enumerate(rising):
        assert not g(k, rg), k
    assert g.most == runaway.RISES - 1 and g.stopped_at is None
    assert g(99, 4 * big)
    assert g.stopped_at == 99 and g(100, 0.0)  # once stopped, it stays stopped


def test_a_regularisation_that_heals_is_not_a_runaway():
    """A spike that IPOPT then lowers by its factor 1/3 each iteration is a healing solve, however
    long it stays above the threshold: the largest single value in the test suite's solves was
    1.3e13, 21 iterations of such a decay from 1e3."""
    assert _trips(HEALING) is None
    spike = 1.29e13
    decay = [0.0] + [spike / 3 ** k for k in range(30)] + [0.0]
    assert sum(v >= runaway.REGULARISATION for v in decay) > 20
    assert _trips(decay) is None


def test_an_iteration_without_regularisation_does_not_end_a_run():
    """At 16 substeps the runaway's large values are broken by single iterations that need no
    regularisation at all; taken as the end of a run they kept the guard from ever acting."""
    assert _trips(SIXTEEN) == 25
    g = runaway.Guard()
    for k, rg in enumerate([0.0, 0.0, 5.0, 0.0, 0.0]):  # outside a run a zero is just small
        assert not g(k, rg)
    assert g.rises == 0


def test_the_recorded_runaway_trips_the_guard():
    assert _trips(RUNAWAY) == 23


def test_the_restart_gets_what_is_left_of_the_budget():
    """The second solve gets the iterations and the wall-clock seconds the first left, so a
    study's time budget (IPOPT's max_wall_time) bounds the two together."""
    calls = []

    def solve_once(guard, extra):
        calls.append(dict(extra))
        first = not calls[:-1]
        for k, rg in enumerate(RUNAWAY if first else []):
            if guard(k, rg):
                break
        n = 24 if first else 7
        return _result("optimal", n, 50.0 if first else 3.0, "Solve_Succeeded")

    out = runaway.guarded(solve_once, runaway.Guard(), 100, 600.0)
    # the robust solve gets half of what is left, the other half stays for IPOPT's own
    assert calls[0] == {} and calls[1] == {**runaway.ROBUST, "max_iter": 38,
                                           "max_wall_time": 275.0}
    assert (out.iterations, out.solve_seconds) == (31, 53.0)
    assert out.restarts[0]["stopped_at"] == 23
    calls.clear()
    runaway.guarded(solve_once, runaway.Guard(), 100)  # no time budget set: none given
    assert "max_wall_time" not in calls[1]


def test_a_robust_solve_that_runs_away_too_gives_way_to_ipopts_own():
    """When the robust options do not cure it, the third solve is IPOPT's own, unwatched: its
    verdict (here infeasible) is the answer, never lost to the guard."""
    calls = []

    def solve_once(guard, extra):
        calls.append((guard is not None, dict(extra)))
        if guard is not None:
            assert next(k for k, rg in enumerate(RUNAWAY) if guard(k, rg)) == 23
            status, n = "max_iterations", 23
        else:
            status, n = "infeasible", 500
        return _result(status, n, 10.0)

    out = runaway.guarded(solve_once, runaway.Guard(), 2000, 600.0)
    assert [c[0] for c in calls] == [True, True, False]
    assert calls[1][1] == {**runaway.ROBUST, "max_iter": 988, "max_wall_time": 295.0}
    assert calls[2][1] == {"max_iter": 1954, "max_wall_time": 580.0}  # the spec's own options
    assert (out.status, out.iterations, out.solve_seconds) == ("infeasible", 546, 30.0)
    assert [r["why"] for r in out.restarts] == ["runaway Hessian regularisation",
                                                "the robust solve ran away too"]
    assert out.restarts[1]["options"] == {} and out.restarts[1]["stopped_at"] == 23


def test_a_robust_solve_that_stalls_gives_way_to_ipopts_own():
    """A robust solve that ends without a verdict in its half of the budget (it stalled with a
    small regularisation, unseen by the guard) is followed by IPOPT's own solve, unwatched, in
    the half left: its verdict is the answer."""
    calls = []

    def solve_once(guard, extra):
        calls.append((guard is not None, dict(extra)))
        if len(calls) == 1:
            assert next(k for k, rg in enumerate(RUNAWAY) if guard(k, rg)) == 23
            status, n, sec = "failed", 23, 20.0
        elif len(calls) == 2:
            status, n, sec = "max_iterations", 120, 290.0  # its wall time ran out
        else:
            status, n, sec = "infeasible", 514, 100.0
        return _result(status, n, sec)

    out = runaway.guarded(solve_once, runaway.Guard(), 2000, 600.0)
    assert [c[0] for c in calls] == [True, True, False]
    assert calls[1][1] == {**runaway.ROBUST, "max_iter": 988, "max_wall_time": 290.0}
    assert calls[2][1] == {"max_iter": 1857, "max_wall_time": 290.0}
    assert (out.status, out.iterations, out.solve_seconds) == ("infeasible", 657, 410.0)
    assert [r["why"] for r in out.restarts] == [
        "runaway Hessian regularisation",
        "the robust solve ended max_iterations in its share of the budget"]
    assert out.restarts[1]["stopped_at"] is None and out.restarts[1]["iterations"] == 120


@pytest.mark.parametrize("status", ["optimal", "infeasible", "killed"])
def test_a_robust_verdict_or_a_kill_is_final(status):
    calls = []

    def solve_once(guard, extra):
        calls.append(dict(extra))
        if len(calls) == 1:
            next(k for k, rg in enumerate(RUNAWAY) if guard(k, rg))
        return _result("failed" if len(calls) == 1 else status, 10, 1.0)

    out = runaway.guarded(solve_once, runaway.Guard(), 2000)
    assert len(calls) == 2 and out.status == status and len(out.restarts) == 1


def test_no_third_solve_when_the_budget_is_spent():
    """A robust solve without a verdict that used up the rest of the time budget (IPOPT can
    overrun its ``max_wall_time``) leaves nothing for IPOPT's own solve: its result stands."""
    calls = []

    def solve_once(guard, extra):
        calls.append(dict(extra))
        if len(calls) == 1:
            next(k for k, rg in enumerate(RUNAWAY) if guard(k, rg))
            return _result("failed", 23, 100.0)
        return _result("max_iterations", 50, 500.0)

    out = runaway.guarded(solve_once, runaway.Guard(), 2000, 600.0)
    assert len(calls) == 2 and calls[1]["max_wall_time"] == 250.0
    assert (out.status, out.iterations, out.solve_seconds) == ("max_iterations", 73, 600.0)
    assert len(out.restarts) == 1


def test_the_guard_stands_aside_when_the_spec_chooses_the_linear_algebra():
    assert runaway.guard_for("off", {}) is None
    assert isinstance(runaway.guard_for("restart", {"tol": 1e-8}), runaway.Guard)
    for key in runaway.USER_CHOICES:
        assert runaway.guard_for("restart", {key: "x"}) is None, key
        assert runaway.guard_for("restart", {f"ipopt.{key}": "x"}) is None, key


def _force(monkeypatch, solves: int = 1) -> None:
    """The first ``solves`` guards of a solve see a rising regularisation, whatever IPOPT's
    is, so each trips at iteration RISES - 1; later guards see IPOPT's own."""
    made: list[runaway.Guard] = []

    class Forced(runaway.Guard):
        def __init__(self) -> None:
            super().__init__()
            self.forced = len(made) < solves
            made.append(self)

        def __call__(self, iteration: int, regularisation: float) -> bool:
            if self.forced:
                regularisation = runaway.REGULARISATION * (1 + iteration)
            return super().__call__(iteration, regularisation)

    monkeypatch.setattr(runaway, "Guard", Forced)


@pytest.mark.parametrize("backend", GUARDED)
def test_a_runaway_is_solved_again_with_the_robust_options(backend, monkeypatch):
    direct = _problem(backend, [f"backend.options.{k}={v!r}".replace("'", '"')
                                for k, v in runaway.ROBUST.items()])
    want = direct.solve({"print_level": 0}).summary
    assert want["status"] == "optimal" and want["restarts"] == []
    _force(monkeypatch)
    s = _problem(backend).solve({"print_level": 0}).summary
    assert s["status"] == "optimal", s["return_status"]
    (r,) = s["restarts"]
    assert r["stopped_at"] == runaway.RISES - 1 and r["iterations"] == r["stopped_at"]
    assert r["options"] == runaway.ROBUST
    assert r["why"] == "runaway Hessian regularisation"
    # the second solve is the robust one from the same start: its iterates are the direct
    # solve's, and the answer counts both solves' iterations
    assert s["iterations"] == r["iterations"] + want["iterations"]
    assert s["cot"] == pytest.approx(want["cot"], rel=1e-9)


@pytest.mark.parametrize("backend", GUARDED)
def test_when_the_robust_solve_runs_away_too_the_answer_is_ipopts_own(backend, monkeypatch):
    want = _problem(backend, ['backend.runaway="off"']).solve({"print_level": 0}).summary
    _force(monkeypatch, solves=2)
    s = _problem(backend).solve({"print_level": 0}).summary
    assert s["status"] == want["status"] == "optimal", s["return_status"]
    first, second = s["restarts"]
    assert second["why"] == "the robust solve ran away too" and second["options"] == {}
    assert first["stopped_at"] == second["stopped_at"] == runaway.RISES - 1
    assert s["iterations"] == first["iterations"] + second["iterations"] + want["iterations"]
    assert s["cot"] == pytest.approx(want["cot"], rel=1e-9)


@pytest.mark.parametrize("backend", GUARDED)
def test_no_guard_when_it_is_off(backend, monkeypatch):
    _force(monkeypatch, solves=3)
    s = _problem(backend, ['backend.runaway="off"']).solve({"print_level": 0}).summary
    assert s["status"] == "optimal" and s["restarts"] == []


@pytest.mark.parametrize("backend", GUARDED)
def test_the_restart_keeps_within_max_iter(backend, monkeypatch):
    monkeypatch.setattr(runaway, "RISES", 3)
    _force(monkeypatch)
    s = _problem(backend).solve({"print_level": 0, "max_iter": 6}).summary
    assert s["status"] == "max_iterations" and s["iterations"] <= 6
    first = s["restarts"][0]
    assert first["iterations"] == first["stopped_at"] == 2


def test_the_guard_option_at_its_default_keeps_the_spec_hash():
    """Runs recorded before the guard existed keep their resume keys (Spec.hash)."""
    def spec(*extra):
        return validate(apply_overrides(read_toml("runs/paper/nominal.toml"), list(extra)))

    assert spec('backend.runaway="restart"').hash() == spec().hash()
    assert spec('backend.runaway="off"').hash() != spec().hash()


def test_the_console_names_each_restart(capsys):
    from pathlib import Path

    from climbopt.console import print_summary

    s = {"status": "optimal", "restarts": [
        {"why": "runaway Hessian regularisation", "iterations": 23, "options": runaway.ROBUST},
        {"why": "the robust solve ran away too", "iterations": 40, "options": {}}]}
    print_summary(s, Path("run"))
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("restarted")]
    assert lines == [
        "restarted     after 23 iterations (runaway Hessian regularisation), again with "
        "mumps_pivtol = 0.01, mu_strategy = adaptive",
        "restarted     after 40 iterations (the robust solve ran away too), again with the "
        "solver settings of the spec, unwatched"]


class _StopsAtTheHandBack(runaway.Guard):
    """The first guard stops the solve at its sixth call: on the NLP of the test below, the
    call IPOPT makes when its restoration phase (forced at the start) hands back."""

    made = 0

    def __init__(self) -> None:
        super().__init__()
        self.first, self.calls = _StopsAtTheHandBack.made == 0, 0
        _StopsAtTheHandBack.made += 1

    def __call__(self, iteration: int, regularisation: float) -> bool:
        self.calls += 1
        if self.first and self.calls == 6 and self.stopped_at is None:
            self.stopped_at = int(iteration)
        return self.stopped_at is not None


@pytest.mark.parametrize("backend", GUARDED)
def test_the_stop_is_numbered_as_ipopt_numbers_its_iterations(backend, monkeypatch):
    """IPOPT calls back once per iteration and once more when a restoration phase hands its
    iterate back, with the restoration's last number (cyipopt passes it; nlpsol does not, and
    the casadi backend counted the calls). A stop there is at IPOPT's iteration: a study point
    reported ``stopped_at`` 336 for a first solve of 327 iterations."""
    monkeypatch.setattr(runaway, "Guard", _StopsAtTheHandBack)
    _StopsAtTheHandBack.made = 0
    b = registry().get("backend", backend)()
    x = b.variable("x", 2, init=[0.5, 2.0])
    b.constraint(x[0] * x[0] + x[1] * x[1] - 4.0)
    b.constraint(x[0] * x[1] - 1.0)
    b.minimize(x[0] * x[0] - x[1] * x[1])
    res = b.solve({"print_level": 0, "start_with_resto": "yes"})
    assert res.status == "optimal", res.return_status
    (r,) = res.restarts
    assert r["iterations"] == 4  # 0, then the restoration's 1r - 4r; the hand-back is 4 again
    assert r["stopped_at"] == r["iterations"]
