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
instead (:class:`Guard`): within a run of iterations whose regularisation is at least
:data:`REGULARISATION`, it counts those whose regularisation did not fall; :data:`RISES` of them
stop the solve, which is then solved again from the same start with :data:`ROBUST` in what is
left of ``max_iter`` (and of ``max_wall_time`` when the spec sets it). A falling value is IPOPT
healing: after a spike it tries a third of the last value first, and when that suffices the
need shrinks. Measured (2026-12-24) on the test suite's 291 solves, no run had more than 5
counted iterations, while the longest run of large values was 19 (a spike to 2.5e8 healing over
11 iterations, then hovering at 1e3 - 3e4), and single values reached 1.3e13, whose decay alone
would take 21 iterations to fall below 1e3. The runaways count 10 at iteration 23 (shooting, 8
substeps) and 62 (Legendre collocation, 4 intervals a piece), and go on for hundreds. On the
main job's solves the regularisation never exceeded 40.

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
#: the iterations of one run at or above :data:`REGULARISATION` whose regularisation did not fall
#: that make a runaway
RISES = 10
#: IPOPT options whose presence says the user chose the linear algebra themselves
USER_CHOICES = ("mumps_pivtol", "mu_strategy", "linear_solver", "hessian_approximation")


class Guard:
    """Watches one solve's Hessian regularisation; called once per IPOPT iteration, it returns
    True when the solve should stop.

    A *run* is a stretch of consecutive iterations at or above :data:`REGULARISATION`. Within a
    run, an iteration whose regularisation is lower than the one before is a healing step (IPOPT
    tries a third of the last value first, and it sufficed): it neither counts nor ends the run.
    Every other iteration of the run counts; :data:`RISES` of them stop the solve."""

    def __init__(self) -> None:
        self.rises = 0  # counted iterations of the current run
        self.most = 0  # the most of any run
        self.last = 0.0
        self.largest = 0.0
        self.stopped_at: int | None = None

    def __call__(self, iteration: int, regularisation: float) -> bool:
        if regularisation >= REGULARISATION:
            self.rises += regularisation >= self.last
        else:
            self.rises = 0
        self.last = regularisation
        self.largest = max(self.largest, regularisation)
        self.most = max(self.most, self.rises)
        if self.rises >= RISES and self.stopped_at is None:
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
            guard: Guard | None, max_iter: int,
            max_wall_time: float | None = None) -> BackendResult:
    """``solve_once(guard, extra)`` watched by ``guard``; a runaway is solved again with
    ``extra`` = :data:`ROBUST` and what is left of the budget: the iterations left of
    ``max_iter`` and, when the spec sets IPOPT's ``max_wall_time``, the seconds left of it (so
    a study's time budget bounds both solves together). The second result, with both solves'
    iterations and seconds, is the answer."""
    first = solve_once(guard, {})
    if guard is None or guard.stopped_at is None:
        return first
    extra: dict[str, Any] = {**ROBUST, "max_iter": max(int(max_iter) - first.iterations, 1)}
    if max_wall_time is not None:
        extra["max_wall_time"] = max(float(max_wall_time) - first.solve_seconds, 1.0)
    second = solve_once(None, extra)
    record = {"why": "runaway Hessian regularisation", "stopped_at": guard.stopped_at,
              "iterations": first.iterations, "seconds": first.solve_seconds,
              "largest_regularisation": guard.largest,
              "options": dict(ROBUST)}
    return replace(second, iterations=first.iterations + second.iterations,
                   solve_seconds=first.solve_seconds + second.solve_seconds,
                   restarts=[*first.restarts, record, *second.restarts])
