"""Solve statuses and exit codes, the same for every solver.

Every solver plugin maps its own return codes onto ``STATUSES``; the IPOPT and fatrop mappings
live beside the backends that drive those solvers."""

from __future__ import annotations

STATUSES = ("optimal", "infeasible", "max_iterations", "failed", "killed")


def exit_code(status: str) -> int:
    """0 for optimal, 3 for any other status (2 is for bad input, before any solve)."""
    return 0 if status == "optimal" else 3
