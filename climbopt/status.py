"""Solve statuses and exit codes (CONVENTIONS.md)."""

from __future__ import annotations

STATUSES = ("optimal", "infeasible", "max_iterations", "failed", "killed")

_IPOPT = {
    "Solve_Succeeded": ("optimal", False),
    "Solved_To_Acceptable_Level": ("optimal", True),
    "Infeasible_Problem_Detected": ("infeasible", False),
    "Restoration_Failed": ("infeasible", False),
    "Not_Enough_Degrees_Of_Freedom": ("infeasible", False),
    "Maximum_Iterations_Exceeded": ("max_iterations", False),
    "Maximum_CpuTime_Exceeded": ("max_iterations", False),
}


def from_ipopt(return_status: str) -> tuple[str, bool]:
    """(status, acceptable) of an IPOPT return status; anything unknown is ``failed``."""
    return _IPOPT.get(return_status, ("failed", False))


def exit_code(status: str) -> int:
    """0 for optimal, 3 for any other status (2 is for bad input, before any solve)."""
    return 0 if status == "optimal" else 3
