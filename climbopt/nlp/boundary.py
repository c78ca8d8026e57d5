"""The rows at the phases' boundaries, written once for the multiphase assembly
(:mod:`climbopt.nlp.assembly`, a mixin of its ``Assembly``): the plastic impact and the
touchdown (eq. 12-14), the lift-off, and the final pose at rest.

Everything is in the OCP's internal units; every row carries its SI unit.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from climbopt.nlp.stages import Node, Stage
from climbopt.problem.ocp import OCP, PhaseOCP


class BoundaryRows:
    """Impact, touchdown, lift-off and final-rest rows; the assembly provides ``ocp``,
    ``backend``, ``p``, ``q_end``, the recording verbs ``variable`` and ``impose``, and
    ``new_stage``, ``contact_state`` and ``force_rows``."""

    ocp: OCP
    backend: Any
    p: Any
    q_end: Any

    def impact(self, iph: int, ph: PhaseOCP, before: Node):
        """The plastic impact (eq. 12-14) into ``ph``'s contacts: a stage of its own."""
        ocp = self.ocp
        n, k, q = ocp.model.n, len(ph.contacts), before.q
        stage = self.new_stage("impact", iph, None, before, continuity="impact")
        qd_plus = self.variable(f"{ph.name}/impact/qd+", n, "qd", iph, 0.0, stage.index)
        Lam = self.variable(f"{ph.name}/impact/impulse", k, "impulse", iph, 0.0, stage.index)
        r = self.backend.apply(ocp.model.sym.impact_residual(ph.contacts), q, before.qd,
                               qd_plus, Lam, self.p)
        self.impose(r, n + k, f"{ph.name}/impact", "impact", ph.name,
                    ocp.momentum_units + ocp.contact_units(ph.contacts, "rate"), stage.index)
        # the landing contacts sit where the final pose has them
        cf = ocp.model.sym.constraint_values(ph.added)
        if ocp.spec.design is None:
            target = np.asarray(cf(ocp.qi(ocp.q_end), ocp.p)).ravel()
        else:  # where the optimised start pose, raised, has them
            target = self.backend.apply(cf, self.q_end, self.p)
        self.impose(self.backend.apply(cf, q, self.p) - target, len(ph.added),
                    f"{ph.name}/touchdown", "touchdown", ph.name,
                    ocp.contact_units(ph.added, "value"), stage.index)
        stage.end = Node(iph, 0, q, qd_plus)
        return qd_plus

    def liftoff_held(self, ph: PhaseOCP) -> tuple[str, ...]:
        """The contacts whose forces the lift-off rows (:meth:`liftoff`) hold at the phase's
        last node: the released ones (zero), or every one (``"free"``: their bounds)."""
        return tuple(ph.released) if ph.liftoff == "zero" else tuple(ph.contacts)

    def liftoff(self, stage: Stage, ph: PhaseOCP, q, qd, tau):
        """At the phase's last node, with the last segment's torque (eq. 10 solved there): the
        released contacts' forces vanish (``liftoff = "zero"``) or only hold their bounds
        (``"free"``: the contact may break while loaded)."""
        zero = ph.liftoff == "zero"
        lb = np.array([0.0 if zero and c in ph.released else -np.inf for c in ph.contacts])
        _, lam = self.contact_state(stage, ph, q, qd, tau, f"{ph.name}/liftoff", 1.0,
                                    "liftoff_lam", "liftoff", lb, -lb)
        if not zero:
            self.force_rows(stage, ph, lam, f"{ph.name}/liftoff")

    def final_rest(self, q, qd):
        """At rest in the final pose: N^T (q - q_end) = 0 and N^T qd = 0 (N of
        :meth:`climbopt.problem.ocp.OCP.rest_projector`)."""
        ocp = self.ocp
        N = ocp.rest_projector()
        qe = self.q_end
        if isinstance(qe, np.ndarray):
            qe = [float(v) for v in qe]
        nr, n = N.shape[1], ocp.model.n
        # A row mixes lengths and angles, so its violation is reported in the unit with the
        # larger SI factor (rad, rad/s): an upper bound.
        rows_q = [sum(float(N[i, j]) * (q[i] - qe[i]) for i in range(n))
                  for j in range(nr)]
        rows_qd = [sum(float(N[i, j]) * qd[i] for i in range(n)) for j in range(nr)]
        for j in range(nr):
            self.impose(rows_q[j], 1, f"final/pose/{j}", "final_pose", "final", ["rad"], None)
            self.impose(rows_qd[j], 1, f"final/rest/{j}", "final_rest", "final", ["rad/s"], None)
