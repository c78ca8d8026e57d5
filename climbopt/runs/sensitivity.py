"""The optimum's sensitivity to every parameter and limit, from the solved NLP (no re-solves).

For an optimum x* with multipliers lam of the NLP min f(x; p) s.t. lbg(p) <= g(x; p) <= ubg(p),
lbx(p) <= x <= ubx(p), the envelope theorem (first-order parametric sensitivity, e.g.
Fiacco 1976) gives

    dJ*/dp = d/dp [ f(x*; p) + lam_g^T (g(x*; p) - b_g(p)) + lam_x^T (x* - b_x(p)) ]

with x* and lam held fixed, b the bound each multiplier's sign says is active (the upper one
for lam > 0). The bracket is the backend's :meth:`~climbopt.plugin.interfaces.Backend.lagrangian`.
Every way a parameter enters the problem counts, whatever the core does with it: the dynamics
(M, f_cg, J take p symbolically), the start and end pose (solved from the parameters), the
total mass and gravity in the CoT's denominator, the limits' bounds. So the derivative is
taken of that bracket over NLPs rebuilt at p +- h (central differences of a smooth function at
a fixed point; builds, no solves), with the NLP's state resolution kept. Valid while the active
set does not change; docs/design.md, "Sensitivities".

The CoT's own derivative equals the objective's when the objective is the CoT; otherwise it is
taken through the solution's own derivative dx*/dp, from the KKT system at the optimum
(:mod:`climbopt.runs.kkt`), with the same rebuilds.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from climbopt.errors import SpecError
from climbopt.problem.spec import Spec

#: relative step of the central difference (of a smooth function: truncation ~ h^2)
REL_STEP = 1e-4
#: the step's floor by unit, where the value is 0 (an undamped joint, a zero pitch)
FLOOR = {"m": 1e-3, "rad": 1e-2, "N m s/rad": 1e-5}


@dataclass(frozen=True)
class Parameter:
    """One quantity the optimum depends on: its key (``params.l_tail``, ``limits.power_max``,
    ``task.jump_height``, ``pose.body_x``), SI value and unit, and how to set it in a spec."""

    key: str
    value: float
    unit: str
    set: Callable[[Spec, float], Spec]


def _set(section: str, name: str) -> Callable[[Spec, float], Spec]:
    def apply(spec: Spec, v: float) -> Spec:
        return dataclasses.replace(spec, **{section: dataclasses.replace(
            getattr(spec, section), **{name: v})})
    return apply


def _set_param(name: str) -> Callable[[Spec, float], Spec]:
    def apply(spec: Spec, v: float) -> Spec:
        m = spec.morphology
        return dataclasses.replace(spec, morphology=dataclasses.replace(
            m, params={**m.params, name: v}))
    return apply


def _set_pose(name: str, defaults: dict[str, float]) -> Callable[[Spec, float], Spec]:
    def apply(spec: Spec, v: float) -> Spec:
        m = spec.morphology
        return dataclasses.replace(spec, morphology=dataclasses.replace(
            m, pose={**defaults, **(m.pose or {}), name: v}))
    return apply


def parameters(spec: Spec, model) -> list[Parameter]:
    """What a run's sensitivities are taken to: every morphology parameter, the start pose's
    parameters (when the pose is solved from them), torque_max, power_max, the jump height and
    the stride time (when it is given, not chosen). A design variable ([design]) is chosen,
    not given: it is left out (its dJ*/dp is 0 at an interior optimum)."""
    morph = model.morph
    free = set(spec.design.names) if spec.design is not None else set()
    out = [Parameter(f"params.{k}", model.params[k], morph.params[k].unit, _set_param(k))
           for k in morph.params if k not in free]
    pose_params = getattr(morph, "pose_params", None) or {}
    if not isinstance(spec.morphology.pose, tuple):
        defaults = {k: float(p.value) for k, p in pose_params.items()}
        given = spec.morphology.pose or {}
        out += [Parameter(f"pose.{k}", float(given.get(k, defaults[k])), p.unit,
                          _set_pose(k, defaults)) for k, p in pose_params.items()]
    lim, task = spec.limits, spec.task
    out += [Parameter("limits.torque_max", lim.torque_max, "N m", _set("limits", "torque_max")),
            Parameter("limits.power_max", lim.power_max, "W", _set("limits", "power_max")),
            Parameter("task.jump_height", task.jump_height, "m", _set("task", "jump_height"))]
    if not task.free_time:
        out.append(Parameter("task.stride_time", task.stride_time, "s",
                             _set("task", "stride_time")))
    return out


def step(par: Parameter) -> float:
    return REL_STEP * (abs(par.value) if par.value else FLOOR.get(par.unit, 1.0))


def _rebuilt(problem, par: Parameter, v: float):
    """``problem``'s NLP rebuilt with ``par`` at ``v`` (its state resolution kept)."""
    from climbopt.runs.problem import Problem

    return Problem(par.set(problem.spec, v), problem.refine)


def _derivative(problem, par: Parameter, h: float, base: float, point, kkt=None
                ) -> tuple[float, bool, float | None]:
    """dJ*/dp by a central difference of the Lagrangian at the fixed ``point``; forward from
    the optimum where p - h is not allowed (r - h < 0). With ``kkt`` (a factorised
    :class:`climbopt.runs.kkt.KKT`) also dCoT*/dp through dx*/dp, from the same rebuilds."""
    from climbopt.runs.kkt import parts_at

    x, _, lam_g = point
    up_p = _rebuilt(problem, par, par.value + h)
    up = up_p.backend.lagrangian(*point)
    up_parts = parts_at(up_p, x, lam_g) if kkt is not None else None
    try:
        down_p = _rebuilt(problem, par, par.value - h)
    except SpecError:
        dcot = kkt.dcot(up_parts, kkt.base, h) if kkt is not None else None
        return (up - base) / h, True, dcot
    down = down_p.backend.lagrangian(*point)
    dcot = (kkt.dcot(up_parts, parts_at(down_p, x, lam_g), h) if kkt is not None else None)
    return (up - down) / (2 * h), False, dcot


def _envelope(spec: Spec, refine, key: str, h: float, base: float, point
              ) -> tuple[float, bool, None]:
    """Worker: :func:`_derivative` without the KKT route, for the parameter ``key`` of
    ``spec``'s NLP at the state resolution ``refine`` (plain data in and out)."""
    from types import SimpleNamespace

    from climbopt.problem.resolve import resolve

    par = next(p for p in parameters(spec, resolve(spec).model) if p.key == key)
    return _derivative(SimpleNamespace(spec=spec, refine=refine), par, h, base, point)


#: rebuilds estimated to take less than this (s) in one process stay there: a worker process
#: starts in a few seconds (imports, the model), which small NLPs do not repay
PARALLEL_FROM = 15.0


def _workers(n: int, build_seconds: float) -> int:
    """Processes for ``n`` independent derivatives (2 n rebuilds of about ``build_seconds``
    each): ``CLIMBOPT_SENSITIVITY_WORKERS`` where it is set; else the cores, but one inside a
    worker of a sweep or multi-start (its siblings have the other cores), and one where the
    rebuilds would take less than PARALLEL_FROM serially."""
    import os

    given = os.environ.get("CLIMBOPT_SENSITIVITY_WORKERS", "").strip()
    if given:  # the user's choice (a cluster node's share of cores, a test)
        if not given.isdigit() or int(given) < 1:
            raise SpecError("CLIMBOPT_SENSITIVITY_WORKERS", f"must be a whole number >= 1; "
                            f"got {given!r}")
        return min(n, int(given))
    if os.environ.get("CLIMBOPT_WORKER") or 2 * n * build_seconds < PARALLEL_FROM:
        return 1
    return max(1, min(n, os.cpu_count() or 1))


def _all_derivatives(problem, pars: list[Parameter], base: float, point, factor,
                     workers: int) -> list[Any]:
    """(dJ*/dp, one-sided, dCoT*/dp) or the exception, for each parameter, in order. Without
    the KKT route the rebuilds run in ``workers`` processes: each parameter's two rebuilds are
    independent of the others'."""
    if factor is not None or workers <= 1:
        out: list[Any] = []
        for par in pars:
            try:
                out.append(_derivative(problem, par, step(par), base, point, factor))
            except (SpecError, ValueError) as exc:
                out.append(exc)
        return out
    from concurrent.futures import FIRST_COMPLETED, wait

    from climbopt.studies.executor import LocalExecutor

    results: list[Any] = [None] * len(pars)
    todo = list(enumerate(pars))
    ex = LocalExecutor(workers)
    running: dict[Any, int] = {}
    try:  # no more jobs than workers at a time: nothing waits in loky's queue when killed
        while todo or running:
            while todo and len(running) < workers:
                i, par = todo.pop(0)
                running[ex.submit(_envelope, problem.spec, problem.refine, par.key, step(par),
                                  base, point)] = i
            done, _ = wait(list(running), return_when=FIRST_COMPLETED)
            for f in done:
                i = running.pop(f)
                try:
                    results[i] = f.result()
                except (SpecError, ValueError) as exc:
                    results[i] = exc
    except BaseException:  # a signal (the run ends killed): stop the workers, do not wait
        ex.shutdown(cancel=True)
        raise
    ex.shutdown()
    return results


def sensitivities(problem, arrays: dict[str, np.ndarray], summary: dict[str, Any],
                  kkt: bool | None = None, workers: int | None = None) -> dict[str, Any]:
    """The summary's sensitivity fields for an optimum of ``problem`` (its NLP's x and
    multipliers in ``arrays``): ``dobjective_d`` (dJ*/dp, SI per the parameter's unit),
    ``dcot_d`` (the CoT's: dJ*/dp where the objective is the CoT, else through dx*/dp of the
    KKT system, :mod:`climbopt.runs.kkt`), ``elasticity`` (p / J dJ*/dp, dimensionless: the
    bar chart's) and ``sensitivity`` (method, seconds, what was skipped and why). ``kkt``
    forces (True) or skips (False) the KKT route; default: where the objective is not the
    CoT. ``workers``: processes for the rebuilds without the KKT route (default
    :func:`_workers`: the cores for a large NLP; the figures do not depend on it)."""
    t0 = time.perf_counter()
    x, lam_x, lam_g = (np.asarray(arrays[k], float) for k in ("nlp_x", "nlp_lam_x", "nlp_lam_g"))
    meta: dict[str, Any] = {"method": "envelope theorem: central differences of the NLP's "
                                      "Lagrangian at the fixed optimum over rebuilt NLPs",
                            "rel_step": REL_STEP, "skipped": {}}
    try:
        base = problem.backend.lagrangian(x, lam_x, lam_g)
    except NotImplementedError as exc:
        meta.update(available=False, why=str(exc) or f"backend {problem.backend.name!r} does "
                    "not evaluate its Lagrangian", seconds=time.perf_counter() - t0)
        return {"sensitivity": meta}
    is_cot = getattr(problem.objective, "is_cot", False)
    factor = None
    if kkt if kkt is not None else not is_cot:
        factor, meta["cot"] = _factorise(problem, x, lam_x, lam_g)
    d: dict[str, float] = {}
    dc: dict[str, float] = {}
    for name in (problem.spec.design.names if problem.spec.design is not None else ()):
        meta["skipped"][f"params.{name}"] = ("a design variable, chosen by the optimiser "
                                             "([design]): dJ*/dp = 0 at an interior optimum")
    pars = parameters(problem.spec, problem.model)
    build = float(getattr(problem, "build_seconds", 0.0))
    jobs = 1 if factor is not None else _workers(len(pars), build) if workers is None else workers
    meta["workers"] = jobs
    results = _all_derivatives(problem, pars, base, (x, lam_x, lam_g), factor, jobs)
    for par, res in zip(pars, results):
        if isinstance(res, Exception):
            meta["skipped"][par.key] = str(res)
            continue
        d[par.key], sided, c = res
        if c is not None:
            dc[par.key] = c
        if sided:
            meta.setdefault("one_sided", []).append(par.key)
    J = float(summary.get("objective", base))
    values = {p.key: p.value for p in parameters(problem.spec, problem.model)}
    out: dict[str, Any] = {"dobjective_d": d,
                           "elasticity": {k: v * values[k] / J if J else math.nan
                                          for k, v in d.items()}}
    if factor is not None:
        out["dcot_d"] = dc
    elif is_cot:
        out["dcot_d"] = dict(d)
    meta.update(available=True, units={p.key: p.unit for p in
                                       parameters(problem.spec, problem.model)},
                seconds=time.perf_counter() - t0)
    out["sensitivity"] = meta
    return out


def _factorise(problem, x, lam_x, lam_g) -> tuple[Any, str]:
    """The KKT matrix at the optimum, or None and why not (a backend without KKT parts, a
    singular matrix: the CoT's derivative is then not reported)."""
    from climbopt.runs.kkt import KKT

    try:
        k = KKT.at(problem, x, lam_x, lam_g)
    except NotImplementedError as exc:
        return None, f"{exc}: the CoT's derivative needs dx*/dp, not computed"
    except RuntimeError as exc:  # splu: a singular KKT matrix (the active set degenerate)
        return None, f"the KKT matrix is singular ({exc}): the CoT's derivative not computed"
    return k, (f"dx*/dp from the KKT system at the optimum ({int(k.A.sum())} active rows, "
               f"{int(k.B.sum())} variables at a bound)")


def attach(problem, sol) -> None:
    """Add :func:`sensitivities` to ``sol``'s summary. A failure is recorded there
    (``sensitivity.why``), not raised: the optimum stands without its sensitivities."""
    try:
        sol.summary.update(sensitivities(problem, sol.arrays, sol.summary))
    except Exception as exc:
        sol.summary["sensitivity"] = {"available": False, "why": f"{type(exc).__name__}: {exc}"}
