"""Objective ``cot``: the cost of transport, eq. 15-17.

CoT = W / (m0 g dy) with W = integral of sum_i |tau_i qd_i| dt (eq. 16), made smooth by the
slack variables of eq. 17 (s+ - s- = tau_i qd_i, s+, s- >= 0, minimise s+ + s-), integrated by
the transcription's quadrature.

Option ``work``: ``"absolute"`` (default, eq. 16 as printed) or ``"positive"``: only the positive
work counts, W = integral of sum_i max(tau_i qd_i, 0) dt, through the same slacks (minimise s+).
The paper prints |.| but discusses that "positive muscle work is considered cheaper than
negative work" (Discussion E); docs/paper.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from climbopt import hookimpl
from climbopt.plugin.interfaces import Objective


@dataclass(frozen=True)
class WorkOptions:
    #: "absolute": W counts |tau_i qd_i| (eq. 16); "positive": only tau_i qd_i > 0
    work: Literal["absolute", "positive"] = "absolute"


class CoT(Objective):
    __doc__ = __doc__
    name = "cot"
    Options = WorkOptions
    is_cot = True

    def expression(self, ctx):
        positive = self.work_counting() == "positive"
        return ctx.work(positive=positive) / (ctx.m0 * ctx.g * ctx.dy)

    def work_counting(self):
        return self.options.work


@hookimpl
def climbopt_objectives():
    return [CoT]
