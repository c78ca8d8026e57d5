"""Morphology ``ankle``: the climber without a tail, with an actuated ankle (Sec. II-E).

q = [x, y, phi, alpha_A, alpha_B, alpha_D] (eq. 20); u = [0, 0, 0, tau_A, tau_B, tau_D] - d qd
(eq. 21), the ankle D damped like the other joints (eq. 5). Body and leg as in ``tail``. The foot
is a body hinged at the end of the lower leg (the ankle D) with the tail's mass and inertia
(docs/paper.md: m_foot = m_tail, I_foot = m_tail l_tail^2 / 12) and its centre of mass at the ankle.
In stance the foot is pinned: it neither translates nor rotates (eq. 22; contact wrench
[lam_x, lam_y, lam_alpha] on constraints ``foot_x``, ``foot_y``, ``foot_angle``, group ``foot``).

Default pose: the tail plugin's targets (body centre at (15, 0) mm, phi = 0, foot on the wall
at (0, -5) mm, knee bent down; the same pose parameters ``body_x``, ``pitch``, ``foot_below``)
with the foot body level (absolute angle 0), solved by the core:
q = [0.015, 0, 0, -0.58999, -1.31812, 1.90811] (rad).
"""

from __future__ import annotations

from climbopt import hookimpl
from climbopt.mechanics.builders import body
from climbopt.mechanics.declare import Contact, Declaration, Joint, Param, Pose, Target
from climbopt.plugin.interfaces import Morphology
from climbopt_plugins.morphologies.tail import KNEE_DOWN, POSE_PARAMS, Tail, body_and_leg, start

_TAIL = Tail.params


class Ankle(Morphology):
    __doc__ = __doc__
    name = "ankle"
    params = {
        **{k: _TAIL[k] for k in ("m_body", "m_leg", "a", "b", "l_leg")},
        "m_foot": Param(_TAIL["m_tail"].value, "kg", "foot mass (the tail's, 0.05 m0)"),
        "I_foot": Param(_TAIL["m_tail"].value * _TAIL["l_tail"].value ** 2 / 12, "kg m^2",
                        "foot inertia about the ankle (the tail's, m_tail l_tail^2 / 12)"),
        "r": Param(_TAIL["r"].value, "N m s/rad", "joint damping of A, B, D", lower=0.0,
                   strict=False),
        "g": _TAIL["g"],
    }
    pose_params = POSE_PARAMS
    joint_labels = {"alpha_A": "hip A", "alpha_B": "knee B", "alpha_D": "ankle D"}

    def declare(self, p):
        base, points, leg = body_and_leg(p)
        foot, toe = body("foot_body", p["m_foot"], p["I_foot"], {"toe": (0.0, -0.25 * p["l_leg"])})
        ankle = Joint("alpha_D", "lower_leg", foot, (0.0, -p["l_leg"]), True, p["r"])
        contacts = (Contact("foot_x", "x", "foot"), Contact("foot_y", "y", "foot"),
                    Contact("foot_angle", "angle", "foot_body"))
        return Declaration(
            base=base, joints=leg.joints + (ankle,), points={**points, **leg.points, **toe},
            contacts=contacts, groups={"foot": ("foot_x", "foot_y", "foot_angle")},
            wall_points=("foot",), links=leg.links + (("foot", "toe"),),
            ellipses=(("body", p["a"], p["b"]),),
            pose=Pose(start(p) + (Target("angle", "foot_body", 0.0),), sign=KNEE_DOWN),
        )


@hookimpl
def climbopt_morphologies():
    return [Ankle]
