"""Design variables in the NLP: morphology parameters chosen by the optimiser ([design],
climbopt.problem.design; docs/design.md, "Design questions").

Without a design question the NLP's parameter vector p is a backend parameter at the spec's
values and the start pose is fixed (its node's bounds). With one, each free parameter is a
bounded variable (role ``design``, internal units) that replaces its entry of p, so that
everything the assembly writes with p (dynamics, impact, lift-off, limits, wall clearance,
projections) follows it; and what the core otherwise computes numerically from p becomes rows
of the NLP:

* the start pose: the first node's q is free, held by the morphology's declared pose
  residual r(q0, p, v) = 0 (climbopt.mechanics.pose, v the pose parameters), its sign hints
  (the knee bent down) as bounds;
* the end pose: q0 raised by the jump height, an expression of q0 (the touchdown targets and
  the final rest use it);
* the total mass: with ``fixed_mass`` held at the spec's by a row; otherwise the CoT's
  m0 is an expression of p (:func:`total_mass`);
* ``constraints``: one linear row each, min <= sum_j c_j p_j <= max, in the row's unit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from climbopt.mechanics.pose import _residual_function, pose_values


@dataclass(frozen=True)
class DesignVars:
    """The design variables of one NLP: the backend handle (internal units), the parameters'
    names and SI units, and their indices in the symbolic model's p."""

    handle: Any
    names: tuple[str, ...]
    units: tuple[str, ...]
    index: tuple[int, ...]


def parameters(asm) -> Any:
    """The NLP's p: the backend parameter at the spec's values, with the design variables in
    place of their entries (recorded in ``asm.st.design``; None without a design question)."""
    ocp, backend = asm.ocp, asm.backend
    p = backend.parameter("p", ocp.p)
    asm.st.design = None
    spec = ocp.spec.design
    if spec is None:
        return p
    sym = ocp.model.sym
    index = tuple(sym.param_names.index(n) for n in spec.names)
    units = tuple(ocp.model.morph.params[n].unit for n in spec.names)
    lb = [ocp.units.to_internal(d.min, u) for d, u in zip(spec.params, units)]
    ub = [ocp.units.to_internal(d.max, u) for d, u in zip(spec.params, units)]
    # the NLP's first variables (x[0:n]): a warm start across design questions relies on it
    # (climbopt.nlp.guess.design_x)
    assert asm.st.n_variables == 0, "the design variables come first"
    v = backend.variable("design", len(index), lb, ub, ocp.p[list(index)], tag="design")
    asm.st.add_variable("design", v, len(index), "design", 0, 0.0, None)
    asm.st.design = DesignVars(v, spec.names, units, index)
    P, D = ca.SX.sym("p", len(ocp.p)), ca.SX.sym("d", len(index))
    entries = [P[i] for i in range(len(ocp.p))]
    for j, i in enumerate(index):
        entries[i] = D[j]
    p = backend.apply(ca.Function("design_p", [P, D], [ca.vertcat(*entries)]), p, v)
    if spec.fixed_mass:
        mass = sym.functions["mass"]
        m0 = float(np.asarray(mass(ocp.p)).item())
        asm.impose(backend.apply(mass, p) - m0, 1, "design/fixed_mass", "design", "all", ["kg"],
                   None)
    for i, row in enumerate(spec.constraints):
        # in the row's unit, internal: sum_j c_j v_j with v_j = p_j / f(unit)
        f = ocp.f(row.unit)
        expr = sum(c * v[spec.names.index(n)] for n, c in row.terms)
        asm.impose(expr, 1, f"design/constraints[{i}]", "design", "all", [row.unit], None,
                   row.min / f, row.max / f)
    return p


def start_node(asm, ph) -> tuple[Any, Any]:
    """The first node (q, qd) at rest in the start pose: fixed by its bounds, or with a design
    question free and held by the pose residual r(q0, p, v) = 0 at the NLP's p."""
    ocp, n = asm.ocp, asm.ocp.model.n
    zero = np.zeros(n)
    if ocp.spec.design is None:
        q0 = ocp.qi(ocp.q_start)
        return asm.node(0, ph, 0, q0, q0, zero, zero)
    sym, u = ocp.model.sym, ocp.units
    lb, ub = np.full(n, -np.inf), np.full(n, np.inf)
    for c, s in sym.decl.pose.sign.items():  # the branch the pose solver keeps (knee down)
        (ub if s < 0 else lb)[sym.coordinates.index(c)] = 0.0
    q, qd = asm.node(0, ph, 0, lb, ub, zero, zero)
    morph = ocp.model.morph
    values = pose_values(morph, ocp.spec.morphology.pose or None)
    declared = getattr(morph, "pose_params", {}) or {}
    v = np.array([u.to_internal(values[k], declared[k].unit) for k in sym.pose_names])
    r = asm.backend.apply(_residual_function(sym), q, asm.p, v)[0]
    units = ["rad" if t.kind == "angle" else "m" for t in sym.decl.pose.targets]
    asm.impose(r, len(units), "start/pose", "start_pose", ph.name, units, None)
    return q, qd


def end_pose(asm, q0) -> Any:
    """The final pose, internal units: the start pose raised by the jump height (numeric, or an
    expression of the first node's q with a design question)."""
    ocp = asm.ocp
    if ocp.spec.design is None:
        return ocp.qi(ocp.q_end)
    return q0 + (ocp.qi(ocp.q_end) - ocp.qi(ocp.q_start))


def total_mass(structure, backend) -> Any:
    """m0 (kg) for the objective: a float, or an expression of the NLP's p when free masses
    may change it (a design question over a mass without ``fixed_mass``)."""
    ocp, d = structure.ocp, structure.design
    spec = ocp.spec.design
    if d is None or spec.fixed_mass or "kg" not in d.units:
        return ocp.m0
    return backend.apply(ocp.model.sym.functions["mass"], structure.p) * ocp.f("kg")


def values_si(structure, res) -> dict[str, float]:
    """The design variables' values at a backend result, SI (empty without a question)."""
    d = structure.design
    if d is None:
        return {}
    x = np.asarray(res.values([d.handle])[0], float).ravel()
    return {n: float(v) * structure.ocp.f(u) for n, v, u in zip(d.names, x, d.units)}
