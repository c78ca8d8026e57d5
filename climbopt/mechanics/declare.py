"""Declarative building blocks of a planar morphology.

A morphology plugin declares *what* the robot is (bodies, joints, points, contacts); the core
(:mod:`climbopt.mechanics.derive`) derives *how* it moves (Euler-Lagrange, eq. A.1-A.8), once.

Frames and conventions (SI, planar, wall at x = 0, robot at x > 0, y up):

- The base body is a floating base with coordinates ``x``, ``y`` (its frame origin, m) and ``phi``
  (rad, counter-clockwise; positive pitches the head towards the wall).
- Every joint is a revolute joint: the child frame's origin sits at ``at`` in the parent frame,
  and its absolute angle is the parent's plus the joint coordinate.
- Body centres of mass and named points are given in their body's own frame. A body frame at
  angle 0 is aligned with the world frame, so a rod hanging straight down has its far end at
  ``(0, -length)``.

Numbers in a declaration may be plain floats or CasADi SX expressions of the parameters, so that
one derivation serves every parameter value.

The coordinates q are derived from the declaration: ``x, y, phi`` of the base, then one per
joint, in the order the declaration lists the joints. The start pose may be declared as targets
(``Pose``) that the core solves for q (:mod:`climbopt.mechanics.pose`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

Scalar = Any  # float or casadi.SX


@dataclass(frozen=True)
class Param:
    """A physical parameter: default value (SI), unit and meaning.

    ``lower`` is the smallest admissible value; ``strict`` makes it exclusive (masses, lengths).
    ``upper`` is the largest (inclusive; a start-pose parameter's declared range).
    ``bounds``: a start-pose parameter's range as a function of the morphology's parameter
    values, ``p -> (lower, upper)`` (a reach ``2 l_leg``, not a number fixed at one size);
    ``lower`` and ``upper`` are then its values at the defaults.
    """

    value: float
    unit: str
    doc: str = ""
    lower: float = 0.0
    strict: bool = True
    upper: float = math.inf
    bounds: Callable[[Mapping[str, float]], tuple[float, float]] | None = None

    def range(self, params: Mapping[str, float] | None = None) -> tuple[float, float]:
        """(lower, upper) at the parameter values ``params`` (the declared numbers without)."""
        if self.bounds is None or params is None:
            return self.lower, self.upper
        lo, hi = self.bounds(params)
        return float(lo), float(hi)


@dataclass(frozen=True)
class Body:
    """A rigid body: mass (kg), inertia about its centre of mass (kg m^2), com in its frame (m)."""

    name: str
    mass: Scalar
    inertia: Scalar
    com: tuple[Scalar, Scalar] = (0.0, 0.0)


@dataclass(frozen=True)
class Joint:
    """A revolute joint whose coordinate is ``name`` (rad).

    ``at`` is the joint location in the parent's frame (m). ``damping`` is r of eq. 4-5
    (N m s rad^-1). ``actuated`` joints carry a torque tau (a column of ``tau``).
    """

    name: str
    parent: str
    child: Body
    at: tuple[Scalar, Scalar] = (0.0, 0.0)
    actuated: bool = True
    damping: Scalar = 0.0


@dataclass(frozen=True)
class Point:
    """A named point fixed in ``body`` at ``at`` (m, body frame)."""

    body: str
    at: tuple[Scalar, Scalar] = (0.0, 0.0)


@dataclass(frozen=True)
class Contact:
    """A contact constraint holding one coordinate: ``x`` or ``y`` of a point, or a body's angle.

    Its multiplier lam is a force (N) along that axis on the point, or a moment (N m) on the body.
    Positive lam along x pushes the robot away from the wall.
    """

    name: str
    kind: Literal["x", "y", "angle"]
    target: str  # point name for x/y, body name for angle


@dataclass(frozen=True)
class Target:
    """A start-pose target: the world ``x`` or ``y`` of a point (m), or a body's absolute
    ``angle`` (rad, CCW), equal to ``value`` (a float or an SX expression of the parameters).

    ``Target("x", "foot")`` puts the foot on the wall; ``Target("x", "body", 0.015)`` puts the
    point ``body`` 15 mm from it; ``Target("angle", "body")`` holds the body upright.
    """

    kind: Literal["x", "y", "angle"]
    target: str  # point name for x/y, body name for angle
    value: Scalar = 0.0


@dataclass(frozen=True)
class Pose:
    """The documented start pose as targets the core solves for q (climbopt.mechanics.pose).

    A target's value may be an expression of the morphology's pose parameters
    (``Morphology.pose_params``, passed to ``declare`` with the physical parameters), so that
    the spec can set the pose by its physical meaning (``[morphology] pose = { body_x = ... }``).

    ``seed`` gives initial values of coordinates (by name, SI; the others start at 0): the
    solution found is the one the damped Newton iteration reaches from it, so the seed chooses
    the branch (knee up or down). ``sign`` asks for a branch explicitly: coordinate name -> +1
    or -1, the sign the solved coordinate must have (e.g. ``{"alpha_B": -1}``: knee bent down);
    a seed that reaches the other branch is retried with the coordinate's sign flipped. With
    fewer targets than coordinates, the solution is the one reached from the seed by
    minimum-norm steps (deterministic).
    """

    targets: tuple[Target, ...]
    seed: dict[str, float] = field(default_factory=dict)
    sign: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class Declaration:
    """Everything the core needs to derive a morphology's dynamics."""

    base: Body
    joints: tuple[Joint, ...]
    points: dict[str, Point]
    contacts: tuple[Contact, ...]
    groups: dict[str, tuple[str, ...]]
    wall_points: tuple[str, ...] = ()
    links: tuple[tuple[str, str], ...] = ()
    ellipses: tuple[tuple[str, Scalar, Scalar], ...] = field(default=())  # (body, a, b) to draw
    #: The shapes kept at x >= 0 when the spec asks for every shape out of the wall
    #: (``limits.wall = "shapes"``): named points and ``"ellipse:<body>"`` (that body's drawn
    #: ellipse, centred at its frame origin, semi-axes a across and b along its frame). None:
    #: every point a link joins and every drawn ellipse.
    clearance: tuple[str, ...] | None = None
    pose: Pose | None = None  # the start pose's targets (None: the plugin's default_pose)
