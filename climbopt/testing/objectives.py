"""Objective contracts: value and gradient on a known trajectory.

The known trajectory is the optimum of the small problem (climbopt.testing.fixtures.solved, the
reference plugins: tail, stance-flight-stance, cot, collocation, casadi). Each objective is built
on that NLP (through the backend verbs, on the ``casadi`` backend, which evaluates it and its
gradient by automatic differentiation) and evaluated there.
"""

from __future__ import annotations

import numpy as np

from climbopt.plugin.interfaces import Objective
from climbopt.plugin.registry import registry
from climbopt.testing._contract import contract
from climbopt.testing.fixtures import reference, rng_for, solved

HOOK = "climbopt_objectives"


def _objective_at_known_trajectory(objective_name):
    import casadi as ca

    from climbopt.nlp.objective_context import ObjectiveContext

    problem, sol, _ = solved(reference("transcription"), "casadi")
    assert sol.status == "optimal", sol.summary.get("return_status")
    cls = registry().get("objective", objective_name)
    assert issubclass(cls, Objective), f"{cls!r} is not a climbopt.plugin.interfaces.Objective"
    bk = problem.backend
    expr = cls().expression(ObjectiveContext(problem.structure, bk))
    nlp = bk.nlp()
    x, p, pval = nlp.x, nlp.p, nlp.pval
    f = ca.Function("f", [x, p], [ca.SX(expr)])
    g = ca.Function("g", [x, p], [ca.gradient(ca.SX(expr), x)])
    return problem, sol, (lambda z: float(f(z, pval))), (lambda z: np.asarray(g(z, pval)).ravel())


@contract(HOOK)
def test_objective_value_on_known_trajectory(objective_name):
    """A finite scalar, the same on a fresh build; ``cot`` equals eq. 15 computed from
    |tau_i qd_i| at the quadrature points (the summary's ``cot``)."""
    problem, sol, f, _ = _objective_at_known_trajectory(objective_name)
    x = sol.arrays["nlp_x"]
    value = f(x)
    assert np.isfinite(value), value
    assert f(x) == value, "the objective must be deterministic"
    if objective_name == "cot":
        # s+ s- = 0 (eq. 17) holds to the solver's tolerance at the optimum
        assert abs(value - sol.summary["cot"]) < 1e-5 * max(1.0, abs(value)), \
            (value, sol.summary["cot"])
    _, _, f2, _ = _objective_at_known_trajectory(objective_name)
    assert f2(x) == value, "two builds of the objective disagree"


@contract(HOOK)
def test_objective_gradient_matches_finite_differences(objective_name):
    """The gradient (automatic differentiation of the backend expression) against central
    differences along a few deterministic random directions."""
    _, sol, f, grad = _objective_at_known_trajectory(objective_name)
    x = sol.arrays["nlp_x"]
    g = grad(x)
    assert g.shape == x.shape and np.all(np.isfinite(g))
    rng = rng_for(objective_name, 1)
    for _ in range(3):
        d = rng.normal(size=x.size) * np.maximum(np.abs(x), 1e-3)
        h = 1e-6
        fd = (f(x + h * d) - f(x - h * d)) / (2 * h)
        ad = float(g @ d)
        assert abs(fd - ad) <= 1e-5 * max(abs(ad), abs(f(x)), 1e-8), (fd, ad)


__all__ = [k for k in list(globals()) if k.startswith("test_")]
