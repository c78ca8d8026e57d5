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


_FATROP = {
    "SOLVER_RET_SUCCESS": "optimal",
    "SOLVER_RET_LIMITED": "max_iterations",
    "SOLVER_RET_INFEASIBLE": "infeasible",
}


def from_fatrop(unified_return_status: str, return_status=None) -> tuple[str, str]:
    """(status, return_status text) of a fatrop solve through CasADi: the unified status
    SOLVER_RET_SUCCESS -> optimal, SOLVER_RET_LIMITED (max_iter) -> max_iterations,
    SOLVER_RET_INFEASIBLE -> infeasible, fatrop's return code 1 (max_iter reached, restoration
    iterations included; CasADi reports it as SOLVER_RET_UNKNOWN) -> max_iterations, anything
    else -> failed. fatrop has no acceptable level.
    The text keeps fatrop's own return code, e.g. ``fatrop:0 (SOLVER_RET_SUCCESS)``."""
    status = _FATROP.get(unified_return_status, "failed")
    if status == "failed" and return_status == 1:  # fatrop's code 1: max_iter reached
        status = "max_iterations"
    return status, f"fatrop:{return_status} ({unified_return_status or 'unknown'})"
