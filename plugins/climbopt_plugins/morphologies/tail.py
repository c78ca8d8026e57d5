"""Morphology ``tail``: the paper's tail-supported climber (Sec. II-B, Fig. 2, Table II).

q = [x, y, phi, alpha_A, alpha_B, alpha_C] (eq. 3): body centre (m), body pitch (rad, CCW, head
towards the wall is positive), hip A, knee B and tail C joint angles (rad). Hip A and tail joint
C sit at the body centre (Discussion E). Each rod hangs along its frame's -y axis at zero angle:
knee = hip + R(phi + alpha_A) (0, -l_leg), foot = knee + R(phi + alpha_A + alpha_B) (0, -l_leg),
tail tip = C + R(phi + alpha_C) (0, -l_tail). The foot is the end of the lower leg, a free,
undamped hinge (no coordinate of its own).

Parameters follow Table II with PAPER-NOTES' corrections (tail mass 4.55e-4 kg = 0.05 m0); body
inertia 1/5 m_b (a^2 + b^2) as printed, rods 1/12 m l^2.

Contacts: ``foot_x``, ``foot_y`` (group ``foot``), ``tail_x`` (group ``tail``, the tip slides
along the wall). Default tail force bound lam_tail_x >= 1e-6 N (the tail must push).

Default pose (PAPER-NOTES, "a default pose that solves"): body centre at (15, 0) mm, phi = 0,
foot on the wall at (0, -5) mm with the knee bent away from the wall and down (at (9.44, -8.31)
mm), tail tip on the wall at (0, -37.08) mm. In this convention that is
q = [0.015, 0, 0, -0.58999, -1.31812, -0.38440] (angles in rad); for other lengths the same
construction (two-link inverse kinematics) is repeated.
"""

from __future__ import annotations

import math

import numpy as np

from climbopt import hookimpl
from climbopt.mechanics.declare import Body, Contact, Declaration, Joint, Param, Point
from climbopt.plugin.interfaces import Morphology

#: The start pose in wall coordinates (m): body centre and foot height.
POSE_BODY_X = 0.015
POSE_FOOT_Y = -0.005


def two_link_ik(hip, foot, l1, l2):
    """Absolute angles (from -y, CCW) of two rods from ``hip`` to ``foot``, knee bent downwards."""
    hx, hy = hip
    fx, fy = foot
    dx, dy = fx - hx, fy - hy
    d = math.hypot(dx, dy)
    if not abs(l1 - l2) < d < l1 + l2:
        raise ValueError(f"foot at {d * 1e3:.2f} mm from the hip is out of the legs' reach")
    a = (l1**2 - l2**2 + d**2) / (2 * d)
    hgt = math.sqrt(max(l1**2 - a**2, 0.0))
    mx, my = hx + a * dx / d, hy + a * dy / d
    knees = [(mx + hgt * dy / d, my - hgt * dx / d), (mx - hgt * dy / d, my + hgt * dx / d)]
    kx, ky = min(knees, key=lambda k: k[1])  # the knee below the hip-foot line

    def ang(v):  # angle theta with R(theta) (0, -1) = v/|v|, i.e. (sin t, -cos t)
        return math.atan2(v[0], -v[1])

    return ang((kx - hx, ky - hy)), ang((fx - kx, fy - ky)), (kx, ky)


def rod(name, m, length):
    """A uniform rod hanging along its frame's -y: inertia m l^2 / 12 about its centre."""
    return Body(name, m, m * length**2 / 12, (0.0, -length / 2))


def body_and_legs(p, hip=(0.0, 0.0)):
    """The elliptic body (inertia 1/5 m (a^2 + b^2), Table II) and the two-segment leg, hip A at
    ``hip`` in the body frame, knee B between the segments; shared by the leg-based plugins."""
    l, r = p["l_leg"], p["r"]
    body = Body("body", p["m_body"], p["m_body"] * (p["a"] ** 2 + p["b"] ** 2) / 5)
    joints = (
        Joint("alpha_A", "body", rod("upper_leg", p["m_leg"], l), hip, True, r),
        Joint("alpha_B", "upper_leg", rod("lower_leg", p["m_leg"], l), (0.0, -l), True, r),
    )
    points = {
        "body": Point("body"), "hip": Point("body", hip), "head": Point("body", (0.0, p["b"])),
        "knee": Point("upper_leg", (0.0, -l)), "foot": Point("lower_leg", (0.0, -l)),
    }
    return body, joints, points


def leg_pose(params) -> tuple[float, float]:
    """alpha_A, alpha_B of the documented start pose: body centre at (POSE_BODY_X, 0), phi = 0,
    foot on the wall at (0, POSE_FOOT_Y), knee bent down (two-link inverse kinematics)."""
    tA, tB, _ = two_link_ik((POSE_BODY_X, 0.0), (0.0, POSE_FOOT_Y), params["l_leg"],
                            params["l_leg"])
    return tA, tB - tA


class Tail(Morphology):
    __doc__ = __doc__
    name = "tail"
    coordinates = ("x", "y", "phi", "alpha_A", "alpha_B", "alpha_C")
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
    force_min = {"tail_x": 1e-6}

    def declare(self, p):
        lt, r = p["l_tail"], p["r"]
        body, joints, points = body_and_legs(p)
        joints += (Joint("alpha_C", "body", rod("tail", p["m_tail"], lt), (0.0, 0.0), True, r),)
        points |= {"tail_joint": Point("body"), "tail_tip": Point("tail", (0.0, -lt))}
        contacts = (Contact("foot_x", "x", "foot"), Contact("foot_y", "y", "foot"),
                    Contact("tail_x", "x", "tail_tip"))
        return Declaration(
            base=body, joints=joints, points=points, contacts=contacts,
            groups={"foot": ("foot_x", "foot_y"), "tail": ("tail_x",)},
            wall_points=("foot", "tail_tip"),
            links=(("hip", "knee"), ("knee", "foot"), ("tail_joint", "tail_tip")),
            ellipses=(("body", p["a"], p["b"]),),
        )

    def default_pose(self, params):
        aA, aB = leg_pose(params)
        lt = params["l_tail"]
        if lt <= POSE_BODY_X:
            raise ValueError("the tail is too short to reach the wall from the default pose")
        tip_y = -math.sqrt(lt**2 - POSE_BODY_X**2)
        tC = math.atan2(-POSE_BODY_X, -tip_y)
        return np.array([POSE_BODY_X, 0.0, 0.0, aA, aB, tC])


@hookimpl
def climbopt_morphologies():
    return [Tail]
