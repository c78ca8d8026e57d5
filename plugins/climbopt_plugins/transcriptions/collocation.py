"""Transcription ``collocation``: direct orthogonal collocation (Appendix B.3, eq. B.1-B.9).

Each segment carries a polynomial of degree d through its start node and d collocation points
(Legendre by default, Radau as an option), from CasADi's ``collocation_points`` and
``collocation_coeff``. The dynamics are imposed implicitly at every collocation point
(eq. B.8 with M qdd = f_cg + u + J^T lam and J qdd + Jdot qd = 0, eq. 6 and 9), continuity by
eq. B.9, and the work integral by the quadrature weights B (Algorithm 1). Power, force and wall
bounds hold at the collocation points (docs/paper.md: eq. 17 per actuator per collocation point).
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
    intervals: int = num(1, "1", "collocation intervals per constant-torque piece (the state "
                         "resolution; phases.segments sets the torque pieces)", min=1, max=64)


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
        o = self.options
        return {"intervals": o.intervals, "degree": o.degree, "points": o.points}

    def refined(self, resolution):
        m = int(resolution.get("intervals", self.options.intervals))
        return {**resolution, "intervals": 2 * m} if 2 * m <= 64 else None

    def segment(self, ctx: SegmentContext) -> SegmentOut:
        """One constant-torque piece as ``intervals`` collocation intervals of h / intervals
        each (eq. B.1-B.9 per interval), joined by continuity of q and qd; the piece's end is
        the last interval's (eq. B.9)."""
        m = int(ctx.resolution.get("intervals", self.options.intervals))
        y, points = (ctx.q0, ctx.qd0), []
        for i in range(m):
            label = "" if m == 1 else f"i{i}/"
            if i > 0:  # the interval's start state, an NLP variable
                q = ctx.var(f"{label}q", ctx.n, ("q", i / m))
                qd = ctx.var(f"{label}qd", ctx.n, ("qd", i / m))
                ctx.impose(q - y[0], ctx.n, "continuity", ctx.ocp.coord_units, sub=f"/i{i}/q")
                ctx.impose(qd - y[1], ctx.n, "continuity", ctx.ocp.rate_units, sub=f"/i{i}/qd")
                y = (q, qd)
            y, pts = self._interval(ctx, y, label, i / m, 1.0 / m)
            points += pts
        return SegmentOut(y[0], y[1], points)

    def _interval(self, ctx: SegmentContext, y0, label: str, frac0: float, dfrac: float):
        """One collocation interval of length dfrac h from y0: its end state and points."""
        d, n, nc = self.options.degree, ctx.n, ctx.nc
        h = ctx.h if dfrac == 1.0 else ctx.h * dfrac
        Q, QD, LAM = [y0[0]], [y0[1]], [None]
        for j in range(1, d + 1):
            fr = frac0 + dfrac * self.abscissae[j]
            Q.append(ctx.var(f"{label}c{j}/q", n, ("q", fr)))
            QD.append(ctx.var(f"{label}c{j}/qd", n, ("qd", fr)))
            LAM.append(ctx.var(f"{label}c{j}/lam", nc, ("lam", fr)) if nc else np.zeros(0))
        points = []
        for j in range(1, d + 1):
            col = self.C[:, j - 1]
            dq = sum(float(col[r]) * Q[r] for r in range(d + 1))
            dqd = sum(float(col[r]) * QD[r] for r in range(d + 1))
            res = ctx.apply(ctx.dyn, Q[j], QD[j], dq, dqd, h, ctx.tau, LAM[j], ctx.p)
            ctx.impose(res, 2 * n + nc, "dynamics", ctx.dyn_units, sub=f"/{label}{j}")
            points.append(InteriorPoint(Q[j], QD[j], LAM[j] if nc else None,
                                        float(self.B[j - 1]) * dfrac,
                                        frac0 + dfrac * self.abscissae[j]))
        q_end = sum(float(self.D[r]) * Q[r] for r in range(d + 1))
        qd_end = sum(float(self.D[r]) * QD[r] for r in range(d + 1))
        return (q_end, qd_end), points


@hookimpl
def climbopt_transcriptions():
    return [Collocation]
