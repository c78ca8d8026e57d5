"""What an objective sees: the transcription's quadrature points, as SI backend expressions."""

from __future__ import annotations

from collections.abc import Sequence

from climbopt.nlp.design import total_mass
from climbopt.nlp.stages import QuadPoint, StageStructure


def vsum(v, n: int):
    """Sum of the n entries of a backend vector."""
    out = v[0]
    for i in range(1, n):
        out = out + v[i]
    return out


class ObjectiveContext:
    """Quadrature over the transcription's interior points (weights w = h B_j).

    ``m0`` (kg), ``g`` (m s^-2) and ``dy`` (m) are floats (``m0`` a backend expression when
    a design question frees masses without ``design.fixed_mass``: climbopt.nlp.design);
    ``work()`` (``work(positive=True)``: the positive work only) and ``torque_squared()``
    are backend expressions in J and N^2 m^2 s. With ``stages``, the quadrature runs over those
    stages only (a stage's share of a separable objective, see
    :attr:`climbopt.plugin.interfaces.Objective.separable`).
    """

    def __init__(self, structure: StageStructure, backend,
                 stages: Sequence[int] | None = None):
        self.structure, self.backend = structure, backend
        ocp = structure.ocp
        self.ocp = ocp
        self.m0 = total_mass(structure, backend)
        self.g = ocp.model.params["g"]
        self.dy = ocp.spec.task.jump_height
        self.nact = len(ocp.model.actuated)
        chosen = range(len(structure.stages)) if stages is None else stages
        self.points: list[QuadPoint] = [qp for i in chosen for qp in structure.stages[i].quad]

    def work(self, positive: bool = False):
        """W = integral of sum_i (s+_i + s-_i) dt, i.e. eq. 16 through the slacks of eq. 17;
        with ``positive``, the positive work only, integral of sum_i s+_i dt (s+ is the
        positive part of tau_i qd_i at the optimum: the same smooth form, one slack)."""
        total = 0
        for qp in self.points:
            load = qp.s_plus if positive else qp.s_plus + qp.s_minus
            total = total + qp.w * vsum(load, self.nact)
        return total * self.ocp.f("J")

    def torque_squared(self):
        """integral of sum_i tau_i^2 dt (eq. 19's loss term without 1/R)."""
        total = 0
        for qp in self.points:
            total = total + qp.w * vsum(qp.tau * qp.tau, self.nact)
        return total * self.ocp.f("N m") ** 2 * self.ocp.f("s")
