"""The runaway guard of the backends that drive IPOPT (``backend.runaway``; docs/backends.md,
"The runaway guard").

At a uniformly fine state resolution, solved cold, IPOPT with its default linear-solver settings
can crawl for hundreds of iterations: on the nominal climb with multiple shooting at 8 substeps
per torque piece the dual infeasibility grew to 2.5e11 and the run stopped at 800 iterations.
Its signature shows from the first iteration: IPOPT regularised the Hessian of the Lagrangian
by 1e4 to 1e9 at every step, although the reduced Hessian's eigenvalues at a crawl point ran
from -0.011 to 385 (so a regularisation of about 0.01 would have fixed the inertia). MUMPS,
at its default pivot tolerance of 1e-6, misjudges the inertia. With ``mumps_pivtol = 0.01``
and ``mu_strategy = "adaptive"`` (:data:`ROBUST`) the same solve converged in 149 iterations.

Those options are not the defaults, because on the problems that converge without them they
move the optimum (the certified main job: CoT 3.777 against 3.636). So the guard watches
instead. A solve whose regularisation is at least :data:`REGULARISATION` in :data:`RUN`
consecutive iterations is stopped, then solved again from the same start with :data:`ROBUST`
in the iterations left of ``max_iter``. Measured (2026-12-24) on the solves of the test suite
(291 of them, optimal or infeasible, none stalled), the longest such run was 10, and 272 had
none. On the main job's solves (guesses and refinement levels) the regularisation never
exceeded 40. The runaways had one from the first iteration (shooting, 8 substeps) or from the
22nd (Legendre collocation, 4 intervals a piece) to the end, hundreds of iterations long.

The guard stands aside when the spec sets the linear solver, its pivot tolerance, the barrier
strategy or a quasi-Newton Hessian itself (those are the user's choices, and the regularisation
means something else under L-BFGS). The result's ``restarts`` (the summary's) says where the first
solve was stopped and what the second used; ``iterations`` and ``solve_seconds`` count both.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import replace
from typing import Any

from climbopt.nlp.result import BackendResult

#: what a runaway solve is solved again with
ROBUST: dict[str, Any] = {"mumps_pivtol": 0.01, "mu_strategy": "adaptive"}
#: the Hessian regularisation (IPOPT's lg(rg) column, unlogged) that counts towards a runaway
REGULARISATION = 1e3
#: the consecutive iterations at or above :data:`REGULARISATION` that make a runaway
RUN = 20
#: IPOPT options whose presence says the user chose the linear algebra themselves
USER_CHOICES = ("mumps_pivtol", "mu_strategy", "linear_solver", "hessian_approximation")


class Guard:
    """Counts the consecutive iterations at or above :data:`REGULARISATION`; called once per
    IPOPT iteration, it returns True when the solve should stop."""

    def __init__(self) -> None:
        self.run = 0
        self.longest = 0
        self.largest = 0.0
        self.stopped_at: int | None = None

    def __call__(self, iteration: int, regularisation: float) -> bool:
        self.run = self.run + 1 if regularisation >= REGULARISATION else 0
        self.largest = max(self.largest, regularisation)
        self.longest = max(self.longest, self.run)
        if self.run >= RUN and self.stopped_at is None:
            self.stopped_at = int(iteration)
        return self.stopped_at is not None


def guard_for(mode: str, ipopt_options: Mapping[str, Any]) -> Guard | None:
    """A fresh guard for one solve with ``ipopt_options`` (IPOPT's own keys, merged), or None
    when the mode is ``off`` or the options already choose the linear algebra."""
    if mode == "off":
        return None
    keys = {str(k).removeprefix("ipopt.") for k in ipopt_options}
    return None if keys & set(USER_CHOICES) else Guard()


def guarded(solve_once: Callable[[Guard | None, dict[str, Any]], BackendResult],
            guard: Guard | None, max_iter: int) -> BackendResult:
    """``solve_once(guard, extra)`` watched by ``guard``; a runaway is solved again with
    ``extra`` = :data:`ROBUST` and the iterations left of ``max_iter``. The second result,
    with both solves' iterations and seconds, is the answer."""
    first = solve_once(guard, {})
    if guard is None or guard.stopped_at is None:
        return first
    left = max(int(max_iter) - first.iterations, 1)
    second = solve_once(None, {**ROBUST, "max_iter": left})
    record = {"why": "runaway Hessian regularisation", "stopped_at": guard.stopped_at,
              "iterations": first.iterations, "seconds": first.solve_seconds,
              "largest_regularisation": guard.largest,
              "options": dict(ROBUST)}
    return replace(second, iterations=first.iterations + second.iterations,
                   solve_seconds=first.solve_seconds + second.solve_seconds,
                   restarts=[*first.restarts, record, *second.restarts])
