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
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

Scalar = Any  # float or casadi.SX


@dataclass(frozen=True)
class Param:
    """A physical parameter: default value (SI), unit and meaning.

    ``lower`` is the smallest admissible value; ``strict`` makes it exclusive (masses, lengths).
    """

    value: float
    unit: str
    doc: str = ""
    lower: float = 0.0
    strict: bool = True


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
