"""Transcription, backend and morphology contracts: solve the small problem and re-simulate it.

The small problem (climbopt.testing.fixtures: tail, stance-flight-stance, dy = 0.04 m,
dt = 0.14 s, 4 segments per phase, cot) is solved with the transcription under test on a
backend it runs on (the reference ``casadi`` if it can), or with the backend under test and a
transcription that runs on it (the reference ``collocation`` if it can). The solution must be
optimal, satisfy every imposed constraint in SI, start and end at rest in the right poses and
re-simulate (scipy, climbopt.runs.verify) within tolerance. Every morphology solves the small
task too, on the reference plugins, with 3 segments per phase (at dy = 0.04 m, or 0.02 m when
that is not optimal).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from climbopt.nlp.result import BackendResult
from climbopt.plugin.interfaces import Backend, Transcription
from climbopt.plugin.registry import registry
from climbopt.testing._contract import contract
from climbopt.testing.fixtures import (
    MORPHOLOGY_JUMP_HEIGHTS,
    MORPHOLOGY_SEGMENTS,
    SMALL_SEGMENTS,
    SMALL_TASK,
    reference,
    solved,
)

#: Tolerances of the small problem (SI): constraints, and re-simulation of the body path.
TOL_CONSTRAINTS = 1e-6
TOL_RESIM_M = 1e-3  # the README's 1 mm target
TOL_IMPACT = 1e-6


def check_small_solution(transcription: str, backend: str, phases: str | None = None,
                         morphology: str | None = None, segments: int = SMALL_SEGMENTS,
                         jump_heights: tuple[float | None, ...] = (None,)):
    """Solve the small problem with these plugins (reference ones for None) and check it; with
    several jump heights (m), the first that solves to optimal is checked."""
    for dy in jump_heights:
        problem, sol, ver = solved(transcription, backend, phases, morphology, segments, dy)
        if sol.status == "optimal":
            break
    s = sol.summary
    assert s["status"] == "optimal", (f"{transcription} x {backend} x {phases} x {morphology}: "
                                      f"{s.get('return_status')}")
    assert s["max_violation"] < TOL_CONSTRAINTS, s["max_violation"]
    q, qd = sol.arrays["q"], sol.arrays["qd"]
    np.testing.assert_allclose(q[0], problem.ocp.q_start, rtol=0, atol=1e-9)
    np.testing.assert_allclose(q[-1], problem.ocp.q_end, rtol=0, atol=TOL_CONSTRAINTS)
    np.testing.assert_allclose(qd[[0, -1]], 0.0, rtol=0, atol=TOL_CONSTRAINTS)
    assert abs(sol.arrays["t"][-1] - SMALL_TASK["stride_time"]) < TOL_CONSTRAINTS
    assert np.isfinite(s["cot"]) and s["cot"] > 0
    assert all(p["success"] for p in ver["resim_by_phase"]), ver["resim_by_phase"]
    assert ver["resim_error_m"] < TOL_RESIM_M, ver["resim_by_phase"]
    assert ver["impact_error"] < TOL_IMPACT, ver["impact_error"]


@contract("climbopt_transcriptions")
def test_transcription_solves_small_problem(transcription_name):
    cls = registry().get("transcription", transcription_name)
    assert issubclass(cls, Transcription)
    backend = reference("backend", lambda b: cls.backends is None or b in cls.backends)
    check_small_solution(transcription_name, backend)


@contract("climbopt_backends")
def test_backend_solves_small_problem(backend_name):
    def runs_on(t):
        allowed = registry().get("transcription", t).backends
        return allowed is None or backend_name in allowed

    check_small_solution(reference("transcription", runs_on), backend_name)


@contract("climbopt_morphologies")
def test_morphology_solves_small_task(morphology_name):
    """The morphology on the reference plugins (stance-flight-stance, cot, collocation, casadi),
    3 segments per phase, from its default pose: optimal, constraints held, re-simulated."""
    check_small_solution(reference("transcription"), reference("backend"),
                         morphology=morphology_name, segments=MORPHOLOGY_SEGMENTS,
                         jump_heights=MORPHOLOGY_JUMP_HEIGHTS)


@contract("climbopt_backends")
def test_backend_verbs_on_a_tiny_nlp(backend_name):
    """The binding verbs on min (x0 - a)^2 + (x1 - 2)^2 s.t. x0 + x1 <= 1, x1 >= 0, with a a
    parameter and the objective through ``apply`` (a CasADi Function of the variable vector and
    the parameter, as the morphology's functions are applied): optimum
    (x0, x1) = (0, 1) for a = 1, multiplier 2 on the constraint."""
    cls = registry().get("backend", backend_name)
    assert issubclass(cls, Backend)
    backend = cls()
    a = backend.parameter("a", 1.0)
    x = backend.variable("x", 2, lb=np.array([-np.inf, 0.0]), ub=np.inf, init=0.5, tag="x")
    backend.set_initial(x, np.array([0.2, 0.3]))
    z, c = ca.SX.sym("z", 2), ca.SX.sym("c")
    dist = ca.Function("dist", [z, c], [(z[0] - c) ** 2 + (z[1] - 2) ** 2])
    backend.constraint(x[0] + x[1], -np.inf, 1.0, tag="tiny/sum")
    backend.minimize(backend.apply(dist, x, a)[0])
    res = backend.solve({"print_level": 0})
    assert isinstance(res, BackendResult)
    assert res.status == "optimal", res.return_status
    assert res.n_variables == 2 and res.n_constraints == 1
    xv = np.asarray(res.values([x])[0]).ravel()
    np.testing.assert_allclose(xv, [0.0, 1.0], atol=1e-6)
    assert abs(res.objective - 2.0) < 1e-6
    assert res.lam_g.shape == (1,) and abs(abs(float(res.lam_g[0])) - 2.0) < 1e-5
    assert res.iterations >= 0 and res.solve_seconds >= 0


__all__ = [k for k in list(globals()) if k.startswith("test_")]
