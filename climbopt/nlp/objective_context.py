"""What an objective sees: the transcription's quadrature points, as SI backend expressions."""

from __future__ import annotations

from climbopt.nlp.assembly import Discretization, vsum


class ObjectiveContext:
    """Quadrature over the transcription's interior points (weights w = h B_j).

    ``m0`` (kg), ``g`` (m s^-2) and ``dy`` (m) are floats; ``work()`` and ``torque_squared()``
    are backend expressions in J and N^2 m^2 s.
    """

    def __init__(self, disc: Discretization, bk):
        self.disc, self.bk = disc, bk
        ocp = disc.ocp
        self.ocp = ocp
        self.m0 = ocp.m0
        self.g = ocp.model.params["g"]
        self.dy = ocp.spec.task.jump_height
        self.nact = len(ocp.model.actuated)

    def work(self):
        """W = integral of sum_i (s+_i + s-_i) dt, i.e. eq. 16 through the slacks of eq. 17."""
        total = 0
        for qp in self.disc.quad:
            total = total + qp.w * vsum(qp.s_plus + qp.s_minus, self.nact)
        return total * self.ocp.f("J")

    def torque_squared(self):
        """integral of sum_i tau_i^2 dt (eq. 19's loss term without 1/R)."""
        total = 0
        for qp in self.disc.quad:
            total = total + qp.w * vsum(qp.tau * qp.tau, self.nact)
        return total * self.ocp.f("N m") ** 2 * self.ocp.f("s")
