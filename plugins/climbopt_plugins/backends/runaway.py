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
:data:`REGULARISATION` (an iteration with none at all inside it is a gap, passed over), it
counts those whose regularisation did not fall; :data:`RISES` of them
stop the solve, which is then solved again from the same start with :data:`ROBUST` in half of
what is left of ``max_iter`` (and of ``max_wall_time`` when the spec sets it), watched again.
Should that run away too, or end without a verdict, a third solve with the spec's own settings,
unwatched, in the rest, gives IPOPT's own answer (:func:`guarded`). A falling value is IPOPT
healing: after a spike it tries a third of the last value first, and when that suffices the
need shrinks. Measured (2026-12-24) on the test suite's 291 solves, no run had more than 5
counted iterations, while the longest run of large values was 19 (a spike to 2.5e8 healing over
11 iterations, then hovering at 1e3 - 3e4), and single values reached 1.3e13, whose decay alone
would take 21 iterations to fall below 1e3; with the gaps passed over, the 206 solves of the
suite's own process (traced again) still count 5 at most. The runaways count 10 at iteration
23 (shooting, 8 substeps), 25 (16 substeps) and 42 (Legendre collocation, 4 intervals a piece),
and go on for hundreds. On the main job's solves the regularisation never exceeded 40.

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
#: the share of what is left of the budget that the robust solve gets; the rest stays for
#: IPOPT's own solve should the robust one end without a verdict
ROBUST_SHARE = 0.5
#: the statuses of a robust solve that are no answer, so IPOPT's own solve follows
UNANSWERED = ("max_iterations", "failed")
#: IPOPT options whose presence says the user chose the linear algebra themselves
USER_CHOICES = ("mumps_pivtol", "mu_strategy", "linear_solver", "hessian_approximation")


class Guard:
    """Watches one solve's Hessian regularisation; called once per IPOPT iteration, it returns
    True when the solve should stop.

    A *run* is a stretch of consecutive iterations at or above :data:`REGULARISATION`. Within a
    run, an iteration whose regularisation is lower than the one before is a healing step (IPOPT
    tries a third of the last value first, and it sufficed): it neither counts nor ends the run.
    An iteration with no regularisation at all (IPOPT prints ``-``; at 16 substeps they come
    singly between values of 1e12 - 1e14, around its restoration phases) is a gap: it is passed
    over, so it neither counts nor ends the run. Every other iteration of the run counts;
    :data:`RISES` of them stop the solve."""

    def __init__(self) -> None:
        self.rises = 0  # counted iterations of the current run
        self.most = 0  # the most of any run
        self.last = 0.0
        self.largest = 0.0
        self.stopped_at: int | None = None

    def __call__(self, iteration: int, regularisation: float) -> bool:
        if regularisation == 0.0 and self.rises and self.stopped_at is None:
            return False  # no regularisation at all inside a run: a gap, not a healing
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
    """``solve_once(guard, extra)`` watched by ``guard``. A runaway is solved again from the
    same start with ``extra`` = :data:`ROBUST`, watched by a fresh guard, in
    :data:`ROBUST_SHARE` of what is left of the budget: of the iterations left of ``max_iter``
    and, when the spec sets IPOPT's ``max_wall_time``, of the seconds left of it (so a study's
    time budget bounds all the solves together). If that solve runs away too, or ends without a
    verdict (:data:`UNANSWERED`: it stalled in another way, say with its dual infeasibility
    growing at a small regularisation, which the guard does not see), the robust options did
    not help here: the problem is solved a third time with IPOPT's own settings, unwatched, in
    all that is left, so the answer is the one IPOPT alone gives when it gives one in that
    budget. The last result, with every solve's iterations and seconds, is the answer."""
    first = solve_once(guard, {})
    if guard is None or guard.stopped_at is None:
        return first
    done, records = [first], []

    def budget() -> tuple[int, float]:  # iterations and seconds left (inf: no time budget)
        return (int(max_iter) - sum(r.iterations for r in done),
                float("inf") if max_wall_time is None
                else float(max_wall_time) - sum(r.solve_seconds for r in done))

    def left(share: float = 1.0) -> dict[str, Any]:
        its, seconds = budget()
        out: dict[str, Any] = {"max_iter": max(int(its * share), 1)}
        if max_wall_time is not None:
            out["max_wall_time"] = max(seconds * share, 1.0)
        return out

    def record(why: str, g: Guard, options: dict[str, Any]) -> dict[str, Any]:
        return {"why": why, "stopped_at": g.stopped_at, "iterations": done[-1].iterations,
                "seconds": done[-1].solve_seconds, "largest_regularisation": g.largest,
                "options": options}

    records.append(record("runaway Hessian regularisation", guard, dict(ROBUST)))
    again = Guard()
    done.append(solve_once(again, {**ROBUST, **left(ROBUST_SHARE)}))
    why = ("the robust solve ran away too" if again.stopped_at is not None
           else f"the robust solve ended {done[-1].status} in its share of the budget"
           if done[-1].status in UNANSWERED else None)
    its, seconds = budget()
    if why is not None and its >= 1 and seconds >= 1.0:
        records.append(record(why, again, {}))
        done.append(solve_once(None, left()))
    last = done[-1]
    return replace(last, iterations=sum(r.iterations for r in done),
                   solve_seconds=sum(r.solve_seconds for r in done),
                   restarts=records)
