"""Objective ``cot_torque2``: the cost of transport plus a torque penalty, eq. 19.

J = CoT + (1/R) integral of sum_i tau_i^2 dt, with CoT of eq. 15-17 (the slacks of ``cot``, and
its option ``work``) and the integral taken by the transcription's quadrature in SI
(N^2 m^2 s), so that R carries the unit N^2 m^2 s. The paper uses R = 1e-4. ``summary.json``
still reports ``cot`` (eq. 15) beside ``objective`` (this J).

Option ``loss``: ``"energy"`` (default, eq. 19 as printed: the loss E_loss added to the
dimensionless CoT as it is) or ``"transport"``: E_loss / (m0 g dy), the loss counted per weight
and height like the work (eq. 19 adds an energy to a ratio; docs/paper.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from climbopt import hookimpl
from climbopt.options import num
from climbopt_plugins.objectives.cot import CoT, WorkOptions


@dataclass(frozen=True)
class Torque2Options(WorkOptions):
    R: float = num(1e-4, "N^2 m^2 s", "weight: the torque term is (1/R) integral sum tau^2 dt",
                   min=0.0, strict=True)
    #: "energy": CoT + E_loss (eq. 19 as printed); "transport": CoT + E_loss / (m0 g dy)
    loss: Literal["energy", "transport"] = "energy"


class CoTTorque2(CoT):
    __doc__ = __doc__
    name = "cot_torque2"
    Options = Torque2Options
    is_cot = False

    def expression(self, ctx):
        loss = ctx.torque_squared() / self.options.R
        if self.options.loss == "transport":
            loss = loss / (ctx.m0 * ctx.g * ctx.dy)
        return super().expression(ctx) + loss


@hookimpl
def climbopt_objectives():
    return [CoTTorque2]
