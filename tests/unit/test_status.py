"""climbopt.nlp.status: the statuses every solver maps onto, and the exit codes of a solve."""

from __future__ import annotations

from climbopt.nlp.status import STATUSES, exit_code


def test_statuses():
    assert STATUSES == ("optimal", "infeasible", "max_iterations", "failed", "killed")


def test_exit_codes():
    """0 for optimal, 3 for every other status; never 2 (bad input, before any solve)."""
    assert exit_code("optimal") == 0
    for status in STATUSES[1:]:
        assert exit_code(status) == 3, status
    assert exit_code("something new") == 3  # anything not optimal is not a success


def test_ipopt_time_limits_are_out_of_budget():
    """IPOPT's CPU and wall-clock limits end a solve like its iteration limit: no solution within
    the budget (``max_iterations``), not a failure to re-run."""
    from climbopt_plugins.backends.ipopt import from_ipopt

    for rs in ("Maximum_Iterations_Exceeded", "Maximum_CpuTime_Exceeded",
               "Maximum_WallTime_Exceeded"):
        assert from_ipopt(rs) == ("max_iterations", False), rs
