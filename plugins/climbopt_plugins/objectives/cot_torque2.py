"""Objective ``cot_torque2``: the cost of transport plus a torque penalty, eq. 19.

J = CoT + (1/R) integral of sum_i tau_i^2 dt, with CoT of eq. 15-17 (the slacks of ``cot``) and
the integral taken by the transcription's quadrature in SI (N^2 m^2 s), so that R carries the unit
N^2 m^2 s. The paper uses R = 1e-4. ``summary.json`` still reports ``cot`` (eq. 15) beside
``objective`` (this J).
"""

from __future__ import annotations

from dataclasses import dataclass

from climbopt import hookimpl
from climbopt.options import num
from climbopt.plugin.interfaces import Objective
from climbopt_plugins.objectives.cot import CoT


@dataclass(frozen=True)
class Torque2Options:
    R: float = num(1e-4, "N^2 m^2 s", "weight: the torque term is (1/R) integral sum tau^2 dt",
                   min=0.0, strict=True)


class CoTTorque2(Objective):
    __doc__ = __doc__
    name = "cot_torque2"
    Options = Torque2Options

    def expression(self, ctx):
        return CoT().expression(ctx) + ctx.torque_squared() / self.options.R


@hookimpl
def climbopt_objectives():
    return [CoTTorque2]
