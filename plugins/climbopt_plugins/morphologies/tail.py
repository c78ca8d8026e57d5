"""Morphology ``tail``: the paper's tail-supported climber (Sec. II-B, Fig. 2, Table II).

q = [x, y, phi, alpha_A, alpha_B, alpha_C] (eq. 3): body centre (m), body pitch (rad, CCW, head
towards the wall is positive), hip A, knee B and tail C joint angles (rad). Hip A and tail joint
C sit at the body centre (Discussion E). Each rod hangs along its frame's -y axis at zero angle:
knee = hip + R(phi + alpha_A) (0, -l_leg), foot = knee + R(phi + alpha_A + alpha_B) (0, -l_leg),
tail tip = C + R(phi + alpha_C) (0, -l_tail). The foot is the end of the lower leg, a free,
undamped hinge (no coordinate of its own).

Parameters follow Table II with the corrections in docs/paper.md (tail mass 4.55e-4 kg =
0.05 m0); body inertia 1/5 m_b (a^2 + b^2) as printed, rods 1/12 m l^2.

Contacts: ``foot_x``, ``foot_y`` (group ``foot``), ``tail_x`` (group ``tail``, the tip slides
along the wall). Default tail force bound lam_tail_x >= 1e-6 N (the tail must push).

Default pose (docs/paper.md, "a default pose that solves"): body centre at (15, 0) mm, phi = 0,
foot on the wall at (0, -5) mm with the knee bent away from the wall and down (at (9.44, -8.31)
mm), tail tip on the wall at (0, -37.08) mm. In this convention that is
q = [0.015, 0, 0, -0.58999, -1.31812, -0.38440] (angles in rad). The pose is declared as
targets (:func:`start`: body centre and pitch, foot on the wall below the body centre, tail tip
on the wall, knee bent down: alpha_B < 0) that the core solves for q at any parameters
(climbopt.mechanics.pose); it equals the two-link inverse kinematics
(climbopt.mechanics.builders.two_link_ik) of earlier versions. The targets' three numbers are
the pose parameters ``body_x``, ``pitch`` and ``foot_below`` (``POSE_PARAMS``, with the ranges
docs/paper.md derives from the paper's treecreeper), which ``[morphology] pose = {...}`` sets.
"""

from __future__ import annotations

import math

from climbopt import hookimpl
from climbopt.mechanics.builders import Chain, chain, elliptic_body, on_wall, placed
from climbopt.mechanics.declare import Body, Contact, Declaration, Param, Point, Pose, Target
from climbopt.plugin.interfaces import Morphology

#: The start pose's physical parameters (docs/paper.md, "The start pose"): defaults and the
#: ranges the paper's description of the treecreeper's clinging pose allows for this model.
POSE_PARAMS = {
    "body_x": Param(0.015, "m", "the body centre's distance from the wall: the body's half "
                    "width a out of it, within the legs' reach 2 l_leg (7-20 mm at the "
                    "defaults)", lower=0.007, strict=False, upper=0.020,
                    bounds=lambda p: (p["a"], 2 * p["l_leg"])),
    "pitch": Param(0.0, "rad", "the body's pitch, head towards the wall positive: within the "
                   "15 degrees the birds pitch (Fig. 3 b3)", lower=-math.radians(15),
                   strict=False, upper=math.radians(15)),
    "foot_below": Param(0.005, "m", "the foot's height below the body centre: the legs hang "
                        "from the hip, within their reach 2 l_leg (20 mm at the defaults)",
                        lower=0.0, strict=False, upper=0.020,
                        bounds=lambda p: (0.0, 2 * p["l_leg"])),
}


def start(p) -> tuple[Target, ...]:
    """The start pose's targets shared by the leg-based plugins, in the pose parameters ``p``:
    body centre at (body_x, 0) pitched by ``pitch``, foot on the wall ``foot_below`` under the
    body centre."""
    return (placed("body", p["body_x"], 0.0, "body", p["pitch"])
            + on_wall("foot", -p["foot_below"]))


KNEE_DOWN = {"alpha_B": -1}


def body_and_leg(p, hip=(0.0, 0.0)) -> tuple[Body, dict[str, Point], Chain]:
    """The elliptic body (Table II) with points ``body``, ``hip``, ``head`` and the two-segment
    leg from the hip A (at ``hip``, body frame) through the knee B to the foot: the core
    builders (climbopt.mechanics.builders) with the tail climber's parameters."""
    body, points = elliptic_body("body", p["m_body"], p["a"], p["b"],
                                 {"body": (0.0, 0.0), "hip": hip, "head": (0.0, p["b"])})
    leg = chain("body", hip, ("alpha_A", "alpha_B"), p["l_leg"], p["m_leg"], p["r"],
                bodies=("upper_leg", "lower_leg"), ends=("knee", "foot"), root="hip")
    return body, points, leg


class Tail(Morphology):
    __doc__ = __doc__
    name = "tail"
    params = {
        "m_body": Param(6.825e-3, "kg", "body mass, 0.75 m0"),
        "m_leg": Param(9.1e-4, "kg", "mass of one leg segment, 0.10 m0"),
        "m_tail": Param(4.55e-4, "kg", "tail mass, 0.05 m0"),
        "a": Param(7e-3, "m", "body semi-axis across the wall"),
        "b": Param(15e-3, "m", "body semi-axis along the wall"),
        "l_leg": Param(1e-2, "m", "length of one leg segment"),
        "l_tail": Param(4e-2, "m", "tail length"),
        "r": Param(1e-4, "N m s/rad", "joint damping of A, B, C", lower=0.0, strict=False),
        "g": Param(9.81, "m/s^2", "gravity"),
    }
    pose_params = POSE_PARAMS
    force_min = {"tail_x": 1e-6}
    joint_labels = {"alpha_A": "hip A", "alpha_B": "knee B", "alpha_C": "tail C"}

    def declare(self, p, hip=(0.0, 0.0), tail_joint=(0.0, 0.0)):
        """The declaration, with the hip A and the tail joint C at ``hip`` and ``tail_joint``
        (m, body frame; the body centre here, moved by the displaced-joints example)."""
        body, points, leg = body_and_leg(p, hip)
        tail = chain("body", tail_joint, ("alpha_C",), p["l_tail"], p["m_tail"], p["r"],
                     bodies=("tail",), ends=("tail_tip",), root="tail_joint")
        contacts = (Contact("foot_x", "x", "foot"), Contact("foot_y", "y", "foot"),
                    Contact("tail_x", "x", "tail_tip"))
        return Declaration(
            base=body, joints=leg.joints + tail.joints,
            points={**points, **leg.points, **tail.points}, contacts=contacts,
            groups={"foot": ("foot_x", "foot_y"), "tail": ("tail_x",)},
            wall_points=("foot", "tail_tip"), links=leg.links + tail.links,
            ellipses=(("body", p["a"], p["b"]),),
            pose=Pose(start(p) + on_wall("tail_tip"), sign=KNEE_DOWN),
        )


@hookimpl
def climbopt_morphologies():
    return [Tail]
