"""The main job's climb with multiple shooting at 8 substeps on every torque piece, from the
cold guess (docs/accuracy.md, "Found on the nominal climb: MUMPS's pivot tolerance"). With
IPOPT's default pivoting the solve stalled for more than 800 iterations, its Hessian
regularised by 10 - 10^4 at each step; with ``mumps_pivtol = 0.01`` and the adaptive barrier
it converges in fewer iterations than the 2-substep cold solve. At the defaults the runaway
guard (docs/backends.md, "The runaway guard") finds the crawl and switches to those options.
Slow: solves of a 10,203-variable NLP (about 15 s each on the 2-core machine)."""

from __future__ import annotations

import pytest

from climbopt.problem.resolve import validate
from climbopt.problem.spec import apply_overrides, read_toml
from climbopt.runs.problem import Problem
from climbopt.studies.compare import pair_data

FINE = ["accuracy.mesh=paper", "initial_guess.strategy=default", "transcription.substeps=8",
        "backend.options.mumps_pivtol=0.01", 'backend.options.mu_strategy="adaptive"']


@pytest.mark.slow
def test_nominal_shooting_at_8_substeps_converges_cold_with_stable_pivoting_and_adaptive_mu():
    data = pair_data(read_toml("runs/nominal.toml"), "multiple_shooting", "casadi")
    problem = Problem(validate(apply_overrides(data, FINE)))
    s = problem.solve({"print_level": 0, "max_iter": 400}).summary
    assert s["status"] == "optimal", (s["return_status"], s["iterations"])
    # measured 149 here
    assert s["iterations"] <= 200
    assert s["cot"] == pytest.approx(1.776, abs=0.01)


@pytest.mark.slow
def test_nominal_shooting_at_8_substeps_is_restarted_by_the_runaway_guard():
    """At the defaults the backend's runaway guard (docs/backends.md) stops the solve IPOPT's
    default pivoting would have crawled through (800 iterations, not converged) and solves it
    again with the robust options: measured 23 + 149 iterations."""
    data = pair_data(read_toml("runs/nominal.toml"), "multiple_shooting", "casadi")
    problem = Problem(validate(apply_overrides(data, FINE[:3])))
    s = problem.solve({"print_level": 0, "max_iter": 400}).summary
    assert s["status"] == "optimal", (s["return_status"], s["iterations"])
    (r,) = s["restarts"]
    assert r["why"] == "runaway Hessian regularisation" and r["iterations"] <= 40
    assert s["iterations"] <= 200
    assert s["cot"] == pytest.approx(1.776, abs=0.01)
