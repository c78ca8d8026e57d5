"""Morphology ``displaced-joints``: the tail climber with its hip A and tail joint C displaced.

The paper's future work (Discussion E): instead of sitting at the body centre, the hip A and the
tail joint C are placed anywhere in the body, at ``(hip_x, hip_y)`` and
``(tail_joint_x, tail_joint_y)`` (m, in the body frame, which at phi = 0 is the world frame: x
away from the wall, y up along the body towards the head at (0, b)). With every offset
0 (the default) this is exactly the ``tail`` morphology, with the same coordinates
q = [x, y, phi, alpha_A, alpha_B, alpha_C], contacts, groups, wall points and parameters.

The declaration is the ``tail`` plugin's own (``Tail.declare``) with the two joint locations
passed in: nothing of the tail model is copied here. The start pose is the tail's declared
targets (body centre at (15, 0) mm, phi = 0, foot on the wall at (0, -5) mm with the knee bent
down, tail tip on the wall), which the core solves with the joints where they now are.
"""

from __future__ import annotations

import math

from climbopt_plugins.morphologies.tail import Tail

from climbopt import hookimpl
from climbopt.mechanics.declare import Param

_OFFSET = {"unit": "m", "lower": -math.inf, "strict": False}


class DisplacedJoints(Tail):
    __doc__ = __doc__
    name = "displaced-joints"
    params = {
        **Tail.params,
        "hip_x": Param(0.0, doc="hip A, body-frame x (across the body, + away from the wall)",
                       **_OFFSET),
        "hip_y": Param(0.0, doc="hip A, body-frame y (along the body, + towards the head)",
                       **_OFFSET),
        "tail_joint_x": Param(0.0, doc="tail joint C, body-frame x", **_OFFSET),
        "tail_joint_y": Param(0.0, doc="tail joint C, body-frame y", **_OFFSET),
    }

    def declare(self, p):
        return Tail.declare(self, p, hip=(p["hip_x"], p["hip_y"]),
                            tail_joint=(p["tail_joint_x"], p["tail_joint_y"]))


@hookimpl
def climbopt_morphologies():
    return [DisplacedJoints]
