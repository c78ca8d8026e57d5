"""Transcription ``collocation``: direct orthogonal collocation (Appendix B.3, eq. B.1-B.9).

Each segment carries a polynomial of degree d through its start node and d collocation points
(Legendre by default, Radau as an option), from CasADi's ``collocation_points`` and
``collocation_coeff``. The dynamics are imposed implicitly at every collocation point
(eq. B.8 with M qdd = f_cg + u + J^T lam and J qdd + Jdot qd = 0, eq. 6 and 9), continuity by
eq. B.9, and the work integral by the quadrature weights B (Algorithm 1). Power, force and wall
bounds hold at the collocation points (PAPER-NOTES: eq. 17 per actuator per collocation point).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import casadi as ca
import numpy as np

from climbopt import hookimpl
from climbopt.nlp.assembly import (
    InteriorPoint,
    SegmentContext,
    SegmentOut,
    SegmentTranscription,
)
from climbopt.options import num


@dataclass(frozen=True)
class CollocationOptions:
    degree: int = num(3, "1", "polynomial degree d", min=1, max=9)
    points: Literal["legendre", "radau"] = "legendre"


class Collocation(SegmentTranscription):
    name = "collocation"
    Options = CollocationOptions

    def __init__(self, options=None):
        super().__init__(options)
        # the collocation abscissae in [0, 1] (not torques: those are ctx.tau)
        points = ca.collocation_points(self.options.degree, self.options.points)
        C, D, B = ca.collocation_coeff(points)
        self.abscissae = [0.0] + [float(t) for t in points]
        self.C = np.asarray(C)
        self.D = np.asarray(D).ravel()
        self.B = np.asarray(B).ravel()

    def resolution(self):
        return {"degree": self.options.degree, "points": self.options.points}

    def segment(self, ctx: SegmentContext) -> SegmentOut:
        d, n, nc = self.options.degree, ctx.n, ctx.nc
        Q, QD, LAM = [ctx.q0], [ctx.qd0], [None]
        for j in range(1, d + 1):
            Q.append(ctx.var(f"c{j}/q", n, ("q", self.abscissae[j])))
            QD.append(ctx.var(f"c{j}/qd", n, ("qd", self.abscissae[j])))
            LAM.append(ctx.var(f"c{j}/lam", nc, ("lam", self.abscissae[j])) if nc else np.zeros(0))
        points = []
        for j in range(1, d + 1):
            col = self.C[:, j - 1]
            dq = sum(float(col[r]) * Q[r] for r in range(d + 1))
            dqd = sum(float(col[r]) * QD[r] for r in range(d + 1))
            res = ctx.apply(ctx.dyn, Q[j], QD[j], dq, dqd, ctx.h, ctx.tau, LAM[j], ctx.p)
            ctx.impose(res, 2 * n + nc, "dynamics", ctx.dyn_units, sub=f"/{j}")
            points.append(InteriorPoint(Q[j], QD[j], LAM[j] if nc else None,
                                        float(self.B[j - 1]), self.abscissae[j]))
        q_end = sum(float(self.D[r]) * Q[r] for r in range(d + 1))
        qd_end = sum(float(self.D[r]) * QD[r] for r in range(d + 1))
        return SegmentOut(q_end, qd_end, points)


@hookimpl
def climbopt_transcriptions():
    return [Collocation]
