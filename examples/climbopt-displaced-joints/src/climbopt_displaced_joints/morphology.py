"""Morphology ``displaced-joints``: the tail climber with its hip A and tail joint C displaced.

The paper's future work (Discussion E): instead of sitting at the body centre, the hip A and the
tail joint C are placed anywhere in the body, at ``(hip_x, hip_y)`` and
``(tail_joint_x, tail_joint_y)`` (m, in the body frame, which at phi = 0 is the world frame: x
away from the wall, y up along the body towards the head at (0, b)). With every offset
0 (the default) this is exactly the ``tail`` morphology, with the same coordinates
q = [x, y, phi, alpha_A, alpha_B, alpha_C], contacts, groups, wall points and parameters.

The declaration is the ``tail`` plugin's own (``Tail.declare``), with the two joint locations and
the ``hip`` and ``tail_joint`` points moved: nothing of the tail model is copied here.

Default pose: the tail's construction with the joints where they now are. Body centre at
(15, 0) mm, phi = 0; the foot on the wall at (0, -5) mm reached from the hip by the two-link
inverse kinematics (knee bent down); the tail tip on the wall, straight from the tail joint.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from climbopt_plugins.morphologies.tail import POSE_BODY_X, POSE_FOOT_Y, Tail, two_link_ik

from climbopt import hookimpl
from climbopt.mechanics.declare import Param, Point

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
        decl = Tail.declare(self, p)
        hip = (p["hip_x"], p["hip_y"])
        tail_joint = (p["tail_joint_x"], p["tail_joint_y"])
        moved = {"alpha_A": hip, "alpha_C": tail_joint}
        joints = tuple(replace(j, at=moved[j.name]) if j.name in moved else j
                       for j in decl.joints)
        points = {**decl.points, "hip": Point("body", hip), "tail_joint": Point("body", tail_joint)}
        return replace(decl, joints=joints, points=points)

    def default_pose(self, params):
        hip = (POSE_BODY_X + params["hip_x"], params["hip_y"])
        tA, tB, _ = two_link_ik(hip, (0.0, POSE_FOOT_Y), params["l_leg"], params["l_leg"])
        cx = POSE_BODY_X + params["tail_joint_x"]  # tail_joint_y only moves the tip along y
        lt = params["l_tail"]
        if not 0 < cx < lt:
            raise ValueError(f"the tail ({lt * 1e3:.1f} mm) cannot reach the wall from the tail "
                             f"joint at x = {cx * 1e3:.1f} mm in the default pose")
        tC = math.atan2(-cx, math.sqrt(lt**2 - cx**2))
        return np.array([POSE_BODY_X, 0.0, 0.0, tA, tB - tA, tC])


@hookimpl
def climbopt_morphologies():
    return [DisplacedJoints]
