"""Morphology ``three-segment-leg``: the tail climber with a leg of three segments.

Hip A, knee B and ankle D join the three leg segments; the tail C hangs from the body centre.
q = (x, y, phi, alpha_A, alpha_B, alpha_D, alpha_C) is derived from the joints. Contacts as for
``tail``: ``foot_x``, ``foot_y`` (group ``foot``), ``tail_x`` (group ``tail``). The start pose
is declared (body centre at (15, 0) mm, upright; foot on the wall at (0, -5) mm; tail tip on
the wall) and solved by the core from the seed. Use: ``climbopt --plugins-dir examples ...``.
"""

from climbopt import hookimpl
from climbopt.mechanics.builders import chain, elliptic_body, on_wall, placed
from climbopt.mechanics.declare import Contact, Declaration, Param, Pose
from climbopt.plugin.interfaces import Morphology


class ThreeSegmentLeg(Morphology):
    name = "three-segment-leg"
    params = {"m_body": Param(6.825e-3, "kg", "body mass"), "a": Param(7e-3, "m", "semi-axis x"),
              "b": Param(15e-3, "m", "semi-axis y"), "m_seg": Param(6.07e-4, "kg", "leg segment"),
              "l_seg": Param(7e-3, "m", "leg segment"), "m_tail": Param(4.55e-4, "kg", "tail"),
              "l_tail": Param(4e-2, "m", "tail"), "g": Param(9.81, "m/s^2", "gravity"),
              "r": Param(1e-4, "N m s/rad", "joint damping", lower=0.0, strict=False)}
    force_min = {"tail_x": 1e-6}
    joint_labels = {"alpha_A": "hip A", "alpha_B": "knee B", "alpha_D": "ankle D",
                    "alpha_C": "tail C"}

    def declare(self, p):
        body, points = elliptic_body("body", p["m_body"], p["a"], p["b"], {"body": (0.0, 0.0)})
        leg = chain("body", (0.0, 0.0), ("alpha_A", "alpha_B", "alpha_D"), p["l_seg"],
                    p["m_seg"], p["r"], ends=("knee", "ankle", "foot"), root="hip")
        tail = chain("body", (0.0, 0.0), ("alpha_C",), p["l_tail"], p["m_tail"], p["r"],
                     ends=("tail_tip",), root="tail_joint")
        return Declaration(
            base=body, joints=leg.joints + tail.joints,
            points={**points, **leg.points, **tail.points},
            contacts=(Contact("foot_x", "x", "foot"), Contact("foot_y", "y", "foot"),
                      Contact("tail_x", "x", "tail_tip")),
            groups={"foot": ("foot_x", "foot_y"), "tail": ("tail_x",)},
            wall_points=("foot", "tail_tip"), links=leg.links + tail.links,
            ellipses=(("body", p["a"], p["b"]),),
            pose=Pose(placed("body", 0.015, 0.0, "body") + on_wall("foot", -0.005)
                      + on_wall("tail_tip"), seed={"alpha_A": -0.5, "alpha_B": -1.0,
                                                   "alpha_D": 0.5}))


@hookimpl
def climbopt_morphologies():
    return [ThreeSegmentLeg]
