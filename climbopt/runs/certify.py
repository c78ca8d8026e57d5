"""Certified answers: an optimum checked along its re-simulated motion, the state resolution
refined where it is not accurate enough (``[accuracy] certify = true``; docs/accuracy.md).

Each level solves the NLP, then re-simulates every segment from the NLP's own start node with
that segment's torque (CVODES, ``samples`` points per segment) and measures, per segment: the
body position and joint-rate errors at the segment's end against the NLP's end node, the power
|tau_i qd_i| along the motion against its bound, the contact forces (eq. 10) along the motion
against their bounds, and the depth into the wall of every shape the phase keeps out of it. A
segment over any tolerance gets the transcription's next finer state resolution
(``Transcription.refined``: collocation doubles its intervals, multiple shooting its
substeps); the torque pieces, i.e. the problem, never change. The next level starts from the
previous optimum moved onto the finer NLP (``climbopt.nlp.guess.interpolate_point``). It stops
when every segment holds its tolerances (``certified``) or after ``max_levels`` refinements.

An answer that misses its tolerances keeps its solver status (so its exit code) and says
``certified: false`` with the segments and figures that missed.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from climbopt.nlp.guess import interpolate_point
from climbopt.problem.spec import AccuracySpec, Spec
from climbopt.runs.bounds import actuator_power, force_excess_samples, power_load
from climbopt.runs.problem import Problem
from climbopt.runs.solution import Solution
from climbopt.runs.verify import segment_motion

#: what level 0's summary says that the certified answer keeps: the guesses tried and kept
KEPT = ("guesses", "guess", "multistart_seconds")

#: the figures a segment is checked on, each against the [accuracy] key of the same name
FIGURES = ("body", "joint_rate", "power", "force", "wall")


@dataclass(frozen=True)
class SegmentCheck:
    """One segment's accuracy figures (SI; ``power`` relative to its bound, > 0 above it), and
    where in the segment (0 its start, 1 its end) the power and the force came closest to or
    went furthest beyond their bounds."""

    phase: str
    seg: int
    body: float
    joint_rate: float
    power: float
    force: float
    wall: float
    power_where: float = 0.0
    force_where: float = 0.0

    def misses(self, acc: AccuracySpec) -> list[str]:
        """The figures over their tolerances."""
        return [k for k in FIGURES if getattr(self, k) > getattr(acc, k)]


def check(problem: Problem, sol: Solution, acc: AccuracySpec) -> list[SegmentCheck]:
    """Every segment's figures along its own re-simulated motion."""
    from climbopt.runs.extract import solution_model

    ocp, model = problem.ocp, solution_model(problem.model, sol.summary)
    lim = problem.spec.limits
    out = []
    for mo in segment_motion(model, sol, ocp.phases, acc.samples):
        ph = ocp.phases[mo["phase"]]
        q, qd, u = mo["q"], mo["qd"], mo["tau"]
        load = power_load(lim, actuator_power(model, lim.power_at, qd, u))
        power = float(load.max()) / lim.power_max - 1.0
        span = max(len(load) - 1, 1)
        force, force_where = 0.0, 0.0
        if ph.contacts:
            lam = np.array([model.contact_forces(a, b, u, ph.contacts) for a, b in zip(q, qd)])
            ex = force_excess_samples(ocp, ph.contacts, lam)
            force, force_where = float(ex.max()), float(np.argmax(ex)) / span
        wall = 0.0
        if ph.clearance:
            fn = model.sym.clearance(ph.clearance)
            x = np.asarray(fn.map(q.shape[0])(q.T, model._p))
            wall = max(0.0, -float(x.min()))
        out.append(SegmentCheck(ph.name, mo["seg"], mo["body"], mo["joint_rate"], power,
                                max(force, 0.0), wall, float(np.argmax(load)) / span,
                                force_where))
    return out


def certify(spec: Spec, options: dict[str, Any] | None = None, warm_start=None,
            problem: Problem | None = None) -> tuple[Problem, Solution]:
    """Solve ``spec``, check, refine and re-solve until certified or out of levels; the last
    level's problem and solution, its summary with ``certified``, ``refinement`` (one entry a
    level) and ``accuracy`` (the worst figures and the segments that missed)."""
    acc = spec.accuracy
    options = dict(options or {})
    problem = problem or Problem(spec)
    t0 = time.perf_counter()
    sol = problem.solve(options, warm_start=warm_start)
    # the best-of-guesses record of level 0 (initial_guess.strategy = "best") stays the answer's
    kept = {k: sol.summary[k] for k in KEPT if k in sol.summary}
    history: list[dict[str, Any]] = []
    certified, missed, checks, recheck = False, [], [], False
    for level in range(acc.max_levels + 1):
        s = sol.summary
        entry = {"level": level, "status": s["status"], "cot": s["cot"],
                 "iterations": s["iterations"], "n_variables": s["n_variables"],
                 "refined_segments": len(problem.refine), "seconds": time.perf_counter() - t0,
                 "restarts": len(s.get("restarts") or [])}
        tries = s.get("level_attempts", [])
        if tries:  # every iteration of the level, the nearby start's included
            entry.update(iterations=sum(a["iterations"] for a in tries),
                         starts="+".join(a["start"] for a in tries))
        if recheck:
            entry["recheck"] = True
        if s["status"] != "optimal":
            history.append(entry)
            checks = []
            if (level == 0 and acc.recheck and s["status"] == "infeasible"
                    and acc.max_levels > 0):
                t0 = time.perf_counter()
                problem, sol = recheck_finer(spec, problem, sol, options)
                recheck = problem.refine != {}
                if recheck:
                    continue
            break
        recheck = False
        checks = check(problem, sol, acc)
        missed = [(c, c.misses(acc)) for c in checks if c.misses(acc)]
        entry.update(worst(checks), missed=len(missed))
        history.append(entry)
        if not missed:
            certified = True
            break
        refine = dict(problem.refine)
        index = {ph.name: i for i, ph in enumerate(problem.ocp.phases)}
        stages = {(s_.phase, s_.seg): s_ for s_ in problem.structure.segments()}
        for c, _ in missed:
            key = (index[c.phase], c.seg)
            finer = problem.transcription.refined(stages[key].resolution)
            if finer is not None:
                refine[key] = finer
        if level == acc.max_levels or refine == problem.refine:
            break
        finer_problem = Problem(spec, refine)
        x0 = interpolate_point(problem.structure, sol.arrays["nlp_x"], finer_problem.structure)
        t0 = time.perf_counter()
        sol = solve_level(finer_problem, x0, options,
                          cap=max(NEARBY_CAP_MIN, history[0]["iterations"] // 2))
        problem = finer_problem
    sol.summary.update(
        **kept, certified=certified, refinement=history,
        accuracy={"tolerances": asdict(acc), **(worst(checks) if checks else {}),
                  "missed": [{"segment": f"{c.phase}/{c.seg}", "over": over}
                             for c, over in missed],
                  "segments": [{"segment": f"{c.phase}/{c.seg}",
                                **{k: v for k, v in asdict(c).items()
                                   if k not in ("phase", "seg")}} for c in checks]})
    return problem, sol


def recheck_finer(spec: Spec, problem: Problem, sol: Solution,
                  options: dict[str, Any]) -> tuple[Problem, Solution]:
    """An infeasible verdict re-checked (``accuracy.recheck``): the same NLP with every segment
    at the transcription's next finer state resolution, solved cold from the guess level 0
    kept (IPOPT's infeasibility is local, and a coarse state resolution can make a feasible
    task look infeasible). Returns the finer problem and its solution, or the inputs when no
    segment can be refined."""
    from dataclasses import replace

    refine = {}
    for s_ in problem.structure.segments():
        finer = problem.transcription.refined(s_.resolution)
        if finer is not None:
            refine[(s_.phase, s_.seg)] = finer
    if not refine:
        return problem, sol
    guess = sol.summary.get("guess") or spec.initial_guess.strategy
    one = replace(spec, initial_guess=replace(spec.initial_guess, strategy=guess))
    finer_problem = Problem(one, refine)
    return finer_problem, finer_problem.solve(options)


#: the fewest iterations a refinement level gets from the nearby start before the fallback
NEARBY_CAP_MIN = 60


def solve_level(problem: Problem, x0, options: dict[str, Any], cap: int) -> Solution:
    """One refinement level from ``x0``, the previous optimum moved onto its NLP: first with
    the backend's nearby start (a small first barrier), at most ``cap`` iterations; if that
    does not reach an optimum, again from ``x0`` with the solver's own barrier. Neither start
    wins everywhere (docs/accuracy.md, "Refining from the coarser level"): the nearby start
    converged in 48 iterations where the plain one took 415 (dy = 40 mm), the plain one in 33
    where the nearby one took 172 (the nominal climb). The summary's ``level_attempts`` lists
    both (start, status, iterations, seconds)."""
    near = problem.backend.nearby_start()
    attempts = []
    sol = None
    for start, opts in (("nearby", {**options, **near, "max_iter": cap}), ("plain", options)):
        if start == "nearby" and not near:
            continue
        sol = problem.solve(opts, warm_start={"x": x0})
        s = sol.summary
        attempts.append({"start": start, "status": s["status"], "iterations": s["iterations"],
                         "seconds": s["solve_seconds"]})
        if s["status"] == "optimal":
            break
    sol.summary["level_attempts"] = attempts
    return sol


def worst(checks: list[SegmentCheck]) -> dict[str, float]:
    """The worst figure of each kind over the segments."""
    return {k: max((getattr(c, k) for c in checks), default=0.0) for k in FIGURES}
