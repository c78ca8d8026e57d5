"""Objective ``cot``: the cost of transport, eq. 15-17.

CoT = W / (m0 g dy) with W = integral of sum_i |tau_i qd_i| dt (eq. 16), made smooth by the
slack variables of eq. 17 (s+ - s- = tau_i qd_i, s+, s- >= 0, minimise s+ + s-), integrated by
the transcription's quadrature.
"""

from __future__ import annotations

from climbopt import hookimpl
from climbopt.plugin.interfaces import Objective


class CoT(Objective):
    __doc__ = __doc__
    name = "cot"

    def expression(self, ctx):
        return ctx.work() / (ctx.m0 * ctx.g * ctx.dy)


@hookimpl
def climbopt_objectives():
    return [CoT]
