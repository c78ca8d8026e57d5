"""What a backend's ``solve`` returns: primal values, multipliers, status and statistics."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class BackendResult:
    status: str  # one of climbopt.nlp.status.STATUSES
    return_status: str  # the solver's own word
    acceptable: bool
    iterations: int
    solve_seconds: float
    objective: float
    x: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    n_variables: int
    n_constraints: int
    stats: dict[str, Any] = field(default_factory=dict)
    evaluate: Callable[[list[Any]], list[np.ndarray]] | None = None
    message: str = ""
    #: solves the backend stopped and ran again within this call, before this answer (each a
    #: dict: ``why``, ``stopped_at`` iteration, ``options`` of the solve that followed, ...);
    #: ``iterations`` and ``solve_seconds`` count them too
    restarts: list[dict[str, Any]] = field(default_factory=list)

    def values(self, exprs: list[Any]) -> list[np.ndarray]:
        """Numeric values of backend expressions at the solution."""
        return self.evaluate(exprs)
